"""The sampled-data loops' compiled group law (``sim/compiled_law.py``) against ``GroupController.control``.

Oracle: the numpy reference law (a second implementation: eqs. 7-9 and 15 in numpy, level by level for eta2).
Tolerance ``TOL * max(1, |reference|)`` as in ``test_live_compiled.py`` (the kernels' own sin/cos, fused
multiply-adds). A physics run through either law gives the same trajectory to rounding where nothing
discontinuous happens (paper-4.1: no contact).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

pytest.importorskip("numba")

from unimarch.errors import InputError  # noqa: E402
from unimarch.model.avoidance import Avoidance  # noqa: E402
from unimarch.model.controller import GroupController  # noqa: E402
from unimarch.model.formation import Formation  # noqa: E402
from unimarch.model.laws import Gains, Law  # noqa: E402
from unimarch.model.paths import Parabola  # noqa: E402
from unimarch.model.switching import Commutation, Mode  # noqa: E402
from unimarch.sim.compiled_law import compiled_law  # noqa: E402

TOL = 1e-12
FORMATIONS = {
    "chain3": Formation.chain([[-0.2, 0.2], [0.2, 0.2]]),
    "tree6": Formation(parents=(-1, 0, 0, 1, 1, 2), offsets=np.random.default_rng(3).normal(size=(6, 2))),
}
READINGS = [
    dict(theta_reading=a, eta4_reading=b, angle_error=c)
    for a, b, c in itertools.product(("atan", "atan2"), ("derivative", "printed"), ("wrapped", "raw"))
]


def controller(law, formation, **kw):
    return GroupController(
        law=law,
        formation=formation,
        gains=Gains(k0=16.0, k1=8.0, c0=16.0, c1=8.0, q0=2.0),
        commutation=Commutation(delta=0.03, **kw.pop("comm", {})),
        **kw,
    )


@pytest.mark.parametrize("law", [Law.ETA1, Law.ETA2, Law.ETA3])
@pytest.mark.parametrize("shape", sorted(FORMATIONS))
@pytest.mark.parametrize("reading", range(len(READINGS)))
def test_the_compiled_law_equals_the_numpy_law(law, shape, reading):
    ctrl = controller(law, FORMATIONS[shape], comm=READINGS[reading])
    path = Parabola(amplitude=0.1, period=10.0)
    rng = np.random.default_rng(reading)
    times = np.sort(rng.uniform(0, 20, size=12))
    compiled, why = compiled_law(ctrl, path, times)
    assert compiled is not None, why
    n = ctrl.n
    for row, t in enumerate(times):
        state = np.column_stack(
            [rng.normal(size=(n, 2)), rng.uniform(0.05, 1.0, n) * rng.choice([-1, 1], n), rng.uniform(-4, 4, n)]
        )
        mode = rng.choice([Mode.MARCHING, Mode.ETA4], size=n).astype(np.int8)
        want, _ = ctrl.control(state, mode, *path.evaluate(t))
        got = compiled.control(state, mode, row)
        np.testing.assert_allclose(got, want, rtol=0, atol=TOL * max(1.0, float(np.max(np.abs(want)))))


def test_what_the_compiled_law_does_not_cover_keeps_the_numpy_law():
    path = Parabola(amplitude=0.1, period=10.0)
    ring = Formation(
        n=3,
        edges=[(0, 2, 1.0, (0.2, 0.0)), (1, 2, 1.0, (0.0, 0.2)), (0, 1, 0.5, (0.2, -0.2)), (1, 0, 0.5, (-0.2, 0.2))],
    )
    cases = {
        "avoidance": controller(
            Law.ETA1,
            FORMATIONS["chain3"],
            avoidance=Avoidance(detection_radius=0.1, safety_distance=0.05, radial_gain=0.5, tangential_gain=0.5),
        ),
        "tree formations": controller(Law.ETA1, ring),
    }
    for words, ctrl in cases.items():
        law, why = compiled_law(ctrl, path, np.zeros(1))
        assert law is None and words in why


def test_a_non_finite_input_raises_the_reference_error():
    ctrl = controller(Law.ETA1, FORMATIONS["chain3"])
    path = Parabola(amplitude=0.1, period=10.0)
    compiled, _ = compiled_law(ctrl, path, np.zeros(1))
    state = np.array([[0.0, 0.0, 0.0, 0.0], [0.1, 0.0, 0.5, 0.0], [0.2, 0.0, 0.5, 0.0]])  # R1 marching at xi 0
    mode = np.zeros(3, dtype=np.int8)
    with pytest.raises(Exception) as want:
        ctrl.control(state, mode, *path.evaluate(0.0))
    with pytest.raises(type(want.value), match=str(want.value)[:30]):
        compiled.control(state, mode, 0)


def test_physics_runs_the_same_trajectory_through_either_law():
    pytest.importorskip("mujoco")
    from unimarch.config.presets import load_preset

    sc = load_preset("paper-4.1").with_overrides(
        [("simulation.method", "physics"), ("robot.preset", "ysr-a-assumed"), ("simulation.t_final", 3.0)]
    )
    a, b = (sc.with_override("simulation.engine", e).run() for e in ("numpy", "numba"))
    assert np.max(np.abs(a.states - b.states)) < 1e-10
    assert [s.t for s in a.switches] == [s.t for s in b.switches]
    with pytest.raises(InputError, match="simulation.engine = 'numba'.*eta1-eta3"):
        sc.with_overrides([("simulation.engine", "numba"), ("controller.law", "tracking")]).run()
