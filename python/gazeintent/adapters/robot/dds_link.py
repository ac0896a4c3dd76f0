"""ROS 2 over DDS without ROS: the ``dds`` robot link, built on the ``cyclonedds`` wheel.

ROS 2 (rmw_cyclonedds, rmw_fastrtps, …) maps a topic ``/name`` to the DDS topic ``rt/name`` with
the type ``pkg::msg::dds_::Type_`` and the default QoS profile RELIABLE / VOLATILE / KEEP_LAST 10,
samples encoded as plain little-endian CDR (XCDR1). :class:`DdsNode` does exactly that, so a ROS 2
node (the UR driver, a detector) and this process see each other as ordinary peers.

Discovery follows the ROS 2 environment as ``rmw_cyclonedds_cpp`` reads it (see docs/robot.md):
``ROS_DOMAIN_ID``; ``ROS_LOCALHOST_ONLY=1`` (Humble); ``ROS_AUTOMATIC_DISCOVERY_RANGE`` and
``ROS_STATIC_PEERS`` (Jazzy and later). :func:`resolve_discovery` turns the environment into a
:class:`Discovery`, :func:`cyclonedds_config` (pure) into the Cyclone XML the domain is created
with. Two differences from ROS 2, both towards not reaching the lab network by surprise: with
nothing set the range is ``LOCALHOST``, not ``SUBNET`` (:data:`DEFAULT_DISCOVERY_RANGE`), and
``LOCALHOST`` / ``OFF`` also bind Cyclone to the loopback interface (unless a static peer is on
another host). A ``CYCLONEDDS_URI`` set by the user decides everything but the domain id, as it
does for Cyclone itself; ``localhost=True`` (``--localhost``) overrides even that.
"""

from __future__ import annotations

import ipaddress
import logging
import os
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar
from xml.sax.saxutils import quoteattr

from gazeintent._extras import needs

with needs("the DDS robot link (--robot dds, robot-sim, ros-probe)"):
    from cyclonedds.core import DDSException, Listener, Policy, Qos
    from cyclonedds.domain import Domain, DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

from gazeintent.adapters.robot import messages as m
from gazeintent.adapters.robot.link import (
    DetectionCallback,
    FloatCallback,
    JointStateCallback,
    LinkError,
    LinkTopics,
    RobotLink,
    dds_topic_name,
    detections_callback,
    ros_domain_id,
)

__all__ = [
    "DEFAULT_DISCOVERY_RANGE",
    "DISCOVERY_RANGES",
    "Discovery",
    "resolve_discovery",
    "cyclonedds_config",
    "ros_default_qos",
    "DdsNode",
    "DdsLink",
]

log = logging.getLogger(__name__)

T = TypeVar("T")

#: ROS 2's automatic discovery ranges (rmw's ``RMW_AUTOMATIC_DISCOVERY_RANGE_*``).
DISCOVERY_RANGES = ("SUBNET", "LOCALHOST", "OFF", "SYSTEM_DEFAULT")
#: The range when neither ``--localhost``, ``CYCLONEDDS_URI``, ``ROS_LOCALHOST_ONLY=1`` nor
#: ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise. ROS 2 (Jazzy) uses SUBNET; a tool that can
#: publish robot trajectories should not reach every robot on the lab network's domain 0 just
#: because nobody set a variable. ``ROS_STATIC_PEERS=<robot PC>`` reaches one robot from here.
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"
_LOOPBACK = "127.0.0.1"
_ROS_DISCOVERY_VARS = ("ROS_LOCALHOST_ONLY", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS")


@dataclass(frozen=True)
class Discovery:
    """How this process finds DDS peers: a ROS 2 discovery range, static peers, or the user's
    own Cyclone configuration (``cyclonedds_uri``), and what decided it (for logs)."""

    range: str = DEFAULT_DISCOVERY_RANGE
    static_peers: tuple[str, ...] = ()
    decided_by: str = "default"
    cyclonedds_uri: str | None = None

    def __post_init__(self) -> None:
        if self.range not in DISCOVERY_RANGES:
            raise ValueError(f"discovery range must be one of {', '.join(DISCOVERY_RANGES)}, got {self.range!r}")

    @property
    def loopback_only(self) -> bool:
        """Whether Cyclone is bound to the loopback interface (nothing leaves this machine)."""
        if self.cyclonedds_uri is not None:
            return False
        return self.range == "OFF" or (self.range == "LOCALHOST" and all(_is_loopback(p) for p in self.static_peers))

    def describe(self) -> str:
        """One line for a log or a ready message."""
        if self.cyclonedds_uri is not None:
            return f"from CYCLONEDDS_URI={self.cyclonedds_uri}"
        what = {
            "LOCALHOST": "this machine only" if self.loopback_only else "this machine and the static peers",
            "OFF": "no discovery: this process only",
            "SUBNET": "multicast on the default interface" + (" and the static peers" if self.static_peers else ""),
            "SYSTEM_DEFAULT": "Cyclone DDS defaults",
        }[self.range]
        peers = f", peers {';'.join(self.static_peers)}" if self.static_peers else ""
        return f"{self.range} ({what}{peers}; {self.decided_by})"


def _is_loopback(address: str) -> bool:
    host = address.strip()
    if host.startswith("["):  # [::1]:7410
        host = host[1:].split("]", 1)[0]
    elif host.count(":") == 1:  # 127.0.0.1:7410 / localhost:7410
        host = host.split(":", 1)[0]
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: assume it is another machine


def resolve_discovery(env: Mapping[str, str] | None = None, localhost: bool = False) -> Discovery:
    """The discovery settings ``env`` (default ``os.environ``) asks for, as rcl reads them.

    Precedence: ``localhost`` (the ``--localhost`` flag) > ``CYCLONEDDS_URI`` >
    ``ROS_LOCALHOST_ONLY=1`` (static peers then ignored, as rcl does) >
    ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (exact names; an unknown value means LOCALHOST, with a
    warning, as rcl does) > :data:`DEFAULT_DISCOVERY_RANGE`. ``ROS_STATIC_PEERS`` is a
    ``;``-separated list, used with SUBNET and LOCALHOST and ignored (with a warning) with OFF
    and SYSTEM_DEFAULT.
    """
    env = os.environ if env is None else env
    uri = env.get("CYCLONEDDS_URI", "").strip() or None
    if localhost:
        if uri is not None:
            log.warning("--localhost: ignoring CYCLONEDDS_URI=%s (loopback only, as asked)", uri)
        return Discovery("LOCALHOST", (), "--localhost")
    if uri is not None:
        ignored = [v for v in _ROS_DISCOVERY_VARS if env.get(v, "").strip()]
        if ignored:
            log.info("CYCLONEDDS_URI is set, so it decides discovery; ignoring %s", ", ".join(ignored))
        return Discovery("SYSTEM_DEFAULT", (), "CYCLONEDDS_URI", cyclonedds_uri=uri)
    peers = tuple(p.strip() for p in env.get("ROS_STATIC_PEERS", "").split(";") if p.strip())
    if env.get("ROS_LOCALHOST_ONLY", "").strip() == "1":
        if peers:
            log.warning("ROS_LOCALHOST_ONLY=1: ignoring ROS_STATIC_PEERS (as ROS 2 does)")
        return Discovery("LOCALHOST", (), "ROS_LOCALHOST_ONLY=1")
    raw = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "")
    if raw == "":
        rng, by = DEFAULT_DISCOVERY_RANGE, "default: ROS_AUTOMATIC_DISCOVERY_RANGE unset"
    elif raw in DISCOVERY_RANGES:
        rng, by = raw, f"ROS_AUTOMATIC_DISCOVERY_RANGE={raw}"
    else:
        log.warning("invalid ROS_AUTOMATIC_DISCOVERY_RANGE=%r (want one of %s); assuming LOCALHOST, as ROS 2 does",
                    raw, ", ".join(DISCOVERY_RANGES))
        rng, by = "LOCALHOST", f"invalid ROS_AUTOMATIC_DISCOVERY_RANGE={raw!r}"
    if peers and rng in ("OFF", "SYSTEM_DEFAULT"):
        log.warning("ROS_AUTOMATIC_DISCOVERY_RANGE=%s: ignoring ROS_STATIC_PEERS (as ROS 2 does)", rng)
        peers = ()
    return Discovery(rng, peers, by + (" + ROS_STATIC_PEERS" if peers else ""))


def cyclonedds_config(discovery: Discovery, pid: int | None = None) -> str | None:
    """The Cyclone DDS XML for ``discovery``, or ``None`` when Cyclone's own configuration applies
    (``CYCLONEDDS_URI``, or its defaults: SYSTEM_DEFAULT, or SUBNET without static peers).

    LOCALHOST: multicast off, unicast discovery to 127.0.0.1 and the static peers over
    well-known ports (participant index ``auto``, as rmw_cyclonedds_cpp does), bound to the
    loopback interface unless a peer is on another machine. OFF: loopback interface, no
    multicast, no peers, and a domain tag unique to this process (``pid``), so that not even a
    participant on this machine matches. SUBNET with static peers: multicast stays on, the peers
    are added.
    """
    if discovery.cyclonedds_uri is not None or discovery.range == "SYSTEM_DEFAULT":
        return None
    if discovery.range == "SUBNET" and not discovery.static_peers:
        return None
    general = ""
    if discovery.loopback_only:
        general += f"<Interfaces><NetworkInterface address={quoteattr(_LOOPBACK)}/></Interfaces>"
    if discovery.range in ("LOCALHOST", "OFF"):
        general += "<AllowMulticast>false</AllowMulticast>"
    if discovery.range == "OFF":
        tag = f"gazeintent_discovery_off_{os.getpid() if pid is None else int(pid)}"
        disc = f"<ParticipantIndex>none</ParticipantIndex><Tag>{tag}</Tag>"
    else:
        peers = ((_LOOPBACK,) if discovery.range == "LOCALHOST" else ()) + discovery.static_peers
        disc = ("<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>"
                "<Peers>" + "".join(f"<Peer address={quoteattr(p)}/>" for p in dict.fromkeys(peers)) + "</Peers>")
    return ('<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any">'
            + (f"<General>{general}</General>" if general else "")
            + f"<Discovery>{disc}</Discovery></Domain></CycloneDDS>")


@dataclass
class _DomainUse:
    domain: Domain | None  # None: Cyclone's implicit domain (CYCLONEDDS_URI / defaults)
    config: str | None
    discovery: Discovery
    users: int


# Cyclone has one configuration per domain id per process; rmw_cyclonedds_cpp counts its nodes
# per domain the same way and refuses a node that asks for different discovery settings.
_domains: dict[int, _DomainUse] = {}
_domains_lock = threading.Lock()


def _acquire_domain(domain_id: int, discovery: Discovery) -> None:
    config = cyclonedds_config(discovery)
    with _domains_lock:
        use = _domains.get(domain_id)
        if use is not None:
            if use.config != config:
                raise LinkError(
                    f"DDS domain {domain_id} is already open in this process with discovery "
                    f"{use.discovery.describe()}; cannot also use {discovery.describe()}")
            use.users += 1
            return
        domain = None
        if config is not None:
            try:
                domain = Domain(domain_id, config)
            except DDSException as exc:
                raise LinkError(
                    f"could not configure DDS domain {domain_id} for discovery {discovery.describe()}: {exc} "
                    "(a participant created without gazeintent may already have opened this domain)") from exc
        _domains[domain_id] = _DomainUse(domain, config, discovery, 1)


def _release_domain(domain_id: int) -> None:
    with _domains_lock:
        use = _domains.get(domain_id)
        if use is None:
            return
        use.users -= 1
        if use.users > 0:
            return
        del _domains[domain_id]
    if use.domain is not None:
        use.domain.__del__()  # deletes the domain (its participants are gone already)


def ros_default_qos(depth: int = 10, reliable: bool = True) -> Qos:
    """ROS 2's default QoS profile as DDS QoS, with the XCDR1 data representation ROS 2 uses."""
    reliability = (
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
        if reliable
        else Policy.Reliability.BestEffort
    )
    return Qos(
        reliability,
        Policy.Durability.Volatile,
        Policy.History.KeepLast(depth),
        # ROS 2 speaks XCDR1; say so explicitly so no cyclonedds version picks XCDR2 for us.
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )


class DdsNode:
    """A DDS participant that publishes and subscribes ROS 2 topics by their ROS names.

    Readers deliver samples to callbacks on Cyclone's listener thread; an exception in a
    callback is logged and the reader keeps going (a bad sample must not stop a live loop).
    """

    def __init__(self, domain_id: int | None = None, localhost: bool = False, discovery: Discovery | None = None) -> None:
        self.domain_id = ros_domain_id() if domain_id is None else int(domain_id)
        if not 0 <= self.domain_id <= 232:
            raise LinkError(f"ROS domain id must be in 0..232, got {self.domain_id}")
        #: What decided how peers are found (``discovery.describe()`` for a log line).
        self.discovery = discovery if discovery is not None else resolve_discovery(localhost=localhost)
        _acquire_domain(self.domain_id, self.discovery)
        try:
            self.participant = DomainParticipant(self.domain_id)
        except DDSException as exc:
            _release_domain(self.domain_id)
            raise LinkError(
                f"could not create a DDS participant on domain {self.domain_id}: {exc} "
                "(check CYCLONEDDS_URI; see docs/robot.md)"
            ) from exc
        log.info("DDS participant on domain %d, discovery %s", self.domain_id, self.discovery.describe())
        self._topics: dict[str, Topic[Any]] = {}
        self._writers: dict[str, DataWriter[Any]] = {}
        self._readers: list[tuple[DataReader[Any], Listener]] = []
        self._lock = threading.Lock()
        self._closed = False

    def _topic(self, ros_name: str, data_type: type) -> Topic[Any]:
        name = dds_topic_name(ros_name)
        topic = self._topics.get(name)
        if topic is None:
            topic = Topic(self.participant, name, data_type, qos=ros_default_qos())
            self._topics[name] = topic
        elif topic.data_type is not data_type:
            raise LinkError(f"topic {ros_name!r} already used with type {topic.data_type.__name__}")
        return topic

    def _check_open(self) -> None:
        if self._closed:
            raise LinkError("the DDS link is closed")

    def writer(self, ros_name: str, data_type: type) -> DataWriter[Any]:
        """The (cached) writer for ``ros_name`` carrying ``data_type``."""
        with self._lock:
            self._check_open()
            key = dds_topic_name(ros_name)
            w = self._writers.get(key)
            if w is None:
                w = DataWriter(self.participant, self._topic(ros_name, data_type), qos=ros_default_qos())
                self._writers[key] = w
            return w

    def publish(self, ros_name: str, sample: Any) -> None:
        """Write ``sample`` on ``ros_name`` (its type picks the DDS type name)."""
        w = self.writer(ros_name, type(sample))
        try:
            w.write(sample)
        except DDSException as exc:
            raise LinkError(f"DDS write on {ros_name!r} failed: {exc}") from exc

    def subscribe(self, ros_name: str, data_type: type[T], callback: Callable[[T], None], reliable: bool = True) -> None:
        """Call ``callback(sample)`` for each valid sample of ``data_type`` arriving on ``ros_name``."""

        def on_data_available(reader: DataReader[Any] | None) -> None:
            # Cyclone can still deliver a callback while the reader is being deleted (on close);
            # the entity lookup then yields None and there is nothing left to take.
            if reader is None:
                return
            try:
                samples = reader.take(N=64)
            except DDSException as exc:
                log.warning("DDS take on %s failed: %s", ros_name, exc)
                return
            for sample in samples:
                if not sample.sample_info.valid_data:
                    continue
                try:
                    callback(sample)
                except Exception:  # noqa: BLE001
                    log.exception("callback for %s raised", ros_name)

        with self._lock:
            self._check_open()
            listener = Listener(on_data_available=on_data_available)
            reader = DataReader(
                self.participant, self._topic(ros_name, data_type), qos=ros_default_qos(reliable=reliable),
                listener=listener,
            )
            self._readers.append((reader, listener))

    def subscriber_count(self, ros_name: str, data_type: type) -> int:
        """Matched remote subscriptions of our writer on ``ros_name`` (creating the writer if needed)."""
        w = self.writer(ros_name, data_type)
        return int(w.get_publication_matched_status().current_count)

    def close(self) -> None:
        """Delete the participant and everything it owns; peers see it leave the domain at once."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._readers.clear()
            self._writers.clear()
            self._topics.clear()
            participant = self.participant
        # Outside the lock: deleting waits for running listener callbacks, which may need it.
        # dds_delete on the participant deletes its readers, writers and topics with it.
        participant.__del__()
        _release_domain(self.domain_id)


class DdsLink(RobotLink):
    """The ``dds`` backend: a ROS 2 peer over Cyclone DDS, no ROS install needed."""

    backend = "dds"

    def __init__(self, topics: LinkTopics | None = None, domain_id: int | None = None, frame_id: str = "world_camera",
                 localhost: bool = False, discovery: Discovery | None = None) -> None:
        super().__init__(topics)
        self.node = DdsNode(domain_id, localhost=localhost, discovery=discovery)
        self.frame_id = frame_id
        # Create the writers now so that remote readers match before the first publish.
        self.node.writer(self.topics.trajectory, m.JointTrajectory)
        self.node.writer(self.topics.gripper_command, m.Float64)
        self.node.writer(self.topics.selection, m.String)
        self.node.writer(self.topics.selection_detection, m.Detection2D)
        self.node.writer(self.topics.decision, m.String)

    def _publish(self, topic: str, sample: Any) -> None:
        self.node.publish(topic, sample)

    @property
    def domain_id(self) -> int:
        """The DDS domain (ROS_DOMAIN_ID) this link talks on."""
        return self.node.domain_id

    def subscribe_joint_states(self, callback: JointStateCallback) -> None:
        """Deliver every sensor_msgs/JointState on the joint states topic."""
        self.node.subscribe(self.topics.joint_states, m.JointState, callback)

    def subscribe_gripper_state(self, callback: FloatCallback) -> None:
        """Deliver every gripper state value."""
        self.node.subscribe(self.topics.gripper_state, m.Float64, lambda s: callback(float(s.data)))

    def subscribe_detections(self, topic: str, callback: DetectionCallback) -> None:
        """Deliver every vision_msgs/Detection2DArray on ``topic`` (plus converted detections)."""
        self.node.subscribe(topic, m.Detection2DArray, detections_callback(callback))

    def trajectory_subscriber_count(self) -> int:
        """Controllers subscribed to the trajectory topic."""
        return self.node.subscriber_count(self.topics.trajectory, m.JointTrajectory)

    def close(self) -> None:
        """Leave the DDS domain."""
        self.node.close()
