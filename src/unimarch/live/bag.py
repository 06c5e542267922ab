"""rosbag2 directories in MCAP storage: written with rosbags, read back with mcap + mcap-ros2-support.

A bag is a directory with ``metadata.yaml`` and ``<name>.mcap`` (profile ``ros2``, schemas ``ros2msg``,
messages ``cdr``), what ``ros2 bag record -s mcap`` writes and ``ros2 bag play`` and Foxglove read. The
messages are stored as they came off the wire (CDR with its encapsulation header); the log time is the
recorder's receive time (CLOCK_REALTIME ns). Reading uses a different library than writing, so a bag
unimarch can score is one other tools can read.
"""

from __future__ import annotations

import struct
from collections import defaultdict
from pathlib import Path

from ..errors import InputError

__all__ = ["BagWriter", "read_bag", "bag_file"]


def _qos(reliable: bool, depth: int, transient_local: bool):
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

    zero = QosTime(sec=0, nsec=0)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=depth,
        reliability=QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
        deadline=zero,
        lifespan=zero,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=zero,
        avoid_ros_namespace_conventions=False,
    )


class BagWriter:
    """A rosbag2 (version 9) MCAP bag being written; :meth:`close` it (also on SIGTERM) or lose its tail.

    Messages are buffered in chunks of up to 1 MiB: a process killed without closing leaves a bag without
    its summary, whose completed chunks only a non-seeking reader recovers.
    """

    def __init__(self, path: str | Path) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        if self.path.exists():
            raise InputError(f"bag directory {str(self.path)!r} exists already; choose another")
        from rosbags.typesys import get_types_from_msg

        from .cdr import TURTLE_POSE, TURTLE_POSE_MSG

        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.typestore.register(get_types_from_msg(TURTLE_POSE_MSG, TURTLE_POSE))
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self.counts: dict[str, int] = defaultdict(int)

    def add(self, topic: str, msg_name: str, *, reliable: bool, depth: int = 10, transient_local: bool = False):
        """A connection for ``topic`` of type ``msg_name`` with the QoS its publisher offers."""
        return self._writer.add_connection(
            topic, msg_name, typestore=self.typestore, offered_qos_profiles=[_qos(reliable, depth, transient_local)]
        )

    def write(self, connection, log_ns: int, data: bytes) -> None:
        self._writer.write(connection, int(log_ns), data)
        self.counts[connection.topic] += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def bag_file(bag_dir: str | Path) -> Path:
    """The ``.mcap`` file of a bag directory (or the file itself)."""
    path = Path(bag_dir)
    if path.is_file() and path.suffix == ".mcap":
        return path
    if not path.is_dir():
        raise InputError(f"bag {str(path)!r} does not exist; give a rosbag2 directory (metadata.yaml + .mcap)")
    files = sorted(path.glob("*.mcap"))
    if not files:
        if list(path.glob("*.db3")):
            raise InputError(
                f"bag {str(path)!r} uses sqlite3 storage; record with `ros2 bag record -s mcap` "
                "or convert it with `ros2 bag convert`"
            )
        raise InputError(f"{str(path)!r} has no .mcap file; give a rosbag2 directory recorded in MCAP storage")
    if len(files) > 1:
        raise InputError(f"bag {str(path)!r} has {len(files)} .mcap files; split bags are not supported")
    return files[0]


def read_bag(bag_dir: str | Path, topics=None) -> dict[str, list]:
    """``{topic: [(log_time_ns, decoded message), ...]}`` in log-time order, decoded by mcap-ros2-support.

    A bag whose writer died before closing it (no summary) is read as far as its completed chunks go.
    """
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader, make_reader
    from mcap_ros2.decoder import DecoderFactory

    file = bag_file(bag_dir)
    out: dict[str, list] = defaultdict(list)
    wanted = None if topics is None else set(topics)
    with file.open("rb") as fh:
        try:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            reader.get_summary()
            items = reader.iter_decoded_messages(topics=list(wanted) if wanted else None)
            for _, channel, message, decoded in items:
                out[channel.topic].append((message.log_time, decoded))
            return dict(out)
        except McapError:
            fh.seek(0)
            out.clear()
    with file.open("rb") as fh:
        try:
            for _, channel, message, decoded in NonSeekingReader(
                fh, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages(log_time_order=False):
                if wanted is None or channel.topic in wanted:
                    out[channel.topic].append((message.log_time, decoded))
        except (McapError, EOFError, ValueError, struct.error):
            pass  # the unfinished tail of a crashed writer
    return {topic: sorted(items, key=lambda item: item[0]) for topic, items in out.items()}
