#!/usr/bin/env python3
"""The worst errors the estimator's property test measures, over more scenes than the test draws (prints).

Usage: ``python scripts/measure_property_scenes.py [--scenes 400] [--seed 20261222]``

Draws ``--scenes`` scenes of ``test/core/perception/test_estimator_properties.py``'s strategy with a fixed
seed and runs its checks with the robots' bounds lifted, so that every error is measured rather than
asserted; prints, per kind (a robot seen whole or in part: range in eq. (11) units, bearing in px; an
obstacle), the worst, the 95th percentile and the count, then the scenes whose other checks failed
(recall, merged obstacles). The bounds in the test are about 1.3 times such worsts. To compare two
commits, run it with each tree first on ``PYTHONPATH`` (the scenes are the same: the strategy is this
tree's test).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test" / "core" / "perception"))
import test_estimator_properties as props  # noqa: E402
from hypothesis import HealthCheck, given, seed, settings  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=400)
    ap.add_argument("--seed", type=int, default=20261222)
    args = ap.parse_args()
    for name in ("ROBOT_BOUND", "BEARING_BOUND_PX", "ROBOT_PARTIAL_BOUND", "BEARING_PARTIAL_BOUND_PX"):
        setattr(props, name, float("inf"))
    measured: dict[str, list[float]] = {key: [] for key in props.MEASURED_WORST}
    failed: list[str] = []

    @seed(args.seed)
    @settings(max_examples=args.scenes, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(props.scenes())
    def run(scene) -> None:
        dets, views, objects, cam = props._scene_frame(scene)
        try:
            got = props._check(dets, views, objects, cam)
        except AssertionError as exc:
            failed.append(str(exc).splitlines()[0][:200])
            return
        for key, values in got.items():
            measured[key].extend(values)

    run()
    print(json.dumps({key: {"worst": round(max(v), 3), "p95": round(float(np.percentile(v, 95)), 3), "n": len(v)}
                      if v else {"n": 0} for key, v in measured.items()}, indent=1))
    print(f"{len(failed)} scenes failed another check:")
    for line in failed:
        print("  " + line)


if __name__ == "__main__":
    main()
