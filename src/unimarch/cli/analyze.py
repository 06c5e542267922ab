"""``unimarch analyze``: Theorem 1's error dynamics, eigenvalues, verdict, settling, gains, paper check."""

from __future__ import annotations

import click

__all__ = ["analyze", "render_text"]


def _num(x: float | None, unit: str = "") -> str:
    return "n/a" if x is None else f"{x:.3g}{unit}"


def _complex(pair) -> str:
    re, im = pair
    if im == 0:
        return f"{re:.6g}"
    return f"{re:.6g} {'+' if im > 0 else '-'} {abs(im):.6g}j"


def _matrix(rows, indent: str = "    ") -> list[str]:
    cells = [[f"{x:g}" for x in row] for row in rows]
    width = max(len(c) for row in cells for c in row)
    return [indent + "[" + "  ".join(c.rjust(width) for c in row) + "]" for row in cells]


def render_text(rep: dict) -> str:
    """Human-readable form of :func:`unimarch.study.analysis_report.analysis_report`."""
    if rep.get("kind") == "first-order":  # the front-point baseline
        from ..study.frontpoint_analysis import render_frontpoint

        return render_frontpoint(rep)
    g = rep["gains"]
    out = [
        f"{rep['scenario']}: law {rep['law']}, n = {rep['n']} ({rep['formation']['kind']}), "
        f"k0 = {g['k0']:g}, k1 = {g['k1']:g}, c0 = {g['c0']:g}, c1 = {g['c1']:g}"
    ]
    if rep["design"]:
        for who, d in rep["design"].items():
            poles = ", ".join(_complex(p) for p in d["poles"])
            out.append(
                f"designed {who}: poles {poles}, zeta = {_num(d['zeta'])}, "
                f"omega_n = {_num(d['omega_n'])} rad/s, block settling "
                f"{_num(d['settling_time_2pct'], ' s')}"
            )
    out.append(
        "error dynamics e'' = (F (x) I2) e' + (D (x) I2) e  (eq. 10, derived from the law; order "
        + ", ".join(rep["order"])
        + ")"
    )
    out.append("  F =")
    out += _matrix(rep["F"])
    out.append("  D =")
    out += _matrix(rep["D"])
    if rep["block_triangular"]:
        out.append("diagonal blocks of M (eq. 12, block upper triangular):")
        for b in rep["blocks"]:
            roots = ", ".join(_complex(r) for r in b["roots"])
            extra = (
                (
                    f"zeta {_num(b['zeta'])}, omega_n {_num(b['omega_n'])}, settles in "
                    f"{_num(b['settling_time_2pct'], ' s')}"
                )
                if b["hurwitz"]
                else b["reason"]
            )
            out.append(f"  {b['robot']:>4} {b['role']:<8}  {b['polynomial_text']:<22} roots {roots:<28}  {extra}")
    else:  # directed cycles couple robots: a robot's own diagonal entry is not a factor of M's spectrum
        out.append(
            "per-robot diagonal entries of M (eq. 12; M is NOT block triangular, so these are not its "
            "eigenvalues: see the eigenvalues and the directed-cycle blocks below):"
        )
        for b in rep["blocks"]:
            out.append(f"  {b['robot']:>4} {b['role']:<8}  {b['polynomial_text']}")
    out.append(
        "eigenvalues of M (each double in the x/y error system): " + ", ".join(_complex(e) for e in rep["eigenvalues"])
    )
    for j in rep["jordan"] or ():
        if j["largest_jordan_block"] > 1:
            k, ev = j["largest_jordan_block"], j["eigenvalue"]
            out.append(
                f"  repeated eigenvalue {_complex(ev)} (x{j['multiplicity']}): largest Jordan block "
                f"{k}, so the error can decay like t^{k - 1} e^({ev[0]:.3g} t)"
            )
    for c in rep.get("cycles") or ():
        eig = ", ".join(_complex(e) for e in c["eigenvalues"])
        verdict = "Hurwitz" if c["hurwitz"] else "NOT Hurwitz"
        out.append(f"  directed cycle {', '.join(c['robots'])} (one block of M, {verdict}): {eig}")
    out += _render_graph(rep)
    out.append(f"spectral abscissa {rep['spectral_abscissa']:.6g} 1/s")
    out.append(f"verdict: {rep['verdict']}")
    for line in rep["offending_blocks"]:
        out.append(f"  offending: {line}")
    sg = rep["string_gain"]
    if sg is not None:
        out.append(
            f"link gain (neighbours' errors -> follower's error, peak over frequency): {sg['peak']:.4g} "
            f"at {sg['at_rad_s']:.3g} rad/s on {sg['link']}: {sg['meaning']}"
        )
    if not rep["formation"].get("is_tree", True):
        for lk in rep["links"]:
            out.append(
                f"  link {lk['parent']} -> {lk['robot']} (W = {lk['weight']:.4g}): {lk['transfer']}, "
                f"peak {lk['peak']:.4g} at {lk['at_rad_s']:.3g} rad/s"
            )
    if rep["run_would_refuse"]:
        out.append(f"  note: `unimarch run` refuses these gains: {rep['run_refusal']}")
    s = rep["settling"]
    line = (
        f"2 % settling of the total error: predicted {_num(s['predicted_linear'], ' s')} (linear model, "
        f"scenario's initial error, window {s['window']:g} s), asymptotic 4/|sigma| = "
        f"{_num(s['asymptotic_estimate'], ' s')}"
    )
    out.append(line)
    if "simulation" in s:
        sim = s["simulation"]
        if sim["status"] == "ok":
            eta4 = ", ".join(f"{x:.2f}" for x in sim["time_in_eta4"])
            note = ""
            if sim["settling_time_2pct"] is None:
                note = " (diverged)" if sim["final_error"] > sim["initial_error"] else " (did not settle)"
            out.append(
                f"  simulated ({sim['method']}): {_num(sim['settling_time_2pct'], ' s')}{note}; error "
                f"{sim['initial_error']:.3g} -> max {sim['max_error']:.3g} -> final "
                f"{sim['final_error']:.3g} m; "
                f"time in eta4 {eta4} s (not covered by Theorem 1)"
            )
        else:
            out.append(f"  simulated: failed ({sim['message']})")
    if "paper_check" in rep:
        out += _render_paper(rep["paper_check"])
    return "\n".join(out) + "\n"


def _render_graph(rep: dict) -> list[str]:
    """The closed form from the pinned normalised Laplacian, beside the derived spectrum."""
    g = rep.get("graph")
    if not g or not g["pinned_laplacian_eigenvalues"]:
        return []
    lam = ", ".join(_complex(x) for x in g["pinned_laplacian_eigenvalues"])
    out = [f"closed form (docs/graphs.md): eigenvalues lambda of the pinned Laplacian L = I - W_FF: {lam}"]
    rows, seen = [], set()
    for fac in g["factors"]:
        label = "leader" if fac["role"] == "leader" else f"lambda = {_complex(fac['lambda'])}"
        if (label, fac["polynomial_text"]) in seen:
            continue
        seen.add((label, fac["polynomial_text"]))
        rows.append((label, fac))
    wide = max(24, *(len(label) for label, _ in rows))  # complex lambdas are longer: keep the columns aligned
    poly = max(34, *(len(fac["polynomial_text"]) for _, fac in rows))
    for label, fac in rows:
        roots = ", ".join(_complex(r) for r in fac["roots"])
        out.append(
            f"  {label:<{wide}} {fac['polynomial_text']:<{poly}} roots {roots}"
            f"{'' if fac['hurwitz'] else '  NOT Hurwitz'}"
        )
    out.append(
        f"  {'agrees' if g['agrees'] else 'DISAGREES'} with the derived eigenvalues (largest deviation "
        f"{g['max_deviation_from_derived']:.2g})"
    )
    return out


def _render_paper(pc: dict) -> list[str]:
    gains = ", ".join(f"{k} = {v:g}" for k, v in pc["gains"].items())
    out = ["", f"paper check (n = {pc['n']}, generic gains {gains} so that no two printed symbols coincide):"]
    for m in pc["matrices"]:
        if m["agrees"]:
            out.append(f"  {m['name']}: agrees with the derivation")
            continue
        out.append(f"  {m['name']}: MISPRINTED")
        out += [f"      {d}" for d in m["differences"]]
        out.append(f"      printed:  {m['printed']}")
        out.append(f"      correct:  {m['correct']}")
        out.append(f"      because:  {m['derivation']}")
    for key, label in (("velocity_claim", "claim after (9)"), ("gamma_ordering", "eqs. (11)-(12)")):
        c = pc[key]
        errs = {k: v for k, v in c.items() if k.endswith(("error", "residual"))}
        out.append(f"  {label}: printed {c['printed']}")
        out.append(f"      correct:  {c['correct']}")
        out.append(f"      because:  {c['derivation']}")
        out.append("      evidence: " + ", ".join(f"{k} = {v:.3g}" for k, v in errs.items()))
    visible = ", ".join(pc["misprints_visible_with_scenario_gains"]) or "none"
    out.append(f"  visible with the scenario's own gains: {visible}")
    return out


@click.command()
@click.argument("scenario_file", required=False, metavar="[SCENARIO.toml]")
@click.option("--preset", help="Analyse a shipped preset (see `unimarch presets`); default paper-4.1.")
@click.option(
    "--law",
    type=click.Choice(["eta1", "eta2", "eta3", "frontpoint", "tracking"]),
    help="Override controller.law (frontpoint: the first-order G of the front-point baseline).",
)
@click.option("--n", "n_robots", type=int, help="Resize the chain to N robots (offsets repeated).")
@click.option(
    "--set",
    "overrides",
    multiple=True,
    metavar="KEY=VALUE",
    help="Override a field, e.g. --set controller.k0=-1 (any sign is accepted here).",
)
@click.option("--settling-time", type=float, help="Design k0, k1 (and c0, c1) for this 2 % settling time.")
@click.option("--damping", type=float, help="Damping ratio zeta for --settling-time.")
@click.option("--poles", help="Design k0, k1 (and c0, c1) from two poles, e.g. -2,-3 or -2+1j,-2-1j.")
@click.option("--leader-settling-time", type=float, help="Design c0, c1 for this settling time (s).")
@click.option("--leader-damping", type=float, help="Damping ratio for --leader-settling-time.")
@click.option("--leader-poles", help="Design c0, c1 from two poles.")
@click.option("--paper-check", is_flag=True, help="Compare with the matrices printed in the paper.")
@click.option("--no-simulate", is_flag=True, help="Skip the simulation (settling-time comparison).")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
def analyze(
    scenario_file,
    preset,
    law,
    n_robots,
    overrides,
    settling_time,
    damping,
    poles,
    leader_settling_time,
    leader_damping,
    leader_poles,
    paper_check,
    no_simulate,
    as_json,
):
    """Theorem 1 for a scenario: error dynamics (10)-(12), eigenvalues, Hurwitz verdict, settling time."""
    from ..config.overrides import parse_overrides
    from ..study.analysis_report import GainDesignRequest, analysis_report, load_for_analysis
    from ..study.output import dumps

    design = GainDesignRequest(
        settling_time=settling_time,
        damping=damping,
        poles=poles,
        leader_settling_time=leader_settling_time,
        leader_damping=leader_damping,
        leader_poles=leader_poles,
    )
    setup = load_for_analysis(
        scenario_file, preset, overrides=parse_overrides(overrides), law=law, n=n_robots, design=design
    )
    report = analysis_report(setup, simulate=not no_simulate, paper=paper_check)
    click.echo(dumps(report) if as_json else render_text(report), nl=False)
