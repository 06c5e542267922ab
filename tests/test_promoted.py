"""Helpers two layers need live once, public in the lower one: atomic writes (with clean-up), rule (16)'s minimum
dwell, the controller-side limits, the robot presets, "did you mean"."""

from __future__ import annotations

import numpy as np
import pytest

from unimarch.atomic import atomic_file, save_npz_atomic, write_text_atomic
from unimarch.model.switching import Mode, hold_min_dwell
from unimarch.sim.testbed import ROBOT_PRESETS, RobotLimits, robot_preset, with_preset


def test_an_atomic_file_appears_whole_or_not_at_all(tmp_path):
    target = tmp_path / "a.txt"
    write_text_atomic(target, "one\n")
    with pytest.raises(RuntimeError), atomic_file(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed mid-write")
    assert target.read_text() == "one\n" and sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    save_npz_atomic(tmp_path / "r.npz", compressed=True, x=np.arange(3))
    assert np.array_equal(np.load(tmp_path / "r.npz")["x"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "r.npz"]


def test_the_minimum_dwell_holds_eta4_until_it_has_passed():
    E, M = int(Mode.ETA4), int(Mode.MARCHING)
    mode = np.array([E, E, M], dtype=np.int8)
    since = np.array([0.0, 0.0, 0.0])
    new = np.array([M, M, E], dtype=np.int8)
    # robot 1 entered eta4 0.05 s ago (stays), robot 2 0.3 s ago... both entered at 0; at t = 0.05 both stay
    out = hold_min_dwell(mode, new, 0.05, since, 0.1)
    assert out.tolist() == [E, E, E] and since.tolist() == [0.0, 0.0, 0.05]
    assert hold_min_dwell(mode, new, 0.1, since.copy(), 0.1).tolist() == [M, M, E]  # 0.1 s passed (slack)
    assert hold_min_dwell(mode, new, 0.05, since.copy(), 0.0).tolist() == new.tolist()


def test_the_controller_side_limits_clip_u_and_the_next_speed():
    lim = RobotLimits(max_u=2.0, max_xi=0.5)
    u = lim.clip_acceleration(np.array([5.0, -5.0, 1.0]), np.array([0.0, 0.0, 0.49]), 0.02)
    assert u.tolist() == pytest.approx([2.0, -2.0, 0.5])  # 0.49 + 0.02 u <= 0.5
    free = np.array([9.0])
    assert RobotLimits().clip_acceleration(free, np.zeros(1), 0.02) is free


def test_a_preset_fills_what_the_robot_table_leaves_out():
    p = ROBOT_PRESETS["ysr-a-assumed"]
    table = with_preset({"preset": "ysr-a-assumed", "radius": 0.05})
    assert table["radius"] == 0.05 and table["wheel_radius"] == p.wheel_radius
    assert with_preset({"wheel_radius": 0.1}) == {"wheel_radius": 0.1}
    with pytest.raises(Exception, match="did you mean 'ysr-a-assumed'"):
        robot_preset("YSR-A-assumed")


def test_the_figures_default_robot_is_the_preset_not_a_copy():
    from unimarch.viz.style import DEFAULT_ROBOT

    p = ROBOT_PRESETS["ysr-a-assumed"]
    assert (DEFAULT_ROBOT.wheel_radius, DEFAULT_ROBOT.axle_length) == (p.wheel_radius, p.axle_length)


def test_live_settings_suggest_the_key_meant():
    from unimarch.config.presets import load_preset
    from unimarch.errors import InputError
    from unimarch.live.settings import live_settings

    with pytest.raises(InputError, match="did you mean 'domain_id'"):
        live_settings(load_preset("paper-4.3"), overrides={"domian_id": 3})
