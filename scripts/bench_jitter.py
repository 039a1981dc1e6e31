#!/usr/bin/env python3
"""How late this host wakes a sleeping process (prints; never fails).

    python scripts/bench_jitter.py [--duration 10] [--period-ms 1]

One process sleeps ``period`` over and over and records how much later than asked
it woke. No ROS, no load of its own: what it measures is the host (scheduler,
hypervisor, other tenants). A real-time run cannot have a latency tail shorter
than the stalls this shows, so scripts/bench_ros.py prints it next to its
real-time latency.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def wake_delays_ms(duration_s: float, period_s: float = 0.001) -> np.ndarray:
    """Each wake-up's delay past the requested sleep (ms), for ``duration_s`` of wall time."""
    out = []
    end = time.monotonic() + duration_s
    last = time.monotonic()
    while last < end:
        time.sleep(period_s)
        now = time.monotonic()
        out.append(now - last - period_s)
        last = now
    return np.maximum(np.array(out) * 1e3, 0.0)


def describe(delays_ms: np.ndarray, duration_s: float) -> str:
    """One line: median, p99 and max delay, and how many stalls of 10 and 20 ms or more."""
    n10, n20 = int((delays_ms >= 10).sum()), int((delays_ms >= 20).sum())
    return (f"wake-up delay median {np.median(delays_ms):.2f} ms, p99 {np.percentile(delays_ms, 99):.2f} ms, "
            f"max {delays_ms.max():.1f} ms; stalls >= 10 ms: {n10} ({n10 / duration_s:.1f}/s), >= 20 ms: {n20} "
            f"over {duration_s:g} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=10.0, help="wall seconds")
    ap.add_argument("--period-ms", type=float, default=1.0, help="requested sleep")
    args = ap.parse_args()
    if not (args.duration > 0 and args.period_ms > 0):
        print("error: --duration and --period-ms must be > 0", file=sys.stderr)
        return 2
    print(f"host: {describe(wake_delays_ms(args.duration, args.period_ms / 1e3), args.duration)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
