"""The launcher's --processes modes and the multi-node host's command line (no ROS needed)."""

from __future__ import annotations

import os
import sys

import pytest

from swarm_formation.launcher.errors import LaunchArgumentError
from swarm_formation.launcher.run import PROCESS_MODES, parse_peers, parse_robots, robot_processes
from swarm_formation.nodes.host import parse_spec


def test_each_mode_places_every_robot_node_exactly_once():
    ids = (1, 2, 3)
    for camera in (True, False):
        kinds = ["depth_estimator", "controller"] if camera else ["controller"]
        want = sorted((k, rid) for rid in ids for k in kinds)
        for mode in PROCESS_MODES:
            procs = robot_processes(ids, camera, mode)
            assert sorted(n for _, nodes in procs for n in nodes) == want, mode
        assert [name for name, _ in robot_processes(ids, camera, "robot")] == ["robot1", "robot2", "robot3"]
        assert [name for name, _ in robot_processes(ids, camera, "swarm")] == ["robots"]
        cores = [name for name, _ in robot_processes(ids, camera, "cores")]
        assert len(cores) == min(len(ids), os.cpu_count() or 1)
        if len(cores) == 2:  # robot k in process k mod n: neighbours in robot order go to different cores
            assert cores == ["robots1+3", "robots2"]
        assert len(robot_processes(ids, camera, "node")) == len(want)
    assert robot_processes((), True, "swarm") == []


def test_host_node_specs():
    assert parse_spec("controller:/robot3:/tmp/p:x.yaml") == ("controller", "/robot3", "/tmp/p:x.yaml")
    for bad in ("controller:/robot3", "world:/robot3:p.yaml", "controller:robot3:p.yaml", "::"):
        with pytest.raises(ValueError, match="node "):
            parse_spec(bad)


def test_robots_none_and_peers():
    assert parse_robots("none", (1, 2)) == ()
    assert parse_peers(None) is None
    assert parse_peers("10.213.0.1, 10.213.0.2") == ("10.213.0.1", "10.213.0.2")
    for bad in ("", "10.213.0.300", "host-a"):
        with pytest.raises(LaunchArgumentError, match="--peers"):
            parse_peers(bad)


@pytest.mark.skipif(not hasattr(os, "SCHED_BATCH"), reason="no SCHED_BATCH on this platform")
def test_a_batch_child_runs_under_sched_batch_and_a_plain_one_does_not(tmp_path):
    from swarm_formation.launcher.processes import Child, stop_all

    probe = [sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"]
    lines: list[str] = []
    children = [Child(name, probe, dict(os.environ), tmp_path / f"{name}.log", lines.append, batch=batch)
                for name, batch in (("batch", True), ("plain", False))]
    for c in children:
        c.proc.wait(timeout=30)
    stop_all(children)
    got = {c.name: (tmp_path / f"{c.name}.log").read_text().split() for c in children}
    assert got == {"batch": [str(os.SCHED_BATCH)], "plain": [str(os.SCHED_OTHER)]}
