"""``unimarch animate RUN_DIR``: a GIF (and MP4) of a saved run."""

from __future__ import annotations

import click

__all__ = ["animate"]


@click.command()
@click.argument("run_dir", metavar="RUN_DIR")
@click.option("--fps", type=float, default=None, help="Frames per second (default 15).")
@click.option(
    "--duration",
    type=float,
    default=None,
    help="Playback length in seconds; the whole run is shown in this time (default 10).",
)
@click.option(
    "--view",
    type=click.Choice(["2d", "3d"]),
    default="2d",
    show_default=True,
    help="3d: animation_3d.gif of the robots as MuJoCo bodies (needs unimarch[physics] and a headless "
    "OpenGL: EGL or OSMesa).",
)
def animate(run_dir, fps, duration, view):
    """Write animation.gif (and animation.mp4) of RUN_DIR from its result.npz and update report.html."""
    from ..study.render import (
        defaults_of_animation,
        open_run_directory,
        read_result,
        read_saved_scenario,
        reproduction_animations,
        reproduction_results,
        robot_from_scenario,
    )
    from ..viz.animation import frame_count, mp4_encoder

    path, is_repro = open_run_directory(run_dir)
    fps, duration = defaults_of_animation(fps, duration)
    frames = frame_count(fps, duration)
    if view == "3d":
        _animate_3d(path, is_repro, fps, duration, frames)
        return
    if is_repro:
        from ..viz.reproduction_report import write_reproduction_report

        results, robot43 = reproduction_results(path)
        reproduction_animations(path, results, fps, duration, progress=True, robot43=robot43)
        write_reproduction_report(path)
        stems = ["animation_sec_4_1", "animation_sec_4_3"]
    else:
        from ..viz.animation import write_animation
        from ..viz.report import write_run_report

        robot = robot_from_scenario(read_saved_scenario(path))
        write_animation(
            read_result(path / "result.npz"),
            path,
            fps=fps,
            duration=duration,
            progress=True,
            radius=None if robot is None else robot.radius,
        )
        write_run_report(path)
        stems = ["animation"]
    kinds = "gif, mp4" if mp4_encoder() else "gif (no MP4 encoder available: install imageio-ffmpeg)"
    click.echo(
        f"wrote {', '.join(f'{path}/{s}' for s in stems)} ({kinds}; {frames} frames at {fps:g} fps) "
        f"and {path}/report.html"
    )


def _animate_3d(path, is_repro: bool, fps: float, duration: float, frames: int) -> None:
    """``--view 3d``: the run's robots as MuJoCo bodies, rendered off-screen into animation_3d.gif."""
    from ..errors import InputError
    from ..study.render import read_result, read_saved_scenario
    from ..viz.animation3d import display_robot, write_animation_3d

    if is_repro:
        raise InputError(
            f"--view 3d draws one run; give one of the reproduction's run directories, e.g. {path / 'sec_4_3'}"
        )
    robot, source = display_robot(read_saved_scenario(path))
    out = write_animation_3d(read_result(path / "result.npz"), path, robot, fps=fps, duration=duration)
    click.echo(f"wrote {out} ({frames} frames at {fps:g} fps; {source})")
