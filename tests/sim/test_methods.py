"""How to simulate is one value: ``SimulationSettings`` passed whole to ``simulate``, ``check_run`` and the batch
engine, keywords replacing fields; each method one entry of ``unimarch.sim.methods.METHODS``."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from unimarch.config.presets import load_preset
from unimarch.config.scenario import Scenario
from unimarch.errors import InputError
from unimarch.sim.budget import check_run
from unimarch.sim.methods import METHODS, Method, register_method
from unimarch.sim.settings import DEFAULTS, SimulationSettings
from unimarch.sim.simulate import simulate


def _scenario(method="rk4", t_final=0.5):
    return load_preset("paper-4.1").with_overrides(
        [("simulation.method", method), ("simulation.t_final", t_final), ("simulation.engine", "numpy")]
    )


@pytest.mark.parametrize("method", ["continuous", "rk4", "sampled"])
def test_settings_value_and_the_old_keywords_give_the_same_run(method):
    sc = _scenario(method)
    s = sc.simulation
    whole = simulate(sc.controller, sc.path, sc.initial_state, settings=s)
    spelled = simulate(
        sc.controller,
        sc.path,
        sc.initial_state,
        s.t_final,
        method=s.method,
        output_dt=s.output_dt,
        dt=s.dt,
        control_period=s.control_period,
        rtol=s.rtol,
        atol=s.atol,
        engine=s.engine,
    )
    assert np.array_equal(whole.t, spelled.t) and np.array_equal(whole.states, spelled.states)
    assert whole.method == method
    assert np.array_equal(sc.run().states, whole.states)


def test_keywords_replace_fields_of_the_settings_and_unknown_ones_are_refused():
    sc = _scenario("rk4", 1.0)
    short = simulate(sc.controller, sc.path, sc.initial_state, 0.5, settings=sc.simulation)
    assert short.t[-1] == pytest.approx(0.5)
    coarse = simulate(sc.controller, sc.path, sc.initial_state, settings=sc.simulation, output_dt=0.1)
    assert np.allclose(np.diff(coarse.t), 0.1)
    with pytest.raises(TypeError, match="did you mean 'method'"):
        simulate(sc.controller, sc.path, sc.initial_state, settings=sc.simulation, metod="rk4")
    with pytest.raises(InputError, match="simulation.method must be one of"):
        simulate(sc.controller, sc.path, sc.initial_state, settings=sc.simulation, method="euler")


def test_check_run_takes_the_same_value():
    sc = _scenario("rk4", 1.0)
    s = dataclasses.replace(sc.simulation, dt=0.003)
    assert check_run(sc.controller, s) == check_run(sc.controller, sc.simulation, dt=0.003)
    assert any("does not divide" in note for note in check_run(sc.controller, s))
    with pytest.raises(InputError, match="memory_limit"):
        check_run(sc.controller, s, memory_limit=1e-9)


def test_the_batch_engine_takes_the_same_value():
    pytest.importorskip("numba")
    from unimarch.sim.batch import run_batch

    sc = _scenario("rk4", 0.5)
    s = dataclasses.replace(sc.simulation, dt=0.01)
    x0 = sc.initial_state[None]
    a = run_batch([sc.controller], [sc.path], x0, settings=s)
    b = run_batch([sc.controller], [sc.path], x0, method="rk4", t_final=0.5, dt=0.01)
    assert a.grid.h == pytest.approx(0.01) and np.array_equal(a.J_integral, b.J_integral)


def test_a_new_method_is_one_registration():
    # a method that runs rk4 at half the step: the scenario schema, simulate and check_run all see it
    def half_step(controller, path, x0, settings, *, engine, testbed=None):
        return METHODS["rk4"].run(
            controller, path, x0, dataclasses.replace(settings, dt=settings.dt / 2), engine=engine, testbed=testbed
        )

    register_method(Method("half-step-rk4", half_step))
    try:
        data = _scenario("rk4").to_dict()
        data["simulation"]["method"] = "half-step-rk4"
        sc = Scenario.from_dict(data)
        res = sc.run()
        ref = simulate(
            sc.controller, sc.path, sc.initial_state, settings=sc.simulation, method="rk4", dt=sc.simulation.dt / 2
        )
        assert np.array_equal(res.states, ref.states)
        with pytest.raises(InputError, match="does not run method 'half-step-rk4'"):
            simulate(sc.controller, sc.path, sc.initial_state, settings=sc.simulation, engine="numba")
        with pytest.raises(ValueError, match="already registered"):
            register_method(Method("half-step-rk4", half_step))
    finally:
        del METHODS["half-step-rk4"]


def test_defaults_are_the_settings_defaults():
    assert isinstance(DEFAULTS, SimulationSettings) and DEFAULTS.max_switches == 100_000
    assert tuple(METHODS)[:3] == ("continuous", "rk4", "sampled")
