"""StampMatcher: pairing by stamp, and what a held primary lacks (the lock-step watchdog's message)."""

from __future__ import annotations

import time

from swarm_formation.nodes.common import StampMatcher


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
