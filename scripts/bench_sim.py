#!/usr/bin/env python3
"""Benchmark: in-process simulator speed against real time (prints; never fails).

    python scripts/bench_sim.py [--config config/paper_fig6.yaml] [--repeats 3] [--duration S]

Runs the scenario closed loop with rendering and estimation on (the camera
pipeline), and with ideal sensing, and prints the median real-time factor
(simulated seconds per wall second) of the repeats.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from dataclasses import replace

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from swarm_formation.core.scenario import load_scenario  # noqa: E402
from swarm_formation.core.simulator import simulate  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default="config/paper_fig6.yaml")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--duration", type=float, help="override duration_s (s)")
    args = ap.parse_args()
    sc = load_scenario(args.config)
    if args.duration:
        sc = replace(sc, timing=replace(sc.timing, duration_s=args.duration))
    frames = len(sc.robots) * sc.timing.frame_rate_hz
    print(f"scenario {sc.name}: M = {len(sc.robots)}, {sc.timing.frame_rate_hz:g} fps "
          f"({frames:g} frames per simulated second), {len(sc.obstacles)} obstacles")
    for sensing in ("camera", "ideal"):
        rtf, sim_t = [], []
        for _ in range(args.repeats):
            s = simulate(sc, sensing=sensing).summary
            rtf.append(s["real_time_factor"])
            sim_t.append(s["sim_time_s"])
        print(f"{sensing:>6}: median real-time factor {statistics.median(rtf):7.1f} x "
              f"(runs: {', '.join(f'{x:.1f}' for x in rtf)}; simulated {statistics.median(sim_t):.1f} s, "
              f"reached goal: {s['reached_goal']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
