"""The scenario file's schema: every section and key with its type and default, the choices of the
keys that take a name, the text limits, and the checks of one table against it (unknown keys with a
"did you mean", wrong types, values outside their choices), dotted ``--set`` overrides on a raw table, and
the figure formats. What the validated values become (the controller, path, formation, testbed):
:mod:`unimarch.config.scenario`; reading a file: :mod:`unimarch.config.loading`.
"""

from __future__ import annotations

import copy
import math
from typing import Any

from .. import validate
from ..errors import InputError
from ..model.baselines import ALL_LAWS
from ..model.formation import NEIGHBOUR_PATTERNS, SHAPES
from ..model.switching import ANGLE_ERRORS, ETA4_READINGS, THETA_READINGS
from ..sim.methods import METHODS
from ..sim.physics.robot import PHYSICAL_KEYS
from ..sim.settings import DEFAULTS, ENGINES
from ..sim.testbed import COMPENSATIONS, ON_LOSS, ROBOT_PRESETS

__all__ = [
    "SCHEMA",
    "CHOICES",
    "SECTIONS",
    "OWNED_ELSEWHERE",
    "NUMBER",
    "TEXT_LIMITS",
    "MAX_SCENARIO_BYTES",
    "FIGURE_FORMATS",
    "checked_section",
    "checked_value",
    "unknown_key",
    "short_value",
    "check_formats",
    "apply_override",
]

NUMBER = (int, float)

# section -> key -> (expected python types, default); a default of ... means required.
SCHEMA: dict[str, dict[str, tuple[tuple[type, ...], Any]]] = {
    "": {"name": ((str,), "unnamed"), "description": ((str,), ""), "source": ((str,), "")},
    "controller": {
        # k0 .. delta are required by eta1-eta3 (checked in _build); the baselines have their own gains
        "law": ((str,), "eta1"),
        "k0": (NUMBER, None),
        "k1": (NUMBER, None),
        "c0": (NUMBER, None),
        "c1": (NUMBER, None),
        "q0": (NUMBER, None),
        "delta": (NUMBER, None),
        # the baselines (unimarch.model.baselines): front point and Kanayama tracking
        "lookahead": (NUMBER, None),
        "frontpoint_k": (NUMBER, None),
        "frontpoint_c": (NUMBER, None),
        "kx": (NUMBER, None),
        "ky": (NUMBER, None),
        "ktheta": (NUMBER, None),
        "velocity_gain": (NUMBER, None),
        "delta_exit": (NUMBER, None),
        "theta_reading": ((str,), "atan"),
        "eta4_reading": ((str,), "derivative"),
        "angle_error": ((str,), "wrapped"),
        "allow_unstable": ((bool,), False),
        "min_dwell": (NUMBER, None),  # testbed realism: minimum time in eta4 (sampled loop only)
    },
    "simulation": {
        "method": ((str,), DEFAULTS.method),
        "t_final": (NUMBER, ...),
        "output_dt": (NUMBER, DEFAULTS.output_dt),
        "dt": (NUMBER, DEFAULTS.dt),
        "control_period": (NUMBER, DEFAULTS.control_period),
        "rtol": (NUMBER, DEFAULTS.rtol),
        "atol": (NUMBER, DEFAULTS.atol),
        "seed": ((int,), None),
        "engine": ((str,), DEFAULTS.engine),
        "memory_limit": (NUMBER, None),
        "physics_rate": (NUMBER, None),  # method "physics" only (unimarch.sim.physics)
    },
    "formation": {
        "kind": ((str,), "chain"),
        "offsets": ((list,), None),
        "spacing": (NUMBER, None),
        "parents": ((list,), None),
        "edges": ((list,), None),
        "slots": ((list,), None),
        "neighbours": ((str,), None),
        "weights": ((list,), None),
    },
    # one [[formation.edges]] table: robot (paper number) follows neighbour with weight and offset
    "formation.edges": {
        "robot": ((int,), ...),
        "neighbour": ((int,), ...),
        "weight": (NUMBER, 1.0),
        "offset": ((list,), None),
    },
    "robot": {
        "wheel_radius": (NUMBER, None),
        "axle_length": (NUMBER, None),
        "preset": ((str,), None),
        "radius": (NUMBER, None),
        "max_wheel_speed": (NUMBER, None),
        "max_xi": (NUMBER, None),
        "max_u": (NUMBER, None),
        # the rigid-body robot of method "physics" (unimarch.sim.physics.robot); other methods ignore them
        **{k: ((list,) if k == "body_inertia" else NUMBER, None) for k in PHYSICAL_KEYS},
    },
    # testbed realism: see unimarch.sim.testbed
    "measurement": {
        "sigma_x": (NUMBER, 0.0),
        "sigma_y": (NUMBER, 0.0),
        "sigma_theta": (NUMBER, 0.0),
        "camera_rate": (NUMBER, None),
        "latency": (NUMBER, 0.0),
        "drop_probability": (NUMBER, 0.0),
        "compensation": ((str,), "none"),
    },
    "command": {
        "loss_probability": (NUMBER, 0.0),
        "on_loss": ((str,), "hold"),
        "stop_timeout": (NUMBER, 0.0),
        "wheel_lag": (NUMBER, 0.0),
    },
    # collision avoidance (unimarch.model.avoidance): the gains' defaults follow k0 and the band R - d
    "avoidance": {
        "enabled": ((bool,), ...),
        "detection_radius": (NUMBER, None),
        "safety_distance": (NUMBER, None),
        "radial_gain": (NUMBER, None),
        "tangential_gain": (NUMBER, None),
        "braking_gain": (NUMBER, None),
    },
    "robots": {"x": (NUMBER, ...), "y": (NUMBER, ...), "xi": (NUMBER, 0.0), "theta": (NUMBER, 0.0)},
    "output": {"formats": ((list, str), None)},  # a string is refused by check_formats, with the fix
}
#: The scenario's text fields: the most characters each may hold and whether it may span lines. A name is
#: a label (a heading, the slug of the default output directory), never a path.
MAX_SCENARIO_BYTES = 4_000_000  # 1000 robots and 10000 waypoints take well under 1 MB
TEXT_LIMITS = {"name": (200, False), "description": (20_000, True), "source": (1_000, False)}
#: Sections validated by the layer that owns them (``[live]``: unimarch.live.settings), kept here as given.
OWNED_ELSEWHERE = ("live",)
SECTIONS = (
    "controller",
    "path",
    "formation",
    "simulation",
    "robot",
    "robots",
    "measurement",
    "command",
    "avoidance",
    "output",
    *OWNED_ELSEWHERE,
)
#: File formats the figures can be written in (``[output] formats``, ``--formats``).
FIGURE_FORMATS = ("png", "svg", "pdf")
CHOICES = {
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


def short_value(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 40 else text[:37] + "..."


def unknown_key(where: str, key: str, allowed) -> InputError:
    hint = validate.suggest(key, sorted(allowed))
    fix = f"; did you mean {hint!r}?" if hint else f"; allowed keys: {', '.join(sorted(allowed))}"
    name = f"{where}.{key}" if where else key
    return InputError(f"unknown key {name!r}{fix}")


def checked_section(raw: dict, name: str, *, required: bool = True) -> dict:
    schema = SCHEMA[name]
    table = raw.get(name, {}) if name else {k: v for k, v in raw.items() if k not in SECTIONS}
    if not isinstance(table, dict):
        raise InputError(f"[{name}] must be a table; got {table!r}")
    if required and name and name not in raw and any(d is ... for _, d in schema.values()):
        raise InputError(f"the scenario needs a [{name}] table")
    out = {}
    for key, value in table.items():
        if key not in schema:
            allowed = set(schema) | (set(SECTIONS) if not name else set())
            raise unknown_key(name, key, allowed)
        out[key] = checked_value(name, key, value, schema[key][0])
    for key, (_, default) in schema.items():
        if key not in out:
            if default is ...:
                raise InputError(f"{name}.{key} is required" if name else f"{key} is required")
            if default is not None:
                out[key] = default
    return out


def checked_value(section: str, key: str, value, types):
    where = f"{section}.{key}" if section else key
    if isinstance(value, bool) and bool not in types:
        raise InputError(f"{where} must be a number; got {value!r}")
    if not isinstance(value, types):
        kind = "a number" if types == NUMBER else ("true or false" if types == (bool,) else types[0].__name__)
        hint = ""
        if types[0] is list and isinstance(value, dict):  # [x] written where [[x]] (an array of tables) is meant
            hint = f" (write [[{where}]], with double brackets, once per entry)"
        raise InputError(f"{where} must be {kind}; got {value!r}{hint}")
    if types == NUMBER and not math.isfinite(value):
        raise InputError(f"{where} must be a finite number; got {value!r}")
    choices = CHOICES.get((section, key))
    if choices and value not in choices:
        fix = validate.did_you_mean(value, choices)
        raise InputError(f"{where} must be one of {', '.join(map(repr, choices))}; got {value!r}{fix}")
    return value


def check_formats(formats, where: str, example: str = "['png', 'svg']") -> tuple[str, ...]:
    """The figure formats of a list such as ``["png", "svg"]``: each one of :data:`FIGURE_FORMATS`, at least
    one, none twice; ``where`` names the field and ``example`` shows a valid value in the one-line error."""
    if (
        isinstance(formats, list | tuple)
        and formats
        and all(f in FIGURE_FORMATS for f in formats)
        and len(set(formats)) == len(formats)
    ):
        return tuple(formats)
    got = list(formats) if isinstance(formats, list | tuple) else formats
    raise InputError(
        f"{where} must list one or more of {', '.join(map(repr, FIGURE_FORMATS))}, each once "
        f"(e.g. {example}); got {got!r}"
    )


def apply_override(data: dict, key: str, value: Any) -> dict:
    """Return a copy of scenario ``data`` with dotted ``key`` (e.g. ``controller.k0``) set to ``value``; an
    entry of an array of tables by its 1-based number (``robots.2.x``: robot R2's x)."""
    out = copy.deepcopy(data)
    parts = key.split(".")
    node = out
    for depth, part in enumerate(parts[:-1]):
        if isinstance(node, list):  # an array of tables ([[robots]], [[formation.edges]]): a 1-based number
            if not (part.isdigit() and 1 <= int(part) <= len(node)) or not isinstance(node[int(part) - 1], dict):
                raise InputError(
                    f"--set {key}: {'.'.join(parts[:depth])} has {len(node)} entries; give one by "
                    f"its number 1..{len(node)}, e.g. {'.'.join(parts[:depth])}.1.{parts[-1]}=..."
                )
            node = node[int(part) - 1]
            continue
        known = part in SCHEMA or part in OWNED_ELSEWHERE
        if depth == 0 and part not in node and known and part != "robots" and len(parts) == 2:
            node[part] = {}  # a known optional section not in the file yet (e.g. measurement.latency)
        if isinstance(node.get(part), list) and depth == len(parts) - 2:
            raise InputError(
                f"--set {key}: {part} is a list of [[{part}]] tables, one per "
                f"{'robot' if part == 'robots' else 'entry'}; give the entry's number, e.g. "
                f"{part}.1.{parts[-1]}=... (R1 is 1), or the whole list"
            )
        if isinstance(node.get(part), list):
            node = node[part]
            continue
        if part not in node or not isinstance(node[part], dict):
            raise unknown_key(
                "",
                key,
                [
                    f"{s}.{k}"
                    for s, keys in SCHEMA.items()
                    if s and s not in ("robots", "formation.edges")
                    for k in keys
                ],
            )
        node = node[part]
    node[parts[-1]] = value
    return out
