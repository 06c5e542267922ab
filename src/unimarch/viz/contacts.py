"""Contacts as the figures, the animation and the report show them: robots closer than twice their radius.

The numbers (closest approach, first contact, time in contact) are those of ``metrics.json``
(:func:`unimarch.sim.metrics.proximity`, from the method's own points). A figure draws the robots at the
output sample nearest to each reported time (the figures draw the result's arrays, never an
interpolation). Where the radius comes from, and whether it is an assumption, is read from the robot
presets: a geometry equal to a preset's is that preset's, with its ``assumed`` notes.
No matplotlib here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.unicycle import DifferentialDrive
from ..sim.result import SimulationResult

__all__ = ["CONTACT_COLOR", "ContactMark", "RadiusSource", "contact_marks", "radius_source", "robots_in_contact"]

#: Marks robots that touch (footprints, markers, the report's flag); not one of the robots' colours.
CONTACT_COLOR = "#c8102e"


@dataclass(frozen=True)
class ContactMark:
    """One instant to mark: ``kind`` ``"first"`` (first contact) or ``"closest"`` (closest approach).

    ``t`` and ``distance`` are the reported values (``metrics.json``); ``index`` is the output sample drawn
    (nearest to ``t``); ``pair`` the two robots' array indices."""

    kind: str
    t: float
    distance: float
    index: int
    pair: tuple[int, int]


@dataclass(frozen=True)
class RadiusSource:
    """The robot radius used for contacts and where it comes from.

    ``radius`` None: no radius given (contacts are not assessed). ``preset``: the robot preset whose
    geometry this is (or None); ``assumed``: the preset marks its radius as an assumption; ``note``: the
    preset's note on the radius, or a sentence saying where the radius comes from."""

    radius: float | None
    preset: str | None = None
    assumed: bool = False
    note: str = ""

    def describe(self) -> str:
        """One line for people: ``"0.0375 m, ASSUMED (robot preset ...)"``, ``"0.105 m (robot preset ...)"``,
        ``"0.05 m (from the scenario's [robot] table)"`` or why there is none (the assumption itself is
        ``note``)."""
        if self.radius is None:
            return "not given: contacts are not assessed (set robot.radius or robot.preset in the scenario)"
        if self.assumed:
            return f"{self.radius:g} m, ASSUMED (robot preset '{self.preset}')"
        if self.preset:
            return f"{self.radius:g} m (robot preset '{self.preset}')"
        return f"{self.radius:g} m ({self.note or 'from the scenario'})"


def radius_source(robot: DifferentialDrive | dict | None) -> RadiusSource:
    """Where the robot radius of a scenario comes from.

    ``robot``: the scenario's :class:`~unimarch.model.unicycle.DifferentialDrive`, or the raw ``[robot]``
    table of a saved ``scenario.toml`` (keys, or ``preset = "..."``; explicit keys win, as in the
    scenario). A named preset, or a geometry (wheel radius, axle length and radius) equal to a preset's,
    is that preset's: its radius is assumed when the preset says so (``ysr-a-assumed``)."""
    from ..sim.testbed import ROBOT_PRESETS, with_preset

    if robot is None:
        return RadiusSource(None)
    if isinstance(robot, dict):
        table = with_preset(robot)
        radius = table.get("radius")
        if not isinstance(radius, int | float) or isinstance(radius, bool):
            return RadiusSource(None)
        geometry = (table.get("wheel_radius"), table.get("axle_length"), float(radius))
    else:
        if robot.radius is None:
            return RadiusSource(None)
        geometry = (robot.wheel_radius, robot.axle_length, float(robot.radius))
    for name, p in ROBOT_PRESETS.items():
        if (p.wheel_radius, p.axle_length, p.radius) == geometry:
            notes = [a for a in p.assumed if a.startswith("radius")]
            return RadiusSource(geometry[2], name, bool(notes), notes[0] if notes else p.name)
    return RadiusSource(geometry[2], note="from the scenario's [robot] table")


def contact_marks(result: SimulationResult, radius: float | None) -> list[ContactMark]:
    """The first contact and the closest approach of a run in which robots touch (closer than
    ``2 radius``, centre to centre); empty without a radius or without a contact.

    The times, pairs and distances are :func:`unimarch.sim.metrics.proximity`'s (the values of
    ``metrics.json``); each mark's ``index`` is the output sample nearest to its time."""
    from ..sim.metrics import proximity

    if radius is None or result.n < 2:
        return []
    near = proximity(result, radius)
    if not near.get("contact"):
        return []
    marks = []
    for kind, t_key, pair_key in (
        ("first", "first_contact_t", "first_contact_pair"),
        ("closest", "min_distance_t", "min_distance_pair"),
    ):
        t = float(near[t_key])
        index = int(np.argmin(np.abs(result.t - t)))
        pair = tuple(sorted(int(name[1:]) - 1 for name in near[pair_key]))
        z = result.states[index, list(pair), :2]
        shown = float(near["min_distance"]) if kind == "closest" else float(np.linalg.norm(z[0] - z[1]))
        marks.append(ContactMark(kind, t, shown, index, pair))
    return marks


def robots_in_contact(positions: np.ndarray, radius: float) -> np.ndarray:
    """Which robots are closer than ``2 radius`` (centre to centre) to at least one other robot.

    ``positions (n, 2)``; returns a boolean array ``(n,)``. All pairs for small groups, a k-d tree
    (``scipy.spatial.cKDTree.query_pairs``) for large ones, so a frame of many robots is not quadratic."""
    from ..sim.proximity import BRUTE_FORCE_ROBOTS

    z = np.asarray(positions, dtype=float)
    n = z.shape[0]
    touching = np.zeros(n, dtype=bool)
    if n < 2:
        return touching
    limit = 2.0 * float(radius)
    if n <= BRUTE_FORCE_ROBOTS:
        d = np.linalg.norm(z[:, None] - z[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        return np.any(d < limit, axis=1)
    from scipy.spatial import cKDTree

    pairs = cKDTree(z).query_pairs(limit, output_type="ndarray")  # distance <= limit: drop the equal ones
    if pairs.size:
        d = np.linalg.norm(z[pairs[:, 0]] - z[pairs[:, 1]], axis=1)
        pairs = pairs[d < limit]
        touching[pairs.ravel()] = True
    return touching
