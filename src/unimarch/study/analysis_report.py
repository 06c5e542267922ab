"""What ``unimarch analyze`` computes for a scenario, as plain JSON-ready data.

The scenario is loaded with ``controller.allow_unstable`` forced on, because analysis exists to answer
"what happens if ..." for zero or negative gains too; the report says whether ``run`` would refuse them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config.presets import load_preset
from ..config.scenario import Scenario, apply_override, read_scenario_data
from ..errors import InputError, SimulationError
from ..model.baselines import BaselineController
from ..model.controller import GroupController
from ..model.formation import Formation, paper_number
from ..model.laws import Gains, Law
from ..model.unicycle import output_velocity
from ..sim.budget import DEFAULT_MEMORY_LIMIT_GB, format_bytes
from ..sim.metrics import settling_time
from ..theory.error_dynamics import (
    derive_error_dynamics,
    jordan_index,
    linear_error_response,
    link_gains,
    stability,
    string_gain,
)
from ..theory.gain_design import BlockDesign, describe_block, design_from_poles, design_from_settling

__all__ = ["AnalysisSetup", "load_for_analysis", "GainDesignRequest", "analysis_report", "GENERIC_GAINS"]

#: Distinct gains for the paper check, so that no two printed symbols take the same value.
GENERIC_GAINS = {"k0": 2.0, "k1": 3.0, "c0": 5.0, "c1": 7.0}


@dataclass(frozen=True, kw_only=True, eq=False)
class AnalysisSetup:
    """A scenario prepared for analysis (possibly resized by ``--n``)."""

    scenario: Scenario
    controller: GroupController
    initial_state: np.ndarray
    refused_by_run: str | None  # the message ``run`` would give, or None
    design: dict | None


@dataclass(frozen=True, kw_only=True)
class GainDesignRequest:
    """``--settling-time/--damping`` or ``--poles``, for followers and (optionally) the leader."""

    settling_time: float | None = None
    damping: float | None = None
    poles: str | None = None
    leader_settling_time: float | None = None
    leader_damping: float | None = None
    leader_poles: str | None = None

    def _one(self, ts, zeta, poles, who: str, flag: str) -> BlockDesign | None:
        if poles is not None and (ts is not None or zeta is not None):
            raise InputError(f"--{flag}poles does not go with --{flag}settling-time/--{flag}damping; give one of them")
        if poles is not None:
            return design_from_poles(poles.split(","), who=who)
        if (ts is None) != (zeta is None):
            raise InputError(
                f"--{flag}settling-time and --{flag}damping go together (seconds, ratio > 0); "
                f"got settling time {ts!r}, damping {zeta!r}"
            )
        if ts is None:
            return None
        return design_from_settling(ts, zeta, who=who)

    def resolve(self) -> tuple[BlockDesign | None, BlockDesign | None]:
        followers = self._one(self.settling_time, self.damping, self.poles, "followers", "")
        leader = self._one(self.leader_settling_time, self.leader_damping, self.leader_poles, "leader", "leader-")
        if leader is None:
            leader = followers
        return followers, leader


def _raw_scenario(scenario_file: str | None, preset: str | None) -> tuple[dict, str]:
    if scenario_file and preset:
        raise InputError("give either a SCENARIO file or --preset, not both")
    if not scenario_file:
        name = preset or "paper-4.1"
        return load_preset(name).to_dict(), f"preset {name}"
    return read_scenario_data(scenario_file), str(scenario_file)


def _resize(scenario: Scenario, n: int) -> tuple[Formation, np.ndarray]:
    """A chain of ``n`` robots like the scenario's: offsets and initial slot errors repeated cyclically."""
    old = scenario.controller.formation
    if not isinstance(n, int) or n < 1:
        raise InputError(f"--n must be a whole number of robots >= 1; got {n!r}")
    if not old.is_chain:
        what = f"a {old.kind}" if old.kind in ("tree", "graph") else f"a {old.kind} whose robots follow more than one"
        raise InputError(
            f"--n resizes chains and shapes whose robots follow one robot each; this formation is {what} "
            "(give every robot in the scenario instead: formation.parents, or formation.edges)"
        )
    if old.kind in ("line", "column", "wedge"):
        spacing = float(scenario.data["formation"]["spacing"])
        new = Formation.shape(old.kind, n, spacing)
    else:
        offs = old.offsets[:-1] if old.n > 1 else np.array([[-0.3, 0.0]])
        new = Formation.chain([offs[k % len(offs)] for k in range(n - 1)])
    m0 = scenario.path.evaluate(0.0)[0]
    x_old = scenario.initial_state
    slip = x_old[:, :2] - (m0 + old.slots())  # initial displacement of each robot from its slot
    # In a chain, index k is n-1-k robots behind the leader; robot j behind copies the old robot
    # (j - 1) mod (n_old - 1) + 1 behind (the leader copies the leader).
    x_new = np.empty((n, 4))
    slots = new.slots()
    for k in range(n):
        j = n - 1 - k
        j_old = 0 if j == 0 or old.n == 1 else 1 + (j - 1) % (old.n - 1)
        src = old.n - 1 - j_old
        x_new[k, :2] = m0 + slots[k] + slip[src]
        x_new[k, 2:] = x_old[src, 2:]
    return new, x_new


def _gain_refusal(raw_ctrl: dict) -> str | None:
    if raw_ctrl.get("allow_unstable") is True:
        return None
    try:
        Gains(**{k: raw_ctrl[k] for k in ("k0", "k1", "c0", "c1", "q0")})
    except InputError as exc:
        return str(exc)
    except KeyError:
        return None
    return None


#: Analyses estimated to take longer than this (s) are refused (an eigen-decomposition of 4n x 4n, ~1 GFLOP/s).
MAX_ANALYSIS_SECONDS = 600.0


def check_analysis_size(n: object) -> None:
    """Refuse ``--n`` values whose matrices (10)-(12) would not fit in memory or take hours to decompose."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InputError(f"--n must be a whole number of robots >= 1; got {n!r}")
    size = 4 * n  # the state of (12): e and e' for 2 coordinates per robot
    memory = 10 * 8.0 * size * size  # F, D, M, the Jacobians and LAPACK's workspace
    seconds = 10.0 * size**3 / 1e9
    largest = int((MAX_ANALYSIS_SECONDS * 1e9 / 10) ** (1 / 3) / 4)
    if memory > DEFAULT_MEMORY_LIMIT_GB * 1e9 or seconds > MAX_ANALYSIS_SECONDS:
        raise InputError(
            f"--n {n} needs matrices of {size} x {size}: about {format_bytes(memory)} of memory and "
            f"{seconds / 3600:.3g} h to decompose; use --n <= {largest}"
        )


def load_for_analysis(
    scenario_file: str | None = None,
    preset: str | None = None,
    *,
    overrides: list[tuple[str, object]] = (),
    law: str | None = None,
    n: int | None = None,
    design: GainDesignRequest | None = None,
) -> AnalysisSetup:
    """Load a scenario for analysis: overrides, law, gain design and size applied; any gains accepted."""
    if n is not None:
        check_analysis_size(n)
    raw, origin = _raw_scenario(scenario_file, preset)
    for key, value in list(overrides) + ([("controller.law", law)] if law else []):
        raw = apply_override(raw, key, value)
    followers, leader = (design or GainDesignRequest()).resolve()
    design_info = None
    if followers is not None or leader is not None:
        design_info = {}
        if followers is not None:
            raw = apply_override(raw, "controller.k0", followers.a)
            raw = apply_override(raw, "controller.k1", followers.b)
            design_info["followers"] = followers.to_dict(("k0", "k1"))
        if leader is not None:
            raw = apply_override(raw, "controller.c0", leader.a)
            raw = apply_override(raw, "controller.c1", leader.b)
            design_info["leader"] = leader.to_dict(("c0", "c1"))
    ctrl = raw.get("controller") if isinstance(raw, dict) else None
    refusal = _gain_refusal(ctrl) if isinstance(ctrl, dict) else None
    if isinstance(ctrl, dict):
        raw = apply_override(raw, "controller.allow_unstable", True)
    scenario = Scenario.from_dict(raw, origin=origin)
    controller, x0 = scenario.controller, scenario.initial_state
    if n is not None and n != controller.n:
        formation, x0 = _resize(scenario, n)
        if isinstance(controller, BaselineController):
            controller = BaselineController(law=controller.law, formation=formation, gains=controller.gains)
        else:
            controller = GroupController(
                law=controller.law, formation=formation, gains=controller.gains, commutation=controller.commutation
            )
    return AnalysisSetup(
        scenario=scenario, controller=controller, initial_state=x0, refused_by_run=refusal, design=design_info
    )


def _pairs(values) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def _none_if_inf(x: float | None) -> float | None:
    return None if x is None or math.isinf(x) or math.isnan(x) else float(x)


def _initial_errors(controller: GroupController, path, x0) -> tuple[np.ndarray, np.ndarray]:
    formation = controller.formation
    m, dm, _ = path.evaluate(0.0)
    zero = np.zeros((formation.n, 2))
    e0 = formation.errors(x0[:, :2], m)
    e0_dot = formation.errors(output_velocity(x0), dm) - formation.errors(zero, np.zeros(2))
    return e0, e0_dot


def _simulated(setup: AnalysisSetup) -> dict:
    from ..sim.metrics import total_error
    from ..sim.simulate import simulate

    s = setup.scenario.simulation
    try:
        result = simulate(setup.controller, setup.scenario.path, setup.initial_state, settings=s)
    except SimulationError as exc:
        return {"status": "failed", "message": str(exc), "settling_time_2pct": None}
    total = total_error(result)
    return {
        "status": "ok",
        "method": s.method,
        "t_final": s.t_final,
        "settling_time_2pct": settling_time(total, result.t),
        "initial_error": float(total[0]),
        "max_error": float(np.max(total)),
        "final_error": float(total[-1]),
        "time_in_eta4": result.time_in_mode().tolist(),
    }


def analysis_report(setup: AnalysisSetup, *, simulate: bool = True, paper: bool = False) -> dict:
    """The full ``analyze`` report (see ``docs/analysis.md`` for every field; a baseline law:
    :func:`unimarch.study.frontpoint_analysis.frontpoint_report`)."""
    controller = setup.controller
    if isinstance(controller, BaselineController):
        from .frontpoint_analysis import frontpoint_report

        if paper:
            raise InputError(
                f"--paper-check compares eta1-eta3 with the paper's matrices; drop it for law {controller.law}"
            )
        return frontpoint_report(setup, simulate=simulate)
    dyn = derive_error_dynamics(controller)
    spec = stability(dyn)
    links = link_gains(dyn)
    g = controller.gains
    formation = controller.formation
    name = lambda k: f"R{paper_number(k)}"  # noqa: E731
    blocks = []
    for blk in spec.blocks:
        info = describe_block(blk.a, blk.b).to_dict(blk.names)
        blocks.append(
            {
                "robot": name(blk.robot),
                "role": blk.role,
                "polynomial": [1.0, blk.b, blk.a],
                "polynomial_text": blk.polynomial,
                "roots": _pairs(blk.roots),
                "hurwitz": blk.hurwitz,
                "reason": blk.reason(),
                "omega_n": info["omega_n"],
                "zeta": info["zeta"],
                "settling_time_2pct": info["settling_time_2pct"],
            }
        )
    sigma = spec.spectral_abscissa
    t_final = setup.scenario.simulation.t_final
    predicted = None
    if spec.hurwitz:
        t = np.linspace(0.0, t_final, int(round(t_final / 0.005)) + 1)
        e0, e0_dot = _initial_errors(controller, setup.scenario.path, setup.initial_state)
        e = linear_error_response(dyn, e0, e0_dot, t)
        predicted = settling_time(np.sqrt(np.sum(e**2, axis=(1, 2))), t)
    report = {
        "scenario": setup.scenario.name,
        "law": str(controller.law),
        "n": formation.n,
        "formation": _formation_info(formation),
        "gains": {"k0": g.k0, "k1": g.k1, "c0": g.c0, "c1": g.c1},
        "design": setup.design,
        "run_would_refuse": setup.refused_by_run is not None,
        "run_refusal": setup.refused_by_run,
        "derivation": {
            "method": "exact extraction from GroupController.control in MARCHING mode (xi != 0)",
            "constant_term": dyn.residual,
            "path_dependence": dyn.path_dependence,
        },
        "order": [name(k) for k in dyn.order],
        "F": dyn.F_ordered.tolist(),
        "D": dyn.D_ordered.tolist(),
        "M": dyn.M.tolist(),
        "block_triangular": spec.block_triangular,
        "blocks": blocks,
        "eigenvalues": _pairs(spec.eigenvalues),
        "eigenvalues_of": "M (eq. 12), 2n values; each is double in the 4n-dimensional error system (x, y)",
        "jordan": None
        if formation.n > 20
        else [
            {"eigenvalue": [ev.real, ev.imag], "multiplicity": mult, "largest_jordan_block": idx}
            for ev, mult, idx in jordan_index(dyn.M, spec.eigenvalues)
        ],
        "spectral_abscissa": sigma,
        "hurwitz": spec.hurwitz,
        "verdict": spec.verdict,
        "offending_blocks": spec.describe_offending(),
        "settling": {
            "definition": "last time the total error sqrt(sum_i |e_i|^2) exceeds 2 % of its peak",
            "asymptotic_estimate": (4.0 / -sigma) if sigma < 0 else None,
            "predicted_linear": predicted,
            "window": t_final,
        },
        "validity": "while every robot runs its marching law (|xi_i| >= delta); eta4 phases are not covered",
        "cycles": [
            {"robots": [name(k) for k in c.robots], "eigenvalues": _pairs(c.eigenvalues), "hurwitz": c.hurwitz}
            for c in spec.cycles
        ],
        "links": [
            {
                "robot": name(lg.robot),
                "parent": name(lg.parent),
                "weight": _weight(formation, lg),
                "transfer": lg.text,
                "peak": lg.peak,
                "at_rad_s": lg.at,
            }
            for lg in links
        ],
        "string_gain": _string(string_gain(dyn, links), name, spec.hurwitz),
        "graph": _graph_closed_form(controller, spec),
    }
    if simulate:
        report["settling"]["simulation"] = _simulated(setup)
        report["settling"]["simulated"] = report["settling"]["simulation"]["settling_time_2pct"]
    if paper:
        report["paper_check"] = _paper(controller)
    return report


def _formation_info(formation: Formation) -> dict:
    out = {"kind": formation.kind, "is_tree": formation.is_tree, "leader": f"R{paper_number(formation.leader)}"}
    if formation.is_tree:
        out["parents"] = [p + 1 if p >= 0 else 0 for p in formation.parents]
    out["edges"] = [
        {
            "robot": f"R{paper_number(e.follower)}",
            "neighbour": f"R{paper_number(e.neighbour)}",
            "weight": e.weight,
            "offset": list(e.offset),
        }
        for e in formation.edges
    ]
    out["directed_cycles"] = [[f"R{paper_number(k)}" for k in c] for c in formation.components if len(c) > 1]
    return out


def _weight(formation: Formation, link) -> float:
    """The normalised weight W_ij of the link's edge."""
    table = formation.table
    slot = np.flatnonzero(table.index[link.robot] == link.parent)
    return float(table.normalised[link.robot, slot[0]]) if slot.size else 0.0


def _graph_closed_form(controller: GroupController, spec) -> dict:
    """The spectrum from the pinned normalised Laplacian (theory/closed_form.py) beside the derived one."""
    from ..theory.closed_form import closed_form_eigenvalues, closed_form_factors, pinned_laplacian_eigenvalues

    f, g = controller.formation, controller.gains
    lam = pinned_laplacian_eigenvalues(f)
    closed = closed_form_eigenvalues(controller.law, g, f)
    derived = np.array(spec.eigenvalues)
    # match each derived eigenvalue to the nearest closed-form one (both are multisets of 2n values)
    deviation = _multiset_distance(derived, closed)
    scale = 1.0 + max(abs(g.k0), abs(g.k1), abs(g.c0), abs(g.c1))
    return {
        "pinned_laplacian_eigenvalues": _pairs(lam),
        "laplacian": "L = I - W_FF (followers; W the row-normalised weights)",
        "factors": [
            {
                "role": fac.role,
                "lambda": None if fac.lam is None else [fac.lam.real, fac.lam.imag],
                "polynomial_text": fac.text,
                "roots": _pairs(fac.roots),
                "hurwitz": fac.hurwitz,
            }
            for fac in closed_form_factors(controller.law, g, f)
        ],
        "closed_form_eigenvalues": _pairs(closed),
        "max_deviation_from_derived": deviation,
        "agrees": bool(deviation <= 1e-6 * scale),
    }


def _multiset_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance after pairing ``a`` and ``b`` optimally (Hungarian assignment on |a_i - b_j|)."""
    from scipy.optimize import linear_sum_assignment

    if a.size != b.size:
        return math.inf
    if a.size == 0:
        return 0.0
    cost = np.abs(a[:, None] - b[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def _string(sg, name, hurwitz: bool) -> dict | None:
    if sg is None:
        return None
    grows = sg.peak > 1.0 + 1e-9
    several = len(sg.neighbours) > 1
    where = f"{', '.join(name(k) for k in sg.neighbours)} -> {name(sg.robot)}"
    per = "per follower (summed over its follower neighbours)" if several else "per follower-to-follower link"
    return {
        "peak": sg.peak,
        "at_rad_s": sg.at,
        "link": where,
        "string_stable": not grows,
        "meaning": (
            f"an error can grow by up to {sg.peak:.3g}x {per} (string instability): long "
            "formations can lose their shape" + (" although M is Hurwitz" if hurwitz else "")
        )
        if grows
        else "errors do not grow from follower to follower (peak <= 1)",
    }


def _paper(controller: GroupController) -> dict:
    from ..theory.paper_check import check_matrices, paper_check

    formation = controller.formation
    if not formation.is_chain:
        raise InputError("--paper-check compares with the paper's open chain; use formation.kind = 'chain'")
    n = max(formation.n, 3)
    chain = formation if formation.n == n else Formation.chain(np.tile([-0.3, 0.0], (n - 1, 1)))
    out = {}
    for label, gains in (("generic", Gains(**GENERIC_GAINS, q0=1.0)), ("scenario", controller.gains)):
        dyn = {
            law.value: derive_error_dynamics(
                GroupController(law=law, formation=chain, gains=gains, commutation=controller.commutation)
            )
            for law in Law
        }
        if label == "generic":
            out = paper_check(dyn, gains)
            out["gains"] = dict(GENERIC_GAINS)
        else:
            out["misprints_visible_with_scenario_gains"] = [c.name for c in check_matrices(dyn, gains) if not c.agrees]
    return out
