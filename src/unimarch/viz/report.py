"""``report.html`` of a run directory: one self-contained page built from the files already there
(``scenario.toml``, ``metrics.json``, the figures, ``animation.gif``), so a report always shows what was saved
(the HTML toolkit: :mod:`unimarch.viz.html`)."""

from __future__ import annotations

from pathlib import Path

from ..atomic import write_text_atomic
from .html import (
    ANIMATION_CAPTION,
    REPORT_NAME,
    animation_html,
    code_spans,
    drawn_figure,
    esc,
    files_list,
    format_value,
    how_to_read,
    html_page,
    metrics_table,
    read_run_directory,
)
from .proximity_html import contact_flag, proximity_section

__all__ = ["write_run_report"]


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
            + (
                f", delta_exit = {ctl['delta_exit']:g}"
                if isinstance(ctl.get("delta_exit"), int | float)
                else ", delta_exit = delta (one threshold)"
                if "delta" in ctl
                else ""
            )
            + "".join(
                f", {k} = {ctl[k]}" for k in ("theta_reading", "eta4_reading", "angle_error", "min_dwell") if k in ctl
            ),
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

        items.append(
            (
                "robot geometry",
                f"not given: wheel speeds use the ASSUMED r = {d.wheel_radius:g} m, "
                f"L = {d.axle_length:g} m (the paper does not give the YSR-A's geometry)",
            )
        )
    return "<dl>" + "".join(f"<dt>{esc(k)}</dt><dd>{esc(v)}</dd>" for k, v in items) + "</dl>"


def _run_figures_html(directory: Path) -> str:
    from .files import RUN_FIGURES  # a dict of captions; importing files does not import matplotlib

    parts = [drawn_figure(directory, stem, esc(cap), stem) for stem, cap in RUN_FIGURES.items()]
    return "".join(p for p in parts if p)


def write_run_report(directory: str | Path, *, note: str = "", descriptions: dict[str, str] | None = None) -> Path:
    """Write ``directory/report.html`` from what the run directory holds; returns its path.

    ``note`` is plain text shown above the scenario (escaped; a span in backticks is shown as code), so a
    path or a name in it can never become markup. ``descriptions``: the meaning of each metric key for the
    metrics table (default :data:`unimarch.sim.metrics.METRIC_DESCRIPTIONS`; a live run adds its ``live_*`` keys).
    """
    directory = Path(directory)
    metrics, toml_text, sc = read_run_directory(directory)
    name = sc.get("name", directory.name)
    figs = _run_figures_html(directory)
    anim = animation_html(directory / "animation.gif", ANIMATION_CAPTION)
    sim = sc.get("simulation", {})
    as_run = (
        f"{metrics.get('law', sc.get('controller', {}).get('law', '?'))}, "
        f"{metrics.get('method', sim.get('method', '?'))}, t_f = {format_value(metrics.get('t_final'))} s, "
        f"{len(metrics.get('robots', sc.get('robots', [])))} robots"
    )
    # the subtitle is what ran (from metrics.json); the file's description may predate --law / --set
    head = [f"<h1>unimarch run: {esc(name)}</h1>", f'<p class="lead">As run: {esc(as_run)}.</p>']
    if sc.get("description"):
        head.append(f"<p>Description in the scenario file: {esc(sc['description'])}</p>")
    if sc.get("source"):
        head.append(f"<p>Source: {esc(sc['source'])}</p>")
    key = [
        ("J (integral, m s)", metrics.get("J_integral")),
        ("J with 1/t_f (m)", metrics.get("J_normalized")),
        ("final formation error (m)", metrics.get("final_formation_error")),
        ("time in eta4 per robot (s)", metrics.get("time_in_eta4")),
        ("closest approach (m)", (metrics.get("proximity") or {}).get("min_distance")),
    ]
    head.append(
        "<p>"
        + " &middot; ".join(f"<strong>{esc(k)}</strong>: {esc(format_value(v))}" for k, v in key if v is not None)
        + "</p>"
    )
    head.append(contact_flag(metrics.get("proximity") or {}))
    if note:
        head.append(f'<div class="note">{code_spans(note)}</div>')
    body = "\n".join(head)
    body += "<h2>Scenario</h2>" + _scenario_summary(sc, metrics)
    body += how_to_read(metrics)
    body += proximity_section(metrics, sc)
    if figs or anim:
        body += "<h2>Figures</h2>" + figs + anim
    else:
        body += (
            '<h2>Figures</h2><p class="note">No figures in this directory (written with --no-plots). '
            f"Draw them with <code>unimarch plot {esc(str(directory))}</code>.</p>"
        )
    body += "<h2>Metrics</h2>" + metrics_table(metrics, robots=metrics.get("robots"), descriptions=descriptions)
    body += "<h2>Scenario file</h2><pre>" + esc(toml_text) + "</pre>"
    body += files_list(directory)
    out = directory / REPORT_NAME
    write_text_atomic(out, html_page(f"unimarch run: {name}", body))
    return out
