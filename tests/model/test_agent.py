"""Each robot's law run alone, with only the signals it is allowed, equals the group controller."""

import numpy as np
import pytest

from tests.conftest import make_controller
from unimarch.errors import InputError
from unimarch.model.agent import agents_for
from unimarch.model.unicycle import output_velocity


@pytest.mark.parametrize("law", ["eta1", "eta2", "eta3"])
def test_agents_with_required_signals_only_equal_group(law, rng):
    ctrl = make_controller(law, offsets=((-0.3, 0.1), (0.2, -0.2), (-0.1, 0.3)))
    agents = agents_for(ctrl)
    parent = ctrl.formation.parent_index()
    for _ in range(10):
        state = rng.normal(size=(4, 4))
        mode = rng.integers(0, 2, size=4).astype(np.int8)
        state[mode == 0, 2] = rng.uniform(0.1, 1.0, size=int(np.sum(mode == 0)))
        path = {
            "path_position": rng.normal(size=2),
            "path_velocity": rng.normal(size=2),
            "path_acceleration": rng.normal(size=2),
        }
        group_inputs, _ = ctrl.control(state, mode, *path.values())
        zd = output_velocity(state)
        accel = {}
        for k in ctrl.formation.order:  # leader first, as messages would flow down the chain
            agent = agents[k]
            available = {
                "pred_position": state[parent[k], :2],
                "pred_velocity": zd[parent[k]],
                "pred_acceleration": accel.get(parent[k]),
                **path,
            }
            given = {name: available[name] for name in agent.required}
            inputs, accel[k] = agent.command(state[k], int(mode[k]), **given)
            np.testing.assert_allclose(inputs, group_inputs[k], rtol=1e-12, atol=1e-12)


def test_agent_refuses_missing_signal():
    agent = agents_for(make_controller("eta2"))[0]
    with pytest.raises(InputError, match="needs pred_acceleration"):
        agent.command(
            [0, 0, 0.5, 0],
            0,
            pred_position=[0.3, 0],
            pred_velocity=[0.5, 0],
            path_velocity=[0.1, 0],
            path_acceleration=[0, 0],
        )
    # In eta4 the marching law's signals are not needed
    inputs, _ = agent.command([0, 0, 0.0, 0], 1, path_velocity=[0.1, 0], path_acceleration=[0, 0])
    assert np.all(np.isfinite(inputs))


def test_agent_mode_rule():
    agent = agents_for(make_controller("eta1", delta=0.1, delta_exit=0.2))[2]
    assert agent.initial_mode(0.0) == 1 and agent.next_mode(1, 0.15) == 1 and agent.next_mode(1, 0.25) == 0
