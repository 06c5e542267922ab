"""DDS transport with ROS 2's conventions (rmw_cyclonedds), over cyclonedds-python 11.0.1.

What a ROS 2 node would see
---------------------------
* Topic ``/robot1/cmd_vel`` is the DDS topic ``rt/robot1/cmd_vel``; the type name is rosidl's
  (``geometry_msgs::msg::dds_::TwistStamped_``); payloads are classic CDR (XCDR1), the only
  representation rmw_cyclonedds allows.
* QoS like rmw_cyclonedds' ``create_readwrite_qos``: KEEP_LAST history, VOLATILE durability (the e-stop and
  the start time: TRANSIENT_LOCAL, so a late joiner still sees them), autodispose off, and the type hash in
  the endpoint's USER_DATA (``typehash=RIHS01_...;``, what Iron and later announce); the participant's
  USER_DATA is ``enclave=/;``.
* The domain id is ``live.domain_id``, else ``ROS_DOMAIN_ID``, else 0.

The loop writes and takes raw CDR bytes (``cyclonedds._clayer.ddspy_write`` / ``ddspy_take``, private API of
the exactly pinned cyclonedds) encoded by :mod:`unimarch.live.cdr`, which is ~10x cheaper than
cyclonedds-python's pure-Python serializer.

Traps of cyclonedds-python 11.0.1 avoided here: ``WaitSet.wait_until`` corrupts memory (use ``wait`` with a
relative timeout); ``take_one(timeout=...)`` raises StopIteration; ``take_iter(timeout=0)`` waits forever and
builds a WaitSet per call; ``WaitSet.set_trigger`` does not wake a blocked wait (a GuardCondition does);
``DomainParticipant`` has no config argument (create ``Domain(id, xml)`` first and keep it alive); a
writer that leaves produces samples without data (``valid_data`` False, skipped here).
"""

from __future__ import annotations

import os
import socket
import time
from importlib import resources
from pathlib import Path

from ..errors import InputError
from .cdr import dds_topic_name, decode_bool, message

__all__ = [
    "LOOPBACK_CONFIG",
    "cyclone_config",
    "ros_discovery",
    "describe_dds_config",
    "MatchCheck",
    "Participant",
    "RawWriter",
    "RawReader",
    "EstopReaders",
    "Waiter",
    "require_live",
]

#: The shipped Cyclone DDS configuration: loopback only, unicast discovery, no multicast.
LOOPBACK_CONFIG = "cyclonedds-loopback.xml"


def require_live(dds_only: bool = False) -> None:
    """Import the ``[live]`` extra's packages (``dds_only``: only cyclonedds, for ``live estop``) or raise
    :class:`~unimarch.extras.MissingExtraError` naming it.

    A cyclonedds wheel whose bundled C library is missing raises IndexError or a loader exception on
    import, not ImportError, so any exception counts as "not installed".
    """
    from ..extras import MissingExtraError, pip_install

    missing = []
    modules = (
        ("cyclonedds.domain",)
        if dds_only
        else ("cyclonedds.domain", "rosbags.rosbag2", "mcap.reader", "mcap_ros2.decoder")
    )
    for module in modules:
        try:
            __import__(module)
        except Exception as exc:  # noqa: BLE001 - see the docstring
            missing.append(f"{module.split('.')[0]} ({type(exc).__name__}: {exc})")
    if missing:
        raise MissingExtraError(
            f"unimarch live needs the optional [live] extra, which is not installed or "
            f"broken: {'; '.join(missing)}; {pip_install('live')} (cyclonedds, rosbags, mcap, "
            "mcap-ros2-support)"
        )


def ros_discovery(env=None) -> tuple[str, str]:
    """Cyclone's configuration as rmw_cyclonedds (ROS 2 Jazzy) builds it from the environment.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (``SUBNET`` when unset; an unknown value means ``LOCALHOST``, as rcl
    reads it), ``ROS_STATIC_PEERS`` (``;``-separated), the deprecated ``ROS_LOCALHOST_ONLY=1`` (``LOCALHOST``,
    static peers ignored), then ``CYCLONEDDS_URI`` appended: ``SUBNET`` keeps Cyclone's multicast discovery
    and adds the static peers; ``LOCALHOST`` turns multicast off and adds ``localhost`` and the static peers;
    ``OFF`` turns multicast off and tags the domain with this process's id (nothing is discovered);
    ``SYSTEM_DEFAULT`` changes nothing.

    Parameters
    ----------
    env : mapping, optional
        The environment (default ``os.environ``).

    Returns
    -------
    (str, str)
        The configuration string for ``Domain`` (XML fragments and URIs separated by commas; empty: Cyclone's
        defaults) and a one-line description of it.
    """
    env = os.environ if env is None else env
    peers = [p.strip() for p in env.get("ROS_STATIC_PEERS", "").split(";") if p.strip()]
    scope = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip() or "SUBNET"
    note = ""
    if env.get("ROS_LOCALHOST_ONLY", "").strip() == "1":
        scope, peers, note = "LOCALHOST", [], " (ROS_LOCALHOST_ONLY=1)"
    elif scope not in ("OFF", "LOCALHOST", "SUBNET", "SYSTEM_DEFAULT"):
        scope, note = "LOCALHOST", f" (unknown ROS_AUTOMATIC_DISCOVERY_RANGE={scope!r} read as LOCALHOST, as rcl does)"
    localhost = scope == "LOCALHOST"
    use_peers = scope in ("SUBNET", "LOCALHOST") and bool(peers)
    no_multicast = scope in ("LOCALHOST", "OFF")
    parts = []
    if localhost or use_peers or no_multicast:
        xml = "<CycloneDDS><Domain>"
        if no_multicast:
            xml += "<General><AllowMulticast>false</AllowMulticast></General>"
        if scope == "OFF":
            xml += f"<Discovery><ParticipantIndex>none</ParticipantIndex><Tag>ros_discovery_off_{os.getpid()}</Tag>"
        else:
            xml += (
                "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
                "<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>"
            )
        if localhost or use_peers:
            xml += "<Peers>" + ('<Peer address="localhost"/>' if localhost else "")
            xml += "".join(f'<Peer address="{p}"/>' for p in (peers if use_peers else [])) + "</Peers>"
        parts.append(xml + "</Discovery></Domain></CycloneDDS>")
    uri = env.get("CYCLONEDDS_URI", "").strip()
    if uri:
        parts.append(uri)
    text = (
        f"ROS_AUTOMATIC_DISCOVERY_RANGE={scope}{note}, "
        + (f"ROS_STATIC_PEERS={';'.join(peers)}" if use_peers else "no static peers")
        + (f", CYCLONEDDS_URI={uri}" if uri else ", CYCLONEDDS_URI unset")
    )
    return ",".join(parts), text


def describe_dds_config(dds_config: str) -> str:
    """One line naming the DDS configuration a process uses (for messages about discovery)."""
    if dds_config == "ros":
        return "'ros' (" + ros_discovery()[1] + ")"
    if dds_config == "environment":
        uri = os.environ.get("CYCLONEDDS_URI", "").strip()
        return f"'environment' ({'CYCLONEDDS_URI=' + uri if uri else 'Cyclone defaults, CYCLONEDDS_URI unset'})"
    if dds_config == "loopback":
        return "'loopback' (the shipped file: this machine only, unicast, no multicast)"
    return f"the file {dds_config}"


def cyclone_config(dds_config: str) -> str | None:
    """The configuration handed to ``Domain``: rmw_cyclonedds' (``"ros"``, :func:`ros_discovery`), the
    shipped loopback file, a user's file, or None.

    ``"environment"`` (and ``"ros"`` when the environment asks for nothing more) gives None:
    ``CYCLONEDDS_URI`` (or Cyclone's defaults, which use the machine's network interfaces) applies.
    """
    if dds_config == "environment":
        return None
    if dds_config == "ros":
        config, _ = ros_discovery()
        return config or None
    if dds_config == "loopback":
        path = Path(str(resources.files("unimarch.live") / LOOPBACK_CONFIG))
    else:
        path = Path(dds_config)
    if not path.is_file():
        raise InputError(f"live.dds_config: no Cyclone DDS XML file {str(path)!r}")
    return path.resolve().as_uri()


class MatchCheck:
    """Reports, once, the endpoints that have matched nobody a few seconds after they were created: a
    command topic without a subscriber, a pose topic without a publisher (wrong names, domain or
    discovery configuration), so that a robot that never moves says why.

    Parameters
    ----------
    endpoints : list of (what, endpoint)
        ``what`` describes the expected peer, e.g. ``"no subscriber on the command topic /robot1/cmd_vel"``;
        ``endpoint`` has ``matched()``.
    domain_id : int
    dds_config : str
    after : float
        Seconds from now.
    """

    def __init__(self, endpoints, domain_id: int, dds_config: str, after: float = 3.0) -> None:
        self.endpoints, self.domain_id, self.dds_config = list(endpoints), domain_id, dds_config
        self.after, self.at = after, time.monotonic() + after
        self.done = not self.endpoints

    def poll(self) -> list[str]:
        """Nothing until due; then, once, one message per endpoint that has matched nothing."""
        if self.done or time.monotonic() < self.at:
            return []
        self.done = True
        where = f"domain {self.domain_id}, DDS configuration {describe_dds_config(self.dds_config)}"
        return [
            f"{what} after {self.after:g} s ({where}); check the topic name, ROS_DOMAIN_ID and live.dds_config"
            for what, endpoint in self.endpoints
            if endpoint.matched() == 0
        ]


_DOMAINS: dict[int, tuple[object, str]] = {}


class Participant:
    """A DDS participant on a domain with the given configuration, and the topics it has created."""

    def __init__(self, domain_id: int, dds_config: str = "loopback") -> None:
        from cyclonedds.core import Policy, Qos
        from cyclonedds.domain import Domain, DomainParticipant

        config = cyclone_config(dds_config)
        # The Domain entity carries the configuration and must outlive the participant; a process can
        # create it once per domain id, so later participants share it.
        if config is not None:
            known = _DOMAINS.get(domain_id)
            if known is None:
                known = _DOMAINS[domain_id] = (Domain(domain_id, config), config)
            elif known[1] != config:
                raise InputError(
                    f"domain {domain_id} already runs with configuration {known[1]} in this "
                    f"process; cannot switch it to {config}"
                )
            self._domain = known[0]
        self.participant = DomainParticipant(domain_id, qos=Qos(Policy.Userdata(data=b"enclave=/;")))
        self.domain_id = domain_id
        self._topics: dict[str, object] = {}

    def topic(self, ros_topic: str, msg_name: str):
        from cyclonedds.topic import Topic

        from .idl import idl_type

        key = dds_topic_name(ros_topic)
        if key not in self._topics:
            self._topics[key] = Topic(self.participant, key, idl_type(msg_name))
        return self._topics[key]

    def close(self) -> None:
        """Delete the participant (and everything it created) now rather than at garbage collection."""
        try:
            self.participant.__del__()
        except Exception:  # noqa: BLE001 - closing twice or at interpreter exit is harmless
            pass


def endpoint_qos(
    msg_name: str,
    *,
    reliable: bool,
    depth: int,
    transient_local: bool = False,
    ignore_local: bool = False,
    tag: str = "",
):
    """KEEP_LAST(depth) QoS like rmw_cyclonedds', with the type hash in USER_DATA (``ignore_local``: not
    matched with endpoints of the same participant, a Cyclone extension that is not on the wire)."""
    from cyclonedds.core import Policy, Qos
    from cyclonedds.util import duration

    extra = (Policy.IgnoreLocal.Participant,) if ignore_local else ()
    return Qos(
        *extra,
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
        if reliable
        else Policy.Reliability.BestEffort,
        Policy.History.KeepLast(depth),
        Policy.Durability.TransientLocal if transient_local else Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
        Policy.WriterDataLifecycle(autodispose=False),
        Policy.Userdata(data=f"typehash={message(msg_name).rihs01};{tag}".encode()),
    )


class RawWriter:
    """Writes CDR bytes (with the encapsulation header) to one ROS topic."""

    def __init__(
        self,
        participant: Participant,
        ros_topic: str,
        msg_name: str,
        *,
        reliable: bool = True,
        depth: int = 10,
        transient_local: bool = False,
        ignore_local: bool = False,
        tag: str = "",
    ) -> None:
        from cyclonedds._clayer import ddspy_write
        from cyclonedds.pub import DataWriter

        self.topic, self.msg_name, self.participant = ros_topic, msg_name, participant  # keeps it alive
        self.writer = DataWriter(
            participant.participant,
            participant.topic(ros_topic, msg_name),
            qos=endpoint_qos(
                msg_name,
                reliable=reliable,
                depth=depth,
                transient_local=transient_local,
                ignore_local=ignore_local,
                tag=tag,
            ),
        )
        self._write, self._ref = ddspy_write, self.writer._ref
        self.sent = 0

    def write(self, data: bytes) -> None:
        # DataWriter.write pads payloads to a multiple of 4; do the same so both paths put equal bytes on the wire
        pad = -len(data) % 4
        ret = self._write(self._ref, data + b"\0" * pad if pad else data)
        if ret < 0:
            raise OSError(f"DDS write to {self.topic} failed with code {ret}")
        self.sent += 1

    def matched(self) -> int:
        return self.writer.get_publication_matched_status().current_count

    def wait_for_acks(self, seconds: float) -> bool:
        try:
            return bool(self.writer.wait_for_acks(int(seconds * 1e9)))
        except Exception:  # noqa: BLE001 - best effort writers have nothing to wait for
            return False


class RawReader:
    """Takes CDR bytes from one ROS topic (samples without data, from a writer leaving, are skipped)."""

    def __init__(
        self,
        participant: Participant,
        ros_topic: str,
        msg_name: str,
        *,
        reliable: bool = False,
        depth: int = 10,
        transient_local: bool = False,
    ) -> None:
        from cyclonedds._clayer import ddspy_take
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
        from cyclonedds.sub import DataReader

        self.topic, self.msg_name, self.participant = ros_topic, msg_name, participant  # keeps it alive
        self.reader = DataReader(
            participant.participant,
            participant.topic(ros_topic, msg_name),
            qos=endpoint_qos(msg_name, reliable=reliable, depth=depth, transient_local=transient_local),
        )
        self.condition = ReadCondition(self.reader, SampleState.Any | ViewState.Any | InstanceState.Any)
        self._take, self._ref, self._mask = ddspy_take, self.reader._ref, self.condition.mask
        self._batch = max(depth, 1)

    def take(self) -> list[bytes]:
        """Every sample waiting, oldest first (non-blocking)."""
        return [data for data, _ in self.take_samples()]

    def take_samples(self) -> list[tuple[bytes, object]]:
        """Every sample waiting with its DDS ``SampleInfo`` (source time, publication handle), oldest first."""
        out = []
        while True:
            got = self._take(self._ref, self._mask, self._batch)
            if isinstance(got, int):
                raise OSError(f"DDS take from {self.topic} failed with code {got}")
            out.extend((data, info) for data, info in got if info.valid_data)
            if len(got) < self._batch:
                return out

    def lost(self) -> int:
        """Samples DDS itself reports as lost on this reader (gaps seen by a best-effort reader)."""
        return int(self.reader.get_sample_lost_status().total_count)

    def matched(self) -> int:
        return self.reader.get_subscription_matched_status().current_count


def _is_true(data: bytes) -> bool:
    try:
        return decode_bool(data)
    except ValueError:
        return False


#: USER_DATA mark of the writers relaying an e-stop (see :class:`EstopReaders`)
RELAY_TAG = "unimarch_estop_relay;"


class EstopReaders:
    """The e-stop topic read so that any publisher a ROS 2 user would use is matched and never lost.

    DDS matches a reader only with writers offering at least what it requests: a reliable reader only
    reliable writers, a transient-local reader only transient-local writers. And a best-effort reader drops
    what a writer sends before the reader itself has discovered that writer, which is what a one-shot
    ``ros2 topic pub --once`` (reliable, volatile: it waits for *its* match, writes once and exits) does
    half the time. So three readers:

    * reliable + transient local: a latched e-stop published before this process started;
    * reliable + volatile: ``ros2 topic pub --once`` and any reliable writer; the writer repeats the sample
      until this reader has acknowledged it, so a sample written during discovery still arrives;
    * best effort + volatile: best-effort writers (which nothing can make lossless).

    A sample reaching several of them is returned once (same writer, same source time, same bytes).

    And one writer, reliable + transient local, long matched with every other unimarch process: a process
    that receives an e-stop **relays** it (:meth:`relay`). A one-shot writer waits for *one* match, so a
    volatile sample reaches only the readers it had discovered when it wrote; the relay brings it to the
    others (controllers, emulator, recorder) within milliseconds, and latches it for processes started
    later. Relays carry ``unimarch_estop_relay;`` in their USER_DATA and are never relayed again.

    Parameters
    ----------
    participant : Participant
    topic : str
        The ROS topic (``live.estop_topic``).
    """

    def __init__(self, participant: Participant, topic: str) -> None:
        bool_msg = "std_msgs/msg/Bool"
        self.readers = [
            RawReader(participant, topic, bool_msg, reliable=True, depth=1, transient_local=True),
            RawReader(participant, topic, bool_msg, reliable=True, depth=8),
            RawReader(participant, topic, bool_msg, reliable=False, depth=8),
        ]
        self.relay_writer = RawWriter(
            participant, topic, bool_msg, reliable=True, depth=1, transient_local=True, ignore_local=True, tag=RELAY_TAG
        )
        self._seen: dict[tuple, None] = {}
        self._relays: dict[int, bool] = {}  # publication handle -> is a relay
        self._to_relay: list[bytes] = []

    def take(self) -> list[bytes]:
        """Every new e-stop sample (CDR bytes), each once, oldest first (non-blocking)."""
        out = []
        for reader in self.readers:
            for data, info in reader.take_samples():
                key = (info.publication_handle, info.source_timestamp, data)
                if key in self._seen:
                    continue
                self._seen[key] = None
                out.append((info.source_timestamp, data))
                if _is_true(data) and not self._is_relay(reader, info.publication_handle):
                    self._to_relay.append(data)
        while len(self._seen) > 256:  # only the newest keys can come again (another reader's copy)
            del self._seen[next(iter(self._seen))]
        return [data for _, data in sorted(out, key=lambda item: item[0])]

    def matched(self) -> int:
        """Writers matched by any of the readers (the largest count)."""
        return max(reader.matched() for reader in self.readers)

    def _is_relay(self, reader: RawReader, handle: int) -> bool:
        if handle not in self._relays:
            try:
                pub = reader.reader.get_matched_publication_data(handle)
                from cyclonedds.core import Policy

                data = pub.qos[Policy.Userdata].data if pub is not None and Policy.Userdata in pub.qos else b""
                self._relays[handle] = RELAY_TAG.encode() in bytes(data or b"")
            except Exception:  # noqa: BLE001 - a writer gone already: relay its sample (harmless)
                self._relays[handle] = False
        return self._relays[handle]

    def relay(self) -> int:
        """Publish every e-stop taken since the last call that was not itself a relay (latched, for every
        other e-stop reader); returns how many."""
        pending, self._to_relay = self._to_relay, []
        for data in pending:
            self.relay_writer.write(data)
        return len(pending)


class Waiter:
    """One WaitSet over readers and a GuardCondition (so another thread or a signal handler can wake it)."""

    def __init__(self, participant: Participant, readers=()) -> None:
        from cyclonedds.core import GuardCondition, WaitSet

        self.waitset = WaitSet(participant.participant)
        self.guard = GuardCondition(participant.participant)
        self.waitset.attach(self.guard)
        for reader in readers:
            self.waitset.attach(reader.condition)

    def wait(self, timeout_ns: int) -> int:
        """Block until a reader has data, the guard is set, or ``timeout_ns`` passes; number triggered."""
        return self.waitset.wait(max(0, int(timeout_ns)))

    def wake(self) -> None:
        self.guard.set(True)

    def clear(self) -> None:
        self.guard.set(False)


def in_private_network() -> bool:
    """True when the only network interface is ``lo`` (a fresh ``unshare --net`` namespace)."""
    try:
        return [name for _, name in socket.if_nameindex()] == ["lo"]
    except OSError:
        return False
