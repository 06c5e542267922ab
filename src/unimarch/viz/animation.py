"""Animation of a run: the robots moving along the marching path, as a GIF (always) and an MP4.

Each frame shows the path m(t) (dashed) with the current point m(t) (a star), every robot as an oriented
unicycle with a trail of its last seconds, the formation links, and a time stamp. A robot's body is filled
with its own colour while it runs the marching law and with orange while it is in eta4. Given the robot
radius, robots that touch another (closer than twice the radius) get a red footprint and outline.

The GIF is written with pillow. The MP4 is written with the ffmpeg binary shipped by the pinned
``imageio-ffmpeg`` package (no system-wide install assumed); when that is unavailable the MP4 is skipped
and :func:`write_animation` says so in its return value.

Frames sample the result at ``n = max(2, round(fps * duration))`` instants evenly spaced over
``[t0, t_final]`` (the nearest output sample is drawn, not an interpolation), so the animation plays the
whole run in ``duration`` seconds of wall-clock time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ..atomic import publish, temporary_beside
from ..errors import InputError
from ..sim.result import SimulationResult
from .scene import AnimationScene

__all__ = [
    "DEFAULT_FPS",
    "DEFAULT_DURATION",
    "frame_count",
    "frame_indices",
    "mp4_encoder",
    "write_animation",
]

DEFAULT_FPS = 15
#: Default playback length in seconds (a 20 s run plays at twice real time).
DEFAULT_DURATION = 10.0


def _check(fps, duration) -> tuple[float, float]:
    if not isinstance(fps, int | float) or not np.isfinite(fps) or fps <= 0 or fps > 60:
        raise InputError(f"--fps must be a number in (0, 60]; got {fps!r}")
    if not isinstance(duration, int | float) or not np.isfinite(duration) or duration <= 0 or duration > 600:
        raise InputError(f"--duration must be a playback time in seconds in (0, 600]; got {duration!r}")
    return float(fps), float(duration)


def frame_count(fps: float = DEFAULT_FPS, duration: float = DEFAULT_DURATION) -> int:
    """Number of frames of an animation: ``max(2, round(fps * duration))``."""
    fps, duration = _check(fps, duration)
    return max(2, int(round(fps * duration)))


def frame_indices(result: SimulationResult, fps: float = DEFAULT_FPS, duration: float = DEFAULT_DURATION) -> np.ndarray:
    """Indices into ``result.t`` of the frames (nearest sample to evenly spaced instants)."""
    targets = np.linspace(result.t[0], result.t[-1], frame_count(fps, duration))
    idx = np.clip(np.searchsorted(result.t, targets), 1, result.t.size - 1)
    left_closer = (targets - result.t[idx - 1]) <= (result.t[idx] - targets)
    return np.where(left_closer, idx - 1, idx)


def mp4_encoder() -> str | None:
    """Path of an ffmpeg binary from the ``imageio-ffmpeg`` package, or None when it is not available."""
    try:
        import imageio_ffmpeg

        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError, OSError):
        return None
    return exe if exe and Path(exe).exists() else None


def write_animation(
    result: SimulationResult,
    directory: str | Path,
    *,
    fps: float = DEFAULT_FPS,
    duration: float = DEFAULT_DURATION,
    formats: Sequence[str] = ("gif", "mp4"),
    stem: str = "animation",
    title: str | None = None,
    progress: bool = False,
    on_frame: Callable[[int, int], None] | None = None,
    radius: float | None = None,
) -> dict[str, Path | None]:
    """Render the animation and write ``<stem>.gif`` and ``<stem>.mp4`` into ``directory``.

    ``radius``: the robots' body radius (m, e.g. ``scenario.robot.radius``); with it, robots closer than
    ``2 radius`` to another are marked in each frame (red footprint and outline, see
    :class:`~unimarch.viz.scene.AnimationScene`).

    Returns ``{format: path}``; the MP4's value is None when no encoder is available. Files appear
    atomically (temporary file + rename). ``progress`` shows a rich progress bar on stderr.
    """
    from PIL import Image

    bad = [f for f in formats if f not in ("gif", "mp4")]
    if bad or not formats:
        raise InputError(f"animation formats must be among 'gif', 'mp4'; got {list(formats)!r}")
    directory = Path(directory)
    idx = frame_indices(result, fps, duration)
    out: dict[str, Path | None] = {}
    tmps: dict[str, Path] = {}
    writer = None
    scene = AnimationScene(result, title, radius=radius)
    gif_frames: list = []
    try:
        if "mp4" in formats:
            exe = mp4_encoder()
            if exe is None:
                out["mp4"] = None
            else:
                tmps["mp4"] = temporary_beside(directory / f"{stem}.mp4")
                writer = _mp4_writer(tmps["mp4"], scene.pixels, fps)
        with _progress(progress, len(idx)) as advance:
            for n_done, i in enumerate(idx, start=1):
                rgb = scene.draw(int(i))
                if writer is not None:
                    writer.send(np.ascontiguousarray(rgb))
                if "gif" in formats:
                    gif_frames.append(
                        Image.fromarray(rgb).quantize(
                            colors=96, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
                        )
                    )
                advance()
                if on_frame is not None:
                    on_frame(n_done, len(idx))
        if writer is not None:
            writer.close()
            writer = None
            publish(tmps.pop("mp4"), directory / f"{stem}.mp4")
            out["mp4"] = directory / f"{stem}.mp4"
        if "gif" in formats:
            tmps["gif"] = temporary_beside(directory / f"{stem}.gif")
            _save_gif(tmps["gif"], gif_frames, fps)
            publish(tmps.pop("gif"), directory / f"{stem}.gif")
            out["gif"] = directory / f"{stem}.gif"
    finally:
        scene.close()
        if writer is not None:
            writer.close()
        for tmp in tmps.values():
            tmp.unlink(missing_ok=True)
    return out


def _mp4_writer(file: Path, pixels: tuple[int, int], fps: float):
    """A started imageio-ffmpeg generator that encodes the RGB frames sent to it as H.264 into ``file``."""
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(
        str(file),
        pixels,
        fps=float(fps),
        codec="libx264",
        pix_fmt_out="yuv420p",
        quality=7,
        macro_block_size=1,
        ffmpeg_log_level="error",
    )
    writer.send(None)
    return writer


def _save_gif(file: Path, frames: list, fps: float) -> None:
    """Looping GIF of the quantised frames; delays in whole milliseconds (GIF stores centiseconds)."""
    frames[0].save(
        file,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=int(round(1000.0 / fps)),
        loop=0,
        optimize=False,
        disposal=1,
    )


class _progress:
    """A rich progress bar on stderr (frames rendered and encoded), or nothing."""

    def __init__(self, show: bool, total: int):
        self.show, self.total, self.bar = show, total, None

    def __enter__(self):
        if not self.show:
            return lambda: None
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.bar = Progress(
            TextColumn("  encoding animation"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("frames"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=False,
        )
        self.bar.__enter__()
        task = self.bar.add_task("frames", total=self.total)
        return lambda: self.bar.advance(task)

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)
        return False
