"""The proximity section of the reports: the flag when robots touch, the table of the closest approach and
contacts, and where the robot radius comes from."""

from __future__ import annotations

import json

from .html import esc, format_value

__all__ = [
    "contact_flag",
    "proximity_rows",
    "proximity_cell_class",
    "proximity_section",
    "proximity_note",
    "radius_source_of",
]


def radius_source_of(sc: dict):
    """Where the saved scenario's robot radius comes from (:func:`unimarch.viz.contacts.radius_source`)."""
    from .contacts import radius_source

    robot = sc.get("robot")
    return radius_source(robot if isinstance(robot, dict) else None)


def _pair(names) -> str:
    return "–".join(str(n) for n in names) if names else "—"


def _seconds(value) -> str:
    return "—" if value is None else f"{value:.4g} s"


def contact_flag(near: dict, where: str = "") -> str:
    """The report's flag when robots touch (``near``: ``metrics.json``'s ``proximity``), else ``""``."""
    if not near.get("contact"):
        return ""
    return (
        f'<div class="contact" role="alert" data-contact="yes"><strong>&#9888; Robots touch{esc(where)}.</strong> '
        f"{esc(' and '.join(near.get('first_contact_pair') or []))} come closer than 2&nbsp;&times;&nbsp;radius = "
        f"{near['contact_distance']:g} m at t = {near['first_contact_t']:.4g} s; robots are closer than that for "
        f"{near['time_in_contact']:.4g} s in all; the closest approach is {near['min_distance']:.4g} m "
        f"({esc(_pair(near.get('min_distance_pair')))} at t = {near['min_distance_t']:.4g} s). The marching "
        "laws do not keep robots apart: see the <code>[avoidance]</code> options (docs/avoidance.md) or the "
        "formation's offsets.</div>"
    )


def proximity_rows(near: dict, source) -> list[tuple[str, str, str, str]]:
    """``(label, shown, data-key, exact JSON)`` rows of a run's proximity; ``source`` its radius source."""

    def exact(key):
        return json.dumps(near.get(key), allow_nan=True)

    has_radius = "radius" in near
    if not near:
        verdict = "not recorded (metrics.json written before proximity was reported: re-run)"
    elif not has_radius:
        verdict = "not assessed: no robot radius"
    else:
        verdict = "TOUCH" if near.get("contact") else "no contact"
    rows = [
        ("contact", verdict, "contact", exact("contact")),
        (
            "closest approach (centre to centre)",
            format_value(near.get("min_distance")) + " m" if near.get("min_distance") is not None else "—",
            "min_distance",
            exact("min_distance"),
        ),
        ("closest pair", _pair(near.get("min_distance_pair")), "min_distance_pair", exact("min_distance_pair")),
        ("at time", _seconds(near.get("min_distance_t")), "min_distance_t", exact("min_distance_t")),
        (
            "robot radius",
            source.describe() if has_radius else "not given: contacts are not assessed",
            "radius",
            exact("radius"),
        ),
        (
            "contact distance 2 radius",
            f"{near['contact_distance']:g} m" if has_radius else "—",
            "contact_distance",
            exact("contact_distance"),
        ),
        (
            "time closer than 2 radius",
            _seconds(near.get("time_in_contact")) if has_radius else "—",
            "time_in_contact",
            exact("time_in_contact"),
        ),
        (
            "first contact",
            (
                f"{_pair(near.get('first_contact_pair'))} at t = {near['first_contact_t']:.4g} s"
                if near.get("contact")
                else ("never" if has_radius else "—")
            ),
            "first_contact_t",
            exact("first_contact_t"),
        ),
    ]
    return rows


_NUMERIC_ROWS = ("min_distance", "min_distance_t", "contact_distance", "time_in_contact")


def proximity_cell_class(key: str, near: dict) -> str:
    """``num`` for numbers; the contact verdict red (``touch``) or green (``clear``)."""
    classes = ["num"] if key in _NUMERIC_ROWS else []
    if key == "contact" and "radius" in near:
        classes.append("touch" if near.get("contact") else "clear")
    return " ".join(classes)


def proximity_section(metrics: dict, sc: dict) -> str:
    """A run report's proximity section: the flag when robots touch, the table, where the radius is from."""
    near = metrics.get("proximity") or {}
    source = radius_source_of(sc)
    rows = proximity_rows(near, source)
    body = ['<h2 id="proximity">Proximity and contacts</h2>']  # the flag itself is at the top of the page
    cells = []
    for label, shown, key, exact in rows:
        cells.append(
            f'<tr><th scope="row">{esc(label)}</th><td class="{proximity_cell_class(key, near)}" '
            f'data-key="{esc(key)}" data-value="{esc(exact)}">{esc(shown)}</td></tr>'
        )
    body.append(
        f'<table class="proximity" data-contact="{_contact_state(near)}"><tbody>{"".join(cells)}</tbody></table>'
    )
    body.append(proximity_note([("", near, source)]))
    return "".join(body)


def _contact_state(near: dict) -> str:
    return "yes" if near.get("contact") else ("no" if "radius" in near else "unknown")


def proximity_note(runs: list[tuple[str, dict, object]]) -> str:
    """What the numbers mean; for a run without a radius its closest approach against the assumed YSR-A
    footprint, for an assumed radius the assumption. ``runs``: ``(name, proximity, radius source)``."""
    from ..sim.testbed import ROBOT_PRESETS

    text = (
        "Distances are between the robots' controlled points z (the wheel axis' midpoints), at the "
        "simulation's own points; two robots touch when they are closer than twice the radius of the disc "
        "that holds a robot's body."
    )
    assumed = ROBOT_PRESETS["ysr-a-assumed"].radius
    named = len(runs) > 1
    for name, near, source in runs:
        where = f" ({name})" if named else ""
        if "radius" not in near and near.get("min_distance") is not None:
            side = "below" if near["min_distance"] < 2 * assumed else "above"
            text += (
                f" Without a radius{where}: for comparison only, the paper's YSR-A robots with the ASSUMED "
                f"radius {assumed:g} m would touch below {2 * assumed:g} m, and the closest approach is "
                f"{side} that."
            )
        elif source.assumed:
            text += f" The radius{where} is an assumption: {source.note}."
    return f"<p>{esc(text)}</p>"
