"""Private network namespaces: run DDS where it can reach nothing but itself.

Even with a loopback-only configuration a DDS participant may send multicast probes and IGMP packets.
Demos, tests and CI therefore run the whole live loop in a fresh network namespace (``unshare --net``)
whose only interface is ``lo``, brought up by ``ip link set lo up``; every process of the run is in it and
the namespace disappears with them. As root ``unshare --net`` suffices; otherwise an unprivileged user
namespace (``--user --map-root-user``) is tried. Nothing falls back to the host network.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess

from ..errors import InputError

__all__ = [
    "MARKER",
    "private_network_prefix",
    "private_network_available",
    "exec_in_private_network",
    "run_in_private_network",
]

#: Set in the environment of a process re-executed inside a private namespace.
MARKER = "UNIMARCH_PRIVATE_NETWORK"
_UP = 'ip link set lo up && exec "$@"'


def _candidates() -> list[list[str]]:
    plain = ["unshare", "--net"]
    user = ["unshare", "--user", "--map-root-user", "--net"]
    return [plain, user] if os.geteuid() == 0 else [user, plain]


@functools.cache
def _working_prefix() -> tuple[tuple[str, ...] | None, str]:
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return None, f"the {tool!r} command is not installed (util-linux / iproute2)"
    reasons = []
    for unshare in _candidates():
        cmd = [*unshare, "sh", "-c", _UP, "sh", "true"]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=20)
        except (OSError, subprocess.TimeoutExpired) as exc:
            reasons.append(f"{' '.join(unshare)}: {exc}")
            continue
        if done.returncode == 0:
            return tuple(unshare), ""
        reasons.append(f"{' '.join(unshare)}: {done.stderr.strip() or f'exit {done.returncode}'}")
    return None, "cannot create a private network namespace (" + "; ".join(reasons) + ")"


def private_network_available() -> tuple[bool, str]:
    """``(True, "")`` if this user can create a network namespace, else ``(False, reason)``."""
    prefix, reason = _working_prefix()
    return prefix is not None, reason


def private_network_prefix() -> list[str]:
    """The command prefix that runs ``argv`` in a fresh namespace with ``lo`` up: ``[*prefix, *argv]``.

    Raises :class:`InputError` when no namespace can be created (with the reason).
    """
    prefix, reason = _working_prefix()
    if prefix is None:
        raise InputError(
            f"--private-network: {reason}; run as root (or allow user namespaces), or leave "
            "the option out to use the host network"
        )
    return [*prefix, "sh", "-c", _UP, "sh"]


def exec_in_private_network(argv: list[str]) -> None:
    """Replace this process by ``argv`` run in a fresh private network namespace (does not return).

    The process keeps its pid through ``unshare`` and ``sh -c 'exec ...'``, so signals sent to it reach
    the re-executed program directly.
    """
    cmd = private_network_prefix() + list(argv)
    os.environ[MARKER] = "1"
    os.execvp(cmd[0], cmd)


def run_in_private_network(argv: list[str], **kwargs) -> subprocess.CompletedProcess:
    """``subprocess.run(argv, **kwargs)`` inside a fresh private network namespace (for tests, benchmarks)."""
    env = dict(kwargs.pop("env", None) or os.environ)
    env[MARKER] = "1"
    return subprocess.run(private_network_prefix() + list(argv), env=env, **kwargs)
