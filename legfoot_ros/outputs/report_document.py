"""The report as one document: ``DIR/report.html``, beside the per-page figures of ``DIR/report/``.

One self-contained HTML page (no file, script or style sheet outside it; no new dependency): the
tables as HTML tables (the spatiotemporal parameters, the strides with their status), then every
figure inlined in the order of the report's pages: an SVG page as its own markup, a PNG as a
``data:`` image, a PDF as a ``data:`` object (shown by browsers with a PDF viewer; the page also
names the file beside it). It is written from the pages just drawn and the tables' contents
(:class:`~.report_figure.TableView`), so it costs the time of reading the pages back (about a
millisecond for an SVG report).
"""

from __future__ import annotations

import base64
import re
from html import escape
from pathlib import Path
from typing import Sequence

from legfoot_ros.outputs.report_figure import TableView

REPORT_HTML = "report.html"

_CSS = """
body { font-family: "DejaVu Sans", Arial, Helvetica, sans-serif; margin: 1.5em; color: #111; }
h1 { font-size: 1.35em; } h2 { font-size: 1.1em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.85em; }
th, td { border: 1px solid #999; padding: 0.2em 0.55em; text-align: left; vertical-align: top; }
th { background: #eee; }
tr.excluded td { color: #a33; }
.notes { font-size: 0.8em; color: #333; white-space: pre-wrap; }
figure { margin: 1.2em 0; page-break-inside: avoid; }
figure svg, figure img, figure object { width: 100%; max-width: 1200px; height: auto; border: 1px solid #ddd; }
figcaption { font-size: 0.8em; color: #555; }
"""

STRIDE_TABLE: tuple[tuple[str, str, int | None], ...] = (
    ("trial", "trial", None), ("side", "side", None), ("cycle", "stride", None),
    ("start_s", "IC (s)", 3), ("toe_off_s", "TO (s)", 3), ("end_s", "next IC (s)", 3),
    ("stride_time_s", "stride time (s)", 3), ("stride_length_m", "stride length (m)", 3),
    ("walking_speed_m_s", "speed (m/s)", 2), ("cadence_steps_per_min", "cadence (steps/min)", 1),
    ("stance_pct", "stance (%)", 1), ("stance_kinetics_coverage", "stance with kinetics", 2),
    ("talocrural_flexion_moment_max_nm_per_kg", "peak talocrural moment (N·m/kg)", 3),
    ("talocrural_flexion_power_max_w_per_kg", "peak talocrural power (W/kg)", 2))
"""The columns of strides.csv the document's strides table shows: (column, heading, decimals)."""


def table_html(view: TableView) -> str:
    """A table page's content (title, header, rows, notes) as HTML."""
    head = "".join(f"<th>{escape(c)}</th>" for c in view.columns)
    rows = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in row) + "</tr>" for row in view.rows)
    notes = f'<p class="notes">{escape(view.notes)}</p>' if view.notes else ""
    return f"<h2>{escape(view.title)}</h2>\n<table><tr>{head}</tr>{rows}</table>\n{notes}\n"


def _number(text: str, decimals: int | None) -> str:
    if decimals is None or not text:
        return text
    try:
        return f"{float(text):.{decimals}f}"
    except ValueError:
        return text


def strides_html(rows: Sequence[dict[str, str]]) -> str:
    """The strides (strides.csv rows) as an HTML table: key columns and each stride's status."""
    shown = [c for c in STRIDE_TABLE if any(row.get(c[0]) for row in rows) or c[0] in ("trial", "side", "cycle")]
    if len({row.get("trial") for row in rows}) <= 1:
        shown = [c for c in shown if c[0] != "trial"]
    head = "".join(f"<th>{escape(h)}</th>" for _, h, _ in shown) + "<th>status</th>"
    body = []
    for row in rows:
        status = "included" if not row.get("excluded") else f"excluded: {row['excluded']}"
        if row.get("kinetics") == "0":
            status += "; no kinetics" + (f" ({row['kinetics_note']})" if row.get("kinetics_note") else "")
        cells = "".join(f"<td>{escape(_number(row.get(c, ''), dec))}</td>" for c, _, dec in shown)
        cls = ' class="excluded"' if row.get("excluded") else ""
        body.append(f"<tr{cls}>{cells}<td>{escape(status)}</td></tr>")
    return (f"<h2>Strides ({len(rows)}; every stride, included or excluded: strides.csv)</h2>\n"
            f"<table><tr>{head}</tr>{''.join(body)}</table>\n")


_XML_DECL = re.compile(r"^\s*<\?xml[^>]*\?>\s*")


def figure_html(path: str | Path) -> str:
    """One page inlined: SVG markup, or a PNG/PDF as a base64 ``data:`` URI."""
    p = Path(path)
    caption = f"<figcaption>{escape(p.parent.name + '/' + p.name)}</figcaption>"
    suffix = p.suffix.lower()
    if suffix == ".svg":
        return f"<figure>{_XML_DECL.sub('', p.read_text(encoding='utf-8'))}{caption}</figure>\n"
    data = base64.b64encode(p.read_bytes()).decode("ascii")
    if suffix == ".png":
        return f'<figure><img alt="{escape(p.stem)}" src="data:image/png;base64,{data}">{caption}</figure>\n'
    if suffix == ".pdf":
        return (f'<figure><object type="application/pdf" data="data:application/pdf;base64,{data}" '
                f'height="800">{escape(p.name)} (PDF)</object>{caption}</figure>\n')
    raise ValueError(f"{p}: expected an .svg, .png or .pdf page")


def write_report_html(path: str | Path, *, title: str, figures: Sequence[Path], tables: Sequence[TableView] = (),
                      strides: Sequence[dict[str, str]] = (), notes: Sequence[str] = ()) -> Path:
    """``path``: the report document (module docstring): ``title``, ``notes`` (paragraphs),
    ``tables``, the ``strides`` table (strides.csv rows) and the ``figures`` inlined."""
    from legfoot_ros import __version__

    parts = [f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{escape(title)}</title>"
             f"<style>{_CSS}</style></head><body>\n<h1>{escape(title)}</h1>\n"]
    parts += [f"<p>{escape(n)}</p>\n" for n in notes]
    parts += [table_html(t) for t in tables]
    if strides:
        parts.append(strides_html(strides))
    parts += [figure_html(f) for f in figures]
    parts.append(f'<p class="notes">legfoot_ros {escape(__version__)}; the pages are also in report/ beside this '
                 f"file, the numbers in summary.json, strides.csv and cycles.csv.</p>\n</body></html>\n")
    out = Path(path)
    out.write_text("".join(parts), encoding="utf-8")
    return out


__all__ = ["REPORT_HTML", "STRIDE_TABLE", "figure_html", "strides_html", "table_html", "write_report_html"]
