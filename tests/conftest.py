import collections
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


# The order in which `pytest -n 2 --dist loadfile --no-loadscope-reorder` (make test) hands files to the two
# workers, longest first, so that neither worker is left with a long file at the end while the other idles.
# tests/test_docs.py first of all: under make test its first test builds the documentation site (one core for
# some minutes: the gallery's examples run) while the other worker runs the rest. Then the files that took
# longest (wall time under -n 2 at load 10, 2026-12-25, after this session's cuts; docs/performance.md, issue
# 23, fourth session), then the others by number of tests, most first (what xdist's own reordering does), ties
# in collection order. A file missing from the suite is ignored.
LONGEST_FIRST = (
    "tests/test_docs.py",
    "tests/sim/test_budget_memory.py",
    "tests/model/test_avoidance_simulated.py",
    "tests/sim/test_batch.py",
    "tests/sim/test_continuous_rule16.py",
    "tests/test_install.py",
    "tests/viz/test_layout.py",
    "tests/cli/test_main.py",
    "tests/sim/kernels/test_metrics.py",
    "tests/live/test_session.py",
    "tests/sim/kernels/test_metrics_closest_pair.py",
    "tests/viz/test_report.py",
    "tests/sim/kernels/test_notice.py",
    "tests/live/test_transport_discovery.py",
    "tests/study/test_sweep.py",
    "tests/sim/kernels/test_cache.py",
    "tests/model/test_graph.py",
    "tests/viz/test_figures.py",
)


def pytest_collection_modifyitems(config, items):
    count = collections.Counter(item.path for item in items)
    rank = {config.rootpath / path: i for i, path in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: (rank.get(item.path, len(rank)), -count[item.path]))
