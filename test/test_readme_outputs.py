"""The output tables of docs/outputs.md list what ``legfoot process`` writes: every results.csv
column (the table's patterns expanded: ``<dof>``, ``<joint>``, ``{a,b}``) and every top-level
summary.json key, and the sign-convention tables of docs/conventions.md are ``legfoot
conventions``'s."""

from __future__ import annotations

import itertools
import re
from pathlib import Path

import pytest

from legfoot_ros.outputs.process_outputs import results_columns
from legfoot_ros.core.conventions import DOF_NAMES, REACTION_JOINTS, conventions_markdown

DOCS = Path(__file__).resolve().parents[1] / "docs"
OUTPUTS = (DOCS / "outputs.md").read_text(encoding="utf-8")
CONVENTIONS = (DOCS / "conventions.md").read_text(encoding="utf-8")


def _table_after(marker: str) -> list[str]:
    """First cells of the Markdown table that follows ``marker`` in the Outputs section."""
    outputs = OUTPUTS.index("## Outputs")  # the process outputs' section
    rest = OUTPUTS[OUTPUTS.index(marker, outputs):].splitlines()[1:]
    rows, started = [], False
    for line in rest:
        line = line.strip()
        if line.startswith("|"):
            started = True
            if not set(line) <= set("|-: "):
                rows.append(line.strip("|").split("|")[0].strip())
        elif started:
            break
    return rows[1:]  # without the header


def _expand(cell: str) -> set[str]:
    out: set[str] = set()
    for name in re.findall(r"`([^`]+)`", cell):
        parts = re.split(r"(<dof>|<joint>|\{[^}]+\})", name)
        choices = []
        for p in parts:
            if p == "<dof>":
                choices.append(DOF_NAMES)
            elif p == "<joint>":
                choices.append(REACTION_JOINTS)
            elif p.startswith("{"):
                choices.append(tuple(p[1:-1].split(",")))
            else:
                choices.append((p,))
        out |= {"".join(c) for c in itertools.product(*choices)}
    return out


def test_every_results_column_is_in_the_outputs_table():
    """The patterns of docs/outputs.md's results.csv table expand to exactly the written columns."""
    listed = set().union(*(_expand(c) for c in _table_after("- `results.csv`:")))
    assert listed == set(results_columns()), (set(results_columns()) - listed, listed - set(results_columns()))


CHIBA03 = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "chiba_msfoot" / "walkNorm_NP1023a03.c3d"


@pytest.mark.skipif(not CHIBA03.is_file(), reason=f"shared trial not found: {CHIBA03}")
def test_every_summary_key_is_in_the_outputs_table(tmp_path):
    """Every top-level key of a chiba run's summary.json is named in docs/outputs.md's table."""
    import json

    from legfoot_ros.cli import main

    assert main(["process", str(CHIBA03), "--markers", "chiba_msfoot", "--side", "right", "--out", str(tmp_path),
                 "--no-recording", "--no-report"]) == 0
    doc = json.loads((tmp_path / "summary.json").read_text())
    listed = set()
    for cell in _table_after("- `summary.json`:"):
        listed |= {n.split(".")[0].split("[")[0] for n in re.findall(r"`([^`]+)`", cell)}
    assert set(doc) <= listed, set(doc) - listed


def test_the_documented_sign_tables_are_the_conventions_module():
    """docs/conventions.md prints ``conventions_markdown()`` verbatim (one source of the signs)."""
    assert conventions_markdown() in CONVENTIONS
