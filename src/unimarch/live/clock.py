"""Clocks of the live loop: absolute deadlines on CLOCK_MONOTONIC, stamps on CLOCK_REALTIME.

Message stamps and the shared start time are wall-clock nanoseconds (CLOCK_REALTIME, as ROS 2 stamps
them), so processes and machines agree on them when their clocks are synchronised (chrony/NTP in a lab;
one clock on one machine). Deadlines are kept on CLOCK_MONOTONIC, which never jumps: a process converts the
shared start time once, at start-up, with :class:`ClockMap`, then sleeps until ``t0 + k T`` with
``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)``, so lateness never accumulates.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import time
from dataclasses import dataclass

import numpy as np

__all__ = ["ClockMap", "sleep_until", "percentiles"]

_CLOCK_MONOTONIC, _TIMER_ABSTIME = 1, 1


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _load_nanosleep():
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.clock_nanosleep
        fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
        fn.restype = ctypes.c_int
        return fn
    except (OSError, AttributeError):
        return None


_NANOSLEEP = _load_nanosleep()


def sleep_until(deadline_ns: int) -> None:
    """Sleep until ``time.monotonic_ns() >= deadline_ns`` (absolute; returns at once if it has passed)."""
    if _NANOSLEEP is None:
        remaining = deadline_ns - time.monotonic_ns()
        if remaining > 0:
            time.sleep(remaining / 1e9)
        return
    ts = _Timespec(deadline_ns // 1_000_000_000, deadline_ns % 1_000_000_000)
    while _NANOSLEEP(_CLOCK_MONOTONIC, _TIMER_ABSTIME, ctypes.byref(ts), None) == 4:  # EINTR: a signal
        if time.monotonic_ns() >= deadline_ns:
            return


@dataclass(frozen=True)
class ClockMap:
    """``realtime_ns - monotonic_ns`` measured once (the tightest of a few readings)."""

    offset_ns: int

    @classmethod
    def measure(cls) -> ClockMap:
        best = None
        for _ in range(5):
            a = time.monotonic_ns()
            r = time.time_ns()
            b = time.monotonic_ns()
            if best is None or b - a < best[0]:
                best = (b - a, r - (a + b) // 2)
        return cls(best[1])

    def to_monotonic(self, realtime_ns: int) -> int:
        return int(realtime_ns) - self.offset_ns

    def to_realtime(self, monotonic_ns: int) -> int:
        return int(monotonic_ns) + self.offset_ns


def percentiles(values, scale: float = 1.0) -> dict:
    """``{"p50", "p99", "max", "count"}`` of ``values`` times ``scale`` (None when there are none)."""
    arr = np.asarray(values, dtype=float).ravel()
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"p50": None, "p99": None, "max": None, "count": 0}
    return {
        "p50": float(np.percentile(arr, 50) * scale),
        "p99": float(np.percentile(arr, 99) * scale),
        "max": float(arr.max() * scale),
        "count": int(arr.size),
    }
