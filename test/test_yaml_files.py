"""The YAML inputs (marker maps, subject files) are read with bounds: a file that is not UTF-8, an
alias bomb, an oversized file or invalid YAML is one line naming the file (exit 1 from the
command line), never a traceback or gigabytes of memory."""

from __future__ import annotations

from pathlib import Path

import pytest

from legfoot_ros.files.marker_maps import load_marker_map
from legfoot_ros.outputs.process_outputs import read_subject
from legfoot_ros.files.yaml_files import MAX_YAML_ALIASES, MAX_YAML_BYTES, YamlFileError, read_yaml
from legfoot_ros.cli import main
from legfoot_ros.core.errors import LegfootError
from legfoot_ros.core.protocol import MarkerMapError

ROOT = Path(__file__).resolve().parents[1]


def _bomb(levels: int, width: int = 9) -> str:
    """A YAML alias bomb: each level a list of ``width`` aliases of the one before (width**levels
    elements once walked)."""
    lines = ["l0: &l0 [" + ", ".join(['"x"'] * width) + "]"]
    lines += [f"l{k}: &l{k} [" + ", ".join([f"*l{k - 1}"] * width) + "]" for k in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


def test_marker_map_cases_are_named_errors(tmp_path):
    """Not UTF-8: the byte and its offset; an alias bomb (9 levels of 9, 9**9 elements walked):
    refused by its alias count before it is built; over the size cap; invalid YAML. Each a
    ``MarkerMapError`` naming the file; the shipped maps still load."""
    cases = {"latin1.yaml": "name: x\nsides:\n  right:\n    M1: Talon\xe9\n".encode("latin-1"),
             "bomb.yaml": _bomb(9).encode(),
             "huge.yaml": b"# " + b"x" * MAX_YAML_BYTES + b"\n",
             "broken.yaml": b"sides: [right\n"}
    want = {"latin1.yaml": "not UTF-8 text (byte 0xe9", "bomb.yaml": f"at most {MAX_YAML_ALIASES} are read",
            "huge.yaml": f"over {MAX_YAML_BYTES:,} bytes", "broken.yaml": "not valid YAML"}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(MarkerMapError, match="marker map") as info:
            load_marker_map(tmp_path / name)
        assert str(info.value).startswith(f"{tmp_path / name}: ") and want[name] in str(info.value), str(info.value)
    assert load_marker_map("chiba_msfoot").name


def test_a_few_aliases_are_read(tmp_path):
    """A document with aliases under the bound reads as YAML says (the alias is the same list)."""
    doc_path = tmp_path / "aliases.yaml"
    doc_path.write_text("a: &a [1, 2]\nb: *a\n", encoding="utf-8")
    assert read_yaml(doc_path, "probe") == {"a": [1, 2], "b": [1, 2]}
    assert issubclass(YamlFileError, LegfootError)


def test_a_damaged_subject_file_and_map_are_one_line_errors(tmp_path, capsys):
    """Through ``legfoot process``: a non-UTF-8 marker map and a non-UTF-8 subject file give exit 1
    and one line naming the file, no traceback."""
    trial = ROOT / "bags" / "synthetic_static.tsv"
    bad_map = tmp_path / "map.yaml"
    bad_map.write_bytes(b"sides:\n  right:\n    M1: \xff\n")
    assert main(["process", "--no-rrd", str(trial), "--markers", str(bad_map), "--out", str(tmp_path / "a")]) == 1
    err = capsys.readouterr().err
    assert f"{bad_map}: the marker map is not UTF-8 text" in err and "Traceback" not in err
    bad_subject = tmp_path / "subject.yaml"
    bad_subject.write_bytes(b"format: legfoot_ros subject 1\nsubject: \xfe\n")
    with pytest.raises(LegfootError, match="the subject file is not UTF-8 text"):
        read_subject(bad_subject)
    assert main(["process", "--no-rrd", str(trial), "--markers", "legfoot_synthetic", "--subject", str(bad_subject),
                 "--out", str(tmp_path / "b")]) == 1
    err = capsys.readouterr().err
    assert f"{bad_subject}: the subject file is not UTF-8 text" in err and "Traceback" not in err
