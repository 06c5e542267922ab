"""The reports' HTML toolkit: a self-contained page, escaping, embedded figures, the metrics table.

Images are embedded as ``data:`` URIs and a Content-Security-Policy forbids any network access: a page can
be mailed or opened offline. No JavaScript. Every metrics cell carries the exact JSON value in
``data-value`` beside the rounded text, so a reader (or a test) can check the table against ``metrics.json``.
The pages: :mod:`unimarch.viz.report` (a run), :mod:`unimarch.viz.reproduction_report` (the paper's
Section 4), :mod:`unimarch.viz.compare_report`.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import tomllib
from pathlib import Path

from ..errors import InputError

__all__ = [
    "REPORT_NAME",
    "ANIMATION_CAPTION",
    "esc",
    "code_spans",
    "format_value",
    "embedded_figure",
    "drawn_figure",
    "animation_html",
    "metrics_table",
    "html_page",
    "how_to_read",
    "files_list",
    "read_run_directory",
]

REPORT_NAME = "report.html"

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,Helvetica,Arial,sans-serif;
max-width:1100px;margin:0 auto;
padding:1.2em 1.5em 3em;color:#222;line-height:1.45}
h1{font-size:1.55em;margin-bottom:.2em}
h2{font-size:1.25em;margin-top:1.8em;border-bottom:1px solid #ddd;padding-bottom:.2em}
h3{font-size:1.05em;margin-top:1.4em}
.lead{color:#555;margin-top:0}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #ccc;padding:.3em .6em;text-align:left;vertical-align:top}
th{background:#f3f3f3}td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
figure{margin:1.2em 0}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.9em;color:#444;margin-top:.3em}
pre{background:#f7f7f7;border:1px solid #e3e3e3;padding:.7em;overflow-x:auto;font-size:.85em}
.note{background:#fff8e6;border-left:4px solid #f4a259;padding:.5em .8em;margin:.8em 0}
.good{color:#17692b}.bad{color:#a8201a}
.contact{background:#fde8ea;border:2px solid #c8102e;border-left-width:8px;padding:.6em .9em;margin:1em 0;
color:#5a0010}.contact strong:first-child{color:#c8102e;font-size:1.1em;letter-spacing:.02em}
td.touch{background:#fde8ea;color:#c8102e;font-weight:700}td.clear{color:#17692b}
dl{display:grid;grid-template-columns:max-content auto;gap:.2em 1em}dt{font-weight:600}dd{margin:0}
footer{margin-top:3em;color:#777;font-size:.85em}
"""

_CSP = (
    "default-src 'none'; img-src data:; media-src data:; style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'"
)

_HOW_TO_READ_TEMPLATE = """<h2 id="read">How to read this report</h2>
<dl>
<dt>R1 .. Rn</dt><dd>the robots in the paper's numbering; the leader ({leader} here; the last one in a
chain) tracks the marching path m(t); in a chain each follower R<sub>i</sub> keeps the offset
c<sub>(i+1)i</sub> from R<sub>i+1</sub>.</dd>
<dt>e<sub>i</sub></dt><dd>formation error z<sub>i</sub> &minus; z<sub>i</sub>* of robot i (the leader's is
its tracking error), where z<sub>i</sub> is the midpoint of the wheel axis (eqs. 5&ndash;6).</dd>
<dt>&eta;<sub>4</sub></dt><dd>the complementary orientation law that takes over while a robot's linear speed
|&xi;| is below the threshold &delta; (eqs. 15&ndash;16); shaded orange in the time plots, orange in the
animation.</dd>
<dt>J</dt><dd>the performance index of Sec. 4.2, &int; sqrt(&Sigma; e<sub>i</sub>&sup2;) dt over the run.</dd>
<dt>Units</dt><dd>metres, seconds, radians; u in m/s&sup2;, w and wheel speeds in rad/s.</dd>
</dl>"""


def how_to_read(metrics: dict | None = None) -> str:
    leader = (metrics or {}).get("leader", "R3")
    return _HOW_TO_READ_TEMPLATE.replace("{leader}", html.escape(str(leader)))


# ------------------------------------------------------------------------------------------ helpers
def esc(text) -> str:
    return html.escape(str(text), quote=True)


def code_spans(text: str) -> str:
    """Plain ``text`` as HTML: everything escaped, each `span` in backticks shown as ``<code>``."""
    parts = str(text).split("`")
    return "".join(esc(p) if i % 2 == 0 else f"<code>{esc(p)}</code>" for i, p in enumerate(parts))


def format_value(value) -> str:
    """How a metric value is shown: 4 significant digits for floats, lists joined per robot."""
    if value is None:
        return "never" if value is None else ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if value == 0.0:
            return "0"
        if not math.isfinite(value):
            return str(value)
        return f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(format_value(v) for v in value)
    if isinstance(value, dict):
        return "; ".join(f"{k}: {format_value(v)}" for k, v in value.items())
    return str(value)


def _data_uri(file: Path, mime: str) -> str:
    return f"data:{mime};base64," + base64.b64encode(file.read_bytes()).decode("ascii")


#: Image types a browser shows in an ``<img>``, in the order a figure's files are preferred for embedding.
_EMBEDDABLE = {".png": "image/png", ".svg": "image/svg+xml", ".gif": "image/gif"}
_FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def embedded_figure(file: Path, caption: str, alt: str) -> str:
    if not file.exists():
        return ""
    return (
        f'<figure id="{esc(file.stem)}"><img src="{_data_uri(file, _EMBEDDABLE[file.suffix])}" alt="{esc(alt)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


def drawn_figure(directory: Path, stem: str, caption: str, alt: str) -> str:
    """Figure ``stem`` of ``directory`` as it was written: its PNG embedded, else its SVG; a PDF alone is named,
    not shown (browsers do not show PDF in an image). The caption names the figure's other files."""
    files = [directory / f"{stem}{suffix}" for suffix in _FIGURE_SUFFIXES]
    files = [f for f in files if f.exists()]
    if not files:
        return ""
    others = files[1:] if files[0].suffix in _EMBEDDABLE else files
    also = (" Also as " + ", ".join(f"<code>{esc(f.name)}</code>" for f in others) + ".") if others else ""
    if files[0].suffix in _EMBEDDABLE:
        return embedded_figure(files[0], caption + also, alt)
    return (
        f'<figure id="{esc(stem)}"><p class="note">Written as PDF only (not shown here): '
        f"<code>{esc(files[0].name)}</code>.</p><figcaption>{caption}</figcaption></figure>"
    )


def metrics_table(
    metrics: dict, *, robots: list[str] | None = None, run: str = "", descriptions: dict[str, str] | None = None
) -> str:
    """An HTML table of ``metrics``: metric, meaning, value (rounded), the exact value in ``data-value``.

    ``descriptions`` maps a key to its meaning (default :data:`unimarch.sim.metrics.METRIC_DESCRIPTIONS`);
    unknown keys are shown with their name only.
    """
    if descriptions is None:
        from ..sim.metrics import METRIC_DESCRIPTIONS as descriptions
    rows = []
    for key, value in metrics.items():
        desc = descriptions.get(key, "")
        exact = esc(json.dumps(value, allow_nan=True))
        shown = format_value(value)
        if isinstance(value, list) and robots and len(value) == len(robots) and key != "robots":
            shown = ", ".join(f"{r}: {format_value(v)}" for r, v in zip(robots, value, strict=True))
        rows.append(
            f'<tr><th scope="row"><code>{esc(key)}</code></th><td>{esc(desc)}</td>'
            f'<td class="num" data-key="{esc(key)}" data-value="{exact}">{esc(shown)}</td></tr>'
        )
    return (
        f'<table class="metrics" '
        f'data-run="{esc(run)}"><thead><tr><th>metric</th><th>meaning</th><th>value</th></tr></thead>'
        f"<tbody>{''.join(rows)}</tbody></table>"
    )


def html_page(title: str, body: str) -> str:
    """A self-contained HTML page (the reports' style and content policy) around ``body``."""
    version = _version()
    when = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{_CSP}">'
        f'<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{esc(title)}</title><style>{_CSS}</style></head><body>\n{body}\n"
        f"<footer>Written by unimarch {version} on {when}. Self-contained: images are embedded; "
        f"no network access is needed or made.</footer></body></html>\n"
    )


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("unimarch")
    except Exception:  # noqa: BLE001 - a report without a version is still a report
        return ""


def read_run_directory(directory: Path) -> tuple[dict, str, dict]:
    mfile, sfile = directory / "metrics.json", directory / "scenario.toml"
    for f in (mfile, sfile):
        if not f.exists():
            raise InputError(f"{str(directory)!r} has no {f.name}; give a directory written by `unimarch run`")
    metrics = json.loads(mfile.read_text(encoding="utf-8"))
    text = sfile.read_text(encoding="utf-8")
    try:
        scenario = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{str(sfile)!r} is not valid TOML ({exc}); re-run `unimarch run` to rewrite it") from None
    return metrics, text, scenario


def animation_html(file: Path, caption: str) -> str:
    if not file.exists():
        return ""
    mp4 = file.with_suffix(".mp4")
    also = f" The same animation as MP4: <code>{esc(mp4.name)}</code> in this directory." if mp4.exists() else ""
    return embedded_figure(file, esc(caption) + also, "animation of the robots")


ANIMATION_CAPTION = (
    "The robots moving along the path (dashed; the star is m(t) now), with trails of their last "
    "seconds and the formation links. A robot's body turns orange while it is in eta4. "
    "Time runs from t = 0 to t_f."
)


def files_list(directory: Path) -> str:
    names = sorted(p.name for p in directory.iterdir() if not p.name.startswith("."))
    return "<p>Files in this directory: " + ", ".join(f"<code>{esc(n)}</code>" for n in names) + ".</p>"
