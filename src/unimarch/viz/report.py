"""``report.html``: one self-contained page per run directory and per reproduction directory.

The page is built from the files already in the directory (``scenario.toml``, ``metrics.json``, the figure
PNGs, ``animation.gif``; for the reproduction ``reproduction.json`` and the runs' sub-directories), so a
report always shows what was saved. Images are embedded as ``data:`` URIs and a Content-Security-Policy
forbids any network access: the file can be mailed or opened offline. No JavaScript.

Every metrics cell carries the exact JSON value in ``data-value`` beside the rounded text, so a reader (or
a test) can check the table against ``metrics.json``.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import tomllib
from pathlib import Path

from ..atomic import write_text_atomic
from ..errors import InputError

__all__ = [
    "drawn_figure",
    "html_page",
    "contact_flag",
    "format_value",
    "metrics_table",
    "write_run_report",
    "write_reproduction_report",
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
    "default-src 'none'; img-src data:; media-src data:; style-src 'unsafe-inline'; "
    "base-uri 'none'; form-action 'none'"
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


def _how_to_read(metrics: dict | None = None) -> str:
    leader = (metrics or {}).get("leader", "R3")
    return _HOW_TO_READ_TEMPLATE.replace("{leader}", html.escape(str(leader)))


# ------------------------------------------------------------------------------------------ helpers
def _esc(text) -> str:
    return html.escape(str(text), quote=True)


def _code_spans(text: str) -> str:
    """Plain ``text`` as HTML: everything escaped, each `span` in backticks shown as ``<code>``."""
    parts = str(text).split("`")
    return "".join(_esc(p) if i % 2 == 0 else f"<code>{_esc(p)}</code>" for i, p in enumerate(parts))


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


def _figure(file: Path, caption: str, alt: str) -> str:
    if not file.exists():
        return ""
    return (
        f'<figure id="{_esc(file.stem)}"><img src="{_data_uri(file, _EMBEDDABLE[file.suffix])}" alt="{_esc(alt)}">'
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
    also = (" Also as " + ", ".join(f"<code>{_esc(f.name)}</code>" for f in others) + ".") if others else ""
    if files[0].suffix in _EMBEDDABLE:
        return _figure(files[0], caption + also, alt)
    return (f'<figure id="{_esc(stem)}"><p class="note">Written as PDF only (not shown here): '
            f"<code>{_esc(files[0].name)}</code>.</p><figcaption>{caption}</figcaption></figure>")


def metrics_table(metrics: dict, *, robots: list[str] | None = None, run: str = "",
                  descriptions: dict[str, str] | None = None) -> str:
    """An HTML table of ``metrics``: metric, meaning, value (rounded), the exact value in ``data-value``.

    ``descriptions`` maps a key to its meaning (default :data:`unimarch.sim.metrics.METRIC_DESCRIPTIONS`);
    unknown keys are shown with their name only.
    """
    if descriptions is None:
        from ..sim.metrics import METRIC_DESCRIPTIONS as descriptions
    rows = []
    for key, value in metrics.items():
        desc = descriptions.get(key, "")
        exact = _esc(json.dumps(value, allow_nan=True))
        shown = format_value(value)
        if isinstance(value, list) and robots and len(value) == len(robots) and key != "robots":
            shown = ", ".join(f"{r}: {format_value(v)}" for r, v in zip(robots, value, strict=True))
        rows.append(
            f'<tr><th scope="row"><code>{_esc(key)}</code></th><td>{_esc(desc)}</td>'
            f'<td class="num" data-key="{_esc(key)}" data-value="{exact}">{_esc(shown)}</td></tr>'
        )
    return (
        f'<table class="metrics" '
        f'data-run="{_esc(run)}"><thead><tr><th>metric</th><th>meaning</th><th>value</th></tr></thead>'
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
        f"<title>{_esc(title)}</title><style>{_CSS}</style></head><body>\n{body}\n"
        f"<footer>Written by unimarch {version} on {when}. Self-contained: images are embedded; "
        f"no network access is needed or made.</footer></body></html>\n"
    )


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("unimarch")
    except Exception:  # noqa: BLE001 - a report without a version is still a report
        return ""


def _read_run(directory: Path) -> tuple[dict, str, dict]:
    mfile, sfile = directory / "metrics.json", directory / "scenario.toml"
    for f in (mfile, sfile):
        if not f.exists():
            raise InputError(
                f"{str(directory)!r} has no {f.name}; give a directory written by `unimarch run`"
            )
    metrics = json.loads(mfile.read_text(encoding="utf-8"))
    text = sfile.read_text(encoding="utf-8")
    try:
        scenario = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(
            f"{str(sfile)!r} is not valid TOML ({exc}); re-run `unimarch run` to rewrite it"
        ) from None
    return metrics, text, scenario


def _scenario_summary(sc: dict, metrics: dict) -> str:
    ctl, path, form, sim = (sc.get(k, {}) for k in ("controller", "path", "formation", "simulation"))
    items = [
        (
            "law",
            f"{ctl.get('law', metrics.get('law', '?'))}"
            + "".join(
                f", {k} = {ctl[k]:g}"
                for k in ("k0", "k1", "c0", "c1", "q0", "delta")
                if isinstance(ctl.get(k), int | float)
            )
            + (f", delta_exit = {ctl['delta_exit']:g}" if isinstance(ctl.get("delta_exit"), int | float)
               else ", delta_exit = delta (one threshold)" if "delta" in ctl else "")
            + "".join(f", {k} = {ctl[k]}" for k in ("theta_reading", "eta4_reading", "angle_error", "min_dwell")
                      if k in ctl),
        ),
        ("path", ", ".join(f"{k} = {v}" for k, v in path.items())),
        ("formation", ", ".join(f"{k} = {v}" for k, v in form.items())),
        ("simulation", ", ".join(f"{k} = {v}" for k, v in sim.items())),
        (
            "robots",
            f"{len(sc.get('robots', []))} ({', '.join(metrics.get('robots', []))}), "
            f"leader {metrics.get('leader', '?')}",
        ),
    ]
    if "robot" in sc:
        units = {"wheel_radius": " m", "axle_length": " m", "radius": " m", "max_wheel_speed": " rad/s"}
        items.append(("robot", ", ".join(f"{k} = {v}{units.get(k, '')}" for k, v in sc["robot"].items())))
    else:
        from .style import DEFAULT_ROBOT as d

        items.append(("robot geometry", f"not given: wheel speeds use the ASSUMED r = {d.wheel_radius:g} m, "
                                        f"L = {d.axle_length:g} m (the paper does not give the YSR-A's geometry)"))
    return "<dl>" + "".join(f"<dt>{_esc(k)}</dt><dd>{_esc(v)}</dd>" for k, v in items) + "</dl>"


def _run_figures_html(directory: Path) -> str:
    from .files import RUN_FIGURES  # a dict of captions; importing files does not import matplotlib

    parts = [drawn_figure(directory, stem, _esc(cap), stem) for stem, cap in RUN_FIGURES.items()]
    return "".join(p for p in parts if p)


def _animation_html(file: Path, caption: str) -> str:
    if not file.exists():
        return ""
    mp4 = file.with_suffix(".mp4")
    also = (
        f" The same animation as MP4: <code>{_esc(mp4.name)}</code> in this directory."
        if mp4.exists()
        else ""
    )
    return _figure(file, _esc(caption) + also, "animation of the robots")


_ANIMATION_CAPTION = (
    "The robots moving along the path (dashed; the star is m(t) now), with trails of their last "
    "seconds and the formation links. A robot's body turns orange while it is in eta4. "
    "Time runs from t = 0 to t_f."
)


def _files_list(directory: Path) -> str:
    names = sorted(p.name for p in directory.iterdir() if not p.name.startswith("."))
    return "<p>Files in this directory: " + ", ".join(f"<code>{_esc(n)}</code>" for n in names) + ".</p>"


# ------------------------------------------------------------------------------------------ proximity
def _radius_source(sc: dict):
    """Where the saved scenario's robot radius comes from (:func:`unimarch.viz.contacts.radius_source`)."""
    from .contacts import radius_source

    robot = sc.get("robot")
    return radius_source(robot if isinstance(robot, dict) else None)


def _pair(names) -> str:
    return "–".join(str(n) for n in names) if names else "—"


def _seconds(value) -> str:
    return "—" if value is None else f"{value:.4g} s"


def contact_flag(near: dict, where: str = "") -> str:
    """The report's flag when robots touch (``near``: ``metrics.json``'s ``proximity``), else ``""``."""
    if not near.get("contact"):
        return ""
    return (
        f'<div class="contact" role="alert" data-contact="yes"><strong>&#9888; Robots touch{_esc(where)}.</strong> '
        f"{_esc(' and '.join(near.get('first_contact_pair') or []))} come closer than 2&nbsp;&times;&nbsp;radius = "
        f"{near['contact_distance']:g} m at t = {near['first_contact_t']:.4g} s; robots are closer than that for "
        f"{near['time_in_contact']:.4g} s in all; the closest approach is {near['min_distance']:.4g} m "
        f"({_esc(_pair(near.get('min_distance_pair')))} at t = {near['min_distance_t']:.4g} s). The marching "
        "laws do not keep robots apart: see the <code>[avoidance]</code> options (docs/avoidance.md) or the "
        "formation's offsets.</div>"
    )


def _proximity_rows(near: dict, source) -> list[tuple[str, str, str, str]]:
    """``(label, shown, data-key, exact JSON)`` rows of a run's proximity; ``source`` its radius source."""
    def exact(key):
        return json.dumps(near.get(key), allow_nan=True)

    has_radius = "radius" in near
    if not near:
        verdict = "not recorded (metrics.json written before proximity was reported: re-run)"
    elif not has_radius:
        verdict = "not assessed: no robot radius"
    else:
        verdict = "TOUCH" if near.get("contact") else "no contact"
    rows = [
        ("contact", verdict, "contact", exact("contact")),
        ("closest approach (centre to centre)", format_value(near.get("min_distance")) + " m"
         if near.get("min_distance") is not None else "—", "min_distance", exact("min_distance")),
        ("closest pair", _pair(near.get("min_distance_pair")), "min_distance_pair", exact("min_distance_pair")),
        ("at time", _seconds(near.get("min_distance_t")), "min_distance_t", exact("min_distance_t")),
        ("robot radius", source.describe() if has_radius else "not given: contacts are not assessed",
         "radius", exact("radius")),
        ("contact distance 2 radius", f"{near['contact_distance']:g} m" if has_radius else "—",
         "contact_distance", exact("contact_distance")),
        ("time closer than 2 radius", _seconds(near.get("time_in_contact")) if has_radius else "—",
         "time_in_contact", exact("time_in_contact")),
        ("first contact", (f"{_pair(near.get('first_contact_pair'))} at t = {near['first_contact_t']:.4g} s"
                           if near.get("contact") else ("never" if has_radius else "—")),
         "first_contact_t", exact("first_contact_t")),
    ]
    return rows


_NUMERIC_ROWS = ("min_distance", "min_distance_t", "contact_distance", "time_in_contact")


def _cell_class(key: str, near: dict) -> str:
    """``num`` for numbers; the contact verdict red (``touch``) or green (``clear``)."""
    classes = ["num"] if key in _NUMERIC_ROWS else []
    if key == "contact" and "radius" in near:
        classes.append("touch" if near.get("contact") else "clear")
    return " ".join(classes)


def _proximity_html(metrics: dict, sc: dict) -> str:
    """A run report's proximity section: the flag when robots touch, the table, where the radius is from."""
    near = metrics.get("proximity") or {}
    source = _radius_source(sc)
    rows = _proximity_rows(near, source)
    body = ['<h2 id="proximity">Proximity and contacts</h2>']   # the flag itself is at the top of the page
    cells = []
    for label, shown, key, exact in rows:
        cells.append(f'<tr><th scope="row">{_esc(label)}</th><td class="{_cell_class(key, near)}" '
                     f'data-key="{_esc(key)}" data-value="{_esc(exact)}">{_esc(shown)}</td></tr>')
    body.append(f'<table class="proximity" data-contact="{_contact_state(near)}"><tbody>{"".join(cells)}'
                "</tbody></table>")
    body.append(_proximity_note([("", near, source)]))
    return "".join(body)


def _contact_state(near: dict) -> str:
    return "yes" if near.get("contact") else ("no" if "radius" in near else "unknown")


def _proximity_note(runs: list[tuple[str, dict, object]]) -> str:
    """What the numbers mean; for a run without a radius its closest approach against the assumed YSR-A
    footprint, for an assumed radius the assumption. ``runs``: ``(name, proximity, radius source)``."""
    from ..sim.testbed import ROBOT_PRESETS

    text = ("Distances are between the robots' controlled points z (the wheel axis' midpoints), at the "
            "simulation's own points; two robots touch when they are closer than twice the radius of the disc "
            "that holds a robot's body.")
    assumed = ROBOT_PRESETS["ysr-a-assumed"].radius
    named = len(runs) > 1
    for name, near, source in runs:
        where = f" ({name})" if named else ""
        if "radius" not in near and near.get("min_distance") is not None:
            side = "below" if near["min_distance"] < 2 * assumed else "above"
            text += (f" Without a radius{where}: for comparison only, the paper's YSR-A robots with the ASSUMED "
                     f"radius {assumed:g} m would touch below {2 * assumed:g} m, and the closest approach is "
                     f"{side} that.")
        elif source.assumed:
            text += f" The radius{where} is an assumption: {source.note}."
    return f"<p>{_esc(text)}</p>"


# ------------------------------------------------------------------------------------------ run report
def write_run_report(directory: str | Path, *, note: str = "", descriptions: dict[str, str] | None = None) -> Path:
    """Write ``directory/report.html`` from what the run directory holds; returns its path.

    ``note`` is plain text shown above the scenario (escaped; a span in backticks is shown as code), so a
    path or a name in it can never become markup. ``descriptions``: the meaning of each metric key for the
    metrics table (default :data:`unimarch.sim.metrics.METRIC_DESCRIPTIONS`; a live run adds its ``live_*`` keys).
    """
    directory = Path(directory)
    metrics, toml_text, sc = _read_run(directory)
    name = sc.get("name", directory.name)
    figs = _run_figures_html(directory)
    anim = _animation_html(directory / "animation.gif", _ANIMATION_CAPTION)
    sim = sc.get("simulation", {})
    as_run = (f"{metrics.get('law', sc.get('controller', {}).get('law', '?'))}, "
              f"{metrics.get('method', sim.get('method', '?'))}, t_f = {format_value(metrics.get('t_final'))} s, "
              f"{len(metrics.get('robots', sc.get('robots', [])))} robots")
    # the subtitle is what ran (from metrics.json); the file's description may predate --law / --set
    head = [f"<h1>unimarch run: {_esc(name)}</h1>", f'<p class="lead">As run: {_esc(as_run)}.</p>']
    if sc.get("description"):
        head.append(f"<p>Description in the scenario file: {_esc(sc['description'])}</p>")
    if sc.get("source"):
        head.append(f"<p>Source: {_esc(sc['source'])}</p>")
    key = [
        ("J (integral, m s)", metrics.get("J_integral")),
        ("J with 1/t_f (m)", metrics.get("J_normalized")),
        ("final formation error (m)", metrics.get("final_formation_error")),
        ("time in eta4 per robot (s)", metrics.get("time_in_eta4")),
        ("closest approach (m)", (metrics.get("proximity") or {}).get("min_distance")),
    ]
    head.append(
        "<p>"
        + " &middot; ".join(
            f"<strong>{_esc(k)}</strong>: {_esc(format_value(v))}" for k, v in key if v is not None
        )
        + "</p>"
    )
    head.append(contact_flag(metrics.get("proximity") or {}))
    if note:
        head.append(f'<div class="note">{_code_spans(note)}</div>')
    body = "\n".join(head)
    body += "<h2>Scenario</h2>" + _scenario_summary(sc, metrics)
    body += _how_to_read(metrics)
    body += _proximity_html(metrics, sc)
    if figs or anim:
        body += "<h2>Figures</h2>" + figs + anim
    else:
        body += (
            '<h2>Figures</h2><p class="note">No figures in this directory (written with --no-plots). '
            f"Draw them with <code>unimarch plot {_esc(str(directory))}</code>.</p>"
        )
    body += "<h2>Metrics</h2>" + metrics_table(metrics, robots=metrics.get("robots"), descriptions=descriptions)
    body += "<h2>Scenario file</h2><pre>" + _esc(toml_text) + "</pre>"
    body += _files_list(directory)
    out = directory / REPORT_NAME
    write_text_atomic(out, html_page(f"unimarch run: {name}", body))
    return out


# ------------------------------------------------------------------------------------------ reproduction
#: Reproduction figures: (file stem, paper figure, caption).
REPRO_FIGURES = {
    "sec_4_1": [
        ("fig03_trajectories", "Fig. 3", "Trajectories in the plane, Sec. 4.1 (eta1, continuous time)."),
        (
            "fig04_orientation",
            "Fig. 4",
            "Orientation differences theta_i - theta_j, Sec. 4.1; the paper: they converge to zero.",
        ),
        (
            "fig05_inputs",
            "Fig. 5",
            "Control inputs u and w of the leader and the followers, Sec. 4.1; shaded: "
            "eta4 (the paper: 'the effects of the commutation become apparent').",
        ),
    ],
    "sec_4_3": [
        (
            "fig08_trajectories",
            "Fig. 8",
            "Trajectories in the plane, Sec. 4.3 set-up (triangle, eta2), simulated "
            "with 20 ms sampling. The paper's figure also shows the experiment; we "
            "have only the simulation.",
        ),
        ("fig09_orientation", "Fig. 9", "Orientation differences, Sec. 4.3, drawn continuously: a whole turn "
         "of one robot against another adds 2 pi instead of a jump from pi to -pi (the legend gives the turns "
         "a difference gains); each ends in (-pi, pi]."),
        (
            "fig10_right_wheels",
            "Fig. 10",
            "Right wheel speeds, Sec. 4.3, for an assumed robot geometry (the "
            "paper does not give the YSR-A's wheel radius or axle length).",
        ),
        ("fig11_left_wheels", "Fig. 11", "Left wheel speeds, Sec. 4.3, same assumed geometry."),
        (
            "sec43_errors",
            "(new)",
            "Formation errors of the Sec. 4.3 run, linear and log scale (not in the paper).",
        ),
        ("sec43_control_period", "(new)", "J of the Sec. 4.3 set-up against the control period, beside rk4: "
         "near the commutation threshold w ~ 1/xi is large, and held for a period it turns a robot by |w| T; "
         "beyond about a radian per period the sampled loop is another closed loop (not in the paper)."),
    ],
}


def _dev_class(rel: float) -> str:
    return "good" if abs(rel) <= 0.2 else "bad"


def _claims_table(rep: dict, run_metrics: dict) -> str:
    rows = []
    for law, e in rep["sec_4_2"].items():
        rel = e["relative_deviation"]
        rows.append(
            f'<tr><td>Sec. 4.2, J for {_esc(law)}</td><td class="num">{e["J_paper"]:.4f}</td>'
            f'<td class="num" data-key="J_integral-{_esc(law)}" data-value="{e["J_integral"]!r}">'
            f'{e["J_integral"]:.4f}</td><td class="num {_dev_class(rel)}">{100 * rel:+.1f} %</td>'
            f"<td>J_integral (no 1/t_f); with 1/t_f ours is {e['J_normalized']:.5f}</td></tr>"
        )
    s = rep["summary"]
    same = s["same_ranking"]
    rows.append(
        f"<tr><td>Sec. 4.2, ranking of the laws by J</td><td>{_esc(' < '.join(s['ranking_paper']))}</td>"
        f"<td>{_esc(' < '.join(s['ranking_ours']))}</td>"
        f'<td class="{"good" if same else "bad"}">{"same" if same else "different"}</td><td></td></tr>'
    )
    for key, label, fig in (("sec_4_2_eta1", "Sec. 4.1", "Fig. 4"), ("sec_4_3", "Sec. 4.3", "Fig. 9")):
        m = run_metrics.get(key)
        if not m:
            continue
        spread, err = m.get("final_orientation_spread"), m.get("final_formation_error")
        rows.append(
            f"<tr><td>{label}: orientation differences converge to zero ({fig})</td><td>&rarr; 0</td>"
            f'<td class="num">{format_value(spread)} rad at t_f</td>'
            f'<td class="{"good" if spread is not None and spread < 1e-2 else "bad"}">'
            f"{'yes' if spread is not None and spread < 1e-2 else 'no'}</td>"
            f"<td>largest |theta_i - theta_j| at t_f = {m.get('t_final', 0):g} s</td></tr>"
        )
        rows.append(
            f"<tr><td>{label}: formation errors converge to zero</td><td>&rarr; 0</td>"
            f'<td class="num">{format_value(err)} m at t_f</td>'
            f'<td class="{"good" if err is not None and err < 1e-2 else "bad"}">'
            f"{'yes' if err is not None and err < 1e-2 else 'no'}</td>"
            f"<td>sqrt(sum_i e_i^2) at t_f</td></tr>"
        )
    return (
        "<table><thead><tr><th>quantity</th><th>paper</th><th>ours</th><th>deviation</th><th>note</th></tr>"
        f"</thead><tbody>{''.join(rows)}</tbody></table>"
    )


def write_reproduction_report(directory: str | Path) -> Path:
    """Write ``directory/report.html`` for a reproduction directory (``reproduction.json`` + run sub-dirs)."""
    directory = Path(directory)
    rfile = directory / "reproduction.json"
    if not rfile.exists():
        raise InputError(
            f"{str(directory)!r} has no reproduction.json; give a directory written by `unimarch reproduce`"
        )
    rep = json.loads(rfile.read_text(encoding="utf-8"))
    runs = {}
    for sub in sorted(p for p in directory.iterdir() if p.is_dir() and (p / "metrics.json").exists()):
        runs[sub.name] = _read_run(sub)
    b = [
        *_reproduction_intro(rep, {k: v[0] for k, v in runs.items()}),
        *_reproduction_proximity({k: (v[0], v[2]) for k, v in runs.items()}),
        *_sec_4_1(directory),
        *_sec_4_2(directory),
        *_sec_4_3(directory, rep),
        *_readings(rep),
        *_runs(runs),
        _files_list(directory),
    ]
    out = directory / REPORT_NAME
    write_text_atomic(out, html_page("unimarch: reproduction of Section 4", "\n".join(x for x in b if x)))
    return out


def _reproduction_intro(rep: dict, run_metrics: dict) -> list[str]:
    """Title, contents and the table of the paper's values beside ours."""
    return [
        "<h1>Reproduction of Hern&aacute;ndez-Mart&iacute;nez et al. (IJARS 2013), Section 4</h1>",
        '<p class="lead">Formation tracking of three unicycle robots along a parabola: the paper\'s '
        'simulations '
        "(Sec. 4.1, 4.2) and its experiment's set-up (Sec. 4.3), recomputed by <code>unimarch "
        "reproduce</code> "
        "from the printed parameters. Nothing is tuned to the printed numbers.</p>",
        '<p>Contents: <a href="#paper-vs-ours">paper vs ours</a> &middot; '
        '<a href="#proximity">proximity</a> &middot; <a href="#sec41">Sec. 4.1</a> &middot; '
        '<a href="#sec42">Sec. 4.2</a> &middot; <a href="#sec43">Sec. 4.3</a> &middot; '
        '<a href="#readings">readings</a> &middot; <a href="#runs">runs</a></p>',
        '<h2 id="paper-vs-ours">The paper\'s values beside ours</h2>',
        "<p>The paper prints numbers only for J (Sec. 4.2); its other claims are qualitative and are checked "
        "here against our runs. Deviation = (ours &minus; paper) / paper; green within 20 %. A claim "
        "&ldquo;converges to zero&rdquo; counts as reproduced (yes) when our value at t_f is below 0.01.</p>",
        _claims_table(rep, run_metrics),
        _how_to_read(),
    ]


#: Column heads of the reproduction's proximity table, in order (runs not listed follow by name).
_RUN_TITLES = {"sec_4_2_eta1": "Sec. 4.1 (paper-4.1, η₁)", "sec_4_3": "Sec. 4.3 (paper-4.3, η₂, 20 ms)",
               "sec_4_2_eta2": "Sec. 4.2, η₂", "sec_4_2_eta3": "Sec. 4.2, η₃"}


def _reproduction_proximity(runs: dict) -> list[str]:
    """Every run's closest approach and contacts side by side (Sec. 4.1 and Sec. 4.3 first), with the
    flag for each run in which robots touch. ``runs``: ``{name: (metrics, scenario table)}``."""
    order = [k for k in _RUN_TITLES if k in runs] + sorted(k for k in runs if k not in _RUN_TITLES)
    if not order:
        return []
    cols = {name: _proximity_rows(runs[name][0].get("proximity") or {}, _radius_source(runs[name][1]))
            for name in order}
    head = "".join(f"<th>{_esc(_RUN_TITLES.get(n, n))}</th>" for n in order)
    body = []
    for r, (label, *_rest) in enumerate(cols[order[0]]):
        cells = []
        for name in order:
            _label, shown, key, exact = cols[name][r]
            cls = _cell_class(key, runs[name][0].get("proximity") or {})
            cells.append(f'<td class="{cls}" data-run="{_esc(name)}" data-key="{_esc(key)}" '
                         f'data-value="{_esc(exact)}">{_esc(shown)}</td>')
        body.append(f'<tr><th scope="row">{_esc(label)}</th>{"".join(cells)}</tr>')
    flags = [contact_flag(runs[n][0].get("proximity") or {}, f" in {_RUN_TITLES.get(n, n)}") for n in order]
    return [
        '<h2 id="proximity">Proximity: how close the robots come</h2>',
        "<p>Nothing in the paper keeps the robots apart. Closest approach of two robots in each run and, where "
        "the scenario gives a robot radius, the contacts (closer than twice the radius). The paper's simulations "
        "(Sec. 4.1, 4.2) give no robot size; the Sec. 4.3 set-up uses the YSR-A's assumed footprint.</p>",
        *[f for f in flags if f],
        f'<table class="proximity"><thead><tr><th></th>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>',
        _proximity_note([(_RUN_TITLES.get(n, n), runs[n][0].get("proximity") or {}, _radius_source(runs[n][1]))
                         for n in order if n in ("sec_4_2_eta1", "sec_4_3")] or
                        [(n, runs[n][0].get("proximity") or {}, _radius_source(runs[n][1])) for n in order]),
    ]


def _sec_4_1(directory: Path) -> list[str]:
    b = [
        '<h2 id="sec41">Sec. 4.1: simulation, line formation, &eta;<sub>1</sub></h2>',
        "<p>Three robots in a horizontal line 0.3 m apart on the parabola m(t) = [0.1 sin(wt), 0.1 "
        "sin&sup2;(wt)], "
        "w = 2&pi;/10, continuous time, t_f = 20 s (preset <code>paper-4.1</code>).</p>",
    ]
    b += [
        drawn_figure(directory, stem, f"<strong>{num}.</strong> {_esc(cap)}", num)
        for stem, num, cap in REPRO_FIGURES["sec_4_1"]
    ]
    b.append(_animation_html(directory / "animation_sec_4_1.gif", "Sec. 4.1 animated. " + _ANIMATION_CAPTION))
    return b


def _sec_4_2(directory: Path) -> list[str]:
    return [
        '<h2 id="sec42">Sec. 4.2: the three laws compared</h2>',
        "<p>Same set-up as Sec. 4.1 with &eta;<sub>1</sub>, &eta;<sub>2</sub>, &eta;<sub>3</sub>. "
        "The paper's "
        "J values are about t_f = 20 times what its formula (with 1/t_f) gives for our runs and "
        "agree with the "
        "integral without 1/t_f, which is what we compare (see readings).</p>",
        drawn_figure(
            directory,
            "compare_laws_errors",
            "Total formation error sqrt(sum_i e_i^2) of the three laws, linear and log scale; the legend "
            "gives our J and the paper's.",
            "comparison of the laws",
        ),
    ]


def _sec_4_3(directory: Path, rep: dict) -> list[str]:
    b = [
        '<h2 id="sec43">Sec. 4.3: the experiment\'s set-up, simulated</h2>',
        "<p>Triangle formation, &eta;<sub>2</sub>, gains k0 = c0 = 16, k1 = c1 = 8, &delta; = 0.03, "
        "sampled data "
        "with T_s = 20 ms and zero-order hold (preset <code>paper-4.3</code>). The experiment itself "
        "(camera, "
        "RF link, YSR-A robots) is not modelled; the paper prints no numbers for it.</p>",
    ]
    e = rep.get("sec_4_3", {})
    if e:
        b.append(
            "<p>"
            + " &middot; ".join(
                f"<strong>{_esc(k)}</strong>: {_esc(format_value(e.get(k)))}"
                for k in (
                    "J_integral",
                    "final_formation_error",
                    "time_in_eta4",
                    "mode_switches",
                    "peak_abs_w",
                )
                if k in e
            )
            + "</p>"
        )
    b.append(_period_table_html(e.get("control_period")))
    b += [
        drawn_figure(directory, stem, f"<strong>{num}.</strong> {_esc(cap)}", num)
        for stem, num, cap in REPRO_FIGURES["sec_4_3"]
    ]
    b.append(_animation_html(directory / "animation_sec_4_3.gif", "Sec. 4.3 animated. " + _ANIMATION_CAPTION))
    return b + _sec_4_3_physics(directory, rep)


def _sec_4_3_physics(directory: Path, rep: dict) -> list[str]:
    """Fig. 8's "simulation vs experiment" with a physics run in the experiment's place (``--physics``)."""
    e = rep.get("sec_4_3_physics")
    if not e:
        return []
    keys = ("J_integral", "kinematic_J_integral", "final_formation_error", "time_at_torque_limit",
            "time_slipping", "first_body_contact_t", "why_not_converged")
    return [
        '<h3 id="sec43-physics">Fig. 8, simulation vs a physics simulation (assumed parameters)</h3>',
        f"<p><strong>Not the paper's experiment.</strong> {_esc(e['label'])}.</p>",
        "<p>" + " &middot; ".join(f"<strong>{_esc(k)}</strong>: {_esc(format_value(e.get(k)))}"
                                  for k in keys if k in e) + "</p>",
        drawn_figure(directory, "fig08_simulation_vs_physics",
                      "<strong>Fig. 8 (our version).</strong> Kinematic simulation (solid) against the physics "
                      "simulation with assumed robot parameters (dashed), standing where the paper has its "
                      "experiment.", "Fig. 8 physics"),
    ]


def _period_table_html(sens: dict | None) -> str:
    """The table of J against the control period (reproduction.json's ``sec_4_3.control_period``)."""
    if not sens:
        return ""
    rk4 = sens["rk4"]
    rows = "".join(
        f'<tr><td>sampled</td><td class="num">{r["control_period"] * 1e3:g} ms</td>'
        f'<td class="num">{r["J_integral"]:.4f}</td><td class="num">{100 * r["relative_to_rk4"]:+.1f} %</td>'
        f'<td class="num">{r["peak_rotation_per_period"]:.3g}</td><td class="num">{r["mode_switches"]}</td></tr>'
        for r in sens["rows"])
    rows += (f'<tr><td>rk4</td><td class="num">dt {rk4["dt"] * 1e3:g} ms</td><td class="num">{rk4["J_integral"]:.4f}'
             f'</td><td>reference</td><td></td><td class="num">{rk4["mode_switches"]}</td></tr>')
    return ("<p>J against the control period: the same closed loop sampled faster, and integrated by rk4 without "
            "the hold. |w| T is the largest rotation a held input commands in one period.</p>"
            "<table><thead><tr><th>method</th><th>period</th><th>J_integral</th><th>against rk4</th>"
            f"<th>peak |w| T (rad)</th><th>mode switches</th></tr></thead><tbody>{rows}</tbody></table>")


def _readings(rep: dict) -> list[str]:
    return [
        '<h2 id="readings">Readings of the paper used here</h2><ul>',
        *(f"<li><strong>{_esc(k)}</strong>: {_esc(v)}</li>" for k, v in rep.get("readings", {}).items()),
        "</ul>",
    ]


def _runs(runs: dict) -> list[str]:
    """Every run's metrics table and scenario file."""
    b = [
        '<h2 id="runs">The runs</h2><p>Each run has its own directory with <code>scenario.toml</code>, '
        "<code>timeseries.csv</code>, <code>metrics.json</code>, <code>result.npz</code> and a report; "
        "<code>unimarch plot DIR</code> draws all figures of one run.</p>"
    ]
    for name, (metrics, toml_text, _sc) in runs.items():
        b.append(f"<h3>{_esc(name)}</h3>" + metrics_table(metrics, robots=metrics.get("robots"), run=name))
        b.append(
            f"<details><summary>scenario of {_esc(name)}</summary><pre>{_esc(toml_text)}</pre></details>"
        )
    return b
