"""Scenarios: the validated table built into what a run needs, fully resolved on save.

A scenario holds everything a run needs: the controller (law, gains, commutation rule), the reference
path, the formation, the initial states and the simulation settings. Loading checks every field; an
unknown key fails with a "did you mean" suggestion, a bad value with a one-line message naming the field,
the value and the fix. ``to_dict()`` writes back every field with its default filled in, so a saved
scenario re-runs as is. The schema (keys, types, defaults, choices) is :mod:`unimarch.config.schema`;
reading a file :mod:`unimarch.config.loading`.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError, ScenarioError
from ..model.avoidance import Avoidance
from ..model.baselines import (
    BASELINE_LAWS,
    DEFAULT_LOOKAHEAD,
    DEFAULT_VELOCITY_GAIN,
    KANAYAMA_GAINS,
    BaselineController,
    BaselineLaw,
)
from ..model.controller import GroupController
from ..model.formation import SHAPES, Formation
from ..model.laws import Gains, Law
from ..model.paths import ReferencePath, path_from_spec
from ..model.switching import Commutation
from ..model.unicycle import DifferentialDrive
from ..sim.physics.loop import PhysicsSettings
from ..sim.physics.robot import physical_robot
from ..sim.settings import DEFAULTS, SimulationSettings
from ..sim.testbed import (
    ROBOT_PRESETS,
    CommandPath,
    Measurement,
    RobotLimits,
    Testbed,
    WheelLimit,
    with_preset,
)
from .loading import parse_toml, read_scenario_data
from .schema import (
    FIGURE_FORMATS,
    NUMBER,
    OWNED_ELSEWHERE,
    TEXT_LIMITS,
    apply_override,
    check_formats,
    checked_section,
    short_value,
)

__all__ = [
    "FIGURE_FORMATS",
    "OutputSettings",
    "Scenario",
    "SimulationSettings",
    "apply_override",
    "check_formats",
    "load_scenario",
    "parse_toml",
    "read_scenario_data",
    "robot_geometry",
]


@dataclass(frozen=True, kw_only=True)
class OutputSettings:
    """``[output]``: ``formats``, the figure file formats a run writes (PNG only unless asked)."""

    formats: tuple[str, ...] = ("png",)


@dataclass(frozen=True, kw_only=True, eq=False)
class Scenario:
    """A validated scenario. Build it with :func:`load_scenario`, :func:`load_preset` or ``from_dict``.

    Attributes
    ----------
    name : str
        The scenario's name (top-level ``name``).
    description : str
        One line; :meth:`with_override` appends what it changed.
    source : str
        Where the set-up comes from (e.g. the paper's section).
    controller : GroupController or BaselineController
        Law (7)-(9), formation (5), gains, commutation (16) and optional avoidance; or a baseline law
        (:mod:`unimarch.model.baselines`).
    path : ReferencePath
        The marching path ``m(t)``.
    initial_state : ndarray, shape (n, 4)
        ``[x, y, xi, theta]`` per robot, one row per ``[[robots]]`` entry in order (row ``k`` is ``R_(k+1)``).
    simulation : SimulationSettings
        The ``[simulation]`` table.
    robot : DifferentialDrive or None
        The robots' geometry from ``[robot]`` (wheel speeds, contacts), if given.
    data : dict
        The fully resolved table (every default filled in), which :meth:`to_dict` returns.
    testbed : Testbed or None
        The testbed realism of ``[measurement]``, ``[command]`` and the robot's limits, if any.
    physics : PhysicsSettings or None
        With ``simulation.method = "physics"``: the rigid-body robot of ``[robot]`` and the physics rate.
    output : OutputSettings
        The ``[output]`` table (figure formats).
    wheel_limit : WheelLimit or None
        The robots' wheel limit (``robot.max_wheel_speed`` or a robot preset's) under ``rk4`` and
        ``continuous``, which integrate the same saturation as the sampled testbed (there it is part of
        ``testbed``).
    """

    name: str
    description: str
    source: str
    controller: GroupController | BaselineController
    path: ReferencePath
    initial_state: np.ndarray
    simulation: SimulationSettings
    robot: DifferentialDrive | None
    data: dict = field(repr=False)
    testbed: Testbed | None = None
    output: OutputSettings = OutputSettings()
    wheel_limit: WheelLimit | None = None
    physics: PhysicsSettings | None = None

    @classmethod
    def from_dict(cls, raw: dict, *, origin: str = "scenario") -> Scenario:
        """Validate a scenario given as a table (what ``tomllib.loads`` returns for a scenario file).

        Parameters
        ----------
        raw : dict
            Sections ``controller`` (law (7)-(9), gains, the commutation rule (16) and readings),
            ``path`` (m(t)), ``formation`` (the offsets c of eq. (5)), ``simulation``, optional ``robot``,
            ``measurement``, ``command``, and ``robots`` (a list of ``{x, y, xi, theta}``, leader last).
        origin : str
            Named at the start of an error message (a file name, a preset).

        Returns
        -------
        Scenario

        Raises
        ------
        ScenarioError
            One line naming the field, the value and the fix (unknown keys get a "did you mean").
        """
        try:
            return _build(raw)
        except InputError as exc:
            raise ScenarioError(f"{origin}: {exc}") from None

    def to_dict(self) -> dict:
        """The fully resolved table (every default filled in): ``from_dict`` of it gives this scenario.

        Returns
        -------
        dict
            A deep copy, safe to change.
        """
        return copy.deepcopy(self.data)

    def to_toml(self) -> str:
        """The scenario as TOML text, re-loadable with :func:`load_scenario` (what a run saves).

        Returns
        -------
        str
            The TOML of :meth:`to_dict`.
        """
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def run(self):
        """Simulate this scenario with :func:`~unimarch.sim.simulate.simulate` and its ``[simulation]`` settings.

        Returns
        -------
        SimulationResult
            A :class:`~unimarch.sim.testbed_loop.TestbedResult` when the scenario has a testbed.

        Raises
        ------
        InputError
            Settings refused before the run (see :meth:`check`).
        SimulationError
            The closed loop diverged or chattered.
        """
        from ..sim.simulate import simulate

        return simulate(
            self.controller,
            self.path,
            self.initial_state,
            settings=self.simulation,
            testbed=self.testbed,
            wheel_limit=self.wheel_limit,
        )

    def check(self) -> list[str]:
        """Check the run's settings before any work (:func:`unimarch.sim.budget.check_run`).

        Returns
        -------
        list of str
            Notes on settings that will be adjusted (e.g. a step that does not divide the horizon).

        Raises
        ------
        InputError
            A wrong initial state, or settings that cannot give a meaningful run (a step or period longer than
            the horizon or beyond the method's stability bound for the gains) or would not fit in memory.
        """
        from ..sim.budget import check_run
        from ..sim.simulate import check_initial_state, resolve_engine

        check_initial_state(self.controller, self.initial_state)
        if self.physics is not None:  # before any work: the extra is there
            from ..extras import require

            require("mujoco", "simulation.method = 'physics'")
        s = self.simulation
        compiled = (
            self.testbed is None
            and self.physics is None
            and resolve_engine(s.engine, s.method, self.controller) == "numba"
        )
        return check_run(self.controller, self.simulation, compiled=compiled)

    def ideal(self) -> Scenario:
        """This scenario without its testbed (the ideal loop): the reference of the realism metrics.

        Returns
        -------
        Scenario
            Without ``[measurement]``, ``[command]``, ``controller.min_dwell`` and ``simulation.seed``; the
            robot keeps its geometry only (no limits).
        """
        data = {k: v for k, v in self.to_dict().items() if k not in ("measurement", "command")}
        data["controller"] = {k: v for k, v in data["controller"].items() if k != "min_dwell"}
        data["simulation"] = {k: v for k, v in data["simulation"].items() if k != "seed"}
        if self.robot is not None:  # geometry only, resolved from a preset if one was named
            data["robot"] = {"wheel_radius": self.robot.wheel_radius, "axle_length": self.robot.axle_length}
            if self.robot.radius is not None:
                data["robot"]["radius"] = self.robot.radius
            if self.physics is not None:  # the rigid bodies stay; only their limits go
                data["robot"].update(self.physics.robot.to_table())
        return Scenario.from_dict(data, origin=f"{self.name} (ideal)")

    def with_override(self, key: str, value: Any) -> Scenario:
        """This scenario with one dotted field changed, e.g. ``("controller.law", "eta2")``; validated.

        Parameters
        ----------
        key : str
            ``section.field`` as in the scenario file (``controller.k0``, ``simulation.method``,
            ``path`` for a whole table ...).
        value :
            The new value, as it would appear in TOML (a number, a string, a table as a dict).

        Returns
        -------
        Scenario
            A new scenario; its description says what was changed, so a report of the run does not
            describe the preset it started from.

        Raises
        ------
        InputError
            An unknown key (with a "did you mean"); a :class:`~unimarch.errors.ScenarioError` (a subclass) for a
            value the scenario's validation refuses.
        """
        return self.with_overrides([(key, value)])

    def with_overrides(self, items) -> Scenario:
        """Apply all ``(dotted key, value)`` pairs, then validate once (so their order does not matter).

        Parameters
        ----------
        items : iterable of (str, object)
            ``(key, value)`` pairs as for :meth:`with_override`.

        Returns
        -------
        Scenario
            A new scenario whose description lists the changes.

        Raises
        ------
        InputError
            An unknown key (with a "did you mean"); a :class:`~unimarch.errors.ScenarioError` (a subclass) for a
            value the scenario's validation refuses.
        """
        items = list(items)
        data = self.to_dict()
        for key, value in items:
            data = apply_override(data, key, value)
        changed = [
            f"{key} = {short_value(value)}"
            for key, value in items
            if key != "description" and data.get("description", "")
        ]
        if changed:
            data["description"] = f"{data['description']} [changed: {', '.join(changed)}]"
        return Scenario.from_dict(data, origin=self.name)


def _build(raw: dict) -> Scenario:
    if not isinstance(raw, dict):
        raise InputError("a scenario must be a TOML table")
    top = checked_section(raw, "")
    for key, (limit, multiline) in TEXT_LIMITS.items():
        validate.text(key, top[key], limit=limit, multiline=multiline)
    ctrl = checked_section(raw, "controller")
    sim = checked_section(raw, "simulation")
    form = checked_section(raw, "formation")
    if "path" not in raw:
        raise InputError("the scenario needs a [path] table with a 'kind' key")
    path = path_from_spec(raw["path"])
    robots_raw = raw.get("robots")
    if not isinstance(robots_raw, list) or not robots_raw:
        raise InputError("the scenario needs one [[robots]] table (x, y, xi, theta) per robot, leader last")
    robots = []
    for k, r in enumerate(robots_raw):
        if not isinstance(r, dict):
            raise InputError(f"robots[{k + 1}] must be a table with x, y, xi, theta; got {r!r}")
        try:
            robots.append(checked_section({"robots": r}, "robots"))
        except InputError as exc:
            raise InputError(str(exc).replace("robots.", f"robots[{k + 1}].", 1)) from None
    x0 = np.array([[r["x"], r["y"], r["xi"], r["theta"]] for r in robots], dtype=float)
    formation = _formation(form, len(robots))
    if ctrl["law"] in BASELINE_LAWS:
        controller, avoidance = _baseline_controller(raw, ctrl, formation), None
    else:
        for key in ("k0", "k1", "c0", "c1", "q0", "delta"):
            if key not in ctrl:
                raise InputError(f"controller.{key} is required (law {ctrl['law']}, eqs. 7-9 and 15-16)")
        gains = Gains(**{k: ctrl[k] for k in ("k0", "k1", "c0", "c1", "q0", "allow_unstable")})
        commutation = Commutation(
            **{k: ctrl.get(k) for k in ("delta", "delta_exit", "theta_reading", "eta4_reading", "angle_error")}
        )
        # delta_exit stays as given: left out it means "= delta", which must follow a later override of delta.
        avoidance = _avoidance(raw, gains)
        controller = GroupController(
            law=Law(ctrl["law"]), formation=formation, gains=gains, commutation=commutation, avoidance=avoidance
        )
    for key in ("t_final", "output_dt", "dt", "control_period", "rtol", "atol", "memory_limit"):
        if key in sim and sim[key] <= 0:
            raise InputError(f"simulation.{key} must be > 0; got {sim[key]!r}")
    settings = SimulationSettings(**sim)
    robot, rb = None, None
    data = {**top, "controller": ctrl, "path": path.to_spec(), "formation": form, "simulation": sim}
    if "robot" in raw:
        data["robot"] = checked_section(raw, "robot")  # as given: a named preset stays a preset
        rb = _robot_section(raw)
        robot = robot_geometry(raw)
    if "avoidance" in raw:
        data["avoidance"] = checked_section(raw, "avoidance")  # as given: derived gains follow later overrides
        _check_clearance(avoidance, robot)
    testbed = _testbed(raw, ctrl, sim, rb, robot, data)
    wheel_limit = None  # rk4 and continuous: the same saturation as the sampled testbed's
    if sim["method"] in ("rk4", "continuous") and rb is not None and rb.get("max_wheel_speed") is not None:
        wheel_limit = WheelLimit(robot=robot, max_wheel_speed=float(rb["max_wheel_speed"]))
    for name in OWNED_ELSEWHERE:
        if name in raw:
            if not isinstance(raw[name], dict):
                raise InputError(f"[{name}] must be a table; got {raw[name]!r}")
            data[name] = copy.deepcopy(raw[name])
    output = OutputSettings()
    if "output" in raw:
        data["output"] = checked_section(raw, "output")
        if "formats" in data["output"]:
            output = OutputSettings(formats=check_formats(data["output"]["formats"], "output.formats"))
    data["robots"] = robots
    physics = None
    if sim["method"] == "physics":
        if rb is None:
            raise InputError(
                "simulation.method = 'physics' needs a [robot] table (robot.preset = 'ysr-a-assumed', "
                "or the dimensions, masses, frictions and motor of docs/physics.md)"
            )
        physics = PhysicsSettings(robot=physical_robot(rb), rate=sim.get("physics_rate", DEFAULTS.physics_rate))
        settings = dataclasses.replace(settings, physics=physics)  # what the method "physics" runs with
    return Scenario(
        name=top["name"],
        description=top["description"],
        source=top["source"],
        controller=controller,
        path=path,
        initial_state=x0,
        simulation=settings,
        robot=robot,
        data=data,
        testbed=testbed,
        output=output,
        physics=physics,
        wheel_limit=wheel_limit,
    )


def _slowest_rate(b: float, a: float) -> float:
    """The decay rate (1/s) of the slowest root of ``s^2 + b s + a`` (0 if not Hurwitz)."""
    return max(0.0, float(-max(np.roots([1.0, b, a]).real)))


def _baseline_controller(raw: dict, ctrl: dict, formation: Formation) -> BaselineController:
    """The baseline law of ``[controller]`` (``law = "frontpoint"`` or ``"tracking"``), its defaults filled in.

    The front point's gains default to the slowest decay rate of the paper's blocks ``s^2 + k1 s + k0`` and
    ``s^2 + c1 s + c0`` (when the scenario has them), so that its errors fade at the same asymptotic rate;
    the tracking gains to Kanayama et al.'s (10, 64, 16).
    """
    from ..model.frontpoint import FrontPointGains
    from ..model.tracking import TrackingGains

    avoidance = raw.get("avoidance")
    if isinstance(avoidance, dict) and avoidance.get("enabled") is True:
        raise InputError(
            f"avoidance.enabled = true goes with eta1, eta2, eta3 only; law {ctrl['law']} runs "
            "without it (set avoidance.enabled = false)"
        )
    ctrl.setdefault("velocity_gain", DEFAULT_VELOCITY_GAIN)
    if ctrl["law"] == BaselineLaw.TRACKING:
        for key, value in zip(("kx", "ky", "ktheta"), KANAYAMA_GAINS, strict=True):
            ctrl.setdefault(key, value)
        gains = TrackingGains(
            kx=ctrl["kx"],
            ky=ctrl["ky"],
            ktheta=ctrl["ktheta"],
            velocity_gain=ctrl["velocity_gain"],
            theta_reading=ctrl["theta_reading"],
        )
    else:
        ctrl.setdefault("lookahead", DEFAULT_LOOKAHEAD)
        for key, (b, a) in (("frontpoint_k", ("k1", "k0")), ("frontpoint_c", ("c1", "c0"))):
            if key not in ctrl:
                if a not in ctrl or b not in ctrl:
                    raise InputError(
                        f"controller.{key} is required for law frontpoint (1/s), or give "
                        f"controller.{a} and controller.{b} to match their slowest rate"
                    )
                ctrl[key] = _slowest_rate(ctrl[b], ctrl[a])
        gains = FrontPointGains(
            lookahead=ctrl["lookahead"],
            k=ctrl["frontpoint_k"],
            c=ctrl["frontpoint_c"],
            velocity_gain=ctrl["velocity_gain"],
        )
    return BaselineController(law=BaselineLaw(ctrl["law"]), formation=formation, gains=gains)


def _avoidance(raw: dict, gains: Gains) -> Avoidance | None:
    """``[avoidance]``: None unless ``enabled = true``; gains left out are ``k0 (R - d)`` (radial and
    tangential, the focus at 45 degrees at the detection radius) and braking 1."""
    if "avoidance" not in raw:
        return None
    av = checked_section(raw, "avoidance")
    if not av["enabled"]:
        return None
    for key, what in (
        ("detection_radius", "metres, at most the formation's smallest desired distance"),
        ("safety_distance", "metres, centre to centre, at least 2 x robot.radius"),
    ):
        if key not in av:
            raise InputError(f"avoidance.{key} is required when avoidance.enabled = true ({what})")
    band = av["detection_radius"] - av["safety_distance"]
    default = gains.k0 * band if band > 0 else 1.0  # a non-positive band is refused by Avoidance itself
    return Avoidance(
        detection_radius=av["detection_radius"],
        safety_distance=av["safety_distance"],
        radial_gain=av.get("radial_gain", default),
        tangential_gain=av.get("tangential_gain", default),
        braking_gain=av.get("braking_gain", 1.0),
    )


def _check_clearance(avoidance: Avoidance | None, robot: DifferentialDrive | None) -> None:
    if avoidance is None or robot is None or robot.radius is None:
        return
    if avoidance.safety_distance < 2.0 * robot.radius:
        raise InputError(
            f"avoidance.safety_distance = {avoidance.safety_distance:g} m is below the contact distance "
            f"2 x robot.radius = {2.0 * robot.radius:g} m: robots would touch before the field holds "
            f"them; set avoidance.safety_distance >= {2.0 * robot.radius:g}"
        )


# ---------------------------------------------------------------------------------------------- testbed
def robot_geometry(data: dict) -> DifferentialDrive | None:
    """The :class:`~unimarch.model.unicycle.DifferentialDrive` of a scenario table's ``[robot]`` (explicit
    keys, or a named robot preset), or None when there is none; what a saved run's scenario.toml gives."""
    if not data.get("robot"):
        return None
    rb = _robot_section(data)
    return DifferentialDrive(
        wheel_radius=float(rb["wheel_radius"]),
        axle_length=float(rb["axle_length"]),
        radius=None if rb.get("radius") is None else float(rb["radius"]),
    )


def _robot_section(raw: dict) -> dict:
    """``[robot]``: geometry from the keys or from ``preset`` (explicit keys win), optional limits."""
    rb = with_preset(checked_section(raw, "robot"))
    missing = [key for key in ("wheel_radius", "axle_length") if key not in rb]
    if missing:
        given = ", ".join(f"robot.{k}" for k in checked_section(raw, "robot")) or "an empty [robot]"
        raise InputError(
            f"{given} is not a robot yet: [robot] needs the wheel geometry too, "
            f"{' and '.join(f'robot.{k}' for k in missing)} (metres), or robot.preset = one of "
            f"{', '.join(sorted(ROBOT_PRESETS))} (keys you give override the preset's)"
        )
    return rb


def _testbed(raw: dict, ctrl: dict, sim: dict, rb: dict | None, robot, data: dict) -> Testbed | None:
    """The scenario's :class:`~unimarch.sim.testbed.Testbed`, or ``None`` when it asks for no realism."""
    meas = checked_section(raw, "measurement") if "measurement" in raw else None
    cmd = checked_section(raw, "command") if "command" in raw else None
    limits = {k: rb[k] for k in ("max_wheel_speed", "max_xi", "max_u") if rb and k in rb}
    if sim["method"] in ("rk4", "continuous"):  # the wheel limit: they integrate it (Scenario.wheel_limit);
        limits.pop("max_wheel_speed", None)  # the controller's xi and u clamps are the sampled loop's only
    dwell = ctrl.get("min_dwell")
    if meas is None and cmd is None and not limits and not dwell and sim.get("seed") is None:
        return None
    asked = [f"[{n}]" for n, v in (("measurement", meas), ("command", cmd)) if v is not None]
    asked += [f"robot.{k}" for k in limits] + (["controller.min_dwell"] if dwell else [])
    asked += ["simulation.seed"] if sim.get("seed") is not None else []
    if sim["method"] not in ("sampled", "physics"):
        raise InputError(
            f"testbed options ({', '.join(asked)}) are simulated with simulation.method = "
            f"'sampled' only; got {sim['method']!r} (set simulation.method = 'sampled')"
        )
    if meas is not None:
        data["measurement"] = meas
    if cmd is not None:
        data["command"] = cmd
    return Testbed(
        measurement=Measurement(**(meas or {})),
        command=CommandPath(**(cmd or {})),
        robot=robot,
        limits=RobotLimits(**limits),
        min_dwell=float(dwell or 0.0),
        seed=sim.get("seed") or 0,
    )


def _formation(form: dict, n: int) -> Formation:
    """The formation of a ``[formation]`` table (robots in paper numbering, the leader usually last).

    ``kind = "chain"`` (``offsets`` = ``[c_21, c_32, ...]``), ``"tree"`` (``parents``, 0 for the leader, and
    one offset per robot), a shape (``spacing``, optional ``neighbours`` and ``weights``), or ``"graph"``:
    ``[[formation.edges]]`` tables ``robot``, ``neighbour``, ``weight`` (default 1) and ``offset``, or
    instead of the offsets ``slots`` (one desired position per robot relative to the leader). Edges are
    filled in (weights, offsets from the slots, which are then dropped) in ``form`` so that the saved
    scenario is explicit.
    """
    kind = form["kind"]
    allowed = {"chain": {"offsets"}, "tree": {"parents", "offsets"}, "graph": {"edges", "slots"}}
    allowed |= {shape: {"spacing", "neighbours", "weights"} for shape in SHAPES}
    for extra in ("offsets", "parents", "edges", "slots", "spacing", "neighbours", "weights"):
        if extra in form and extra not in allowed[kind]:
            goes = [k for k, keys in allowed.items() if extra in keys and k not in SHAPES[1:]]
            raise InputError(
                f"formation.{extra} does not go with kind = {kind!r}; use kind = {' or '.join(repr(g) for g in goes)}"
            )
    if kind in SHAPES:
        if "spacing" not in form:
            raise InputError(f"formation.spacing is required for kind = {kind!r} (metres between robots)")
        weights = form.get("weights", [1.0, 1.0])
        if len(weights) != 2 or not all(isinstance(w, NUMBER) and not isinstance(w, bool) for w in weights):
            raise InputError(f"formation.weights must be two numbers [first, second neighbour]; got {weights!r}")
        return Formation.shape(
            kind, n, form["spacing"], neighbours=form.get("neighbours", "ahead"), weights=tuple(weights)
        )
    if kind == "graph":
        return _graph(form, n)
    offsets = form.get("offsets")
    if offsets is None:
        raise InputError(f"formation.offsets is required for kind = {kind!r}")
    if kind == "chain":
        if len(offsets) != n - 1:
            raise InputError(
                f"formation.offsets has {len(offsets)} entries [c_21, c_32, ...], so the chain has "
                f"{len(offsets) + 1} robots, but there are {n} [[robots]] tables; give one offset per follower"
            )
        return Formation.chain(_pairs("formation.offsets", offsets))
    parents = form.get("parents")
    if parents is None or len(parents) != n or len(offsets) != n:
        raise InputError(
            f"formation kind = 'tree' needs parents and offsets with one entry per robot ({n}); "
            "parents in paper numbering, 0 for the leader"
        )
    if not all(isinstance(p, int) and not isinstance(p, bool) for p in parents):
        raise InputError(f"formation.parents must be whole robot numbers; got {parents!r}")
    return Formation(parents=tuple(p - 1 for p in parents), offsets=_pairs("formation.offsets", offsets))


def _graph(form: dict, n: int) -> Formation:
    """``kind = "graph"``: the ``[[formation.edges]]`` tables, validated one by one, then the graph."""
    raw = form.get("edges")
    if not raw:
        raise InputError(
            "formation kind = 'graph' needs [[formation.edges]] tables (robot, neighbour, weight, "
            "offset), one per robot-neighbour link, robots in paper numbering"
        )
    slots = _pairs("formation.slots", form["slots"]) if "slots" in form else None
    if slots is not None and slots.shape[0] != n:
        raise InputError(f"formation.slots must give one [x, y] per robot ({n}, leader included); got {slots.shape[0]}")
    edges, resolved = [], []
    for k, table in enumerate(raw):
        where = f"formation.edges[{k + 1}]"
        if not isinstance(table, dict):
            raise InputError(f"{where} must be a table with robot, neighbour, weight, offset; got {table!r}")
        try:
            e = checked_section({"formation.edges": table}, "formation.edges")
        except InputError as exc:
            raise InputError(str(exc).replace("formation.edges.", f"{where}.", 1)) from None
        i, j = e["robot"], e["neighbour"]
        for key, value in (("robot", i), ("neighbour", j)):
            if not 1 <= value <= n:
                raise InputError(
                    f"{where}.{key} must be a robot number 1..{n} (paper numbering, [[robots]] order); got {value}"
                )
        if ("offset" in e) == (slots is not None):
            raise InputError(
                f"{where} needs an offset [x, y] (desired z_robot - z_neighbour)"
                if slots is None
                else f"{where}.offset does not go with formation.slots (offsets come from the slots); give one of them"
            )
        if slots is not None:
            e["offset"] = (slots[i - 1] - slots[j - 1]).tolist()
        c = _pairs(f"{where}.offset", [e["offset"]])[0]
        edges.append((i - 1, j - 1, e["weight"], c))
        resolved.append({"robot": i, "neighbour": j, "weight": float(e["weight"]), "offset": [float(x) for x in c]})
    form["edges"] = resolved
    form.pop("slots", None)  # written out as the edges' offsets
    return Formation(n=n, edges=edges, kind="graph")


def _pairs(where: str, value) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where} must be a list of [x, y] pairs; got {value!r}") from None
    if arr.size == 0:  # a chain of one robot: the leader alone
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2 or not np.all(np.isfinite(arr)):
        raise InputError(f"{where} must be a list of finite [x, y] pairs; got {value!r}")
    return arr


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file.

    Parameters
    ----------
    path : str or Path
        A TOML file with the sections described in the README (``[controller]``, ``[path]``,
        ``[formation]``, ``[simulation]``, ``[[robots]]`` ...). Reading it never executes code.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        With one line naming the field, the value and the fix.
    """
    return Scenario.from_dict(read_scenario_data(path), origin=str(path))
