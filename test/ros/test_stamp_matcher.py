"""StampMatcher: pairing by stamp, and what a held primary lacks (the lock-step watchdog's message, HeldCheck)."""

from __future__ import annotations

import time

from swarm_formation.nodes.common import HeldCheck, StampMatcher


def test_pairs_by_stamp_in_order_and_reports_what_a_held_primary_lacks() -> None:
    m = StampMatcher(("odom", "pan"))
    assert m.add_primary(2, "d2") == []
    assert m.add_side("odom", 2, "o2") == []
    assert m.held(0.0)[::2] == (2, ["pan"])  # (stamp, _, missing streams)
    assert m.held(60.0) is None  # not held that long yet
    assert m.add_primary(4, "d4") == []
    assert m.add_side("pan", 2, "p2") == [("d2", {"odom": "o2", "pan": "p2"})]
    time.sleep(0.01)
    key, age, missing = m.held(0.005)
    assert (key, missing) == (4, ["odom", "pan"]) and age >= 0.005
    m.add_side("odom", 4, "o4")
    assert m.add_side("pan", 4, "p4") == [("d4", {"odom": "o4", "pan": "p4"})]
    assert m.held(0.0) is None


def test_held_check_names_a_missing_publisher_only_while_side_messages_still_arrive() -> None:
    m = StampMatcher(("pan",))
    check = HeldCheck(m, "camera/image_raw", after_s=0.0)
    assert check(0) is None  # nothing has arrived at all: not yet started
    m.add_side("pan", 1, "p1")
    assert check(0) == ("camera/image_raw: no publisher matched, while pan arrive: is its node running, "
                        "and does DDS discovery reach it?")  # unmatched at two checks, pan arriving between
    m.add_side("pan", 2, "p2")
    assert check(1) is None  # the image's publisher is there
    m.add_side("pan", 3, "p3")
    # The world ends between two checks: pan arrived before its end, its publishers are gone now.
    assert check(0) is None
    assert check(0) is None  # and nothing new since
    m.add_side("pan", 5, "p5")
    assert check(0) is not None  # pan arrives again while the image's publisher stays gone: a fault
    m.add_primary(4, "i4")  # a frame whose pan never comes is still reported as held
    assert check(0).startswith("camera/image_raw of t = 0.000 s held for 0 s: no pan of that stamp")
