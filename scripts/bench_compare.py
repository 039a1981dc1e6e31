#!/usr/bin/env python3
"""A benchmark at a git ref and at HEAD, back to back: medians and ratios (prints; never fails on speed).

Usage::

    python scripts/bench_compare.py REF [--bench perception|sim|run|executor] [--runs N] [--warmup N]
        [--bench-args "..."] [--head-script]

REF is checked out into a temporary worktree (``git worktree add --detach``, removed afterwards);
each side runs its own copy of the bench script with ``PYTHONPATH`` pointing at its own tree, one
process per run, the two sides alternating (REF, HEAD, REF, HEAD, ...) so that a change of the
machine's load hits both, after ``--warmup`` unmeasured runs of each. HEAD is this checkout as it
is (uncommitted changes included, and said).
Printed per metric: the median of each side over the runs, and HEAD / REF (above 1: HEAD faster
for rates, slower for CPU seconds); with the load average before and after, which every such
number depends on. The benches and their default arguments:

- ``perception``: ``scripts/bench_perception.py --no-accuracy --repeats 3``: render and estimate,
  frames/s of CPU time, per camera case;
- ``sim``: ``scripts/bench_sim.py --config config/paper_fig5.yaml --lanes 1 --repeats 1
  --duration 10``: the in-process simulator's real-time factor per sensing mode;
- ``run``: ``scripts/run_swarm.py`` as the README runs it (Fig. 5, lock-step, recorded, analysed),
  each run into its own temporary ``--out``: the whole command's wall and CPU, and from its
  ``launcher.json`` and ``summary.json`` the start-up (launch to every node matched), the frame
  loop's wall time and the CPU its processes spent in the loop (``run_cpu_s``);
- ``executor``: ``scripts/bench_executor.py --seconds 2 --repeats 3``: CPU per received message
  with rclpy's executor and LeanExecutor, and LeanExecutor's idle wake-up (an older ref's script
  may not print the latter).

``--head-script``: the REF side runs HEAD's copy of the bench script (copied into its tree, so it
imports REF's package): for a measure the script at REF does not print yet.

Each run's CPU seconds (user + system of the bench process and its children) and wall seconds are
compared too.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCHES = {
    "perception": ("scripts/bench_perception.py", ["--no-accuracy", "--repeats", "3"]),
    "sim": ("scripts/bench_sim.py", ["--config", "config/paper_fig5.yaml", "--lanes", "1", "--repeats", "1",
                                     "--duration", "10"]),
    "run": ("scripts/run_swarm.py", []),
    "executor": ("scripts/bench_executor.py", ["--seconds", "2", "--repeats", "3"]),
}


def _git(*args: str, cwd: Path = ROOT) -> str:
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True, text=True).stdout.strip()


def parse(bench: str, text: str) -> dict[str, float]:
    """The metrics a bench printed: name -> value (rates: higher is faster)."""
    out: dict[str, float] = {}
    if bench == "perception":
        case = None
        for line in text.splitlines():
            m = re.match(r"speed, \S+, (.+?): ", line)
            if m:
                case = m.group(1)
                continue
            m = re.match(r"\s+(render|estimate)\s*: median\s+([\d.]+) frames/s wall clock,\s+([\d.]+) frames/s CPU",
                         line)
            if m and case:
                out[f"{m.group(1)}, {case} (frames/s CPU)"] = float(m.group(3))
    elif bench == "executor":
        for line in text.splitlines():
            m = re.match(r"\s*(rclpy|lean): median\s+([\d.]+) us CPU per message", line)
            if m:
                out[f"{m.group(1)} executor, per message (us)"] = float(m.group(2))
            m = re.match(r"lean idle wake-up over (\d+) nodes: median\s+([\d.]+) us", line)
            if m:
                out[f"lean idle wake-up, {m.group(1)} nodes (us)"] = float(m.group(2))
    elif bench == "run":
        out.update(json.loads(text) if text.startswith("{") else {})
    elif bench == "sim":
        for line in text.splitlines():
            m = re.match(r"\s*(.+?): median real-time factor\s+([\d.]+) x", line)
            if m:
                out[f"{m.group(1)} (real-time factor)"] = float(m.group(2))
    return out


def run_once(tree: Path, bench: str, args: list[str]) -> tuple[dict[str, float], float, float, str]:
    """One run of ``bench`` in ``tree``: (metrics, CPU s, wall s, error text or '')."""
    script = tree / BENCHES[bench][0]
    if not script.exists():
        return {}, float("nan"), float("nan"), f"{BENCHES[bench][0]} does not exist there"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), *filter(None, [os.environ.get("PYTHONPATH")])]))
    with tempfile.TemporaryDirectory(prefix="bench_run_") as out:
        extra = ["--out", out] if bench == "run" else []
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, str(script), *args, *extra], cwd=tree, env=env, capture_output=True,
                              text=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        text = run_metrics(Path(out)) if bench == "run" else proc.stdout
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    last = (proc.stderr or proc.stdout).strip().splitlines()[-1:]
    err = "" if proc.returncode == 0 else f"exit {proc.returncode}: {last}"
    return parse(bench, text), cpu, wall, err


def run_metrics(out: Path) -> str:
    """A run's start-up, loop wall and loop CPU (JSON) from its launcher.json and summary.json ('' if missing)."""
    try:
        launcher = json.loads((out / "launcher.json").read_text())
        summary = json.loads((out / "summary.json").read_text())
    except (OSError, ValueError):
        return ""
    got = {"start-up (s)": launcher.get("startup_s"), "frame loop wall (s)": summary.get("wall_time_s"),
           "frame loop CPU, all processes (s)": sum((launcher.get("run_cpu_s") or {}).values()) or None}
    return json.dumps({k: v for k, v in got.items() if v is not None})


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ref", help="git ref to compare HEAD against (commit, branch, tag)")
    ap.add_argument("--bench", choices=sorted(BENCHES), default="perception")
    ap.add_argument("--runs", type=int, default=3, help="runs of each side (default: %(default)s)")
    ap.add_argument("--warmup", type=int, default=1,
                    help="unmeasured runs of each side first (default: %(default)s: a fresh tree compiles and "
                         "caches the estimator's compiled loops on its first run)")
    ap.add_argument("--head-script", action="store_true",
                    help="run HEAD's bench script on the REF side too (it imports REF's package)")
    ap.add_argument("--bench-args", help="arguments for the bench instead of its defaults (one string)")
    args = ap.parse_args()
    if args.runs < 1 or args.warmup < 0:
        print(f"bench_compare: --runs must be at least 1 and --warmup at least 0, got {args.runs}, {args.warmup}",
              file=sys.stderr)
        return 2
    try:
        ref_sha = _git("rev-parse", "--verify", f"{args.ref}^{{commit}}")
        head_sha = _git("rev-parse", "HEAD")
        dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    except subprocess.CalledProcessError as exc:
        print(f"bench_compare: git ref {args.ref!r}: {exc.stderr.strip() or exc}", file=sys.stderr)
        return 2
    bench_args = shlex.split(args.bench_args) if args.bench_args is not None else BENCHES[args.bench][1]
    with tempfile.TemporaryDirectory(prefix="bench_compare_") as tmp:
        ref_tree = Path(tmp) / "ref"
        _git("worktree", "add", "--detach", str(ref_tree), ref_sha)
        try:
            if args.head_script:
                script = BENCHES[args.bench][0]
                (ref_tree / script).write_bytes((ROOT / script).read_bytes())
            sides = {"REF": ref_tree, "HEAD": ROOT}
            metrics: dict[str, dict[str, list[float]]] = {"REF": {}, "HEAD": {}}
            load0 = os.getloadavg()
            print(f"bench {args.bench} ({BENCHES[args.bench][0]} {' '.join(bench_args)}), {args.runs} runs a side")
            print(f"REF  {args.ref} = {ref_sha[:10]}\nHEAD {head_sha[:10]}{' + uncommitted changes' if dirty else ''}")
            print(f"load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f} ({os.cpu_count()} cores)",
                  flush=True)
            for k in range(args.warmup):
                for side, tree in sides.items():
                    run_once(tree, args.bench, bench_args)
                    print(f"  warm-up {k + 1} {side}", flush=True)
            for k in range(args.runs):
                for side, tree in sides.items():
                    got, cpu, wall, err = run_once(tree, args.bench, bench_args)
                    if err:
                        print(f"  run {k + 1} {side}: {err}", flush=True)
                    for name, value in {**got, "process CPU (s)": cpu, "process wall (s)": wall}.items():
                        metrics[side].setdefault(name, []).append(value)
                    print(f"  run {k + 1} {side}: {cpu:.1f} s CPU, {wall:.1f} s wall", flush=True)
            load1 = os.getloadavg()
            names = list(dict.fromkeys([*metrics["HEAD"], *metrics["REF"]]))
            width = max(len(n) for n in names)
            print(f"\n{'metric':<{width}}  {'REF':>10}  {'HEAD':>10}  HEAD / REF (median of {args.runs})")
            for name in names:
                ref_v = statistics.median(metrics["REF"].get(name, [float("nan")]))
                head_v = statistics.median(metrics["HEAD"].get(name, [float("nan")]))
                ratio = head_v / ref_v if ref_v else float("nan")
                note = "  (time: below 1 is faster)" if name.endswith(("(s)", "(us)")) else ""
                print(f"{name:<{width}}  {ref_v:10.2f}  {head_v:10.2f}  {ratio:6.2f} x{note}")
            print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(ref_tree)], cwd=ROOT, capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
