"""``report.html`` of ``unimarch compare``: one sentence per metric, the table, the overlays, the laws' sources."""

from __future__ import annotations

import html
import json
from pathlib import Path

from ..atomic import write_text_atomic
from .html import drawn_figure, html_page

__all__ = ["write_compare_report", "LAW_SOURCES"]

#: Where each law comes from and what it assumes (the long form is docs/baselines.md).
LAW_SOURCES = {
    "eta1": "Hernandez-Martinez et al. 2013, eq. (7): midpoint, dynamic extension, m'' and the neighbour's z, z'; "
    "eta4 (15) near xi = 0 (rule 16).",
    "eta2": "ibid., eq. (8): the neighbour's z, z', z'' instead of m''; eta4 near xi = 0.",
    "eta3": "ibid., eq. (9): m', m'' and the neighbour's z only; eta4 near xi = 0.",
    "frontpoint": "The front-point marching law of the paper's ref. [7] as the paper describes it: the point l ahead "
    "of the axle follows m' - gain x error (first order, kinematic), offsets between front points; "
    "no eta4; the heading is not controlled. v enters through the servo u = k_v (v - xi). Its midpoints "
    "sit l behind its front points, so its errors (6) at the midpoints keep up to l per robot.",
    "tracking": "Kanayama, Kimura, Miyazaki, Noguchi, ICRA 1990: each robot tracks its own target m(t) + slot "
    "(no communication); reference heading and turn rate from m', m'' (eq. 17); |v_r| in the heading "
    "damping so that a reversing path stays stable. v enters through u = k_v (v - xi).",
}


def _esc(text) -> str:
    return html.escape(str(text), quote=True)


def _cell(stat: dict) -> str:
    med, lo, hi = stat["median"], stat["p05"], stat["p95"]
    if med is None:
        return "never / n/a"
    if lo is None or hi is None or lo == hi:
        return f"{med:.4g}"
    return f"{med:.4g} <small>[{lo:.3g}, {hi:.3g}]</small>"


def write_compare_report(directory: str | Path, result: dict) -> Path:
    """Write ``directory/report.html`` from the summary ``result`` (what ``compare.json`` holds).

    Parameters
    ----------
    directory : str or Path
        The compare directory (its figures ``errors`` and ``orientation`` are embedded if present).
    result : dict
        :func:`unimarch.study.compare.run_compare`'s summary.

    Returns
    -------
    Path
        The report file.
    """
    directory = Path(directory)
    plan, laws = result["plan"], list(result["laws"])
    runs = plan["runs"]
    what = (
        "one run per law from the scenario's initial state"
        if runs == 1
        else f"{runs} runs per law from perturbed initial states (seed {plan['seed']}; replicate r starts from the "
        f"same state for every law: paired), medians with [5 %, 95 %]"
    )
    body = [
        f"<h1>unimarch compare: {_esc(result['scenario'])}</h1>",
        f"<p>{_esc(', '.join(laws))} on the same scenario ({_esc(result['method'])}, t<sub>f</sub> = "
        f"{result['t_final']:g} s), {_esc(what)}. Errors are those of eq. (6) at the robots' midpoints for "
        "every law.</p>",
        "<h2>Which law wins</h2><ul>",
    ]
    body += [f"<li>{_esc(v['sentence'])}</li>" for v in result["verdicts"].values()]
    body.append("</ul><h2>Table</h2><table class='metrics'><thead><tr><th>metric</th>")
    body += [f"<th>{_esc(law)}</th>" for law in laws]
    body.append("</tr></thead><tbody>")
    for m in result["metrics"]:
        body.append(f"<tr><th scope='row'>{_esc(m['label'])} <small>({_esc(m['better'])} is better)</small></th>")
        for law in laws:
            stat = result["laws"][law][m["key"]]
            body.append(
                f"<td class='num' data-key='{_esc(m['key'])}' data-law='{_esc(law)}' "
                f"data-value='{_esc(json.dumps(stat))}'>{_cell(stat)}</td>"
            )
        body.append("</tr>")
    body.append(
        "<tr><th scope='row'>diverged runs</th>"
        + "".join(f"<td class='num'>{result['laws'][law]['diverged']}</td>" for law in laws)
        + "</tr>"
    )
    for role in ("leader", "follower"):
        body.append(
            f"<tr><th scope='row'>what a {role} uses</th>"
            + "".join(
                f"<td><small>{_esc(', '.join(result['laws'][law]['information'][role]))}</small></td>" for law in laws
            )
            + "</tr>"
        )
    body.append("</tbody></table>")
    body.append(drawn_figure(directory, "errors", "Formation error sqrt(sum_i ||e_i||^2) per law.", "formation errors"))
    body.append(
        drawn_figure(
            directory,
            "orientation",
            "Orientation disagreement max_ij |theta_i - theta_j| (wrapped).",
            "orientation disagreement",
        )
    )
    body.append("<h2>The laws</h2><dl>")
    body += [f"<dt>{_esc(law)}</dt><dd>{_esc(LAW_SOURCES.get(law, ''))}</dd>" for law in laws]
    body.append(
        f"</dl><p>Wheel speeds and contacts use {_esc(result.get('robot', ''))}. Definitions: orientation "
        "settling time = time after which the disagreement stays below "
        f"{plan['orientation_tol']:g} rad; time at the wheel limit = the longest any robot's wheel is at or "
        "beyond its limit (testbed: the periods the limit scaled the set-point down). See docs/baselines.md."
        "</p>"
    )
    notes = sorted({n for r in result["runs"] for n in r.get("notes", [])})
    if notes:
        body.append("<h2>Notes</h2><ul>" + "".join(f"<li>{_esc(n)}</li>" for n in notes) + "</ul>")
    out = directory / "report.html"
    write_text_atomic(out, html_page(f"unimarch compare: {result['scenario']}", "\n".join(b for b in body if b)))
    return out
