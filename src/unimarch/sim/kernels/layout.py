"""Names for every column, slot and code the kernels share with their Python driver.

The kernels index plain arrays; this module names what each index means, so that no kernel and no driver
writes a bare ``tab[row, 7]`` or ``law == 1``. Everything the kernels take from outside this package
comes in here (and only here), listed in :data:`OUTSIDE_VALUES`: numba compiles these values into the
machine code, so they are part of the kernel cache key (:mod:`.cache`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ...model.laws import Law
from ...model.switching import Mode
from ...model.unicycle import THETA, XI, U, W, X, Y
from ..result import DIVERGENCE_BOUND

__all__ = [
    "X",
    "Y",
    "XI",
    "THETA",
    "U",
    "W",
    "M_X",
    "M_Y",
    "DM_X",
    "DM_Y",
    "DDM_X",
    "DDM_Y",
    "XI_D",
    "THETA_D",
    "FF_XI",
    "FF_THETA",
    "TABLE_COLUMNS",
    "K0",
    "K1",
    "C0",
    "C1",
    "Q0",
    "GAIN_COLUMNS",
    "DELTA",
    "DELTA_EXIT",
    "THRESHOLD_COLUMNS",
    "ETA1",
    "ETA2",
    "ETA3",
    "LAW_CODES",
    "MARCHING",
    "ETA4",
    "BOUND",
    "J_INTEGRAL",
    "FINAL_ERROR",
    "MAX_ERROR",
    "SETTLING_TIME",
    "MIN_DISTANCE",
    "MIN_DISTANCE_T",
    "MIN_PAIR_I",
    "MIN_PAIR_J",
    "CONTACT_TIME",
    "FIRST_CONTACT_T",
    "CONTACT_PAIR_I",
    "CONTACT_PAIR_J",
    "RUN_METRICS",
    "LAST_T",
    "LAST_F",
    "LAST_TOUCH",
    "LAST_FIELDS",
    "SETTLING_FRACTION",
    "TIME_IN_ETA4",
    "PEAK_ABS_W",
    "PEAK_ABS_U",
    "PEAK_ABS_XI",
    "PEAK_WHEEL_RIGHT",
    "PEAK_WHEEL_LEFT",
    "ROBOT_METRICS",
    "WHEEL_RADIUS",
    "HALF_AXLE",
    "CONTACT_DISTANCE",
    "BODY_COLUMNS",
    "OK",
    "NONFINITE",
    "LOG_FULL",
    "CODE",
    "FAIL_STEP",
    "FAIL_ROBOT",
    "LOG_LENGTH",
    "STATUS_FIELDS",
    "LOG_STEP",
    "LOG_ROBOT",
    "LOG_NEW",
    "LOG_FIELDS",
    "OUTSIDE_VALUES",
    "Formation",
    "GraphFormation",
    "RK4Grid",
    "LawParams",
    "Outcome",
]

# columns of a path-table row: m, m', m'' (eq. 17's inputs), h_d = [xi_d, theta_d] of (17) and the
# feed-forward of (15) (h_d' by default, h_d as printed)
M_X, M_Y, DM_X, DM_Y, DDM_X, DDM_Y, XI_D, THETA_D, FF_XI, FF_THETA = range(10)
TABLE_COLUMNS = 10

# columns of a gains row (eqs. 7-9 and 15) and of a commutation row (rule 16 with its hysteresis)
K0, K1, C0, C1, Q0 = range(5)
GAIN_COLUMNS = 5
DELTA, DELTA_EXIT = range(2)
THRESHOLD_COLUMNS = 2

ETA1, ETA2, ETA3 = range(3)
LAW_CODES = {Law.ETA1: ETA1, Law.ETA2: ETA2, Law.ETA3: ETA3}
MARCHING, ETA4 = int(Mode.MARCHING), int(Mode.ETA4)

#: a state component at or beyond this (or non-finite) is a diverged closed loop, as in the reference
BOUND = float(DIVERGENCE_BOUND)

# per-run metrics (columns), accumulated at the method's own metric points (MetricSamples of the reference):
# J by the trapezoidal rule, the final and the largest formation error, the 2 % settling time (nan: never),
# the closest approach of two robots (distance, time, pair as array indices; -1 for a single robot), the
# time closer than CONTACT_DISTANCE and the first contact (time and pair; nan / -1: none)
(
    J_INTEGRAL,
    FINAL_ERROR,
    MAX_ERROR,
    SETTLING_TIME,
    MIN_DISTANCE,
    MIN_DISTANCE_T,
    MIN_PAIR_I,
    MIN_PAIR_J,
    CONTACT_TIME,
    FIRST_CONTACT_T,
    CONTACT_PAIR_I,
    CONTACT_PAIR_J,
) = range(12)
RUN_METRICS = 12
# what the accumulation keeps of the previous metric point (per lane): its time, error f and contact flag
LAST_T, LAST_F, LAST_TOUCH = range(3)
LAST_FIELDS = 3
#: the settling band, a fraction of the peak error (the reference's ``settling_time(fraction=0.02)``)
SETTLING_FRACTION = 0.02
# per-robot metrics (rows, each over the robots): peaks over the metric points (of the wheels' rim speeds
# xi +- w L/2: batch.wheel_speed_peaks divides them by the wheel radius)
TIME_IN_ETA4, PEAK_ABS_W, PEAK_ABS_U, PEAK_ABS_XI, PEAK_WHEEL_RIGHT, PEAK_WHEEL_LEFT = range(6)
ROBOT_METRICS = 6
# columns of a run's body row: wheel radius r and half the axle length L/2 (wheel speeds (v +- w L/2) / r),
# the contact distance 2 x radius (nan where unknown: no contact is counted)
WHEEL_RADIUS, HALF_AXLE, CONTACT_DISTANCE = range(3)
BODY_COLUMNS = 3

# a run's status: its code, and where it failed
OK, NONFINITE, LOG_FULL = range(3)
CODE, FAIL_STEP, FAIL_ROBOT, LOG_LENGTH = range(4)
STATUS_FIELDS = 4

# one row of the switch log: at step `LOG_STEP`, robot `LOG_ROBOT` changed to mode `LOG_NEW`
LOG_STEP, LOG_ROBOT, LOG_NEW = range(3)
LOG_FIELDS = 3

#: the values above that come from outside the kernel package (part of the kernel cache key)
OUTSIDE_VALUES = {
    "state columns": (X, Y, XI, THETA),
    "input columns": (U, W),
    "modes": (MARCHING, ETA4),
    "laws": tuple(sorted((str(k), v) for k, v in LAW_CODES.items())),
    "divergence bound": BOUND,
}


class Formation(NamedTuple):
    """The formation tree shared by a batch: ``order`` breadth-first (parents first), ``parent`` of each
    robot (the leader's is itself), ``leader`` (bool); indices unsigned (no negative-index wrap-around)."""

    order: np.ndarray
    parent: np.ndarray
    leader: np.ndarray


class GraphFormation(NamedTuple):
    """A formation graph shared by a batch (followers with several neighbours, weighted): ``order`` the
    robots so that a robot comes after every robot it follows outside its directed cycle (the leader first),
    ``leader`` (bool), and per robot its ``d`` neighbour slots (padded with weight 0 and the robot's own
    index, as :class:`unimarch.model.formation.NeighbourTable`): ``index (n, d)`` (unsigned), raw ``weight``
    and ``normalised`` weights ``(n, d)``, ``offset (n, d, 2)``."""

    order: np.ndarray
    leader: np.ndarray
    index: np.ndarray
    weight: np.ndarray
    normalised: np.ndarray
    offset: np.ndarray


class RK4Grid(NamedTuple):
    """The time grid of the RK4 kernels."""

    h: float  # the step
    steps: int
    every: int  # an output every `every` steps (and at the last)


class LawParams(NamedTuple):
    """The law of a run (or, lanes last, of the lanes of a block): offsets ``(n, 2)``, gains
    ``(GAIN_COLUMNS,)``, law code, raw-angle flag (eq. 15 without the wrap)."""

    offsets: np.ndarray
    gains: np.ndarray
    law: int
    raw: bool


class Outcome(NamedTuple):
    """What a kernel writes for one run or one block (a batch's arrays lead with its run or block axis):
    ``run_metrics (RUN_METRICS, lanes)`` and ``status (STATUS_FIELDS, lanes)`` (one lane but in the SIMD
    blocks), ``robot_metrics (ROBOT_METRICS, n)`` and switch ``counts (n,)`` (``(..., n, B)`` in the SIMD
    blocks), the switch ``log (capacity, LOG_FIELDS)`` (capacity 0 but in the scalar kernels)."""

    run_metrics: np.ndarray
    robot_metrics: np.ndarray
    status: np.ndarray
    counts: np.ndarray
    log: np.ndarray
