"""The on-disk kernel cache, keyed by the kernel sources themselves, and the decorators every kernel uses.

numba keys a cached function by its own source file only. A kernel that inlines a law piece from another
file (every kernel here does) would keep its old machine code after that piece changed. So the cache lives
in a directory named after a sha256 of every source file of this package (read as text, not imported)
and of the values the kernels take from outside it (:data:`.layout.OUTSIDE_VALUES`): any edit of a
kernel source gives a new directory, and everything compiles afresh. The directory is
``$NUMBA_CACHE_DIR/unimarch-kernels-<hash>`` when the user sets ``NUMBA_CACHE_DIR``, else
``$XDG_CACHE_HOME/unimarch/kernels-<hash>`` (``~/.cache`` without ``XDG_CACHE_HOME``), which works for
read-only installs too. Directories of other hashes not used for :data:`PRUNE_AFTER_DAYS` are removed.

:func:`compiled` sets numba's ``CACHE_DIR`` only while it creates a dispatcher (numba fixes a function's
cache location then), so other numba users in the process keep theirs.

Whether a kernel is in the cache is numba's own question (its index also depends on the source files'
stamps, the signature, the numba version and the CPU), answered when the kernel is first called: numba
compiles only on a miss, and announces that with its ``numba:compile`` event. The listener registered
here passes each entry kernel's first such event (and the first of any other unimarch function) to
:func:`.notice.announce`, which prints
:func:`first_compile_message` where :func:`unimarch.sim.kernels.compile_notice` is active.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

import numba
import numba.core.compiler
from numba.core import event

from . import inlining, notice
from .layout import OUTSIDE_VALUES

__all__ = [
    "SOURCE_HASH",
    "CACHE_DIR",
    "CACHE_ENABLED",
    "OPTIONS",
    "ENTRY_KERNELS",
    "compiled",
    "inline",
    "source_hash",
    "prepare",
    "cache_root",
    "first_compile_message",
]

#: numba options of every kernel (the numpy error model: a division by zero gives inf/nan, never raises;
#: fused multiply-adds allowed)
OPTIONS = {"error_model": "numpy", "nogil": True, "fastmath": {"contract"}}
#: kernel cache directories of other source versions unused for this long are removed
PRUNE_AFTER_DAYS = 30
_PACKAGE = Path(__file__).resolve().parent
_LOCK = threading.Lock()
_TOP_PACKAGE = __package__.split(".")[0] + "."

#: The kernels a run calls first, what each computes and about how many seconds it takes to compile into an
#: empty cache (2-core shared VM, numba 0.68, CPU seconds of the compile, rounded; docs/performance.md, "Issue
#: 23, seventh session"). A kernel's compiled callees compile with it; a run needs one of these (a sweep: one per
#: method and family).
ENTRY_KERNELS = {
    # not measured again: run.py --compile builds this right-hand side without calling it (0.3 s)
    "closed_loop_rhs": ("the continuous method's right-hand side", 3),
    # CPU seconds of each compile into an empty cache, one process each: an A-B of these sources against the
    # session's start (37bfd06), 2026-12-25 14:56-15:00, load 1.0 (docs/performance.md, "Issue 23, seventh
    # session"; this machine's speed varies by ~1.3x within a day: read them as about)
    "rk4_run": ("the RK4 method", 8),
    "sampled_run": ("the sampled-data method", 10),
    # a batch of scalar runs calls these on threads (unimarch.sim.run_threads; no kernel of its own)
    "rk4_blocks": ("SIMD blocks of RK4 runs", 14),
    "robot_lanes_rk4": ("RK4 runs of a large formation", 9),
    "graph_rk4_run": ("the RK4 method on a formation graph", 10),
    "graph_sampled_run": ("the sampled-data method on a formation graph", 11),
    # the same from metrics.SWEEP_FROM robots (the closest pair by the sweep; in one kernel with the all-pairs
    # loop behind `if sweep is None` they took 28-57 CPU-s)
    "rk4_run_swept": ("the RK4 method on a large formation", 10),
    "sampled_run_swept": ("the sampled-data method on a large formation", 10),
    "graph_rk4_run_swept": ("the RK4 method on a large formation graph", 10),
    "graph_sampled_run_swept": ("the sampled-data method on a large formation graph", 10),
    # the live controller's, compiled during its warm-up, before it reports ready (about 6 s wall for both)
    "hosted_laws": ("the live controller's laws", 5),
    "hosted_modes": ("the live controller's rule (16)", 1),
    "agent_command": ("one robot's compiled control step", 5),
    # the physics plant's servos and skid drag between two MuJoCo steps
    "servo_step": ("the physics plant's wheel servos", 1),
}


def source_hash(package: Path = _PACKAGE) -> str:
    """sha256 (hex) of every ``*.py`` file of the kernel package (names and bytes) and of the outside values."""
    h = hashlib.sha256()
    for path in sorted(package.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    h.update(repr(sorted(OUTSIDE_VALUES.items())).encode())
    return h.hexdigest()


def cache_root() -> tuple[Path, str]:
    """The folder that holds the kernel cache directories, and the prefix of their names."""
    user = os.environ.get("NUMBA_CACHE_DIR")
    if user:
        return Path(user), "unimarch-kernels-"
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "unimarch", "kernels-"


def prepare(directory: Path) -> bool:
    """Create ``directory`` (and mark it used now); False where it cannot be written."""
    try:
        fresh = not directory.exists()
        directory.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=directory).close()
        os.utime(directory)
    except OSError:
        return False
    if fresh:
        _prune(directory)
    return True


def _prune(keep: Path) -> None:
    cutoff = time.time() - PRUNE_AFTER_DAYS * 86400
    prefix = keep.name[: keep.name.rindex("-") + 1]
    for other in keep.parent.glob(prefix + "*"):
        try:
            if other != keep and other.is_dir() and other.stat().st_mtime < cutoff:
                shutil.rmtree(other, ignore_errors=True)
        except OSError:
            pass


inlining.install()  # before any kernel compiles: numba's inliner without its scope copies per block
SOURCE_HASH = source_hash()
_root, _prefix = cache_root()
#: where this version of the kernel sources is cached
CACHE_DIR = _root / f"{_prefix}{SOURCE_HASH[:20]}"
#: False where CACHE_DIR cannot be written: kernels then compile in every process (never a stale cache)
CACHE_ENABLED = prepare(CACHE_DIR)


class _ScalarLoops(numba.core.compiler.Compiler):
    """numba's compiler with LLVM's loop vectoriser off while it runs (numba reads the setting when it
    builds each pass pipeline, under its compiler lock; callees compiled meanwhile are compiled so too).
    The cache key does not hold the setting: a function always compiles with the one its decorator gives."""

    def _compile_core(self):
        saved = numba.config.LOOP_VECTORIZE
        numba.config.LOOP_VECTORIZE = 0
        try:
            return super()._compile_core()
        finally:
            numba.config.LOOP_VECTORIZE = saved


def compiled(fn=None, vectorize=True, **options):
    """``numba.njit`` with :data:`OPTIONS`, cached in :data:`CACHE_DIR`: ``@compiled``, ``@compiled(parallel=True)``
    (an option given here replaces the one of :data:`OPTIONS`); ``vectorize=False`` compiles the function with
    LLVM's loop vectoriser off (:class:`_ScalarLoops`)."""

    def decorate(f):
        with _LOCK:
            saved = numba.config.CACHE_DIR
            numba.config.CACHE_DIR = str(CACHE_DIR)
            try:
                extra = {} if vectorize else {"pipeline_class": _ScalarLoops}
                return numba.njit(cache=CACHE_ENABLED, **{**OPTIONS, **options, **extra})(f)
            finally:
                numba.config.CACHE_DIR = saved

    return decorate if fn is None else decorate(fn)


def first_compile_message(kernel: str, directory: Path | None = None, enabled: bool | None = None) -> str:
    """The line said before ``kernel`` compiles: what, how long it took here, and that it happens once
    (or, where the cache cannot be written, that it happens in every process)."""
    directory = CACHE_DIR if directory is None else directory
    enabled = CACHE_ENABLED if enabled is None else enabled
    role, seconds = ENTRY_KERNELS.get(kernel, (None, None))
    what = f"the numba kernel of {role} ({kernel})" if role else f"numba kernel {kernel}"
    took = f"about {seconds} s" if seconds else "seconds to a minute"
    if not enabled:
        return (
            f"compiling {what}, {took}, in every run: the kernel cache {directory} cannot be written "
            "(set NUMBA_CACHE_DIR to a writable folder)"
        )
    return f"first run: compiling {what}, {took}, once per installation (cached in {directory})"


class _CompileListener(event.Listener):
    """Passes numba's compile events (cache misses) of unimarch's functions to :func:`compile_notice`: these
    kernels and any numba function elsewhere in the package; numba's own internal ones only compile inside them."""

    def on_start(self, ev):
        fn = getattr((ev.data or {}).get("dispatcher"), "py_func", None)
        if fn is not None and getattr(fn, "__module__", "").startswith(_TOP_PACKAGE):
            name = fn.__name__  # each entry kernel once; its compiled callees compile within its notice
            notice.announce(lambda: first_compile_message(name), name if name in ENTRY_KERNELS else None)

    def on_end(self, ev):
        pass


event.register("numba:compile", _CompileListener())


def inline(fn):
    """A piece inlined into its callers at numba-IR level: no call, no reference counting of its arrays."""
    return compiled(fn, inline="always")
