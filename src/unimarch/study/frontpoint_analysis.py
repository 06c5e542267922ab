"""What ``unimarch analyze`` reports for the front-point baseline: ``G``, its eigenvalues, the heading dynamics."""

from __future__ import annotations

import numpy as np

from ..errors import InputError, SimulationError
from ..model.baselines import BaselineController, BaselineLaw
from ..model.formation import paper_number
from ..model.frontpoint import front_point
from ..sim.metrics import settling_time
from ..theory.frontpoint_dynamics import derive_frontpoint_dynamics, frontpoint_response, heading_dynamics

__all__ = ["frontpoint_report", "render_frontpoint"]


def frontpoint_report(setup, *, simulate: bool = True) -> dict:
    """The ``analyze`` report of a scenario whose law is a baseline (``setup``: an ``AnalysisSetup``).

    Raises
    ------
    InputError
        The tracking baseline: Kanayama's error dynamics are nonlinear and depend on ``v_r(t)``.
    """
    controller: BaselineController = setup.controller
    if controller.law != BaselineLaw.FRONTPOINT:
        raise InputError(
            f"analyze derives linear error dynamics; law {controller.law} (Kanayama) has none: its "
            "linearisation depends on the reference speed v_r(t); use `unimarch compare` to measure it"
        )
    g = controller.gains
    dyn = derive_frontpoint_dynamics(controller)
    sc = setup.scenario
    t_final = sc.simulation.t_final
    heading = heading_dynamics(sc.path, g.lookahead, t_final)
    name = lambda k: f"R{paper_number(k)}"  # noqa: E731
    sigma = dyn.spectral_abscissa
    f = controller.formation
    m0 = sc.path.evaluate(0.0)[0]
    e0 = f.errors(front_point(setup.initial_state, g.lookahead), m0)
    t = np.linspace(0.0, t_final, int(round(t_final / 0.005)) + 1)
    predicted = (
        settling_time(np.sqrt(np.sum(frontpoint_response(dyn, e0, t) ** 2, axis=(1, 2))), t) if sigma < 0 else None
    )
    rep = {
        "scenario": sc.name,
        "law": str(controller.law),
        "n": f.n,
        "kind": "first-order",
        "gains": {"lookahead": g.lookahead, "frontpoint_k": g.k, "frontpoint_c": g.c, "velocity_gain": g.velocity_gain},
        "error_dynamics": "e_p' = (G (x) I2) e_p on the front points p = z + l [cos theta, sin theta] (with xi = v)",
        "derivation": {
            "method": "exact extraction from BaselineController.kinematic_command",
            "constant_term": dyn.residual,
            "path_dependence": dyn.path_dependence,
        },
        "order": [name(k) for k in dyn.order],
        "G": dyn.G_ordered.tolist(),
        "eigenvalues": [[float(e.real), float(e.imag)] for e in dyn.eigenvalues],
        "velocity_servo_eigenvalue": -g.velocity_gain,
        "spectral_abscissa": sigma,
        "hurwitz": sigma < 0,
        "verdict": (
            "Hurwitz: the front-point errors converge exponentially"
            if sigma < 0
            else "not Hurwitz: the front-point errors do not converge"
        ),
        "heading": {
            "law": "theta' = (|p'| / l) sin(phi - theta): not controlled, not in G",
            "speed_range": list(heading.speed_range),
            "max_lookahead_curvature": heading.max_lookahead_curvature,
            "stops": heading.stops,
            "steady_lag": heading.steady_lag,
            "rate": heading.rate,
        },
        "settling": {
            "predicted_linear": predicted,
            "asymptotic_estimate": 4.0 / -sigma if sigma < 0 else None,
            "window": t_final,
        },
    }
    if simulate:
        rep["settling"]["simulation"] = _simulated(setup, e0)
    return rep


def _simulated(setup, e0) -> dict:
    from ..sim.simulate import simulate

    sc, g = setup.scenario, setup.controller.gains
    s = sc.simulation
    try:
        res = simulate(setup.controller, sc.path, setup.initial_state, settings=s)
    except SimulationError as exc:
        return {"status": "failed", "message": str(exc)}
    ep = setup.controller.formation.errors(front_point(res.states, g.lookahead), sc.path.evaluate(res.t)[0])
    total = np.sqrt(np.sum(ep**2, axis=(1, 2)))
    return {
        "status": "ok",
        "method": s.method,
        "settling_time_2pct": settling_time(total, res.t),
        "initial_error": float(np.linalg.norm(e0)),
        "final_error": float(total[-1]),
    }


def render_frontpoint(rep: dict) -> str:
    """Human-readable form of :func:`frontpoint_report`."""
    g = rep["gains"]
    out = [
        f"{rep['scenario']}: law frontpoint, n = {rep['n']}, l = {g['lookahead']:g} m, k = {g['frontpoint_k']:.4g}, "
        f"c = {g['frontpoint_c']:.4g}, k_v = {g['velocity_gain']:g} (1/s)",
        f"error dynamics {rep['error_dynamics']}; order {', '.join(rep['order'])}",
        "  G =",
    ]
    cells = [[f"{x:.6g}" for x in row] for row in rep["G"]]
    width = max(len(c) for row in cells for c in row)
    out += ["    [" + "  ".join(c.rjust(width) for c in row) + "]" for row in cells]
    out.append(
        "eigenvalues of G (each double in x/y): "
        + ", ".join(f"{re:.6g}" if im == 0 else f"{re:.6g}{im:+.6g}j" for re, im in rep["eigenvalues"])
    )
    out.append(f"velocity servo xi' = k_v (v - xi): {rep['velocity_servo_eigenvalue']:g} per robot (not in G)")
    out.append(f"spectral abscissa {rep['spectral_abscissa']:.6g} 1/s; verdict: {rep['verdict']}")
    h = rep["heading"]
    line = (
        f"heading (internal dynamics) {h['law']}; on this path |m'| in [{h['speed_range'][0]:.3g}, "
        f"{h['speed_range'][1]:.3g}] m/s, max l|kappa| = {h['max_lookahead_curvature']:.3g}, {h['stops']} stop(s)"
    )
    if h["steady_lag"] is not None:
        line += f"; steady heading lag arcsin(l kappa) = {h['steady_lag']:.4g} rad, rate {h['rate']:.4g} 1/s"
    out.append(line)
    s = rep["settling"]
    fmt = lambda x: "n/a" if x is None else f"{x:.3g} s"  # noqa: E731
    out.append(
        f"2 % settling of the front-point error: predicted {fmt(s['predicted_linear'])} (linear), asymptotic "
        f"{fmt(s['asymptotic_estimate'])}"
    )
    sim = s.get("simulation")
    if sim:
        out.append(
            f"  simulated ({sim.get('method')}): {fmt(sim.get('settling_time_2pct'))}"
            if sim["status"] == "ok"
            else f"  simulated: failed ({sim['message']})"
        )
    return "\n".join(out) + "\n"
