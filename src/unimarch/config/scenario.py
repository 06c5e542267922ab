"""Scenario files (TOML): validated on load, fully resolved on save, and the paper's presets.

A scenario holds everything a run needs: the controller (law, gains, commutation rule), the reference
path, the formation, the initial states and the simulation settings. Loading checks every field; an
unknown key fails with a "did you mean" suggestion, a bad value with a one-line message naming the field,
the value and the fix. ``to_dict()`` writes back every field with its default filled in, so a saved
scenario re-runs as is.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import validate
from ..errors import InputError, ScenarioError
from ..model.avoidance import Avoidance
from ..model.baselines import (
    ALL_LAWS,
    BASELINE_LAWS,
    DEFAULT_LOOKAHEAD,
    DEFAULT_VELOCITY_GAIN,
    KANAYAMA_GAINS,
    BaselineController,
    BaselineLaw,
)
from ..model.controller import GroupController
from ..model.formation import NEIGHBOUR_PATTERNS, SHAPES, Formation
from ..model.laws import Gains, Law
from ..model.paths import ReferencePath, path_from_spec
from ..model.switching import ANGLE_ERRORS, ETA4_READINGS, THETA_READINGS, Commutation
from ..model.unicycle import DifferentialDrive
from ..sim.methods import METHODS
from ..sim.physics.loop import PhysicsSettings
from ..sim.physics.robot import PHYSICAL_KEYS, physical_robot
from ..sim.settings import DEFAULTS, ENGINES, SimulationSettings
from ..sim.testbed import (
    COMPENSATIONS,
    ON_LOSS,
    ROBOT_PRESETS,
    CommandPath,
    Measurement,
    RobotLimits,
    Testbed,
    WheelLimit,
    with_preset,
)

__all__ = ["FIGURE_FORMATS", "OutputSettings", "Scenario", "SimulationSettings", "apply_override", "check_formats",
           "load_scenario", "parse_toml", "read_scenario_data", "robot_geometry"]

_NUMBER = (int, float)

# section -> key -> (expected python types, default); a default of ... means required.
_SCHEMA: dict[str, dict[str, tuple[tuple[type, ...], Any]]] = {
    "": {"name": ((str,), "unnamed"), "description": ((str,), ""), "source": ((str,), "")},
    "controller": {
        # k0 .. delta are required by eta1-eta3 (checked in _build); the baselines have their own gains
        "law": ((str,), "eta1"), "k0": (_NUMBER, None), "k1": (_NUMBER, None), "c0": (_NUMBER, None),
        "c1": (_NUMBER, None), "q0": (_NUMBER, None), "delta": (_NUMBER, None),
        # the baselines (unimarch.model.baselines): front point and Kanayama tracking
        "lookahead": (_NUMBER, None), "frontpoint_k": (_NUMBER, None), "frontpoint_c": (_NUMBER, None),
        "kx": (_NUMBER, None), "ky": (_NUMBER, None), "ktheta": (_NUMBER, None), "velocity_gain": (_NUMBER, None),
        "delta_exit": (_NUMBER, None), "theta_reading": ((str,), "atan"),
        "eta4_reading": ((str,), "derivative"), "angle_error": ((str,), "wrapped"),
        "allow_unstable": ((bool,), False),
        "min_dwell": (_NUMBER, None),   # testbed realism: minimum time in eta4 (sampled loop only)
    },
    "simulation": {
        "method": ((str,), DEFAULTS.method), "t_final": (_NUMBER, ...), "output_dt": (_NUMBER, DEFAULTS.output_dt),
        "dt": (_NUMBER, DEFAULTS.dt), "control_period": (_NUMBER, DEFAULTS.control_period),
        "rtol": (_NUMBER, DEFAULTS.rtol), "atol": (_NUMBER, DEFAULTS.atol), "seed": ((int,), None),
        "engine": ((str,), DEFAULTS.engine), "memory_limit": (_NUMBER, None),
        "physics_rate": (_NUMBER, None),   # method "physics" only (unimarch.sim.physics)
    },
    "formation": {
        "kind": ((str,), "chain"), "offsets": ((list,), None), "spacing": (_NUMBER, None),
        "parents": ((list,), None), "edges": ((list,), None), "slots": ((list,), None),
        "neighbours": ((str,), None), "weights": ((list,), None),
    },
    # one [[formation.edges]] table: robot (paper number) follows neighbour with weight and offset
    "formation.edges": {"robot": ((int,), ...), "neighbour": ((int,), ...), "weight": (_NUMBER, 1.0),
                        "offset": ((list,), None)},
    "robot": {"wheel_radius": (_NUMBER, None), "axle_length": (_NUMBER, None), "preset": ((str,), None),
              "radius": (_NUMBER, None),
              "max_wheel_speed": (_NUMBER, None), "max_xi": (_NUMBER, None), "max_u": (_NUMBER, None),
              # the rigid-body robot of method "physics" (unimarch.sim.physics.robot); other methods ignore them
              **{k: ((list,) if k == "body_inertia" else _NUMBER, None) for k in PHYSICAL_KEYS}},
    # testbed realism: see unimarch.sim.testbed
    "measurement": {"sigma_x": (_NUMBER, 0.0), "sigma_y": (_NUMBER, 0.0), "sigma_theta": (_NUMBER, 0.0),
                    "camera_rate": (_NUMBER, None), "latency": (_NUMBER, 0.0),
                    "drop_probability": (_NUMBER, 0.0), "compensation": ((str,), "none")},
    "command": {"loss_probability": (_NUMBER, 0.0), "on_loss": ((str,), "hold"),
                "stop_timeout": (_NUMBER, 0.0), "wheel_lag": (_NUMBER, 0.0)},
    # collision avoidance (unimarch.model.avoidance): the gains' defaults follow k0 and the band R - d
    "avoidance": {"enabled": ((bool,), ...), "detection_radius": (_NUMBER, None),
                  "safety_distance": (_NUMBER, None), "radial_gain": (_NUMBER, None),
                  "tangential_gain": (_NUMBER, None), "braking_gain": (_NUMBER, None)},
    "robots": {"x": (_NUMBER, ...), "y": (_NUMBER, ...), "xi": (_NUMBER, 0.0), "theta": (_NUMBER, 0.0)},
    "output": {"formats": ((list, str), None)},   # a string is refused by check_formats, with the fix
}
#: The scenario's text fields: the most characters each may hold and whether it may span lines. A name is
#: a label (a heading, the slug of the default output directory), never a path.
MAX_SCENARIO_BYTES = 4_000_000   # 1000 robots and 10000 waypoints take well under 1 MB
TEXT_LIMITS = {"name": (200, False), "description": (20_000, True), "source": (1_000, False)}
#: Sections validated by the layer that owns them (``[live]``: unimarch.live.settings), kept here as given.
_OWNED_ELSEWHERE = ("live",)
_SECTIONS = ("controller", "path", "formation", "simulation", "robot", "robots", "measurement", "command",
             "avoidance", "output", *_OWNED_ELSEWHERE)
#: File formats the figures can be written in (``[output] formats``, ``--formats``).
FIGURE_FORMATS = ("png", "svg", "pdf")
_CHOICES = {
    ("controller", "law"): ALL_LAWS,
    ("controller", "theta_reading"): THETA_READINGS,
    ("controller", "eta4_reading"): ETA4_READINGS,
    ("controller", "angle_error"): ANGLE_ERRORS,
    ("simulation", "method"): METHODS,
    ("simulation", "engine"): ENGINES,
    ("formation", "kind"): ("chain", "tree", "graph") + SHAPES,
    ("formation", "neighbours"): NEIGHBOUR_PATTERNS,
    ("measurement", "compensation"): COMPENSATIONS,
    ("command", "on_loss"): ON_LOSS,
    ("robot", "preset"): tuple(sorted(ROBOT_PRESETS)),
}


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

        return simulate(self.controller, self.path, self.initial_state, settings=self.simulation,
                        testbed=self.testbed, wheel_limit=self.wheel_limit)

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
        if self.physics is not None:   # before any work: the extra is there
            from ..extras import require

            require("mujoco", "simulation.method = 'physics'")
        s = self.simulation
        compiled = (self.testbed is None and self.physics is None
                    and resolve_engine(s.engine, s.method, self.controller) == "numba")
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
        if self.robot is not None:   # geometry only, resolved from a preset if one was named
            data["robot"] = {"wheel_radius": self.robot.wheel_radius, "axle_length": self.robot.axle_length}
            if self.robot.radius is not None:
                data["robot"]["radius"] = self.robot.radius
            if self.physics is not None:   # the rigid bodies stay; only their limits go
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
        changed = [f"{key} = {_short(value)}" for key, value in items
                   if key != "description" and data.get("description", "")]
        if changed:
            data["description"] = f"{data['description']} [changed: {', '.join(changed)}]"
        return Scenario.from_dict(data, origin=self.name)


def _short(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _unknown(where: str, key: str, allowed) -> InputError:
    hint = validate.suggest(key, sorted(allowed))
    fix = f"; did you mean {hint!r}?" if hint else f"; allowed keys: {', '.join(sorted(allowed))}"
    name = f"{where}.{key}" if where else key
    return InputError(f"unknown key {name!r}{fix}")


def _section(raw: dict, name: str, *, required: bool = True) -> dict:
    schema = _SCHEMA[name]
    table = raw.get(name, {}) if name else {k: v for k, v in raw.items() if k not in _SECTIONS}
    if not isinstance(table, dict):
        raise InputError(f"[{name}] must be a table; got {table!r}")
    if required and name and name not in raw and any(d is ... for _, d in schema.values()):
        raise InputError(f"the scenario needs a [{name}] table")
    out = {}
    for key, value in table.items():
        if key not in schema:
            allowed = set(schema) | (set(_SECTIONS) if not name else set())
            raise _unknown(name, key, allowed)
        out[key] = _typed(name, key, value, schema[key][0])
    for key, (_, default) in schema.items():
        if key not in out:
            if default is ...:
                raise InputError(f"{name}.{key} is required" if name else f"{key} is required")
            if default is not None:
                out[key] = default
    return out


def _typed(section: str, key: str, value, types):
    where = f"{section}.{key}" if section else key
    if isinstance(value, bool) and bool not in types:
        raise InputError(f"{where} must be a number; got {value!r}")
    if not isinstance(value, types):
        kind = "a number" if types == _NUMBER else ("true or false" if types == (bool,) else types[0].__name__)
        hint = ""
        if types[0] is list and isinstance(value, dict):   # [x] written where [[x]] (an array of tables) is meant
            hint = f" (write [[{where}]], with double brackets, once per entry)"
        raise InputError(f"{where} must be {kind}; got {value!r}{hint}")
    if types == _NUMBER and not math.isfinite(value):
        raise InputError(f"{where} must be a finite number; got {value!r}")
    choices = _CHOICES.get((section, key))
    if choices and value not in choices:
        fix = validate.did_you_mean(value, choices)
        raise InputError(f"{where} must be one of {', '.join(map(repr, choices))}; got {value!r}{fix}")
    return value


def _build(raw: dict) -> Scenario:
    if not isinstance(raw, dict):
        raise InputError("a scenario must be a TOML table")
    top = _section(raw, "")
    for key, (limit, multiline) in TEXT_LIMITS.items():
        validate.text(key, top[key], limit=limit, multiline=multiline)
    ctrl = _section(raw, "controller")
    sim = _section(raw, "simulation")
    form = _section(raw, "formation")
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
            robots.append(_section({"robots": r}, "robots"))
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
        commutation = Commutation(**{k: ctrl.get(k) for k in
                                     ("delta", "delta_exit", "theta_reading", "eta4_reading", "angle_error")})
        # delta_exit stays as given: left out it means "= delta", which must follow a later override of delta.
        avoidance = _avoidance(raw, gains)
        controller = GroupController(law=Law(ctrl["law"]), formation=formation, gains=gains,
                                     commutation=commutation, avoidance=avoidance)
    for key in ("t_final", "output_dt", "dt", "control_period", "rtol", "atol", "memory_limit"):
        if key in sim and sim[key] <= 0:
            raise InputError(f"simulation.{key} must be > 0; got {sim[key]!r}")
    settings = SimulationSettings(**sim)
    robot, rb = None, None
    data = {**top, "controller": ctrl, "path": path.to_spec(), "formation": form, "simulation": sim}
    if "robot" in raw:
        data["robot"] = _section(raw, "robot")   # as given: a named preset stays a preset
        rb = _robot_section(raw)
        robot = robot_geometry(raw)
    if "avoidance" in raw:
        data["avoidance"] = _section(raw, "avoidance")   # as given: derived gains follow later overrides
        _check_clearance(avoidance, robot)
    testbed = _testbed(raw, ctrl, sim, rb, robot, data)
    wheel_limit = None   # rk4 and continuous: the same saturation as the sampled testbed's
    if sim["method"] in ("rk4", "continuous") and rb is not None and rb.get("max_wheel_speed") is not None:
        wheel_limit = WheelLimit(robot=robot, max_wheel_speed=float(rb["max_wheel_speed"]))
    for name in _OWNED_ELSEWHERE:
        if name in raw:
            if not isinstance(raw[name], dict):
                raise InputError(f"[{name}] must be a table; got {raw[name]!r}")
            data[name] = copy.deepcopy(raw[name])
    output = OutputSettings()
    if "output" in raw:
        data["output"] = _section(raw, "output")
        if "formats" in data["output"]:
            output = OutputSettings(formats=check_formats(data["output"]["formats"], "output.formats"))
    data["robots"] = robots
    physics = None
    if sim["method"] == "physics":
        if rb is None:
            raise InputError("simulation.method = 'physics' needs a [robot] table (robot.preset = 'ysr-a-assumed', "
                             "or the dimensions, masses, frictions and motor of docs/physics.md)")
        physics = PhysicsSettings(robot=physical_robot(rb), rate=sim.get("physics_rate", DEFAULTS.physics_rate))
        settings = dataclasses.replace(settings, physics=physics)   # what the method "physics" runs with
    return Scenario(name=top["name"], description=top["description"], source=top["source"],
                    controller=controller, path=path, initial_state=x0, simulation=settings, robot=robot,
                    data=data, testbed=testbed, output=output, physics=physics, wheel_limit=wheel_limit)


def check_formats(formats, where: str, example: str = "['png', 'svg']") -> tuple[str, ...]:
    """The figure formats of a list such as ``["png", "svg"]``: each one of :data:`FIGURE_FORMATS`, at least
    one, none twice; ``where`` names the field and ``example`` shows a valid value in the one-line error."""
    if (isinstance(formats, list | tuple) and formats and all(f in FIGURE_FORMATS for f in formats)
            and len(set(formats)) == len(formats)):
        return tuple(formats)
    got = list(formats) if isinstance(formats, list | tuple) else formats
    raise InputError(f"{where} must list one or more of {', '.join(map(repr, FIGURE_FORMATS))}, each once "
                     f"(e.g. {example}); got {got!r}")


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
        raise InputError(f"avoidance.enabled = true goes with eta1, eta2, eta3 only; law {ctrl['law']} runs "
                         "without it (set avoidance.enabled = false)")
    ctrl.setdefault("velocity_gain", DEFAULT_VELOCITY_GAIN)
    if ctrl["law"] == BaselineLaw.TRACKING:
        for key, value in zip(("kx", "ky", "ktheta"), KANAYAMA_GAINS, strict=True):
            ctrl.setdefault(key, value)
        gains = TrackingGains(kx=ctrl["kx"], ky=ctrl["ky"], ktheta=ctrl["ktheta"],
                              velocity_gain=ctrl["velocity_gain"], theta_reading=ctrl["theta_reading"])
    else:
        ctrl.setdefault("lookahead", DEFAULT_LOOKAHEAD)
        for key, (b, a) in (("frontpoint_k", ("k1", "k0")), ("frontpoint_c", ("c1", "c0"))):
            if key not in ctrl:
                if a not in ctrl or b not in ctrl:
                    raise InputError(f"controller.{key} is required for law frontpoint (1/s), or give "
                                     f"controller.{a} and controller.{b} to match their slowest rate")
                ctrl[key] = _slowest_rate(ctrl[b], ctrl[a])
        gains = FrontPointGains(lookahead=ctrl["lookahead"], k=ctrl["frontpoint_k"], c=ctrl["frontpoint_c"],
                                velocity_gain=ctrl["velocity_gain"])
    return BaselineController(law=BaselineLaw(ctrl["law"]), formation=formation, gains=gains)


def _avoidance(raw: dict, gains: Gains) -> Avoidance | None:
    """``[avoidance]``: None unless ``enabled = true``; gains left out are ``k0 (R - d)`` (radial and
    tangential, the focus at 45 degrees at the detection radius) and braking 1."""
    if "avoidance" not in raw:
        return None
    av = _section(raw, "avoidance")
    if not av["enabled"]:
        return None
    for key, what in (("detection_radius", "metres, at most the formation's smallest desired distance"),
                      ("safety_distance", "metres, centre to centre, at least 2 x robot.radius")):
        if key not in av:
            raise InputError(f"avoidance.{key} is required when avoidance.enabled = true ({what})")
    band = av["detection_radius"] - av["safety_distance"]
    default = gains.k0 * band if band > 0 else 1.0   # a non-positive band is refused by Avoidance itself
    return Avoidance(detection_radius=av["detection_radius"], safety_distance=av["safety_distance"],
                     radial_gain=av.get("radial_gain", default), tangential_gain=av.get("tangential_gain", default),
                     braking_gain=av.get("braking_gain", 1.0))


def _check_clearance(avoidance: Avoidance | None, robot: DifferentialDrive | None) -> None:
    if avoidance is None or robot is None or robot.radius is None:
        return
    if avoidance.safety_distance < 2.0 * robot.radius:
        raise InputError(f"avoidance.safety_distance = {avoidance.safety_distance:g} m is below the contact distance "
                         f"2 x robot.radius = {2.0 * robot.radius:g} m: robots would touch before the field holds "
                         f"them; set avoidance.safety_distance >= {2.0 * robot.radius:g}")


# ---------------------------------------------------------------------------------------------- testbed
def robot_geometry(data: dict) -> DifferentialDrive | None:
    """The :class:`~unimarch.model.unicycle.DifferentialDrive` of a scenario table's ``[robot]`` (explicit
    keys, or a named robot preset), or None when there is none; what a saved run's scenario.toml gives."""
    if not data.get("robot"):
        return None
    rb = _robot_section(data)
    return DifferentialDrive(wheel_radius=float(rb["wheel_radius"]), axle_length=float(rb["axle_length"]),
                             radius=None if rb.get("radius") is None else float(rb["radius"]))


def _robot_section(raw: dict) -> dict:
    """``[robot]``: geometry from the keys or from ``preset`` (explicit keys win), optional limits."""
    rb = with_preset(_section(raw, "robot"))
    missing = [key for key in ("wheel_radius", "axle_length") if key not in rb]
    if missing:
        given = ", ".join(f"robot.{k}" for k in _section(raw, "robot")) or "an empty [robot]"
        raise InputError(f"{given} is not a robot yet: [robot] needs the wheel geometry too, "
                         f"{' and '.join(f'robot.{k}' for k in missing)} (metres), or robot.preset = one of "
                         f"{', '.join(sorted(ROBOT_PRESETS))} (keys you give override the preset's)")
    return rb


def _testbed(raw: dict, ctrl: dict, sim: dict, rb: dict | None, robot, data: dict) -> Testbed | None:
    """The scenario's :class:`~unimarch.sim.testbed.Testbed`, or ``None`` when it asks for no realism."""
    meas = _section(raw, "measurement") if "measurement" in raw else None
    cmd = _section(raw, "command") if "command" in raw else None
    limits = {k: rb[k] for k in ("max_wheel_speed", "max_xi", "max_u") if rb and k in rb}
    if sim["method"] in ("rk4", "continuous"):   # the wheel limit: they integrate it (Scenario.wheel_limit);
        limits.pop("max_wheel_speed", None)   # the controller's xi and u clamps are the sampled loop's only
    dwell = ctrl.get("min_dwell")
    if meas is None and cmd is None and not limits and not dwell and sim.get("seed") is None:
        return None
    asked = [f"[{n}]" for n, v in (("measurement", meas), ("command", cmd)) if v is not None]
    asked += [f"robot.{k}" for k in limits] + (["controller.min_dwell"] if dwell else [])
    asked += ["simulation.seed"] if sim.get("seed") is not None else []
    if sim["method"] not in ("sampled", "physics"):
        raise InputError(f"testbed options ({', '.join(asked)}) are simulated with simulation.method = "
                         f"'sampled' only; got {sim['method']!r} (set simulation.method = 'sampled')")
    if meas is not None:
        data["measurement"] = meas
    if cmd is not None:
        data["command"] = cmd
    return Testbed(measurement=Measurement(**(meas or {})), command=CommandPath(**(cmd or {})), robot=robot,
                   limits=RobotLimits(**limits), min_dwell=float(dwell or 0.0), seed=sim.get("seed") or 0)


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
            raise InputError(f"formation.{extra} does not go with kind = {kind!r}; use kind = "
                             f"{' or '.join(repr(g) for g in goes)}")
    if kind in SHAPES:
        if "spacing" not in form:
            raise InputError(f"formation.spacing is required for kind = {kind!r} (metres between robots)")
        weights = form.get("weights", [1.0, 1.0])
        if len(weights) != 2 or not all(isinstance(w, _NUMBER) and not isinstance(w, bool) for w in weights):
            raise InputError(f"formation.weights must be two numbers [first, second neighbour]; got {weights!r}")
        return Formation.shape(kind, n, form["spacing"], neighbours=form.get("neighbours", "ahead"),
                               weights=tuple(weights))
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
        raise InputError("formation kind = 'graph' needs [[formation.edges]] tables (robot, neighbour, weight, "
                         "offset), one per robot-neighbour link, robots in paper numbering")
    slots = _pairs("formation.slots", form["slots"]) if "slots" in form else None
    if slots is not None and slots.shape[0] != n:
        raise InputError(f"formation.slots must give one [x, y] per robot ({n}, leader included); "
                         f"got {slots.shape[0]}")
    edges, resolved = [], []
    for k, table in enumerate(raw):
        where = f"formation.edges[{k + 1}]"
        if not isinstance(table, dict):
            raise InputError(f"{where} must be a table with robot, neighbour, weight, offset; got {table!r}")
        try:
            e = _section({"formation.edges": table}, "formation.edges")
        except InputError as exc:
            raise InputError(str(exc).replace("formation.edges.", f"{where}.", 1)) from None
        i, j = e["robot"], e["neighbour"]
        for key, value in (("robot", i), ("neighbour", j)):
            if not 1 <= value <= n:
                raise InputError(f"{where}.{key} must be a robot number 1..{n} (paper numbering, [[robots]] "
                                 f"order); got {value}")
        if ("offset" in e) == (slots is not None):
            raise InputError(f"{where} needs an offset [x, y] (desired z_robot - z_neighbour)"
                             if slots is None else
                             f"{where}.offset does not go with formation.slots (offsets come from the slots); "
                             "give one of them")
        if slots is not None:
            e["offset"] = (slots[i - 1] - slots[j - 1]).tolist()
        c = _pairs(f"{where}.offset", [e["offset"]])[0]
        edges.append((i - 1, j - 1, e["weight"], c))
        resolved.append({"robot": i, "neighbour": j, "weight": float(e["weight"]), "offset": [float(x) for x in c]})
    form["edges"] = resolved
    form.pop("slots", None)     # written out as the edges' offsets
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


def apply_override(data: dict, key: str, value: Any) -> dict:
    """Return a copy of scenario ``data`` with dotted ``key`` (e.g. ``controller.k0``) set to ``value``; an
    entry of an array of tables by its 1-based number (``robots.2.x``: robot R2's x)."""
    out = copy.deepcopy(data)
    parts = key.split(".")
    node = out
    for depth, part in enumerate(parts[:-1]):
        if isinstance(node, list):   # an array of tables ([[robots]], [[formation.edges]]): a 1-based number
            if not (part.isdigit() and 1 <= int(part) <= len(node)) or not isinstance(node[int(part) - 1], dict):
                raise InputError(f"--set {key}: {'.'.join(parts[:depth])} has {len(node)} entries; give one by "
                                 f"its number 1..{len(node)}, e.g. {'.'.join(parts[:depth])}.1.{parts[-1]}=...")
            node = node[int(part) - 1]
            continue
        known = part in _SCHEMA or part in _OWNED_ELSEWHERE
        if depth == 0 and part not in node and known and part != "robots" and len(parts) == 2:
            node[part] = {}   # a known optional section not in the file yet (e.g. measurement.latency)
        if isinstance(node.get(part), list) and depth == len(parts) - 2:
            raise InputError(f"--set {key}: {part} is a list of [[{part}]] tables, one per "
                             f"{'robot' if part == 'robots' else 'entry'}; give the entry's number, e.g. "
                             f"{part}.1.{parts[-1]}=... (R1 is 1), or the whole list")
        if isinstance(node.get(part), list):
            node = node[part]
            continue
        if part not in node or not isinstance(node[part], dict):
            raise _unknown("", key, [f"{s}.{k}" for s, keys in _SCHEMA.items()
                                     if s and s not in ("robots", "formation.edges") for k in keys])
        node = node[part]
    node[parts[-1]] = value
    return out


def read_scenario_data(path: str | Path) -> dict:
    """The raw table of a scenario file (TOML, not validated); raises :class:`ScenarioError` if unreadable."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES and path.is_file():
            raise ScenarioError(f"{str(path)!r} is {size / 1e6:.1f} MB; a scenario is at most "
                                f"{MAX_SCENARIO_BYTES // 1_000_000} MB of TOML (a few kB usually)")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{str(path)!r} is not a text file (a scenario is TOML text, UTF-8); "
                            "give a .toml scenario such as `unimarch presets --show paper-4.1` prints") from None
    return parse_toml(text, str(path))


def parse_toml(text: str, where: str) -> dict:
    """``tomllib.loads(text)`` with its failures as one-line :class:`ScenarioError` naming ``where``: invalid
    TOML, and arrays or tables nested too deeply for the parser (which recurses once per level).

    Parameters
    ----------
    text : str
        TOML text.
    where : str
        What the text is (a file name, ``--set x``), named first in the error.

    Returns
    -------
    dict
        The parsed table.

    Raises
    ------
    ScenarioError
        Not valid TOML, or nested more deeply than the parser can follow.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{where}: arrays or tables nested too deeply to read (a scenario nests a few "
                            "levels); flatten the value") from None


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
