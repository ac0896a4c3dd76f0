"""DDS probes for checking a ROS 2 link from the outside: raw samples and discovered endpoints.

:class:`RawCapture` records the serialised bytes (4-byte encapsulation header + CDR payload) of
every sample arriving on a topic, exactly as they came off the wire; :func:`discovered_endpoints`
lists the publications/subscriptions DDS discovery reports (topic, type name, QoS). Both are what
one needs to ask "does the robot side see what ROS 2 would send?" — the tests use them, and they
help when bringing up a real robot (``gazeintent ros-probe --help``).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any

from gazeintent._extras import optional
from gazeintent.adapters.ros_messages import DdsMessage
from gazeintent.apps.cli_args import int_range, positive_float

# Imported here but checked where used (_deps.check()), so that --help works without the extra.
with optional("gazeintent ros-probe") as _deps:
    from cyclonedds._clayer import ddspy_take
    from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication, BuiltinTopicDcpsSubscription
    from cyclonedds.core import InstanceState, Listener, SampleState, ViewState
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from gazeintent.adapters.robot.dds_link import DdsNode, ros_default_qos
    from gazeintent.adapters.robot.link import dds_topic_name

__all__ = ["RawCapture", "Endpoint", "discovered_endpoints", "main"]


class RawCapture:
    """Collect the raw serialised samples arriving on ROS topic ``ros_name`` of type ``data_type``.

    ``samples`` is a list of ``(monotonic arrival time, bytes)``; :meth:`decoded` deserialises them.
    """

    def __init__(self, participant: DomainParticipant, ros_name: str, data_type: type[DdsMessage], reliable: bool = True) -> None:
        _deps.check()
        self.data_type = data_type
        self.samples: list[tuple[float, bytes]] = []
        self._cv = threading.Condition()
        mask = SampleState.Any | ViewState.Any | InstanceState.Any

        def on_data_available(reader: DataReader[Any]) -> None:
            ret = ddspy_take(reader._ref, mask, 64)  # noqa: SLF001  (the wrapper would deserialise)
            if isinstance(ret, int):
                return
            with self._cv:
                for data, info in ret:
                    if info.valid_data:
                        self.samples.append((time.monotonic(), bytes(data)))
                self._cv.notify_all()

        self._listener = Listener(on_data_available=on_data_available)
        self._topic: Topic[Any] = Topic(participant, dds_topic_name(ros_name), data_type, qos=ros_default_qos())
        self.reader = DataReader(participant, self._topic, qos=ros_default_qos(depth=100, reliable=reliable),
                                 listener=self._listener)

    def wait_for(self, count: int, timeout_s: float) -> bool:
        """Wait until at least ``count`` samples arrived; False on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while len(self.samples) < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(left)
            return True

    def decoded(self) -> list[Any]:
        """The samples deserialised with ``data_type``."""
        with self._cv:
            return [self.data_type.deserialize(b) for _, b in self.samples]

    def writer_count(self) -> int:
        """Matched remote writers."""
        return int(self.reader.get_subscription_matched_status().current_count)


@dataclass(frozen=True)
class Endpoint:
    """A discovered DDS endpoint."""

    kind: str  # "publication" | "subscription"
    topic_name: str
    type_name: str
    qos: str

    def as_dict(self) -> dict[str, str]:
        """JSON-friendly form."""
        return {"kind": self.kind, "topic_name": self.topic_name, "type_name": self.type_name, "qos": self.qos}


def discovered_endpoints(participant: DomainParticipant, wait_s: float = 1.0, until_topic: str | None = None) -> list[Endpoint]:
    """Publications and subscriptions seen by discovery within ``wait_s`` (ours included).

    With ``until_topic`` (a DDS topic name like ``rt/joint_states``) it returns as soon as a
    publication on that topic has been seen (or after ``wait_s``).
    """
    _deps.check()
    readers = {
        "publication": BuiltinDataReader(participant, BuiltinTopicDcpsPublication),
        "subscription": BuiltinDataReader(participant, BuiltinTopicDcpsSubscription),
    }
    found: dict[tuple[str, str], Endpoint] = {}
    deadline = time.monotonic() + wait_s
    while True:
        for kind, reader in readers.items():
            for s in reader.take(N=256):
                if not getattr(s, "topic_name", None) or s.topic_name.startswith("DCPS"):
                    continue  # skip disposals and the builtin readers themselves
                found[(kind, str(s.key))] = Endpoint(kind, s.topic_name, s.type_name, repr(s.qos))
        # A publisher is what a caller waits for: the subscriber side (a robot's controller) is
        # usually there long before the node that will publish to it.
        if until_topic is not None and any(e.topic_name == until_topic and e.kind == "publication" for e in found.values()):
            break
        if time.monotonic() >= deadline:
            break
        time.sleep(0.05)
    return sorted(found.values(), key=lambda e: (e.topic_name, e.kind))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``gazeintent ros-probe``."""
    parser.description = ("List the DDS publications/subscriptions (topic, type name, QoS) visible on a domain, "
                          "as JSON lines. Discovery follows the same ROS_* variables as every gazeintent participant.")
    parser.add_argument("--domain-id", type=int_range(0, 232), default=None, help="DDS domain (default: $ROS_DOMAIN_ID or 0)")
    parser.add_argument("--wait", type=positive_float, default=2.0, help="seconds to listen (default 2)")
    parser.add_argument("--until-topic", default=None,
                        help="stop early once a publication on this DDS topic (e.g. rt/joint_states) is seen")
    parser.add_argument("--localhost", "--loopback", action="store_true",
                        help="this machine only (loopback), whatever ROS_* discovery variables or CYCLONEDDS_URI say")


def main(args: argparse.Namespace) -> int:
    """Run ``gazeintent ros-probe``: print the discovered endpoints as JSON lines."""
    _deps.check()
    node = DdsNode(args.domain_id, localhost=args.localhost)  # discovery as every gazeintent DDS participant
    print(f"probe: domain {node.domain_id}, discovery {node.discovery.describe()}", file=sys.stderr, flush=True)
    try:
        for e in discovered_endpoints(node.participant, args.wait, args.until_topic):
            print(json.dumps(e.as_dict()), flush=True)
    finally:
        node.close()
    return 0
