"""The Fast DDS profiles: discovery reaches every participant of the largest valid run, and a slow
shared-memory listener is not taken for a dead one.

Localhost discovery is unicast to the discovery ports of participant ids 0..N-1
(``maxInitialPeersRange``); rmw_fastrtps's own N is 32, short of an M = 16 run's
35 participants (test/ros/test_discovery.py shows both sides with real processes).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from swarm_formation.core.scenario import MIN_HUE_SEPARATION_DEG

REPO = Path(__file__).resolve().parents[2]
PROFILES = [REPO / "config" / "fastdds_profile.xml", REPO / "swarm_formation" / "recording" / "fastdds_recorder.xml"]
NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


UDP_PROFILE = REPO / "config" / "fastdds_udp_profile.xml"  # run_swarm.py --peers: across hosts


@pytest.mark.parametrize("profile", [*PROFILES, UDP_PROFILE], ids=lambda p: p.name)
def test_discovery_reaches_every_participant_of_the_largest_swarm(profile: Path) -> None:
    root = ET.parse(profile).getroot()
    udp = [t for t in root.iter(f"{NS}transport_descriptor") if t.findtext(f"{NS}type") == "UDPv4"]
    assert len(udp) == 1, "one UDPv4 transport, the one that expands the localhost initial peer"
    peers = int(udp[0].findtext(f"{NS}maxInitialPeersRange", "32"))
    # In use: listed among the participant's user transports (rmw_fastrtps appends its own
    # UDPv4 transport after them; the first UDPv4 transport expands the initial peers).
    used = [e.text for e in root.iter(f"{NS}userTransports") for e in e.iter(f"{NS}transport_id")]
    assert udp[0].findtext(f"{NS}transport_id") in used
    max_robots = math.floor(360.0 / MIN_HUE_SEPARATION_DEG)  # colour identities bound the swarm size
    participants = 2 * max_robots + 3  # two nodes per robot, world, recorder, launcher
    assert participants <= peers < 120, (participants, peers)  # a domain's ports leave room for 120 ids


@pytest.mark.parametrize("profile", PROFILES, ids=lambda p: p.name)
def test_a_slow_shared_memory_listener_is_not_declared_dead(profile: Path) -> None:
    """The SHM transport's health check waits 10 s, not Fast DDS's 1 s (docs/ROS.md: a port declared dead
    while its owner lives leaves the owner deaf; seen on this 2-core machine while 35 processes started)."""
    root = ET.parse(profile).getroot()
    shm = [t for t in root.iter(f"{NS}transport_descriptor") if t.findtext(f"{NS}type") == "SHM"]
    assert len(shm) == 1
    assert int(shm[0].findtext(f"{NS}healthy_check_timeout_ms", "1000")) >= 10000


def test_the_profile_across_hosts_has_no_shared_memory() -> None:
    # Every sample crosses the network: the only transport is UDPv4, and the built-in ones (SHM among them) are off.
    root = ET.parse(UDP_PROFILE).getroot()
    assert [t.findtext(f"{NS}type") for t in root.iter(f"{NS}transport_descriptor")] == ["UDPv4"]
    assert [e.text for e in root.iter(f"{NS}useBuiltinTransports")] == ["false"]


@pytest.mark.parametrize("profile", [*PROFILES, UDP_PROFILE], ids=lambda p: p.name)
def test_writers_ask_for_acknowledgements_often(profile: Path) -> None:
    """Every writer's default profile heartbeats every 0.1 s at most while a sample is unacknowledged: the
    world's end waits for its readers' acknowledgements of every frame, one heartbeat period (Fast DDS's
    default: 3 s) at worst."""
    root = ET.parse(profile).getroot()
    writers = [w for w in root.iter(f"{NS}data_writer") if w.get("is_default_profile") == "true"]
    assert len(writers) == 1
    hb = writers[0].find(f"{NS}times/{NS}heartbeatPeriod")
    assert hb is not None
    assert int(hb.findtext(f"{NS}sec")) + int(hb.findtext(f"{NS}nanosec")) / 1e9 <= 0.1


@pytest.mark.parametrize("profile", [PROFILES[0], UDP_PROFILE], ids=lambda p: p.name)
def test_participants_announce_themselves_often_while_a_run_starts(profile: Path) -> None:
    """A node that comes up after another's first announcements must not wait for the next periodic one
    (3 s by default): every 0.1 s over the first seconds (the recorder announces every 0.2 s throughout)."""
    root = ET.parse(profile).getroot()
    initial = root.find(f".//{NS}discovery_config/{NS}initialAnnouncements")
    assert initial is not None
    period = initial.find(f"{NS}period")
    period_s = int(period.findtext(f"{NS}sec", "0")) + int(period.findtext(f"{NS}nanosec", "0")) / 1e9
    assert period_s <= 0.1 and int(initial.findtext(f"{NS}count")) * period_s >= 2.5
