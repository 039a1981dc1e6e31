"""What the launcher needs to record every run into ``--out DIR/bag`` and analyse it at the end.

``scripts/run_swarm.py`` (``swarm_formation/launcher/run.py``) calls three functions:

- :func:`add_arguments` on its parser: ``--no-record``, ``--record-images``, ``--no-analysis``,
  ``--video``;
- :func:`recorder_launch` before it spawns the world: the recorder process's
  command line (``python -m swarm_formation.recording.recorder``), the
  environment it adds to the run's ROS environment, and the bag it writes. The
  launcher starts it, watches and stops it like any node. The world waits for
  the recorder's report that it has matched every publisher before frame 0, so
  the launcher does not wait for it;
- with ``--live``, :func:`check_live` on the arguments and :func:`live_launch`: the live
  view's command line (``python -m swarm_formation.recording.live``, a Foxglove
  WebSocket server); the launcher starts it with the nodes and stops it with them;
- :func:`preload_analysis` once every node has matched: the analysis's imports, in the background;
- :func:`finish` after the run: the recorder has closed the bag when the
  launcher stopped it (SIGINT); a bag a killed recorder left is recovered; then
  ``scripts/analyze_bag.py``'s analysis writes ``DIR/analysis/`` unless
  ``--no-analysis``, and with ``--video`` ``scripts/render_video.py``'s video of
  the bag goes to ``DIR/run.mp4``.

The bag holds the world's summary as ``/sim/summary``: the world publishes it
at its end (transient local) and waits until its readers, the recorder among
them, have it.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import yaml

from swarm_formation.core.resources import ResourceError
from swarm_formation.recording.bagio import scenario_yaml
from swarm_formation.recording.errors import RecordingError

RECORDER_PROFILE = Path(__file__).with_name("fastdds_recorder.xml")  # announces itself often: see the file
LIVE_HOST = "127.0.0.1"  # the live view serves this machine only


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The recording options of the launcher."""
    g = parser.add_argument_group("recording")
    g.add_argument("--no-record", action="store_true", help="do not record the run into OUT/bag")
    g.add_argument("--record-images", action="store_true", help="record camera frames too (large)")
    g.add_argument("--no-analysis", action="store_true", help="do not analyse the bag into OUT/analysis at the end")
    g.add_argument("--video", action="store_true",
                   help="write OUT/run.mp4 at the end: the run's video, drawn from the bag (scripts/render_video.py)")
    g.add_argument("--live", action="store_true",
                   help="serve the run live to Foxglove (ws://localhost:PORT) while it runs (needs the 'live' extra)")
    g.add_argument("--live-port", type=int, default=8765, metavar="PORT",
                   help="port of the live view (0: any free one; default: %(default)s)")


def check_live(args) -> str | None:
    """Why ``--live`` cannot be served (one line naming the option), or None."""
    if not getattr(args, "live", False):
        return None
    from swarm_formation.recording.live import port_free

    if not 0 <= args.live_port <= 65535:
        return f"--live-port must be 0..65535, got {args.live_port}"
    try:
        import foxglove  # noqa: F401
    except ImportError:
        return "--live needs the foxglove-sdk package: pip install -e '.[live]'"
    if args.live_port and not port_free(LIVE_HOST, args.live_port):
        return f"--live-port {args.live_port}: the port is in use on {LIVE_HOST}"
    return None


def live_launch(out: Path, sc, port: int) -> list[str]:
    """The live view's command line for a run into ``out`` (the scenario as run in ``out/recording``)."""
    rec_dir = out / "recording"
    rec_dir.mkdir(parents=True, exist_ok=True)
    scenario = rec_dir / "scenario.yaml"
    scenario.write_text(effective_scenario_yaml(sc), encoding="utf-8")
    return [sys.executable, "-m", "swarm_formation.recording.live", "--scenario", str(scenario), "--host", LIVE_HOST,
            "--port", str(port)]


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


@dataclass(frozen=True)
class RecorderLaunch:
    """How the launcher starts a run's recorder: its command line, environment additions and bag."""

    argv: list[str]
    env: dict[str, str]
    bag: Path


def recorder_launch(out: Path, sc, *, record_images: bool, lockstep: bool) -> RecorderLaunch:
    """The recorder process of a run into ``out`` (``out/bag``; the scenario as run in ``out/recording``)."""
    rec_dir = out / "recording"
    rec_dir.mkdir(parents=True, exist_ok=True)
    scenario = rec_dir / "scenario.yaml"
    scenario.write_text(effective_scenario_yaml(sc), encoding="utf-8")
    ready = rec_dir / "ready"
    ready.unlink(missing_ok=True)
    bag = _free_bag_path(out)
    argv = [sys.executable, "-m", "swarm_formation.recording.recorder", "--bag", str(bag), "--scenario",
            str(scenario), "--time", "sim", "--ready-file", str(ready)]
    if record_images:
        argv.append("--record-images")
    argv.append("--report-matched")  # the world waits for the recorder's match before frame 0
    argv.append("--tf")  # no node of a simulated run publishes transforms: the recorder derives them
    if lockstep:  # the lock-step nodes publish transient local
        argv.append("--transient-local")
    env = {}
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(recorder_profile())
    return RecorderLaunch(argv, env, bag)


def recorder_profile() -> Path:
    """The recorder's Fast DDS profile (package data); ResourceError when the install left it out."""
    if not RECORDER_PROFILE.is_file():
        raise ResourceError(f"{RECORDER_PROFILE}: no such file (package data of swarm_formation.recording)")
    return RECORDER_PROFILE


def preload_analysis() -> threading.Thread:
    """Import what :func:`finish`'s analysis needs (matplotlib, rosbags and its typestore) in a background
    thread, while the run goes on: at the end they cost 1-1.5 s of the run's wall time, during a lock-step
    run a core is mostly idle."""

    def load() -> None:
        from swarm_formation.core.viz import plots  # noqa: F401
        from swarm_formation.recording import analysis  # noqa: F401
        from swarm_formation.recording.bagio import typestore

        typestore()

    t = threading.Thread(target=load, daemon=True, name="preload-analysis")
    t.start()
    return t


def finish(bag: Path, out: Path, say: Callable[[str], None], *, analysis: bool = True, video: bool = False) -> None:
    """After the run: recover the bag if its recorder was killed, analyse it into ``out/analysis``, draw
    ``out/run.mp4`` with ``video``."""
    if not Path(bag).exists():
        return
    from swarm_formation.core.errors import VideoError
    from swarm_formation.recording.recover import needs_recovery, recover

    try:
        if needs_recovery(bag):
            r = recover(bag)
            say(f"[recording] the recorder did not close {bag}: recovered {r.messages} messages")
        say(f"[recording] bag: {bag}")
        if analysis:
            from swarm_formation.recording.analysis import analyze

            s = analyze(bag, out / "analysis")
            say(f"[recording] analysis of the bag: {out / 'analysis'} (reached_goal {s['reached_goal']}, "
                f"sim time {s['sim_time_s']:.2f} s)")
        if video:
            from swarm_formation.core.progress import TextProgress
            from swarm_formation.recording.bag_video import render_bag_video

            info = render_bag_video(bag, out / "run.mp4", progress=TextProgress("[video]", sys.stdout))
            say(f"[recording] video: {info.describe()}")
    except (RecordingError, VideoError) as exc:
        say(f"[recording] error: {exc}")
