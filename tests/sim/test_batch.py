"""The compiled engine against the numpy reference (an independent second implementation).

Both engines must agree to <= 1e-9 on states for every law, both fixed-step methods, every reading of the
commutation and formations given by parent arrays; runs are chosen so that robots switch (they all start
at rest in eta4, and on the parabola with the literal atan reading they stop and reverse, re-entering eta4).
Horizons are short and steps coarse so the numpy reference stays cheap; the kernels compile once.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

pytest.importorskip("numba")

from unimarch.config.presets import load_preset  # noqa: E402
from unimarch.config.scenario import Scenario  # noqa: E402
from unimarch.errors import InputError, SimulationError  # noqa: E402
from unimarch.sim.metrics import compute_metrics  # noqa: E402
from unimarch.sim.simulate import simulate  # noqa: E402

TOL = 1e-9


def _scenario(**over) -> Scenario:
    sc = load_preset("paper-4.1")
    for key, value in over.items():
        sc = sc.with_override(key.replace("__", "."), value)
    return sc


def _tree_scenario(law: str) -> Scenario:
    """Five robots, leader R3 in the middle, two branches (R2 <- R1 and R4 <- R5): a tree, not a chain."""
    data = load_preset("paper-4.1").to_dict()
    data["controller"]["law"] = law
    data["formation"] = {
        "kind": "tree",
        "parents": [2, 3, 0, 3, 4],
        "offsets": [[-0.3, 0.0], [-0.3, 0.1], [0.0, 0.0], [-0.3, -0.1], [-0.3, 0.0]],
    }
    data["robots"] = [
        {"x": -0.6, "y": 0.1, "xi": 0.0, "theta": 0.3},
        {"x": -0.25, "y": 0.12, "xi": 0.05, "theta": 0.0},
        {"x": 0.03, "y": 0.03, "xi": 0.0, "theta": 0.0},
        {"x": -0.33, "y": -0.1, "xi": -0.02, "theta": -0.5},
        {"x": -0.7, "y": -0.05, "xi": 0.0, "theta": 2.0},
    ]
    return Scenario.from_dict(data)


def _both(sc: Scenario, method: str, t_final: float, **kw):
    out = []
    for engine in ("numpy", "numba"):
        out.append(simulate(sc.controller, sc.path, sc.initial_state, t_final, method=method, engine=engine, **kw))
    return out


def _assert_same(ref, fast):
    assert ref.states.shape == fast.states.shape
    np.testing.assert_array_equal(ref.t, fast.t)
    assert np.max(np.abs(ref.states - fast.states)) <= TOL
    assert np.max(np.abs(ref.inputs - fast.inputs)) <= 1e3 * TOL  # inputs divide by xi near the threshold
    np.testing.assert_array_equal(ref.modes, fast.modes)
    np.testing.assert_array_equal(ref.initial_modes, fast.initial_modes)
    # the engine takes m, m', m'' from its path table rows at the output instants: same floats as evaluating
    np.testing.assert_allclose(fast.path, ref.path, rtol=0, atol=1e-14)
    assert np.max(np.abs(ref.errors - fast.errors)) <= 2 * TOL
    assert [(e.robot, e.old, e.new) for e in ref.switches] == [(e.robot, e.old, e.new) for e in fast.switches]
    np.testing.assert_allclose([e.t for e in ref.switches], [e.t for e in fast.switches], rtol=0, atol=1e-12)


METHOD_KW = {"rk4": {"dt": 0.005, "output_dt": 0.01}, "sampled": {"control_period": 0.02, "output_dt": 0.005}}


@pytest.mark.parametrize("method", ["rk4", "sampled"])
@pytest.mark.parametrize(
    "t_final, dt, output_dt, period",
    [(20.0, 0.001, 0.002, 0.02), (1.2345, 0.001, 0.0005, 0.02), (0.7, 0.003, 0.01, 0.03), (1.0, 0.001, 0.003, 0.03)],
)
def test_output_rows_of_the_path_table_are_the_output_instants(method, t_final, dt, output_dt, period):
    from unimarch.sim.batch import Grid

    grid = Grid.build(method, t_final, dt=dt, output_dt=output_dt, control_period=period)
    times = grid.table_times()
    np.testing.assert_array_equal(times[grid.output_rows()], grid.output_t)
    table = np.stack([times, -times], axis=1)
    np.testing.assert_array_equal(grid.output_table(table), table[grid.output_rows()])


def test_a_result_does_not_share_memory_with_the_path_table_cache():
    # a user editing result.path in place must not change later runs (the table is cached per path and grid)
    sc = _scenario()
    kw = {"method": "rk4", "engine": "numba", "dt": 0.005, "output_dt": 0.01}
    first = simulate(sc.controller, sc.path, sc.initial_state, 1.0, **kw)
    first.path[:] = 0.0
    second = simulate(sc.controller, sc.path, sc.initial_state, 1.0, **kw)
    ref = simulate(
        sc.controller, sc.path, sc.initial_state, 1.0, method="rk4", engine="numpy", dt=0.005, output_dt=0.01
    )
    np.testing.assert_array_equal(second.path, ref.path)
    assert np.max(np.abs(second.states - ref.states)) <= TOL


@pytest.mark.parametrize("method", ["rk4", "sampled"])
@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_engines_agree_for_every_law_on_a_switching_run(law, method):
    # 4 s covers the start in eta4 (all at rest) and the reversal at t = 2.5 s (literal atan reading),
    # where the robots stop and pass through |xi| < delta again.
    ref, fast = _both(_scenario(controller__law=law), method, 4.0, **METHOD_KW[method])
    assert len(ref.switches) >= 6, "the run is meant to switch in and out of eta4"
    assert any(e.t > 1.0 and e.new == 1 for e in ref.switches), "a re-entry into eta4 is part of the test"
    _assert_same(ref, fast)


READINGS = [
    {"controller__theta_reading": "atan2"},
    {"controller__eta4_reading": "printed"},
    {"controller__angle_error": "raw"},
    {"controller__delta_exit": 0.03},
    {"controller__delta_exit": 0.04, "controller__delta": 0.03, "controller__law": "eta2"},
]


def _ids(over: dict) -> str:
    return ",".join(f"{k.split('__')[1]}={v}" for k, v in over.items())


@pytest.mark.parametrize("method", ["rk4", "sampled"])
@pytest.mark.parametrize("over", READINGS, ids=_ids)
def test_engines_agree_for_every_commutation_reading(over, method):
    sc = _scenario(**over)
    # start some robots turned away so that the wrapped and raw heading errors differ
    x0 = sc.initial_state.copy()
    x0[:, 3] = [3.0, -2.5, 0.4]
    data = sc.to_dict()
    for k, r in enumerate(data["robots"]):
        r["theta"] = float(x0[k, 3])
    sc = Scenario.from_dict(data)
    ref, fast = _both(sc, method, 3.0, **METHOD_KW[method])
    assert ref.switches
    _assert_same(ref, fast)


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_engines_agree_on_a_tree_formation(law):
    sc = _tree_scenario(law)
    assert not sc.controller.formation.is_chain
    for method in ("rk4", "sampled"):
        ref, fast = _both(sc, method, 2.0, **METHOD_KW[method])
        assert ref.switches
        _assert_same(ref, fast)


def test_engines_agree_on_a_long_chain_with_eta2():
    data = load_preset("paper-4.1").to_dict()
    n = 12
    data["controller"]["law"] = "eta2"
    data["formation"] = {"kind": "line", "spacing": 0.3}
    rng = np.random.default_rng(3)
    data["robots"] = [
        {
            "x": -0.3 * (n - 1 - k) + float(rng.normal(0, 0.05)),
            "y": float(rng.normal(0, 0.05)),
            "xi": float(rng.uniform(-0.05, 0.1)),
            "theta": float(rng.uniform(-1, 1)),
        }
        for k in range(n)
    ]
    sc = Scenario.from_dict(data)
    ref, fast = _both(sc, "rk4", 2.0, dt=0.01, output_dt=0.01)
    _assert_same(ref, fast)


def _four_runs():
    scs = [
        _scenario(controller__k0=k0, controller__law=law)
        for k0, law in [(2.0, "eta1"), (8.0, "eta2"), (5.0, "eta3"), (1.0, "eta1")]
    ]
    x0s = np.stack([s.initial_state for s in scs])
    x0s[1, :, 3] += 0.5
    return scs, x0s


@functools.cache
def _four_reference_metrics() -> tuple[dict, ...]:
    """compute_metrics of the numpy reference's runs of :func:`_four_runs`, run once for both kernels' tests."""
    scs, x0s = _four_runs()
    return tuple(
        compute_metrics(
            simulate(s.controller, s.path, x0s[r], 4.0, method="rk4", engine="numpy", dt=0.005, output_dt=0.05)
        )
        for r, s in enumerate(scs)
    )


@pytest.mark.parametrize("kernel", ["scalar", "simd"])
def test_batch_metrics_match_the_reference_metrics(kernel):
    from unimarch.sim.batch import run_batch

    scs, x0s = _four_runs()
    # outputs every 10 steps: both engines take the metrics from every step whatever output_dt
    batch = run_batch(
        [s.controller for s in scs],
        [s.path for s in scs],
        x0s,
        method="rk4",
        t_final=4.0,
        dt=0.005,
        output_dt=0.05,
        kernel=kernel,
        block=3,
    )  # block 3: two blocks, one padded
    for r, m in enumerate(_four_reference_metrics()):
        assert batch.J_integral[r] == pytest.approx(m["J_integral"], rel=1e-10)
        assert batch.final_error[r] == pytest.approx(m["final_formation_error"], rel=1e-8, abs=1e-12)
        np.testing.assert_allclose(batch.time_in_eta4[r], m["time_in_eta4"], atol=1e-9)
        np.testing.assert_allclose(batch.peak_abs_w[r], m["peak_abs_w"], rtol=1e-8)
        np.testing.assert_allclose(batch.peak_abs_u[r], m["peak_abs_u"], rtol=1e-8)
        np.testing.assert_array_equal(batch.switch_counts[r], m["mode_switches"])


def test_simd_batch_mixes_laws_readings_and_a_diverging_run():
    from unimarch.sim.batch import NONFINITE, OK, run_batch

    overs = [
        {"controller__law": "eta2", "controller__angle_error": "raw"},
        {"controller__law": "eta3", "controller__theta_reading": "atan2"},
        {"controller__k0": 4e4, "controller__k1": 4e2},  # diverges at dt = 0.05
        {"controller__eta4_reading": "printed", "controller__delta_exit": 0.03},
    ]
    scs = [_scenario(**o) for o in overs]
    x0s = np.stack([s.initial_state for s in scs])
    x0s[:, :, 3] = [3.0, -2.5, 0.4]
    args = ([s.controller for s in scs], [s.path for s in scs], x0s)
    kw = {"method": "rk4", "t_final": 5.0, "dt": 0.05, "output_dt": 0.05}
    simd = run_batch(*args, **kw, kernel="simd")
    scalar = run_batch(*args, **kw, kernel="scalar")
    np.testing.assert_array_equal(simd.status, [OK, OK, NONFINITE, OK])
    np.testing.assert_array_equal(simd.status, scalar.status)
    # where a blown-up state crosses the overflow threshold may differ by one step (rounding near 1e308)
    assert abs(int(simd.fail_step[2]) - int(scalar.fail_step[2])) <= 1
    ok = simd.status == OK
    np.testing.assert_allclose(simd.J_integral[ok], scalar.J_integral[ok], rtol=1e-11)
    np.testing.assert_allclose(simd.peak_abs_w[ok], scalar.peak_abs_w[ok], rtol=1e-9)
    np.testing.assert_array_equal(simd.switch_counts[ok], scalar.switch_counts[ok])
    assert simd.switch_counts[ok].sum() > 0


def test_simd_blocks_run_a_tree_as_the_numpy_reference():
    """The SIMD blocks on a tree (two branches from a leader in the middle), every law and the readings,
    in one block of six lanes, against the numpy reference run by run."""
    from unimarch.sim.batch import run_batch

    overs = [
        {"controller__law": "eta1"},
        {"controller__law": "eta2", "controller__angle_error": "raw"},
        {"controller__law": "eta3", "controller__theta_reading": "atan2"},
        {"controller__law": "eta2", "controller__eta4_reading": "printed", "controller__delta_exit": 0.03},
        {"controller__law": "eta1", "controller__k0": 2.0},
        {"controller__law": "eta3", "controller__c1": 2.0},
    ]
    scs = [_tree_scenario("eta1").with_overrides([(k.replace("__", "."), v) for k, v in o.items()]) for o in overs]
    assert not scs[0].controller.formation.is_chain
    x0s = np.stack([s.initial_state for s in scs])
    x0s[1::2, :, 3] += [3.0, -2.5, 0.4, 2.9, -3.1]  # turned away: the wrapped and raw heading errors differ
    # outputs every 10 steps: both engines take the metrics from every step whatever output_dt
    batch = run_batch(
        [s.controller for s in scs],
        [s.path for s in scs],
        x0s,
        method="rk4",
        t_final=3.0,
        dt=0.005,
        output_dt=0.05,
        kernel="simd",
    )
    for r, s in enumerate(scs):
        m = compute_metrics(
            simulate(s.controller, s.path, x0s[r], 3.0, method="rk4", engine="numpy", dt=0.005, output_dt=0.05)
        )
        assert batch.J_integral[r] == pytest.approx(m["J_integral"], rel=1e-10)
        assert batch.final_error[r] == pytest.approx(m["final_formation_error"], rel=1e-8)
        np.testing.assert_allclose(batch.time_in_eta4[r], m["time_in_eta4"], atol=1e-9)
        np.testing.assert_allclose(batch.peak_abs_w[r], m["peak_abs_w"], rtol=1e-8)
        np.testing.assert_allclose(batch.peak_abs_u[r], m["peak_abs_u"], rtol=1e-8)
        np.testing.assert_array_equal(batch.switch_counts[r], m["mode_switches"])
    assert batch.switch_counts.sum() > 0


@pytest.mark.parametrize("law", ["eta1", "eta2"])
def test_robot_lanes_use_the_raw_heading_error_when_asked(law):
    """angle_error = "raw" on the robot lanes (a large tree, robots turned whole turns away) as the scalar
    kernel computes it, and far from the wrapped reading (so the case tells the two apart)."""
    from unimarch.sim.batch import run_batch

    sc = _big_formation("tree", law=law).with_override("controller.angle_error", "raw")
    x0 = sc.initial_state.copy()
    x0[::2, 3] += 2 * np.pi * (np.arange(x0[::2].shape[0]) % 5)  # up to four whole turns
    assert np.all(x0[::3, 2] == 0.0)  # these start in eta4, where the heading error acts
    kw = {"method": "rk4", "t_final": 3.0, "dt": 0.005, "output_dt": 0.01}
    lanes = run_batch([sc.controller], [sc.path], x0[None], kernel="lanes", **kw)
    scalar = run_batch([sc.controller], [sc.path], x0[None], kernel="scalar", **kw)
    for f in ("J_integral", "final_error", "time_in_eta4", "peak_abs_u", "peak_abs_w"):
        assert _rel(getattr(lanes, f), getattr(scalar, f)) <= TOL, f
    np.testing.assert_array_equal(lanes.switch_counts, scalar.switch_counts)
    wrapped = sc.with_override("controller.angle_error", "wrapped")
    other = run_batch([wrapped.controller], [wrapped.path], x0[None], kernel="lanes", **kw)
    assert _rel(other.peak_abs_w, scalar.peak_abs_w) > 1e4 * TOL


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_robot_lane_kernel_matches_the_reference_metrics(law):
    from unimarch.sim.batch import run_batch

    sc = _tree_scenario(law)
    x0 = sc.initial_state
    b = run_batch(
        [sc.controller], [sc.path], x0[None], method="rk4", t_final=3.0, dt=0.005, output_dt=0.1, kernel="lanes"
    )
    m = compute_metrics(
        simulate(sc.controller, sc.path, x0, 3.0, method="rk4", engine="numpy", dt=0.005, output_dt=0.1)
    )
    assert b.J_integral[0] == pytest.approx(m["J_integral"], rel=1e-10)
    assert b.final_error[0] == pytest.approx(m["final_formation_error"], rel=1e-8)
    np.testing.assert_allclose(b.time_in_eta4[0], m["time_in_eta4"], atol=1e-9)
    np.testing.assert_allclose(b.peak_abs_w[0], m["peak_abs_w"], rtol=1e-8)
    np.testing.assert_allclose(b.peak_abs_u[0], m["peak_abs_u"], rtol=1e-8)
    np.testing.assert_array_equal(b.switch_counts[0], m["mode_switches"])
    assert sum(m["mode_switches"]) > 0
    with pytest.raises(InputError, match="lanes"):
        run_batch([sc.controller], [sc.path], x0[None], method="rk4", t_final=0.1, kernel="lanes", record=True)


def _big_formation(kind: str, n: int = 40, law: str = "eta2") -> Scenario:
    """n robots on a chain (line) or a random branching tree (leader last); every third robot starts at
    rest (in eta4), the others moving, so followers march while their parent is still in eta4."""
    data = load_preset("paper-4.1").to_dict()
    data["controller"]["law"] = law
    rng = np.random.default_rng(11)
    if kind == "chain":
        data["formation"] = {"kind": "line", "spacing": 0.3}
        parents = list(range(1, n)) + [-1]
        offsets = np.tile([-0.3, 0.0], (n, 1))
    else:
        parents = [int(rng.integers(k + 1, min(k + 4, n))) for k in range(n - 1)] + [-1]
        offsets = np.column_stack([np.full(n, -0.3), rng.uniform(-0.2, 0.2, n)])
        offsets[-1] = 0.0
        data["formation"] = {"kind": "tree", "parents": [q + 1 for q in parents], "offsets": offsets.tolist()}
    z = np.zeros((n, 2))
    for k in range(n - 2, -1, -1):  # parents have higher indices
        z[k] = z[parents[k]] + offsets[k] + rng.normal(0, 0.03, 2)
    data["robots"] = [
        {
            "x": float(z[k, 0]),
            "y": float(z[k, 1]),
            "xi": 0.0 if k % 3 == 0 else float(rng.choice([-1, 1]) * rng.uniform(0.03, 0.08)),
            "theta": float(rng.uniform(-1.5, 1.5)),
        }
        for k in range(n)
    ]
    return Scenario.from_dict(data)


def _rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


@pytest.mark.parametrize("kind", ["chain", "tree"])
def test_robot_lane_kernel_runs_eta2_as_the_scalar_kernel(kind):
    """eta2 on the robot lanes (the z'' recurrence in breadth-first order) against the scalar kernel."""
    from unimarch.sim.batch import run_batch

    sc = _big_formation(kind)
    c, x0 = sc.controller, sc.initial_state
    assert c.formation.is_chain == (kind == "chain")
    kw = {"method": "rk4", "t_final": 4.0, "dt": 0.005, "output_dt": 0.01}
    lanes = run_batch([c], [sc.path], x0[None], kernel="lanes", **kw)
    scalar = run_batch([c], [sc.path], x0[None], kernel="scalar", **kw)
    auto = run_batch([c], [sc.path], x0[None], **kw)  # n = 40 >= 32: auto takes the lanes for eta2 too
    parents = np.array(c.formation.parents)
    init = lanes.initial_modes[0]
    followers = parents >= 0
    # a follower marching while its parent is in eta4: the parent's eta4-realised z'' feeds the recurrence
    assert np.any((init[followers] == 0) & (init[parents[followers]] == 1))
    for res in (lanes, auto):
        assert _rel(res.J_integral, scalar.J_integral) <= TOL
        assert _rel(res.final_error, scalar.final_error) <= TOL
        assert _rel(res.time_in_eta4, scalar.time_in_eta4) <= TOL
        assert _rel(res.peak_abs_u, scalar.peak_abs_u) <= TOL
        assert _rel(res.peak_abs_w, scalar.peak_abs_w) <= TOL
        np.testing.assert_array_equal(res.switch_counts, scalar.switch_counts)
        np.testing.assert_array_equal(res.status, [0])
    np.testing.assert_array_equal(auto.J_integral, lanes.J_integral)
    np.testing.assert_array_equal(auto.peak_abs_u, lanes.peak_abs_u)
    # the run starts in eta4 and switches out (and back) during the run
    assert scalar.switch_counts.sum() >= 20
    t4 = scalar.time_in_eta4[0]
    assert np.any((t4 > 0) & (t4 < 4.0))
    # the case is sensitive to the recurrence: eta1 (m'' in place of the parent's z'') differs by far more
    # than the tolerance
    e1 = _big_formation(kind, law="eta1")
    other = run_batch([e1.controller], [e1.path], x0[None], kernel="lanes", **kw)
    assert _rel(other.J_integral, scalar.J_integral) > 1e4 * TOL
    assert _rel(other.peak_abs_u, scalar.peak_abs_u) > 1e4 * TOL


def test_vectorised_sincos_matches_libm():
    from unimarch.sim.kernels.trig import vsincos as _vsincos

    x = np.concatenate(
        [np.linspace(-50, 50, 100_001), [0.0, -0.0, np.pi / 4, 3 * np.pi / 4, 1e4 + 0.3], [2e5, -3e7, 1e12]]
    )  # the last three take the libm fallback
    c, s = np.empty_like(x), np.empty_like(x)
    _vsincos(x, c, s)
    assert np.max(np.abs(c - np.cos(x))) < 4e-16 * 8
    assert np.max(np.abs(s - np.sin(x))) < 4e-16 * 8


def test_a_diverging_run_raises_the_same_error_in_both_engines():
    # Unstable gains (s^2 - 40 s - 400 has a root at +48/s) blow up within a second; both engines stop at
    # the first step whose state leaves the reference's DIVERGENCE_BOUND. (A step beyond RK4's stability
    # bound for positive gains is refused before the run.)
    sc = _scenario(controller__allow_unstable=True, controller__k0=-400.0, controller__k1=-40.0)
    msgs = []
    for engine in ("numpy", "numba"):
        with pytest.raises(SimulationError, match="diverged at t = .* robot R") as info:
            with np.errstate(all="ignore"):
                simulate(sc.controller, sc.path, sc.initial_state, 5.0, method="rk4", dt=0.005, engine=engine)
        msgs.append(str(info.value))
    assert msgs[0] == msgs[1]


def test_engine_option_is_validated_and_auto_picks_numba():
    from unimarch.sim.simulate import resolve_engine

    assert resolve_engine("auto", "rk4") == "numba"
    assert resolve_engine("auto", "sampled") == "numba"
    assert resolve_engine("auto", "continuous") == "numba"  # scipy's solver, compiled right-hand side
    assert resolve_engine("numpy", "continuous") == "numpy"
    sc = _scenario()
    with pytest.raises(InputError, match="simulation.engine must be one of"):
        simulate(sc.controller, sc.path, sc.initial_state, 1.0, method="rk4", engine="fortran")
    with pytest.raises(Exception, match="simulation.engine must be one of"):
        _scenario(simulation__engine="fast")
    assert _scenario(simulation__engine="numpy").simulation.engine == "numpy"


# ---------------------------------------------------------------- continuous: compiled right-hand side
def _reference_rhs(controller, path, t, y, mode):
    """The numpy vector field of ``_simulate_continuous`` (the reference), written out again here."""
    from unimarch.model.unicycle import extended_rhs

    s = y.reshape(controller.n, 4)
    m, dm, ddm = path.evaluate(t)
    inputs, _ = controller.control(s, mode, m, dm, ddm)
    return extended_rhs(s, inputs).ravel()


_PATHS = {
    "parabola": {"kind": "parabola", "amplitude": 0.1, "period": 10.0},
    "circle": {"kind": "circle", "radius": 0.7, "period": 15.0, "center": [0.2, -0.1], "phase": 0.4, "clockwise": True},
    "line": {"kind": "line", "start": [0.1, 0.2], "velocity": [0.05, -0.02]},
}


@pytest.mark.parametrize("path_kind", list(_PATHS))
@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
@pytest.mark.parametrize("reading", [("atan", "derivative", "wrapped"), ("atan2", "printed", "raw")])
@pytest.mark.parametrize("tree", [False, True])
def test_compiled_continuous_rhs_is_the_numpy_vector_field(path_kind, law, reading, tree):
    from unimarch.model.paths import path_from_spec
    from unimarch.sim.batch import compiled_rhs

    theta_reading, eta4_reading, angle_error = reading
    sc = _tree_scenario(law) if tree else _scenario(controller__law=law)
    sc = sc.with_overrides(
        [
            ("controller.theta_reading", theta_reading),
            ("controller.eta4_reading", eta4_reading),
            ("controller.angle_error", angle_error),
        ]
    )
    path = path_from_spec(_PATHS[path_kind])
    rhs = compiled_rhs(sc.controller, path)
    rng = np.random.default_rng(7)
    n = sc.controller.n
    for _ in range(40):
        s = np.column_stack(
            [
                rng.uniform(-1, 1, n),
                rng.uniform(-1, 1, n),
                rng.choice([-1, 1], n) * rng.uniform(0.02, 0.5, n),
                rng.uniform(-8, 8, n),
            ]
        )
        mode = rng.integers(0, 2, n).astype(np.int8)
        t = float(rng.uniform(0, 30))
        ref = _reference_rhs(sc.controller, path, t, s.ravel(), mode)
        fast = rhs(t, s.ravel(), mode)
        assert np.all(np.abs(fast - ref) <= 1e-12 * np.maximum(1.0, np.abs(ref))), (fast, ref)


def test_compiled_rhs_covers_the_analytic_paths_only():
    from unimarch.model.paths import path_from_spec
    from unimarch.sim.batch import compiled_rhs

    sc = _scenario()
    assert compiled_rhs(sc.controller, path_from_spec({"kind": "lemniscate"})) is None
    with pytest.raises(InputError, match="'numba' with method 'continuous' needs a path of kind"):
        simulate(
            sc.controller,
            path_from_spec({"kind": "lemniscate"}),
            sc.initial_state,
            1.0,
            method="continuous",
            engine="numba",
        )


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_continuous_runs_agree_with_the_numpy_reference(law):
    """Same switches (robot, direction) at the same located times and the same J, to solver tolerance;
    the paper run switches 27 times, so the event location and _also_crossing are exercised."""
    from unimarch.sim.metrics import J_integral

    sc = _scenario(controller__law=law)
    ref, fast = (simulate(sc.controller, sc.path, sc.initial_state, 20.0, engine=e) for e in ("numpy", "numba"))
    assert len(ref.switches) >= 4
    assert [(e.robot, e.old, e.new) for e in ref.switches] == [(e.robot, e.old, e.new) for e in fast.switches]
    assert max(abs(a.t - b.t) for a, b in zip(ref.switches, fast.switches, strict=True)) <= 1e-8
    assert abs(J_integral(ref) - J_integral(fast)) <= 1e-8 * J_integral(ref)
    np.testing.assert_array_equal(ref.modes, fast.modes)
    assert np.max(np.abs(ref.states - fast.states)) <= 1e-7


# ------------------------------------------------------------------------------------------ formation graphs
def _ring_controller(law: str, w: float = 1.0):
    """Leader R4; R1..R3 each follow the leader and the next one round a directed cycle (weight w)."""
    from unimarch.model.controller import GroupController
    from unimarch.model.formation import Formation
    from unimarch.model.laws import Gains
    from unimarch.model.switching import Commutation

    ang = np.deg2rad([150.0, 210.0, 270.0])
    slots = np.vstack([np.c_[0.3 * np.cos(ang), 0.3 * np.sin(ang)], [0.0, 0.0]])
    edges = [(i, 3, 1.0, slots[i] - slots[3]) for i in range(3)]
    edges += [(i, (i + 1) % 3, w, slots[i] - slots[(i + 1) % 3]) for i in range(3)]
    return GroupController(
        law=law,
        formation=Formation(n=4, edges=edges),
        gains=Gains(k0=5.0, k1=5.0, c0=3.0, c1=5.0, q0=2.0),
        commutation=Commutation(delta=0.017),
    )


def _ring_start():
    """At rest near the slots (all start in eta4 and switch out), headings spread."""
    from unimarch.model.paths import Parabola

    m = Parabola(amplitude=0.1, period=10.0).evaluate(0.0)[0]
    z = (
        m
        + _ring_controller("eta1").formation.slots()
        + np.array([[0.05, -0.02], [-0.03, 0.04], [0.02, 0.03], [0.01, -0.01]])
    )
    return np.column_stack([z, [0.0, 0.02, 0.0, 0.0], [0.4, -0.3, 1.2, 0.0]])


@pytest.mark.parametrize("method", ["rk4", "sampled"])
@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_engines_agree_on_a_formation_graph(law, method):
    """graph-5 (two followers with two weighted neighbours each), from rest: a switching run."""
    sc = load_preset("graph-5").with_override("controller.law", law)
    ref, fast = _both(sc, method, 1.0, **METHOD_KW[method])
    # on the compiled engine (no fallback note; other notes, e.g. rk4's chattering advice, may come)
    assert len(ref.switches) >= 3 and not any("numpy reference" in note for note in fast.notes), fast.notes
    _assert_same(ref, fast)
    m_ref, m_fast = compute_metrics(ref, sc.robot), compute_metrics(fast, sc.robot)
    assert m_fast["J_integral"] == pytest.approx(m_ref["J_integral"], rel=1e-10)
    np.testing.assert_allclose(m_fast["peak_abs_w"], m_ref["peak_abs_w"], rtol=1e-8)
    np.testing.assert_allclose(m_fast["time_in_eta4"], m_ref["time_in_eta4"], atol=1e-9)
    np.testing.assert_allclose(fast.samples.total_error, ref.samples.total_error, rtol=0, atol=TOL)


@pytest.mark.parametrize("method", ["rk4", "sampled"])
@pytest.mark.parametrize("law", ["eta1", "eta3"])
def test_engines_agree_on_a_graph_with_a_directed_cycle(law, method):
    """eta1 and eta3 read no neighbour acceleration, so a directed cycle needs no joint solve."""
    from unimarch.model.paths import Parabola

    c, p = _ring_controller(law), Parabola(amplitude=0.1, period=10.0)
    ref, fast = (
        simulate(c, p, _ring_start(), 1.0, method=method, engine=e, **METHOD_KW[method]) for e in ("numpy", "numba")
    )
    assert len(ref.switches) >= 3
    _assert_same(ref, fast)


def test_a_batch_of_graphs_with_different_weights_matches_each_reference_run():
    """Sweeps batch runs of one structure; a graph's weights and offsets may differ from run to run."""
    from unimarch.model.paths import Parabola
    from unimarch.sim.batch import run_batch

    p = Parabola(amplitude=0.1, period=10.0)
    cs = [_ring_controller("eta1", 1.0), _ring_controller("eta3", 2.5)]
    x0 = _ring_start()
    b = run_batch(cs, [p, p], np.stack([x0, x0]), method="rk4", t_final=1.0, dt=0.005, output_dt=0.01)
    for r, c in enumerate(cs):
        m = compute_metrics(simulate(c, p, x0, 1.0, method="rk4", engine="numpy", dt=0.005, output_dt=0.01))
        assert b.J_integral[r] == pytest.approx(m["J_integral"], rel=1e-10)
        assert b.final_error[r] == pytest.approx(m["final_formation_error"], rel=1e-8, abs=1e-12)
        np.testing.assert_allclose(b.peak_abs_w[r], m["peak_abs_w"], rtol=1e-8)
        assert list(b.switch_counts[r]) == m["mode_switches"]
    with pytest.raises(InputError, match="kernel = 'simd' runs tree formations"):
        run_batch(cs, [p, p], np.stack([x0, x0]), method="rk4", t_final=1.0, kernel="simd")


def test_a_diverging_graph_run_raises_the_same_error_in_both_engines():
    sc = load_preset("graph-5").with_overrides(
        [("controller.allow_unstable", True), ("controller.k0", -400.0), ("controller.k1", -40.0)]
    )
    errors = []
    for engine in ("numpy", "numba"):
        with pytest.raises(SimulationError, match="diverged at t = .* robot R") as info:
            with np.errstate(all="ignore"):
                simulate(sc.controller, sc.path, sc.initial_state, 5.0, method="rk4", engine=engine, dt=0.005)
        errors.append(str(info.value))
    assert errors[0] == errors[1]
