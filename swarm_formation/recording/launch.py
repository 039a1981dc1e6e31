"""The launcher's recording hooks: record every run into ``--out DIR/bag`` and analyse it at the end.

``scripts/run_swarm.py`` (``swarm_formation/launcher/run.py``) calls three functions:

- :func:`add_arguments` on its parser: ``--no-record``, ``--record-images``, ``--no-analysis``;
- :func:`start_recorder` before it spawns the world: starts the recorder process
  (``python -m swarm_formation.recording.recorder``, in the run's ROS
  environment) and returns it as a launcher ``Child`` (or None with
  ``--no-record``), which the launcher watches and stops like any node. The
  world waits for the recorder's report that it has matched every publisher
  before frame 0, so the launcher does not wait for it here;
- :func:`finish` after the run: the recorder has closed the bag when the
  launcher stopped it (SIGINT); a bag a killed recorder left is recovered; then
  ``scripts/analyze_bag.py``'s analysis writes ``DIR/analysis/`` unless
  ``--no-analysis``.

The recorder is stopped with every other process; as the world has already
exited when a run ends normally, the bag then holds everything the world
published, and the world's ``summary.json`` (``--summary-file``), as ``/sim/summary``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml

from swarm_formation.recording.bagio import scenario_yaml

RECORDER_PROFILE = Path(__file__).with_name("fastdds_recorder.xml")  # announces itself often: see the file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The recording options of the launcher."""
    g = parser.add_argument_group("recording")
    g.add_argument("--no-record", action="store_true", help="do not record the run into OUT/bag")
    g.add_argument("--record-images", action="store_true", help="record camera frames too (large)")
    g.add_argument("--no-analysis", action="store_true", help="do not analyse the bag into OUT/analysis at the end")


def effective_scenario_yaml(sc) -> str:
    """The scenario as run (the launcher's --duration and --seed applied), as stored in the bag."""
    doc = yaml.safe_load(scenario_yaml(sc))
    doc["seed"] = int(sc.seed)
    doc.setdefault("timing", {})["duration_s"] = float(sc.timing.duration_s)
    return yaml.safe_dump(doc, sort_keys=False)


def _free_bag_path(out: Path) -> Path:
    bag = out / "bag"
    if bag.exists():  # an earlier run into the same --out: keep it, never overwrite
        bag.rename(out / f"bag-{time.strftime('%Y%m%d-%H%M%S')}")
    return bag


def start_recorder(run, env: dict[str, str]):
    """Start the recorder of a launcher ``Run`` and wait until it is subscribed; None with --no-record."""
    from swarm_formation.launcher.processes import Child

    if getattr(run.args, "no_record", False):
        return None
    out = Path(run.out)
    rec_dir = out / "recording"
    rec_dir.mkdir(parents=True, exist_ok=True)
    scenario = rec_dir / "scenario.yaml"
    scenario.write_text(effective_scenario_yaml(run.sc), encoding="utf-8")
    ready = rec_dir / "ready"
    ready.unlink(missing_ok=True)
    bag = _free_bag_path(out)
    argv = [sys.executable, "-m", "swarm_formation.recording.recorder", "--bag", str(bag), "--scenario",
            str(scenario), "--time", "sim", "--ready-file", str(ready), "--summary-file", str(out / "summary.json")]
    if getattr(run.args, "record_images", False):
        argv.append("--record-images")
    argv.append("--report-matched")  # the world waits for the recorder's match before frame 0
    if run.lockstep:  # the lock-step nodes publish transient local
        argv.append("--transient-local")
    if RECORDER_PROFILE.exists():  # (a non-editable install without package data runs with the run's profile)
        env = dict(env, FASTRTPS_DEFAULT_PROFILES_FILE=str(RECORDER_PROFILE))
    # Not waited for: the world does not send frame 0 before the recorder has matched every
    # publisher (--report-matched), so the nodes start alongside it.
    child = Child("recorder", argv, env, out / "logs" / "recorder.log", run.console.line)
    run.recording_bag = bag
    return child


def finish(run, code: int) -> int:
    """After the run: recover the bag if its recorder was killed, then analyse it; returns ``code`` unchanged."""
    bag = getattr(run, "recording_bag", None)
    if bag is None or not Path(bag).exists():
        return code
    from swarm_formation.recording.errors import RecordingError
    from swarm_formation.recording.recover import needs_recovery, recover

    say = run.console.line
    try:
        if needs_recovery(bag):
            r = recover(bag)
            say(f"[recording] the recorder did not close {bag}: recovered {r.messages} messages")
        say(f"[recording] bag: {bag}")
        if not getattr(run.args, "no_analysis", False):
            from swarm_formation.recording.analysis import analyze

            out = Path(run.out) / "analysis"
            s = analyze(bag, out)
            say(f"[recording] analysis of the bag: {out} (reached_goal {s['reached_goal']}, "
                f"sim time {s['sim_time_s']:.2f} s)")
    except RecordingError as exc:
        say(f"[recording] error: {exc}")
    return code
