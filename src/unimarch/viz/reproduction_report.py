"""``report.html`` of a reproduction directory (``unimarch reproduce``): the paper's values beside ours, the
proximity of every run, Sec. 4.1-4.3 with their figures, the readings and the runs.

Each section's set-up (robots, formation, path, law and gains, method, t_f) is rendered from the scenario
saved in the run's directory, not retyped, so the page says what ran.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..atomic import write_text_atomic
from ..errors import InputError
from .html import (
    ANIMATION_CAPTION,
    REPORT_NAME,
    animation_html,
    drawn_figure,
    esc,
    files_list,
    format_value,
    how_to_read,
    html_page,
    metrics_table,
    read_run_directory,
)
from .proximity_html import contact_flag, proximity_cell_class, proximity_note, proximity_rows, radius_source_of

__all__ = ["REPRO_FIGURES", "write_reproduction_report", "setup_text"]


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
        (
            "fig09_orientation",
            "Fig. 9",
            "Orientation differences, Sec. 4.3, drawn continuously: a whole turn "
            "of one robot against another adds 2 pi instead of a jump from pi to -pi (the legend gives the turns "
            "a difference gains); each ends in (-pi, pi].",
        ),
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
        (
            "sec43_control_period",
            "(new)",
            "J of the Sec. 4.3 set-up against the control period, beside rk4: "
            "near the commutation threshold w ~ 1/xi is large, and held for a period it turns a robot by |w| T; "
            "beyond about a radian per period the sampled loop is another closed loop (not in the paper).",
        ),
    ],
}


def _dev_class(rel: float) -> str:
    return "good" if abs(rel) <= 0.2 else "bad"


def _claims_table(rep: dict, run_metrics: dict) -> str:
    rows = []
    for law, e in rep["sec_4_2"].items():
        rel = e["relative_deviation"]
        rows.append(
            f'<tr><td>Sec. 4.2, J for {esc(law)}</td><td class="num">{e["J_paper"]:.4f}</td>'
            f'<td class="num" data-key="J_integral-{esc(law)}" data-value="{e["J_integral"]!r}">'
            f'{e["J_integral"]:.4f}</td><td class="num {_dev_class(rel)}">{100 * rel:+.1f} %</td>'
            f"<td>J_integral (no 1/t_f); with 1/t_f ours is {e['J_normalized']:.5f}</td></tr>"
        )
    s = rep["summary"]
    same = s["same_ranking"]
    rows.append(
        f"<tr><td>Sec. 4.2, ranking of the laws by J</td><td>{esc(' < '.join(s['ranking_paper']))}</td>"
        f"<td>{esc(' < '.join(s['ranking_ours']))}</td>"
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
        runs[sub.name] = read_run_directory(sub)
    saved = {name: run[2] for name, run in runs.items()}  # each run's scenario.toml: the set-ups shown
    b = [
        *_reproduction_intro(rep, {k: v[0] for k, v in runs.items()}),
        *_reproduction_proximity({k: (v[0], v[2]) for k, v in runs.items()}),
        *_sec_4_1(directory, saved.get("sec_4_2_eta1")),
        *_sec_4_2(directory, rep, saved.get("sec_4_2_eta1")),
        *_sec_4_3(directory, rep, saved.get("sec_4_3")),
        *_readings(rep),
        *_runs(runs),
        files_list(directory),
    ]
    out = directory / REPORT_NAME
    write_text_atomic(out, html_page("unimarch: reproduction of Section 4", "\n".join(x for x in b if x)))
    return out


def _reproduction_intro(rep: dict, run_metrics: dict) -> list[str]:
    """Title, contents and the table of the paper's values beside ours."""
    return [
        "<h1>Reproduction of Hern&aacute;ndez-Mart&iacute;nez et al. (IJARS 2013), Section 4</h1>",
        '<p class="lead">Formation tracking of three unicycle robots along a parabola: the paper\'s '
        "simulations "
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
        how_to_read(),
    ]


#: Column heads of the reproduction's proximity table, in order (runs not listed follow by name).
_RUN_TITLES = {
    "sec_4_2_eta1": "Sec. 4.1 (paper-4.1, η₁)",
    "sec_4_3": "Sec. 4.3 (paper-4.3, η₂, 20 ms)",
    "sec_4_2_eta2": "Sec. 4.2, η₂",
    "sec_4_2_eta3": "Sec. 4.2, η₃",
}


def _reproduction_proximity(runs: dict) -> list[str]:
    """Every run's closest approach and contacts side by side (Sec. 4.1 and Sec. 4.3 first), with the
    flag for each run in which robots touch. ``runs``: ``{name: (metrics, scenario table)}``."""
    order = [k for k in _RUN_TITLES if k in runs] + sorted(k for k in runs if k not in _RUN_TITLES)
    if not order:
        return []
    cols = {
        name: proximity_rows(runs[name][0].get("proximity") or {}, radius_source_of(runs[name][1])) for name in order
    }
    head = "".join(f"<th>{esc(_RUN_TITLES.get(n, n))}</th>" for n in order)
    body = []
    for r, (label, *_rest) in enumerate(cols[order[0]]):
        cells = []
        for name in order:
            _label, shown, key, exact = cols[name][r]
            cls = proximity_cell_class(key, runs[name][0].get("proximity") or {})
            cells.append(
                f'<td class="{cls}" data-run="{esc(name)}" data-key="{esc(key)}" '
                f'data-value="{esc(exact)}">{esc(shown)}</td>'
            )
        body.append(f'<tr><th scope="row">{esc(label)}</th>{"".join(cells)}</tr>')
    flags = [contact_flag(runs[n][0].get("proximity") or {}, f" in {_RUN_TITLES.get(n, n)}") for n in order]
    return [
        '<h2 id="proximity">Proximity: how close the robots come</h2>',
        "<p>Nothing in the paper keeps the robots apart. Closest approach of two robots in each run and, where "
        "the scenario gives a robot radius, the contacts (closer than twice the radius). The paper's simulations "
        "(Sec. 4.1, 4.2) give no robot size; the Sec. 4.3 set-up uses the YSR-A's assumed footprint.</p>",
        *[f for f in flags if f],
        f'<table class="proximity"><thead><tr><th></th>{head}</tr></thead><tbody>{"".join(body)}</tbody></table>',
        proximity_note(
            [
                (_RUN_TITLES.get(n, n), runs[n][0].get("proximity") or {}, radius_source_of(runs[n][1]))
                for n in order
                if n in ("sec_4_2_eta1", "sec_4_3")
            ]
            or [(n, runs[n][0].get("proximity") or {}, radius_source_of(runs[n][1])) for n in order]
        ),
    ]


_LAWS = {"eta1": "&eta;<sub>1</sub>", "eta2": "&eta;<sub>2</sub>", "eta3": "&eta;<sub>3</sub>"}


def _num(value) -> str:
    return f"{value:g}" if isinstance(value, int | float) and not isinstance(value, bool) else esc(value)


def _path_text(path: dict) -> str:
    if path.get("kind") == "parabola":  # model.paths.Parabola's m(t)
        a, period = _num(path.get("amplitude")), _num(path.get("period"))
        return f"the parabola m(t) = [{a} sin(wt), {a} sin&sup2;(wt)], w = 2&pi;/{period}"
    return "path " + ", ".join(f"{esc(k)} = {esc(v)}" for k, v in path.items())


def _formation_text(formation: dict) -> str:
    offsets = formation.get("offsets")
    if formation.get("kind") == "chain" and isinstance(offsets, list):
        pairs = ", ".join(f"c<sub>{k + 2}{k + 1}</sub> = ({_num(o[0])}, {_num(o[1])})" for k, o in enumerate(offsets))
        return f"a chain with offsets {pairs} m"
    return "formation " + ", ".join(f"{esc(k)} = {esc(v)}" for k, v in formation.items())


def _method_text(sim: dict) -> str:
    method = sim.get("method")
    if method == "sampled":
        return f"sampled data with T<sub>s</sub> = {1e3 * sim['control_period']:g} ms and zero-order hold"
    if method == "rk4":
        return f"rk4 with dt = {1e3 * sim['dt']:g} ms"
    return "continuous time" if method == "continuous" else f"method {esc(method)}"


def setup_text(sc: dict) -> str:
    """A saved scenario's set-up as one HTML sentence: robots, formation, path, law and gains, method, t_f,
    preset (what the reproduction ran, read from its ``scenario.toml``)."""
    ctl, sim = sc.get("controller", {}), sc.get("simulation", {})
    law = ctl.get("law", "?")
    gains = ", ".join(f"{k} = {_num(ctl[k])}" for k in ("k0", "k1", "c0", "c1", "delta") if k in ctl)
    gains = gains.replace("delta =", "&delta; =")
    return (
        f"{len(sc.get('robots', []))} robots in {_formation_text(sc.get('formation', {}))} on "
        f"{_path_text(sc.get('path', {}))}; {_LAWS.get(law, esc(law))} with {gains}; {_method_text(sim)}, "
        f"t<sub>f</sub> = {_num(sim.get('t_final'))} s (preset <code>{esc(sc.get('name', '?'))}</code>)."
    )


def _sec_4_1(directory: Path, sc: dict | None) -> list[str]:
    b = ['<h2 id="sec41">Sec. 4.1: simulation, line formation, &eta;<sub>1</sub></h2>']
    if sc:
        b.append(f"<p>{setup_text(sc)}</p>")
    b += [
        drawn_figure(directory, stem, f"<strong>{num}.</strong> {esc(cap)}", num)
        for stem, num, cap in REPRO_FIGURES["sec_4_1"]
    ]
    b.append(animation_html(directory / "animation_sec_4_1.gif", "Sec. 4.1 animated. " + ANIMATION_CAPTION))
    return b


def _sec_4_2(directory: Path, rep: dict, sc: dict | None) -> list[str]:
    laws = ", ".join(_LAWS.get(law, esc(law)) for law in rep.get("sec_4_2", {}))
    t_f = _num((sc or {}).get("simulation", {}).get("t_final"))
    return [
        '<h2 id="sec42">Sec. 4.2: the three laws compared</h2>',
        f"<p>Same set-up as Sec. 4.1 with {laws}. The paper's J values are about t_f = {t_f} times what its "
        "formula (with 1/t_f) gives for our runs and agree with the integral without 1/t_f, which is what we "
        "compare (see readings).</p>",
        drawn_figure(
            directory,
            "compare_laws_errors",
            "Total formation error sqrt(sum_i e_i^2) of the three laws, linear and log scale; the legend "
            "gives our J and the paper's.",
            "comparison of the laws",
        ),
    ]


def _sec_4_3(directory: Path, rep: dict, sc: dict | None) -> list[str]:
    b = [
        '<h2 id="sec43">Sec. 4.3: the experiment\'s set-up, simulated</h2>',
        f"<p>{setup_text(sc) + ' ' if sc else ''}The experiment itself (camera, RF link, YSR-A robots) is not "
        "modelled; the paper prints no numbers for it.</p>",
    ]
    e = rep.get("sec_4_3", {})
    if e:
        b.append(
            "<p>"
            + " &middot; ".join(
                f"<strong>{esc(k)}</strong>: {esc(format_value(e.get(k)))}"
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
        drawn_figure(directory, stem, f"<strong>{num}.</strong> {esc(cap)}", num)
        for stem, num, cap in REPRO_FIGURES["sec_4_3"]
    ]
    b.append(animation_html(directory / "animation_sec_4_3.gif", "Sec. 4.3 animated. " + ANIMATION_CAPTION))
    return b + _sec_4_3_physics(directory, rep)


def _sec_4_3_physics(directory: Path, rep: dict) -> list[str]:
    """Fig. 8's "simulation vs experiment" with a physics run in the experiment's place (``--physics``)."""
    e = rep.get("sec_4_3_physics")
    if not e:
        return []
    keys = (
        "J_integral",
        "kinematic_J_integral",
        "final_formation_error",
        "time_at_torque_limit",
        "time_slipping",
        "first_body_contact_t",
        "why_not_converged",
    )
    return [
        '<h3 id="sec43-physics">Fig. 8, simulation vs a physics simulation (assumed parameters)</h3>',
        f"<p><strong>Not the paper's experiment.</strong> {esc(e['label'])}.</p>",
        "<p>"
        + " &middot; ".join(f"<strong>{esc(k)}</strong>: {esc(format_value(e.get(k)))}" for k in keys if k in e)
        + "</p>",
        drawn_figure(
            directory,
            "fig08_simulation_vs_physics",
            "<strong>Fig. 8 (our version).</strong> Kinematic simulation (solid) against the physics "
            "simulation with assumed robot parameters (dashed), standing where the paper has its "
            "experiment.",
            "Fig. 8 physics",
        ),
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
        for r in sens["rows"]
    )
    rows += (
        f'<tr><td>rk4</td><td class="num">dt {rk4["dt"] * 1e3:g} ms</td><td class="num">{rk4["J_integral"]:.4f}'
        f'</td><td>reference</td><td></td><td class="num">{rk4["mode_switches"]}</td></tr>'
    )
    return (
        "<p>J against the control period: the same closed loop sampled faster, and integrated by rk4 without "
        "the hold. |w| T is the largest rotation a held input commands in one period.</p>"
        "<table><thead><tr><th>method</th><th>period</th><th>J_integral</th><th>against rk4</th>"
        f"<th>peak |w| T (rad)</th><th>mode switches</th></tr></thead><tbody>{rows}</tbody></table>"
    )


def _readings(rep: dict) -> list[str]:
    return [
        '<h2 id="readings">Readings of the paper used here</h2><ul>',
        *(f"<li><strong>{esc(k)}</strong>: {esc(v)}</li>" for k, v in rep.get("readings", {}).items()),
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
        b.append(f"<h3>{esc(name)}</h3>" + metrics_table(metrics, robots=metrics.get("robots"), run=name))
        b.append(f"<details><summary>scenario of {esc(name)}</summary><pre>{esc(toml_text)}</pre></details>")
    return b
