import os

import numpy as np
import pytest
from hypothesis import settings

from unimarch.model.controller import GroupController
from unimarch.model.formation import Formation
from unimarch.model.laws import Gains
from unimarch.model.switching import Commutation

# `make test` and CI draw the same random scenarios every run (a failure reproduces, a landing never depends on
# luck); UNIMARCH_HYPOTHESIS=explore draws new ones each run, for hunting.
# MuJoCo picks its OpenGL back-end when first imported: headless EGL for `animate --view 3d` (test_physics_animate3d)
os.environ.setdefault("MUJOCO_GL", "egl")
settings.register_profile("repro", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("UNIMARCH_HYPOTHESIS", "repro"))

PAPER_X0 = np.array([[-0.63, 0.02, 0.0, 0.0], [-0.28, -0.04, 0.0, 0.0], [0.03, 0.03, 0.0, 0.0]])


def make_controller(law="eta1", *, offsets=((-0.3, 0.0), (-0.3, 0.0)), gains=None, **commutation):
    gains = gains or Gains(k0=5.0, k1=5.0, c0=3.0, c1=5.0, q0=2.0)
    commutation = {"delta": 0.017, **commutation}
    return GroupController(
        law=law, formation=Formation.chain(offsets), gains=gains, commutation=Commutation(**commutation)
    )


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
