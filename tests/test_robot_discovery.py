"""ROS 2 discovery settings → Cyclone DDS configuration, and what they do between two processes.

The second process is ``tests/_dds_peer.py`` (or ``gazeintent robot-sim``) with the environment
under test; this process subscribes. Everything stays on loopback: no test configures a range
that would send to another address (SUBNET is only checked as XML). Negative results ("they do
not see each other") are judged against a positive control from another process on the same
domain and topic: once the control's samples have been flowing for a while, discovery has had
its chance.
"""

from __future__ import annotations

import os
import random
import subprocess
import sys
import threading
import uuid
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path
from typing import Any

import pytest

from gazeintent.adapters.robot import LinkError
from gazeintent.adapters.robot import messages as m
from gazeintent.adapters.robot.dds_link import (
    DEFAULT_DISCOVERY_RANGE,
    DdsNode,
    Discovery,
    cyclonedds_config,
    resolve_discovery,
)
from gazeintent.adapters.robot.link import loopback_config_path, rclpy_discovery_env

pytestmark = pytest.mark.timeout(120)

HERE = Path(__file__).resolve().parent
NS = {"c": "https://cdds.io/config"}
DISCOVERY_VARS = ("CYCLONEDDS_URI", "ROS_DOMAIN_ID", "ROS_LOCALHOST_ONLY", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                  "ROS_STATIC_PEERS")
LOCALHOST = Discovery("LOCALHOST", (), "test")
_domains = random.sample(range(202, 233), 12)  # this module's own domain ids (others use 50..201)


def _xml(config: str | None) -> ET.Element:
    assert config is not None
    return ET.fromstring(config)


def _peers(root: ET.Element) -> list[str]:
    return [p.get("address", "") for p in root.findall("c:Domain/c:Discovery/c:Peers/c:Peer", NS)]


def _text(root: ET.Element, path: str) -> str | None:
    el = root.find(path, NS)
    return None if el is None else el.text


def _interfaces(root: ET.Element) -> list[str]:
    return [i.get("address", "") for i in root.findall("c:Domain/c:General/c:Interfaces/c:NetworkInterface", NS)]


# -- the pure part ----------------------------------------------------------------------------

def test_nothing_set_means_this_machine_only() -> None:
    d = resolve_discovery({})
    assert DEFAULT_DISCOVERY_RANGE == "LOCALHOST" and d.range == "LOCALHOST" and d.loopback_only
    root = _xml(cyclonedds_config(d))
    assert _interfaces(root) == ["127.0.0.1"]
    assert _text(root, "c:Domain/c:General/c:AllowMulticast") == "false"
    assert _peers(root) == ["127.0.0.1"]
    assert _text(root, "c:Domain/c:Discovery/c:ParticipantIndex") == "auto"


def test_ros_variables_as_rcl_reads_them(caplog: pytest.LogCaptureFixture) -> None:
    assert resolve_discovery({"ROS_LOCALHOST_ONLY": "1"}).range == "LOCALHOST"
    assert resolve_discovery({"ROS_LOCALHOST_ONLY": "0"}).range == DEFAULT_DISCOVERY_RANGE
    with caplog.at_level("WARNING"):
        d = resolve_discovery({"ROS_LOCALHOST_ONLY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                               "ROS_STATIC_PEERS": "10.1.2.3"})
    assert (d.range, d.static_peers) == ("LOCALHOST", ()) and "ignoring ROS_STATIC_PEERS" in caplog.text
    for rng in ("SUBNET", "LOCALHOST", "OFF", "SYSTEM_DEFAULT"):
        assert resolve_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": rng}).range == rng
    caplog.clear()
    with caplog.at_level("WARNING"):
        assert resolve_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": "subnet"}).range == "LOCALHOST"  # names are exact
    assert "invalid ROS_AUTOMATIC_DISCOVERY_RANGE='subnet'" in caplog.text
    d = resolve_discovery({"ROS_STATIC_PEERS": " 10.0.0.5 ;robot.local;; "})
    assert d.static_peers == ("10.0.0.5", "robot.local") and d.range == DEFAULT_DISCOVERY_RANGE
    caplog.clear()
    with caplog.at_level("WARNING"):
        off = resolve_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF", "ROS_STATIC_PEERS": "127.0.0.1"})
    assert off.static_peers == () and "ignoring ROS_STATIC_PEERS" in caplog.text


def test_cyclonedds_uri_and_the_localhost_flag_win(caplog: pytest.LogCaptureFixture) -> None:
    env = {"CYCLONEDDS_URI": "file:///etc/mine.xml", "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}
    d = resolve_discovery(env)
    assert d.cyclonedds_uri == "file:///etc/mine.xml" and cyclonedds_config(d) is None  # Cyclone reads it itself
    with caplog.at_level("WARNING"):
        forced = resolve_discovery(env, localhost=True)
    assert forced.cyclonedds_uri is None and forced.range == "LOCALHOST" and forced.loopback_only
    assert "ignoring CYCLONEDDS_URI" in caplog.text
    assert resolve_discovery({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, localhost=True).range == "LOCALHOST"


def test_each_range_maps_to_cyclone_like_rmw_cyclonedds() -> None:
    assert cyclonedds_config(Discovery("SYSTEM_DEFAULT")) is None
    assert cyclonedds_config(Discovery("SUBNET")) is None  # Cyclone's default: multicast
    sub = _xml(cyclonedds_config(Discovery("SUBNET", ("10.0.0.5", "robot.local"))))
    assert _peers(sub) == ["10.0.0.5", "robot.local"] and _interfaces(sub) == []
    assert _text(sub, "c:Domain/c:General/c:AllowMulticast") is None  # multicast stays on
    off = _xml(cyclonedds_config(Discovery("OFF"), pid=4242))
    assert _peers(off) == [] and _interfaces(off) == ["127.0.0.1"]
    assert _text(off, "c:Domain/c:General/c:AllowMulticast") == "false"
    assert _text(off, "c:Domain/c:Discovery/c:Tag") == "gazeintent_discovery_off_4242"
    assert cyclonedds_config(Discovery("OFF"), pid=1) != cyclonedds_config(Discovery("OFF"), pid=2)
    remote = Discovery("LOCALHOST", ("192.168.56.101",))
    root = _xml(cyclonedds_config(remote))
    # a peer on another machine cannot be reached over lo: no interface restriction then
    assert not remote.loopback_only and _interfaces(root) == [] and _peers(root) == ["127.0.0.1", "192.168.56.101"]
    local = Discovery("LOCALHOST", ("localhost", "127.0.0.1:7410", "[::1]:7410"))
    assert local.loopback_only and _peers(_xml(cyclonedds_config(local))) == ["127.0.0.1", "localhost",
                                                                              "127.0.0.1:7410", "[::1]:7410"]
    odd = 'a"b<c>&d'
    assert _peers(_xml(cyclonedds_config(Discovery("SUBNET", (odd,))))) == [odd]  # escaped, not injected


def test_rclpy_gets_the_same_default_through_the_variables_rcl_reads() -> None:
    both = {"ROS_LOCALHOST_ONLY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}  # Humble reads one, Jazzy the other
    assert rclpy_discovery_env({}) == both
    assert rclpy_discovery_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) == {}  # the user decided
    assert rclpy_discovery_env({"CYCLONEDDS_URI": "file:///x.xml"}) == {}
    assert rclpy_discovery_env({"ROS_STATIC_PEERS": "10.0.0.5"}) == {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    assert rclpy_discovery_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, localhost=True) == both


def test_shipped_loopback_file_is_the_localhost_configuration() -> None:
    def canon(root: ET.Element) -> list[tuple[str, str, tuple[tuple[str, str], ...]]]:
        return [(e.tag, (e.text or "").strip(), tuple(sorted(e.attrib.items()))) for e in root.iter()]

    shipped = ET.parse(loopback_config_path()).getroot()
    assert canon(shipped) == canon(_xml(cyclonedds_config(LOCALHOST)))


def test_one_discovery_setting_per_domain_per_process() -> None:
    domain = _domains[0]
    a = DdsNode(domain, discovery=LOCALHOST)
    try:
        b = DdsNode(domain, discovery=Discovery("LOCALHOST", (), "another caller"))  # same XML: shared
        with pytest.raises(LinkError, match=f"domain {domain} is already open in this process with discovery LOCALHOST"):
            DdsNode(domain, discovery=Discovery("OFF"))
        b.close()
    finally:
        a.close()
    c = DdsNode(domain, discovery=Discovery("OFF"))  # all closed: the domain can be configured anew
    assert c.discovery.range == "OFF"
    c.close()


# -- two processes ----------------------------------------------------------------------------

def _env(**settings: str) -> dict[str, str]:
    """This environment without any discovery setting inherited from the test session, plus ``settings``."""
    env = {k: v for k, v in os.environ.items() if k not in DISCOVERY_VARS}
    env.update(settings)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Peer:
    """``tests/_dds_peer.py`` in a subprocess, publishing ``<tag> <n>`` on ``topic``."""

    def __init__(self, env: dict[str, str], topic: str, tag: str, *extra: str) -> None:
        self.proc = subprocess.Popen([sys.executable, str(HERE / "_dds_peer.py"), "--topic", topic, "--tag", tag, *extra],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, env=env)
        self.ready = _line_with(self.proc, "ready ")

    def stop(self) -> str:
        try:
            out, _ = self.proc.communicate(timeout=20)  # closes its stdin: it stops and leaves the domain
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        return out


def _line_with(proc: subprocess.Popen[str], marker: str, timeout: float = 30.0) -> str:
    """The output of ``proc`` up to the first line containing ``marker`` (log lines may come first).

    Bounded: a thread reads, this one waits on an event with a timeout.
    """
    lines: list[str] = []
    found = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if marker in line:
                found.set()
                return

    threading.Thread(target=read, daemon=True).start()
    if not found.wait(timeout):
        proc.kill()
        pytest.fail(f"second process did not get ready: {lines!r}")
    return "".join(lines)


class Inbox:
    """A subscriber in this process counting samples by tag, with bounded waits."""

    def __init__(self, domain: int, topic: str, discovery: Discovery = LOCALHOST) -> None:
        self.node = DdsNode(domain, discovery=discovery)
        self.counts: Counter[str] = Counter()
        self._cv = threading.Condition()
        self.node.subscribe(topic, m.String, self._on)

    def _on(self, msg: Any) -> None:
        with self._cv:
            self.counts[msg.data.split(" ", 1)[0]] += 1
            self._cv.notify_all()

    def wait_for(self, tag: str, count: int, timeout: float = 30.0) -> bool:
        """Wait until ``count`` samples tagged ``tag`` arrived (False after ``timeout`` s)."""
        with self._cv:
            return self._cv.wait_for(lambda: self.counts[tag] >= count, timeout)

    def close(self) -> None:
        self.node.close()


def _topic() -> str:
    return f"/gazeintent_test/discovery_{uuid.uuid4().hex[:12]}"  # no crosstalk with other runs


def _control_flowed(inbox: Inbox, tag: str) -> None:
    """The positive control: the first sample, then 25 more (0.5 s of discovery for everyone else)."""
    assert inbox.wait_for(tag, 1), f"no sample from the control peer {tag!r}"
    first = inbox.counts[tag]
    assert inbox.wait_for(tag, first + 25)


def test_domain_ids_separate_processes() -> None:
    same, other = _domains[1], _domains[2]
    topic = _topic()
    a, b = Inbox(same, topic), Inbox(other, topic)
    peer = Peer(_env(ROS_DOMAIN_ID=str(same)), topic, "p")
    try:
        assert "LOCALHOST" in peer.ready
        _control_flowed(a, "p")  # the same ROS_DOMAIN_ID sees it
        assert b.counts["p"] == 0  # another domain id, same machine, same topic: nothing
    finally:
        peer.stop()
        a.close()
        b.close()


@pytest.mark.parametrize("setting", [{"ROS_LOCALHOST_ONLY": "1"}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
                                     {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "127.0.0.1;localhost"},
                                     {}], ids=["localhost_only", "range_localhost", "localhost_with_peers", "nothing_set"])
def test_localhost_settings_reach_a_peer_over_loopback(setting: dict[str, str]) -> None:
    domain, topic = _domains[3], _topic()
    inbox = Inbox(domain, topic)
    peer = Peer(_env(ROS_DOMAIN_ID=str(domain), **setting), topic, "p")
    try:
        assert "LOCALHOST (this machine only" in peer.ready
        assert inbox.wait_for("p", 10)
    finally:
        peer.stop()
        inbox.close()


def test_discovery_off_isolates_even_from_static_peers() -> None:
    domain, topic = _domains[4], _topic()
    inbox = Inbox(domain, topic)
    off = Peer(_env(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="OFF", ROS_STATIC_PEERS="127.0.0.1"),
               topic, "off")
    control = Peer(_env(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"), topic, "on")
    try:
        assert "ready OFF" in off.ready
        assert "ignoring ROS_STATIC_PEERS" in off.ready  # as ROS 2 does: OFF means no discovery at all
        _control_flowed(inbox, "on")
        assert inbox.counts["off"] == 0
    finally:
        off.stop()
        control.stop()
        inbox.close()


def test_cyclonedds_uri_overrides_the_ros_variables() -> None:
    domain, topic = _domains[5], _topic()
    inbox = Inbox(domain, topic)
    # OFF would isolate it (test above); the user's Cyclone file decides instead
    peer = Peer(_env(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="OFF",
                     CYCLONEDDS_URI="file://" + loopback_config_path()), topic, "p")
    try:
        assert "from CYCLONEDDS_URI=file://" in peer.ready
        assert inbox.wait_for("p", 10)
    finally:
        peer.stop()
        inbox.close()


def test_robot_sim_localhost_flag_overrides_cyclonedds_uri() -> None:
    domain = _domains[6]
    # a CYCLONEDDS_URI that would keep robot-sim away from everyone (its own domain tag)
    isolating = ('<CycloneDDS xmlns="https://cdds.io/config"><Domain Id="any"><General><Interfaces>'
                 '<NetworkInterface address="127.0.0.1"/></Interfaces><AllowMulticast>false</AllowMulticast></General>'
                 '<Discovery><Tag>nobody_else</Tag></Discovery></Domain></CycloneDDS>')
    states = threading.Event()
    got: list[Any] = []
    node = DdsNode(domain, discovery=LOCALHOST)
    node.subscribe("/joint_states", m.JointState, lambda s: (got.append(s), len(got) >= 5 and states.set()))
    proc = subprocess.Popen([sys.executable, "-m", "gazeintent.apps.cli", "robot-sim", "--localhost", "--duration", "60",
                             "--rate", "50"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=_env(ROS_DOMAIN_ID=str(domain), CYCLONEDDS_URI=isolating))
    try:
        ready = _line_with(proc, "robot-sim ready")
        assert "robot-sim ready" in ready and f"domain {domain}" in ready and "--localhost" in ready
        assert states.wait(30), "no joint states from robot-sim --localhost"
        assert got[0].name[0] == "shoulder_pan_joint"
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=20)
        node.close()
    assert "ignoring CYCLONEDDS_URI" in ready and "robot-sim stopped" in out
