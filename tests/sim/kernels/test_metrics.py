"""The compiled engine's metrics against the numpy reference's, with output_dt much larger than the step.

The reference (sim/rk4.py, sim/sampled.py) computes J, the largest error, the settling time, the peaks and
the proximity from its MetricSamples: every RK4 step, 10 points per control period. The kernels accumulate
the same figures at the same points while they run, whatever output_dt; so with output_dt = 20 dt both
must agree with the reference, and changing output_dt alone must not change a bit of the kernels'
metrics. Scenarios are drawn from a seeded generator: paths of four kinds, chains and branching trees,
every law, starts at rest (in eta4) and moving, a robot geometry with a body radius that makes robots
touch.

Tolerances: the kernels compute the reference's floating-point operations to rounding (states <= 1e-9,
tests/sim/test_batch.py); a sum in another order (J, the time in contact) agrees to 1e-10 relative; inputs
divide by xi near the commutation threshold, so peaks of w and of the wheel speeds get 1e-7 relative.
Times picked by a comparison (settling, closest approach, first contact) must be the same points.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("numba")

from unimarch.config.presets import load_preset  # noqa: E402
from unimarch.config.scenario import Scenario  # noqa: E402
from unimarch.errors import InputError  # noqa: E402
from unimarch.sim.batch import run_batch  # noqa: E402
from unimarch.sim.metrics import compute_metrics  # noqa: E402
from unimarch.sim.simulate import simulate  # noqa: E402

DT = 0.005
PERIOD = 0.02
PATHS = [
    {"kind": "parabola", "amplitude": 0.1, "period": 10.0},
    {"kind": "circle", "radius": 0.7, "period": 15.0, "center": [0.2, -0.1], "phase": 0.4, "clockwise": True},
    {"kind": "line", "start": [0.1, 0.2], "velocity": [0.05, -0.02]},
    {"kind": "lemniscate", "amplitude": 0.5, "period": 20.0, "center": [0.0, 0.0]},
]
ROBOT = {"wheel_radius": 0.025, "axle_length": 0.07, "radius": 0.0375}


def _random_scenario(seed: int) -> Scenario:
    """A seeded scenario: path kind, chain or branching tree of 2-5 robots, law, rest or moving start.

    Robots start near their desired places with a spread of about the body size, so some runs touch."""
    rng = np.random.default_rng(seed)
    data = load_preset("paper-4.1").to_dict()
    data["controller"]["law"] = ["eta1", "eta2", "eta3"][seed % 3]
    data["path"] = PATHS[seed % 4]
    data["robot"] = dict(ROBOT)
    n = int(rng.integers(2, 6))
    order = rng.permutation(n)  # order[0] leads; every robot follows one placed before it
    parents = np.full(n, -1)
    offsets = np.zeros((n, 2))
    chain = seed % 2 == 0
    for a in range(1, n):
        parents[order[a]] = order[a - 1] if chain else order[int(rng.integers(0, a))]
        offsets[order[a]] = [-0.15 - 0.1 * rng.random(), rng.uniform(-0.15, 0.15)]
    data["formation"] = {"kind": "tree", "parents": [int(p) + 1 for p in parents], "offsets": offsets.tolist()}
    z = np.zeros((n, 2))
    for a in order:
        z[a] = (z[parents[a]] if parents[a] >= 0 else 0.0) + offsets[a] + rng.normal(0, 0.04, 2)
    moving = seed % 3 != 1
    data["robots"] = [
        {
            "x": float(z[k, 0]),
            "y": float(z[k, 1]),
            "xi": float(rng.choice([-1, 1]) * rng.uniform(0.03, 0.1)) if moving and k % 2 else 0.0,
            "theta": float(rng.uniform(-2, 2)),
        }
        for k in range(n)
    ]
    return Scenario.from_dict(data)


SEEDS = list(range(12))


def _reference(sc, method, t_final, output_dt):
    kw = {"dt": DT} if method == "rk4" else {"control_period": PERIOD}
    res = simulate(
        sc.controller, sc.path, sc.initial_state, t_final, method=method, engine="numpy", output_dt=output_dt, **kw
    )
    return compute_metrics(res, sc.robot)


def _batch(sc, method, t_final, output_dt, kernel="auto", copies=1, record=False):
    kw = {"dt": DT} if method == "rk4" else {"control_period": PERIOD}
    return run_batch(
        [sc.controller] * copies,
        [sc.path] * copies,
        np.repeat(sc.initial_state[None], copies, 0),
        method=method,
        t_final=t_final,
        output_dt=output_dt,
        kernel=kernel,
        robots=sc.robot,
        record=record,
        **kw,
    )


def _assert_metrics(b, r, m):
    """Run ``r`` of batch ``b`` against the reference's compute_metrics ``m``."""
    assert b.status[r] == 0
    assert b.J_integral[r] == pytest.approx(m["J_integral"], rel=1e-10)
    assert b.final_error[r] == pytest.approx(m["final_formation_error"], rel=1e-8, abs=1e-12)
    assert b.max_error[r] == pytest.approx(m["max_formation_error"], rel=1e-10)
    settle = b.settling_time[r]
    assert (None if math.isnan(settle) else float(settle)) == m["settling_time_2pct"]
    np.testing.assert_allclose(b.time_in_eta4[r], m["time_in_eta4"], atol=1e-9)
    np.testing.assert_array_equal(b.switch_counts[r], m["mode_switches"])
    np.testing.assert_allclose(b.peak_abs_u[r], m["peak_abs_u"], rtol=1e-7)
    np.testing.assert_allclose(b.peak_abs_w[r], m["peak_abs_w"], rtol=1e-7)
    np.testing.assert_allclose(b.peak_abs_xi[r], m["peak_abs_xi"], rtol=1e-10)
    np.testing.assert_allclose(b.peak_wheel_right[r], m["peak_wheel_speed_right"], rtol=1e-7)
    np.testing.assert_allclose(b.peak_wheel_left[r], m["peak_wheel_speed_left"], rtol=1e-7)
    _assert_proximity(b.proximity(r), m["proximity"])
    _assert_same_vocabulary(b.metrics(r), m)


def _assert_same_vocabulary(fast: dict, ref: dict):
    """BatchResult.metrics gives compute_metrics' keys, shapes and values (to the engines' agreement)."""
    assert set(fast) <= set(ref)
    assert set(ref) - set(fast) <= {"law", "robots", "leader", "final_errors", "final_orientation_spread"}
    for key, value in fast.items():
        if key == "proximity":
            _assert_proximity(value, ref[key])
        elif isinstance(value, (str, type(None))) or key in ("mode_switches", "starts_in_eta4"):
            assert value == ref[key], key
        else:
            np.testing.assert_allclose(value, ref[key], rtol=1e-7, atol=1e-9, err_msg=key)


def _assert_proximity(fast: dict, ref: dict):
    assert fast.keys() == ref.keys()
    for key, value in ref.items():
        if isinstance(value, float) and key != "min_distance_t" and key != "first_contact_t":
            assert fast[key] == pytest.approx(value, rel=1e-10, abs=1e-13), key
        else:
            assert fast[key] == value, key


@pytest.mark.parametrize("seed", SEEDS)
def test_rk4_batch_metrics_match_the_reference_with_output_every_20_steps(seed):
    sc = _random_scenario(seed)
    m = _reference(sc, "rk4", 2.5, 20 * DT)
    for kernel, copies in (("scalar", 1), ("simd", 3)):
        b = _batch(sc, "rk4", 2.5, 20 * DT, kernel=kernel, copies=copies)
        for r in range(copies):
            _assert_metrics(b, r, m)
    lanes = _batch(sc, "rk4", 2.5, 20 * DT, kernel="lanes")
    _assert_metrics(lanes, 0, m)


@pytest.mark.parametrize("seed", SEEDS)
def test_sampled_batch_metrics_match_the_reference_with_one_output_per_period(seed):
    sc = _random_scenario(seed)
    m = _reference(sc, "sampled", 2.5, PERIOD)
    _assert_metrics(_batch(sc, "sampled", 2.5, PERIOD, copies=2), 1, m)


def test_the_random_scenarios_cover_what_they_claim():
    """Trees and chains, every law and path kind, rest and moving starts, contacts and none, runs that
    switch (a run that settles within its horizon is the paper-4.3 case below)."""
    scs = [_random_scenario(s) for s in SEEDS]
    assert any(not s.controller.formation.is_chain for s in scs) and any(s.controller.formation.is_chain for s in scs)
    assert {str(s.controller.law) for s in scs} == {"eta1", "eta2", "eta3"}
    assert {s.path.kind for s in scs} == {p["kind"] for p in PATHS}
    assert any(np.all(s.initial_state[:, 2] == 0) for s in scs) and any(np.any(s.initial_state[:, 2]) for s in scs)
    batches = [_batch(s, "rk4", 2.5, 20 * DT) for s in scs]
    assert any(b.first_contact_t[0] >= 0 for b in batches)
    assert any(np.isnan(b.first_contact_t[0]) for b in batches)
    assert any(np.isnan(b.settling_time[0]) for b in batches)
    assert any(b.switch_counts[0].sum() > 0 for b in batches)


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_batch_metrics_do_not_change_when_only_output_dt_changes(method):
    """Bit for bit within each kernel family (across families the sums differ in the last bit)."""
    sc = _random_scenario(3)
    step = DT if method == "rk4" else PERIOD / 10
    families = {"scalar": [_batch(sc, method, 2.0, f * step, kernel="scalar") for f in (1, 3, 20, 80)]}
    if method == "rk4":
        families["simd"] = [_batch(sc, method, 2.0, f * step, kernel="simd", copies=2) for f in (1, 20)]
        families["lanes"] = [_batch(sc, method, 2.0, f * step, kernel="lanes") for f in (1, 20)]
    fields = (
        "J_integral",
        "final_error",
        "max_error",
        "settling_time",
        "peak_abs_u",
        "peak_abs_w",
        "peak_abs_xi",
        "peak_wheel_right",
        "peak_wheel_left",
        "min_distance",
        "min_distance_t",
        "min_distance_pair",
        "time_in_contact",
        "first_contact_t",
        "first_contact_pair",
        "time_in_eta4",
        "switch_counts",
    )
    for family, runs in families.items():
        assert runs[0].grid.output_t.size > runs[-1].grid.output_t.size  # the output grids do differ
        for b in runs[1:]:
            for f in fields:
                np.testing.assert_array_equal(getattr(b, f)[0], getattr(runs[0], f)[0], err_msg=f"{family} {f}")


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_simulate_with_numba_reports_the_reference_metrics_whatever_output_dt(method):
    """engine = "numba" returns a SimulationResult with the metric samples of the method's points, so
    compute_metrics (settling time, peaks, proximity for any radius) is the reference's."""
    sc = _random_scenario(5)
    kw = {"dt": DT} if method == "rk4" else {"control_period": PERIOD}
    ref = simulate(sc.controller, sc.path, sc.initial_state, 2.0, method=method, engine="numpy", output_dt=0.1, **kw)
    fast = simulate(sc.controller, sc.path, sc.initial_state, 2.0, method=method, engine="numba", output_dt=0.1, **kw)
    assert fast.samples is not None
    np.testing.assert_array_equal(fast.samples.t, ref.samples.t)
    np.testing.assert_array_equal(fast.samples.weight, ref.samples.weight)
    assert np.max(np.abs(fast.samples.total_error - ref.samples.total_error)) <= 1e-9
    mr, mf = compute_metrics(ref, sc.robot), compute_metrics(fast, sc.robot)
    for key in ("J_integral", "max_formation_error", "final_formation_error"):
        assert mf[key] == pytest.approx(mr[key], rel=1e-9), key
    assert mf["settling_time_2pct"] == mr["settling_time_2pct"]
    for key in ("peak_abs_u", "peak_abs_w", "peak_abs_xi", "peak_wheel_speed_right", "peak_wheel_speed_left"):
        np.testing.assert_allclose(mf[key], mr[key], rtol=1e-7, err_msg=key)
    _assert_proximity(mf["proximity"], mr["proximity"])
    # and the batch's own accumulation says the same as compute_metrics on the recorded samples
    b = _batch(sc, method, 2.0, 0.1, kernel="scalar")
    _assert_metrics(b, 0, mf)


@pytest.mark.parametrize("method", ["rk4", "sampled"])
def test_the_paper_experiment_touches_in_both_engines(method):
    """paper-4.3 drives R1 and R2 into each other (README): the same closest approach, time in contact and
    first contact from the batch kernels as from the reference; a settled run's settling time too."""
    sc = load_preset("paper-4.3")
    assert sc.robot is not None and sc.robot.radius is not None
    m = _reference(sc, method, 6.0, 0.2)
    b = _batch(sc, method, 6.0, 0.2, copies=2)
    assert m["proximity"]["contact"] and m["proximity"]["first_contact_pair"] == ["R1", "R2"]
    assert m["settling_time_2pct"] is not None
    _assert_metrics(b, 0, m)
    _assert_metrics(b, 1, m)


def test_without_a_radius_there_are_no_contact_fields_and_without_wheels_no_wheel_speeds():
    sc = _random_scenario(0)
    res = simulate(sc.controller, sc.path, sc.initial_state, 1.0, method="rk4", engine="numpy", dt=DT, output_dt=0.1)
    m = compute_metrics(res)
    from unimarch.model.unicycle import DifferentialDrive

    b = run_batch(
        [sc.controller],
        [sc.path],
        sc.initial_state[None],
        method="rk4",
        t_final=1.0,
        dt=DT,
        output_dt=0.1,
        robots=[None],
    )
    assert np.all(np.isnan(b.peak_wheel_right)) and np.isnan(b.time_in_contact[0]) and np.isnan(b.radius[0])
    _assert_proximity(b.proximity(0), m["proximity"])
    wheels = DifferentialDrive(wheel_radius=0.03, axle_length=0.1)
    b = run_batch(
        [sc.controller],
        [sc.path],
        sc.initial_state[None],
        method="rk4",
        t_final=1.0,
        dt=DT,
        output_dt=0.1,
        robots=wheels,
    )
    mw = compute_metrics(res, wheels)
    np.testing.assert_allclose(b.peak_wheel_left[0], mw["peak_wheel_speed_left"], rtol=1e-7)
    assert "contact" not in b.proximity(0)
    with pytest.raises(InputError, match="one robot geometry per run"):
        run_batch(
            [sc.controller],
            [sc.path],
            sc.initial_state[None],
            method="rk4",
            t_final=1.0,
            dt=DT,
            robots=[wheels, wheels],
        )


def test_a_single_robot_has_no_closest_pair():
    data = load_preset("paper-4.1").to_dict()
    data["formation"] = {"kind": "tree", "parents": [0], "offsets": [[0.0, 0.0]]}
    data["robots"] = [{"x": 0.05, "y": 0.0, "xi": 0.0, "theta": 0.0}]
    data["robot"] = dict(ROBOT)
    sc = Scenario.from_dict(data)
    m = _reference(sc, "rk4", 1.0, 0.1)
    for kernel in ("scalar", "lanes"):
        b = _batch(sc, "rk4", 1.0, 0.1, kernel=kernel)
        _assert_metrics(b, 0, m)
        assert b.min_distance[0] == np.inf and list(b.min_distance_pair[0]) == [-1, -1]


def test_continuous_is_refused_by_the_batch_engine_with_the_fix():
    sc = _random_scenario(1)
    with pytest.raises(InputError, match="engine = 'numpy' for the continuous solver"):
        run_batch([sc.controller], [sc.path], sc.initial_state[None], method="continuous", t_final=1.0)


def test_the_settling_band_is_the_references():
    import inspect

    from unimarch.sim.kernels.layout import SETTLING_FRACTION
    from unimarch.sim.metrics import settling_time

    assert inspect.signature(settling_time).parameters["fraction"].default == SETTLING_FRACTION


# ------------------------------------------------------------------- the robot lanes' sorted sweep
def _brute_closest(z):
    """The reference's pair and squared distance (first minimum in numpy.triu_indices order)."""
    i, j = np.triu_indices(z.shape[0], 1)
    d = z[i] - z[j]
    d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    best = int(np.argmin(d2))
    return d2[best], int(i[best]), int(j[best])


def _sweep():
    from unimarch.sim.kernels.metrics import closest_pair_sorted

    return closest_pair_sorted


@pytest.mark.parametrize("layout", ["scattered", "row", "column", "lattice"])
def test_the_sorted_sweep_finds_the_references_closest_pair(layout):
    """Random sets, formations along x or along y (the sweep takes the wider axis) and lattices, whose
    many equal distances test the tie rule; the order arrays are kept from call to call, as in a run."""
    sweep = _sweep()
    rng = np.random.default_rng(4)
    n = 60
    order = np.array([np.arange(n), np.arange(n)])
    for trial in range(40):
        if layout == "scattered":
            z = rng.uniform(-1, 1, (n, 2))
        elif layout == "row":
            z = np.column_stack([np.linspace(0, 10, n) + rng.normal(0, 0.05, n), rng.normal(0, 0.05, n)])
        elif layout == "column":
            z = np.column_stack([rng.normal(0, 0.05, n), np.linspace(0, 10, n) + rng.normal(0, 0.05, n)])
        else:  # equal distances everywhere; shuffled so the index order differs from the spatial one
            g = np.array([(a, b) for a in range(6) for b in range(10)], dtype=float) * 0.25
            z = g[rng.permutation(n)] + (trial % 3) * 0.5
        S = np.ascontiguousarray(np.column_stack([z, np.zeros((n, 2))]).T)
        d2, i, j = sweep(S, order)
        want = _brute_closest(z)
        assert (i, j) == want[1:]
        assert d2 == pytest.approx(want[0], rel=4e-16)  # the kernels may fuse dx*dx + dy*dy (one rounding)
        wide = int(np.ptp(z[:, 1]) > np.ptp(z[:, 0]))  # the swept axis' order is sorted, the other kept
        assert np.all(np.diff(S[wide, order[wide]]) >= 0)
        assert all(sorted(row) == list(range(n)) for row in order)


@pytest.mark.parametrize("spread", [0.02, 0.3])
def test_the_movement_bound_stands_in_only_where_the_pair_cannot_count(spread):
    """nearest_pair against all pairs on a random walk (robots bunched or spread out, steps of 1 mm to
    1 cm): where it returns the bound instead of a pair, the true closest distance is at least the
    floor (the closest so far, or the contact distance) and at least the bound; elsewhere it is the
    reference's pair and distance."""
    from unimarch.sim.kernels.metrics import nearest_pair

    rng = np.random.default_rng(5)
    n = 50
    z = np.column_stack([np.arange(n) * spread, rng.normal(0, spread, n)])
    S = np.ascontiguousarray(np.column_stack([z, np.zeros((n, 2))]).T)
    pos0, order, near = np.zeros((2, n)), np.array([np.arange(n), np.arange(n)]), np.full(1, np.nan)
    closest, contact, bounded = np.inf, 0.5 * spread, 0
    for step in range(400):
        S[:2] += rng.normal(0, [0.001, 0.01][step % 2], (2, n))
        floor = np.inf if step == 0 else max(closest, contact)
        d2, i, j = nearest_pair(S, pos0, order, near, floor)
        want = _brute_closest(S[:2].T)
        if i == -1:
            bounded += 1
            assert np.sqrt(want[0]) >= floor and d2 <= want[0]
        else:
            assert (i, j) == want[1:] and d2 == pytest.approx(want[0], rel=4e-16)
        closest = min(closest, np.sqrt(d2))
    assert bounded < 400 and (bounded > 0 or spread < 0.1)  # spread out: the bound is taken too


def test_large_formations_report_the_references_proximity_with_the_sorted_sweep():
    """n = 40 on the robot lanes and on the scalar kernel (both the sorted sweep, from metrics.SWEEP_FROM
    robots) against the numpy reference and against each other, point for point."""
    data = load_preset("paper-4.1").to_dict()
    n = 40
    rng = np.random.default_rng(2)
    parents = [int(rng.integers(k + 1, min(k + 4, n))) for k in range(n - 1)] + [-1]
    offsets = np.column_stack([np.full(n, -0.12), rng.uniform(-0.1, 0.1, n)])
    offsets[-1] = 0.0
    data["formation"] = {"kind": "tree", "parents": [q + 1 for q in parents], "offsets": offsets.tolist()}
    z = np.zeros((n, 2))
    for k in range(n - 2, -1, -1):
        z[k] = z[parents[k]] + offsets[k] + rng.normal(0, 0.03, 2)
    data["robots"] = [
        {"x": float(z[k, 0]), "y": float(z[k, 1]), "xi": 0.0, "theta": float(rng.uniform(-1, 1))} for k in range(n)
    ]
    data["robot"] = dict(ROBOT)
    sc = Scenario.from_dict(data)
    m = _reference(sc, "rk4", 1.5, 0.1)
    lanes = _batch(sc, "rk4", 1.5, 0.1, kernel="lanes")
    scalar = _batch(sc, "rk4", 1.5, 0.1, kernel="scalar")
    recorded = _batch(sc, "rk4", 1.5, 0.1, kernel="scalar", record=True)  # a recording kernel: the same
    assert m["proximity"]["contact"]  # robots touch: the contact fields are exercised
    _assert_metrics(lanes, 0, m)
    _assert_metrics(scalar, 0, m)
    _assert_metrics(recorded, 0, m)
    for f in ("min_distance", "min_distance_t", "min_distance_pair", "first_contact_t", "first_contact_pair"):
        np.testing.assert_array_equal(getattr(lanes, f), getattr(scalar, f), err_msg=f)
        np.testing.assert_allclose(getattr(recorded, f), getattr(scalar, f), rtol=1e-12, err_msg=f)
    assert recorded.time_in_contact[0] == pytest.approx(scalar.time_in_contact[0], rel=1e-12)
