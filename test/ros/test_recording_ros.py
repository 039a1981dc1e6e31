"""The recorder as a real process: round trip, Ctrl-C and SIGKILL at a random moment of a live stream.

The stream is a short simulated run (``recording.simbag``) published again by
``recording.replay`` at its own pace; the recorder records it with ``--time sim``.
Every check is on message log times (sim seconds, which the replay plays at
one sim second per wall second), never on wall time.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from swarm_formation.core.scenario import load_scenario  # noqa: E402
from swarm_formation.core.simulator import simulate  # noqa: E402
from swarm_formation.recording.bagio import iter_messages  # noqa: E402
from swarm_formation.recording.recover import needs_recovery, recover  # noqa: E402
from swarm_formation.recording.simbag import write_sim_bag  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
FIG5 = ROOT / "config" / "paper_fig5.yaml"
MAX_LOSS_S = 1.0  # the requirement: at most about the last second is lost


def ros_env() -> dict[str, str]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(random.randint(200, 230)),
               PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture(scope="module")
def source_bag(tmp_path_factory):
    sc = load_scenario(FIG5)
    sc = replace(sc, sensing=replace(sc.sensing, mode="ideal", quantize=True),
                 timing=replace(sc.timing, duration_s=6.0))
    result = simulate(sc, stop_at_goal=False)
    path = tmp_path_factory.mktemp("src") / "run"
    write_sim_bag(result, path)
    return path, result


def start(args: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", *args], env=env, cwd=ROOT, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, start_new_session=True)


def wait_for_file(path: Path, proc: subprocess.Popen, timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        assert proc.poll() is None, f"process exited early ({proc.returncode})"
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.05)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def record(tmp_path: Path, src: Path, *, interrupt=None):
    """Record the replay of ``src``; ``interrupt`` = (signal, after_s) hits the recorder mid-stream.

    Returns (recorded bag, log time in ns the replay had reached when the signal was sent, or None).
    """
    env = ros_env()
    bag, ready, progress = tmp_path / "rec", tmp_path / "ready", tmp_path / "progress"
    rec = start(["swarm_formation.recording.recorder", "--bag", str(bag), "--scenario", str(FIG5),
                 "--time", "sim", "--ready-file", str(ready)], env, tmp_path / "recorder.log")
    replay = None
    try:
        wait_for_file(ready, rec)
        replay = start(["swarm_formation.recording.replay", str(src), "--progress-file", str(progress)], env,
                       tmp_path / "replay.log")
        at_signal = None
        if interrupt is None:
            assert replay.wait(timeout=60) == 0
            stop(rec)
        else:
            sig, after_s = interrupt
            wait_for_file(progress, replay)
            time.sleep(after_s)
            at_signal = int(progress.read_text())
            rec.send_signal(sig)
            rec.wait(timeout=10)
        return bag, at_signal
    finally:
        for p in (replay, rec):
            if p is not None:
                stop(p)


def by_topic(bag: Path) -> dict[str, list]:
    out = defaultdict(list)
    for m in iter_messages(bag):
        out[m.topic].append(m)
    return out


def same_payload(sent: bytes, got: bytes) -> bool:
    """DDS pads a serialized payload to a multiple of 4 bytes; the message bytes themselves are untouched."""
    return got[:len(sent)] == sent and len(got) - len(sent) < 4 and not any(got[len(sent):])


def test_round_trip_and_analysis(tmp_path, source_bag):
    from swarm_formation.recording.analysis import analyze

    src, result = source_bag
    bag, _ = record(tmp_path, src)
    sent, got = by_topic(src), by_topic(bag)
    assert sent.keys() == got.keys()
    for topic, msgs in sent.items():
        assert len(got[topic]) == len(msgs), topic
        assert all(same_payload(a.data, b.data) for a, b in zip(msgs, got[topic])), topic
    summary = analyze(bag, tmp_path / "analysis")
    expected = dict(result.summary)
    for key in ("wall_time_s", "real_time_factor"):
        expected.pop(key), summary.pop(key)
    assert summary == expected


def check_loss(src: Path, bag: Path, at_signal_ns: int, what: str) -> float:
    """Every message logged more than MAX_LOSS_S before the signal is in the bag; returns the loss (s)."""
    got = {(m.topic, m.log_time_ns) for m in iter_messages(bag)}
    missing = [m for m in iter_messages(src) if (m.topic, m.log_time_ns) not in got]
    first_missing_ns = min((m.log_time_ns for m in missing), default=None)
    last_ns = max(t for _, t in got)
    loss_s = max(0.0, (at_signal_ns - last_ns) / 1e9)
    print(f"{what}: signal at log time {at_signal_ns / 1e9:.3f} s, last recorded {last_ns / 1e9:.3f} s "
          f"(lost {loss_s:.3f} s), first missing {None if first_missing_ns is None else first_missing_ns / 1e9}")
    if first_missing_ns is not None:
        assert first_missing_ns >= at_signal_ns - MAX_LOSS_S * 1e9
    return loss_s


def test_ctrl_c_at_a_random_moment_leaves_a_complete_bag(tmp_path, source_bag):
    src, _ = source_bag
    bag, at_signal = record(tmp_path, src, interrupt=(signal.SIGINT, random.uniform(1.0, 4.0)))
    assert not needs_recovery(bag)  # closed cleanly: metadata.yaml, summary and index are there
    assert check_loss(src, bag, at_signal, "SIGINT") <= MAX_LOSS_S


def test_sigkill_loses_at_most_about_a_second(tmp_path, source_bag):
    src, _ = source_bag
    bag, at_signal = record(tmp_path, src, interrupt=(signal.SIGKILL, random.uniform(1.0, 4.0)))
    assert needs_recovery(bag)
    report = recover(bag)
    assert report.messages > 0
    assert check_loss(src, bag, at_signal, "SIGKILL") <= MAX_LOSS_S
