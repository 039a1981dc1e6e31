"""Writing and reading the package's rosbag2 bags (MCAP storage, Jazzy typestore, format version 9).

Writing: :class:`BagWriter` wraps ``rosbags.rosbag2.Writer`` and adds what a
recorder that must not lose data needs. rosbags' MCAP writer closes a chunk only
when it holds 1 MiB and writes the summary, the index and ``metadata.yaml`` at
``close()`` only; :meth:`BagWriter.flush` closes the pending chunk early, pushes
it out of Python's buffer and ``fsync``\\ s it, and :meth:`BagWriter.maybe_flush`
does that every ``flush_period_s`` of wall time. A recorder killed between two
flushes therefore loses at most one flush period; what it never wrote (summary,
chunk index, ``metadata.yaml``) :mod:`swarm_formation.recording.recover` rebuilds.

Self-contained bags: the scenario's YAML text is the first message, on
``/sim/scenario`` (``std_msgs/msg/String``, log time 0), and again in the
metadata's ``custom_data`` (key ``swarm_formation.scenario_yaml``) when the bag
is closed cleanly. The recorder also stores how log times were taken
(``swarm_formation.log_time``: ``sim`` or ``wall``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from swarm_formation.core.errors import ScenarioError
from swarm_formation.core.scenario import Scenario, parse_scenario
from swarm_formation.nodes import contract
from swarm_formation.recording.errors import RecordingError

SCENARIO_TOPIC = "/sim/scenario"
SUMMARY_TOPIC = contract.SUMMARY  # the world's summary (std_msgs/String, JSON), published as it ends
STRING_TYPE = "std_msgs/msg/String"
SCENARIO_KEY = "swarm_formation.scenario_yaml"
LOG_TIME_KEY = "swarm_formation.log_time"
WALL_SPAN_KEY = "swarm_formation.wall_span_s"
FLUSH_PERIOD_S = 0.25  # wall time between chunk flushes: the most a SIGKILL can lose (plus one message's latency)

_TYPESTORE = None
_ZERO = QosTime(0, 0)
LATCHED_QOS = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, _ZERO, _ZERO,
                  QosLiveliness.AUTOMATIC, _ZERO, False)


def typestore():
    """The ROS 2 Jazzy typestore (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def string_cdr(text: str) -> bytes:
    """A std_msgs/String as CDR bytes."""
    ts = typestore()
    return bytes(ts.serialize_cdr(ts.types[STRING_TYPE](data=text), STRING_TYPE))


def scenario_yaml(sc: Scenario) -> str:
    """The YAML text stored in a bag for a scenario: its parsed source, dumped again."""
    if not sc.source:
        raise RecordingError(f"scenario {sc.name!r} has no source document to store in the bag")
    return yaml.safe_dump(sc.source, sort_keys=False)


class BagWriter:
    """A rosbag2 (MCAP, version 9) writer that flushes complete chunks to disk every ``flush_period_s``.

    Messages are passed as CDR bytes, untouched. ``log_time_ns`` is what the bag
    indexes by; see :mod:`swarm_formation.recording.recorder` for how the
    recorder chooses it.
    """

    def __init__(self, path: str | os.PathLike, *, scenario_text: str | None = None,
                 flush_period_s: float = FLUSH_PERIOD_S, fsync: bool = True) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"{self.path}: exists already; a bag is never overwritten")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, Any] = {}
        self.flush_period_s = float(flush_period_s)
        self.fsync = fsync
        self._last_flush = time.monotonic()
        self._dirty = False
        self.counts: dict[str, int] = {}
        if scenario_text is not None:
            self._writer.set_custom_data(SCENARIO_KEY, scenario_text)
            self.write(SCENARIO_TOPIC, STRING_TYPE, 0, string_cdr(scenario_text))
            self.flush()  # the scenario reaches the disk before anything else happens

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type of every connection so far."""
        return {t: c.msgtype for t, c in self._connections.items()}

    def set_custom_data(self, key: str, value: str) -> None:
        """A key of the metadata's custom_data (written at close)."""
        self._writer.set_custom_data(key, value)

    def add_topic(self, topic: str, msgtype: str, msgdef: str | None = None, rihs01: str | None = None,
                  latched: bool = False):
        """Register a topic (once); its type must be in the Jazzy typestore unless msgdef and rihs01 are given.

        ``latched``: offered as transient local (depth 1) in the bag's metadata, so a player
        republishes it to late subscribers and viewers keep it shown.
        """
        if topic in self._connections:
            conn = self._connections[topic]
            if conn.msgtype != msgtype:
                raise RecordingError(f"{topic}: type {msgtype} differs from the recorded {conn.msgtype}")
            return conn
        qos = {"offered_qos_profiles": [LATCHED_QOS]} if latched else {}
        try:
            if msgdef is not None and rihs01 is not None:
                conn = self._writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs01, **qos)
            else:
                conn = self._writer.add_connection(topic, msgtype, typestore=typestore(), **qos)
        except Exception as exc:  # rosbags raises several kinds for unknown types
            raise RecordingError(f"{topic}: cannot record type {msgtype}: {exc}") from None
        self._connections[topic] = conn
        self.counts[topic] = 0
        return conn

    def write(self, topic: str, msgtype: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Write one message's CDR bytes; registers the topic on first use."""
        conn = self._connections.get(topic) or self.add_topic(topic, msgtype)
        self._writer.write(conn, int(log_time_ns), data)
        self.counts[topic] += 1
        self._dirty = True

    def flush(self) -> None:
        """Close the pending chunk and push it to the disk (readable after a kill from here on)."""
        storage = self._writer.storage
        if storage is None:
            return
        if self._dirty and storage.chunk.msgs:
            storage.close_chunk()  # rosbags' own chunk writer: chunk record + its message indexes
        storage.bio.flush()
        if self.fsync:
            os.fsync(storage.bio.fileno())
        self._dirty = False
        self._last_flush = time.monotonic()

    def maybe_flush(self) -> bool:
        """Flush if ``flush_period_s`` has passed since the last flush; True when it did."""
        if time.monotonic() - self._last_flush >= self.flush_period_s:
            self.flush()
            return True
        return False

    def close(self) -> None:
        """Write the summary, the index and metadata.yaml: a complete bag."""
        if self._writer.storage is not None:
            self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- reading


@dataclass
class BagMessage:
    """One message of a bag: topic, type, log time (ns), raw CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass
class BagInfo:
    """What a bag's metadata says."""

    path: Path
    topics: dict[str, str]  # topic -> type
    counts: dict[str, int]
    start_ns: int
    end_ns: int
    custom_data: dict[str, str] = field(default_factory=dict)


def _any_reader(path: str | os.PathLike):
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not (path / "metadata.yaml").exists():
        hint = " (a recorder that was killed leaves none: run scripts/recover_bag.py on it)" \
            if any(path.glob("*.mcap")) else ""
        raise RecordingError(f"{path}: no metadata.yaml{hint}")
    return AnyReader([path], default_typestore=typestore())


class OpenBag:
    """A bag opened once (rosbags' AnyReader), for several reads: its info, messages, scenario.

    Each open parses the bag's summary and message definitions again (about 0.4 s for a run's
    bag): a reader that needs all three opens it once, ``with OpenBag(path) as bag: ...``.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._opened = _any_reader(self.path)
        self.reader = None

    def __enter__(self) -> OpenBag:
        self.reader = self._opened.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._opened.__exit__(*exc)

    def info(self) -> BagInfo:
        """Topics, counts, time span and custom data (metadata.yaml's)."""
        with open(self.path / "metadata.yaml", encoding="utf-8") as f:
            meta = yaml.safe_load(f) or {}
        custom = dict((meta.get("rosbag2_bagfile_information") or {}).get("custom_data") or {})
        counts: dict[str, int] = {}
        for c in self.reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        return BagInfo(self.path, {c.topic: c.msgtype for c in self.reader.connections}, counts,
                       self.reader.start_time, self.reader.end_time, custom)

    def messages(self, topics: list[str] | None = None) -> Iterator[BagMessage]:
        """Every message (or those of ``topics``) in log-time order, as raw bytes."""
        conns = [c for c in self.reader.connections if topics is None or c.topic in topics]
        if not conns:  # (rosbags reads every connection when given none)
            return
        for conn, t_ns, raw in self.reader.messages(connections=conns):
            yield BagMessage(conn.topic, conn.msgtype, t_ns, bytes(raw))

    def scenario(self) -> Scenario:
        """The scenario the bag was recorded with (its ``/sim/scenario`` message)."""
        for m in self.messages([SCENARIO_TOPIC]):
            text = deserialize(m).data
            try:
                return parse_scenario(yaml.safe_load(text), f"{self.path}:{SCENARIO_TOPIC}")
            except (ScenarioError, yaml.YAMLError) as exc:
                raise RecordingError(f"{self.path}: the stored scenario is invalid: {exc}") from None
        raise RecordingError(f"{self.path}: no {SCENARIO_TOPIC} message: the bag does not say which scenario it "
                             "ran")


def bag_info(path: str | os.PathLike) -> BagInfo:
    """Topics, counts, time span and custom data of a bag (opened with rosbags' AnyReader)."""
    with OpenBag(path) as bag:
        return bag.info()


def iter_messages(path: str | os.PathLike, topics: list[str] | None = None) -> Iterator[BagMessage]:
    """Every message (or those of ``topics``) in log-time order, as raw bytes (rosbags AnyReader)."""
    with OpenBag(path) as bag:
        yield from bag.messages(topics)


def deserialize(msg: BagMessage):
    """The message object (rosbags dataclass) of a raw bag message.

    Bytes past the end of the message are ignored: Fast DDS pads some payloads by
    more than the 3 bytes rosbags' ``deserialize_cdr`` accepts (a world's or
    rclpy's ``sensor_msgs/JointState`` with one joint arrives with 8 more).
    """
    from rosbags.serde import SerdeError

    ts = typestore()
    try:
        return ts.deserialize_cdr(msg.data, msg.msgtype)
    except SerdeError as exc:
        if "size mismatch" not in str(exc):
            raise RecordingError(f"{msg.topic}: cannot read a {msg.msgtype}: {exc}") from None
    msgdef = ts.get_msgdef(msg.msgtype)
    read = msgdef.deserialize_cdr_le if msg.data[1] == 1 else msgdef.deserialize_cdr_be
    return read(msg.data[4:], 0, msgdef.cls, ts)[0]


def scenario_from_bag(path: str | os.PathLike) -> Scenario:
    """The scenario a bag was recorded with (its ``/sim/scenario`` message)."""
    with OpenBag(path) as bag:
        return bag.scenario()
