"""``unimarch animate --view 3d``: a saved run rendered by MuJoCo's off-screen renderer, as a GIF.

The robots are the rigid bodies of :mod:`unimarch.sim.physics.mjcf` (a physics run's own robot; for a
kinematic run, bodies of its ``[robot]`` geometry, or the assumed YSR-A's when it has none) placed at the
recorded poses frame by frame; the marching point m(t) is a black marker and each robot leaves a trail.
Rendering needs an OpenGL context without a screen: EGL (``MUJOCO_GL=egl``, the default here) or OSMesa
(``MUJOCO_GL=osmesa``). Where neither works the command stops with exit code 2 naming what to install.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..atomic import publish, temporary_beside
from ..errors import InputError
from ..extras import require
from ..sim.physics.mjcf import chassis_geom, robot_mjcf
from ..sim.physics.robot import PHYSICAL_PRESETS, PhysicalRobot, physical_robot
from ..sim.result import SimulationResult

__all__ = ["write_animation_3d", "display_robot", "RENDERER_HELP"]

#: What to install when no headless OpenGL context can be made.
RENDERER_HELP = (
    "`animate --view 3d` needs MuJoCo's off-screen renderer: install EGL (Debian: apt-get install "
    "libegl1 libegl-mesa0 libgl1) or OSMesa (apt-get install libosmesa6, then MUJOCO_GL=osmesa)"
)

_SCENE = """
  <visual><headlight ambient=".3 .3 .3" diffuse=".35 .35 .35"/><global offwidth="{w}" offheight="{h}"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".92 .92 .9" rgb2=".82 .84 .82" width="256" height="256"/>
    <material name="floor" texture="grid" texrepeat="20 20"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" diffuse=".35 .35 .35"/>"""


def display_robot(scenario: dict) -> tuple[PhysicalRobot, str]:
    """The bodies to draw for a saved scenario table and where they come from.

    Parameters
    ----------
    scenario : dict
        The run's ``scenario.toml``.

    Returns
    -------
    (PhysicalRobot, str)
        A physics run's own robot; a kinematic run's ``[robot]`` geometry on the assumed YSR-A's other values
        (the wheel narrowed to fit its footprint); else the assumed YSR-A.
    """
    table = dict(scenario.get("robot") or {})
    if scenario.get("simulation", {}).get("method") == "physics":
        return physical_robot(table), "the run's physical robot"
    base = dict(PHYSICAL_PRESETS["ysr-a-assumed"][0])
    if not {"wheel_radius", "axle_length"} <= set(table) and "preset" not in table:
        return PhysicalRobot(**base), "the assumed YSR-A (the run has no [robot])"
    from ..config.scenario import robot_geometry

    drive = robot_geometry(scenario)
    radius = drive.radius or max(base["radius"], drive.axle_length / 2 + 0.004, drive.wheel_radius * 1.2)
    base.update(
        wheel_radius=drive.wheel_radius,
        axle_length=drive.axle_length,
        radius=radius,
        wheel_width=min(base["wheel_width"], 2 * (radius - drive.axle_length / 2)),
        body_height=max(base["body_height"], 2 * drive.wheel_radius),
        com_offset=0.0,
    )
    return PhysicalRobot(**base), "bodies of the run's [robot] geometry"


def _renderer(mujoco, model, width: int, height: int):
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # no GL library, no device: the one-line error names what to install
        raise InputError(
            f"{RENDERER_HELP} ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None


def _add_marker(mujoco, scene, pos, size: float, rgba) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(
        scene.geoms[scene.ngeom],
        mujoco.mjtGeom.mjGEOM_SPHERE,
        np.array([size, size, size]),
        np.asarray(pos, float),
        np.eye(3).ravel(),
        np.asarray(rgba, np.float32),
    )
    scene.ngeom += 1


def write_animation_3d(
    result: SimulationResult,
    directory: str | Path,
    robot: PhysicalRobot,
    *,
    fps: float,
    duration: float,
    stem: str = "animation_3d",
    width: int = 640,
    height: int = 400,
) -> Path:
    """Render ``result`` with MuJoCo and write ``directory/<stem>.gif`` atomically.

    Parameters
    ----------
    result : SimulationResult
        Any run (its poses are drawn; nothing is simulated).
    directory : str or Path
        Where the GIF goes.
    robot : PhysicalRobot
        The bodies to draw (:func:`display_robot`).
    fps, duration : float
        Frames per second and playback length, as for the 2-D animation.
    stem : str
        File name without ``.gif``.
    width, height : int
        Pixels.

    Returns
    -------
    Path
        The GIF.

    Raises
    ------
    InputError
        No headless OpenGL context (:data:`RENDERER_HELP`); MuJoCo missing names ``unimarch[physics]``.
    """
    os.environ.setdefault("MUJOCO_GL", "egl")
    mujoco = require("mujoco", "`animate --view 3d`")
    from matplotlib.colors import to_rgba
    from PIL import Image

    from .animation import frame_indices
    from .style import robot_colors

    n = result.n
    xml = robot_mjcf(robot, n, 0.002).replace("\n  <worldbody>", _SCENE.format(w=width, h=height), 1)
    xml = xml.replace(
        '<geom name="floor" type="plane" size="0 0 1"',
        '<geom name="floor" type="plane" size="0 0 1" material="floor"',
        1,
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    renderer = _renderer(mujoco, model, width, height)
    q = data.qpos.reshape(n, 6)
    xy = result.states[..., :2]
    lo, hi = xy.reshape(-1, 2).min(axis=0), xy.reshape(-1, 2).max(axis=0)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = [*(0.5 * (lo + hi)), 0.0]
    camera.distance = 1.1 * float(max(np.max(hi - lo), 0.3)) + 0.2
    camera.azimuth, camera.elevation = -90.0, -55.0
    colors = [np.array(to_rgba(c)) for c in robot_colors(n)]
    for k in range(n):  # each chassis in its robot's colour, as in the 2-D figures
        model.geom_rgba[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, chassis_geom(k))] = [*colors[k][:3], 0.85]
    idx = frame_indices(result, fps, duration)
    frames = []
    for i in idx:
        q[:] = 0.0
        q[:, 0], q[:, 1], q[:, 3] = xy[i, :, 0], xy[i, :, 1], result.states[i, :, 3]
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera)
        scene = renderer.scene
        m = result.path[i, 0]
        _add_marker(mujoco, scene, [m[0], m[1], 0.01], 0.012, [0, 0, 0, 1])
        trail = np.unique(np.linspace(max(0, i - 2000), i, 60).astype(int))  # the last 2000 samples
        for k in range(n):
            for j in trail:
                _add_marker(mujoco, scene, [xy[j, k, 0], xy[j, k, 1], 0.002], 0.004, colors[k])
        frames.append(Image.fromarray(renderer.render()))
    renderer.close()
    target = Path(directory) / f"{stem}.gif"
    tmp = temporary_beside(target)
    try:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
        publish(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return target
