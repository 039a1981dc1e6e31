#!/usr/bin/env python3
"""Run the test suite under coverage, as CI does, and report it per subpackage.

Every process the tests start is measured too: the ROS nodes, the launcher, the
recorder and the simulator's worker processes (``[coverage:run]`` in setup.cfg:
``patch = subprocess``; ``sigterm = true`` saves a node stopped by SIGTERM).

    .venv/bin/python scripts/run_tests.py [--serial] [pytest arguments]

Without pytest arguments the tests that start ROS processes (marker ``ros``) and the others
run side by side, two pytest processes (on two cores a lock-step run keeps about one busy, so
the halves share the machine); each one's output is printed when it ends. ``--serial``, or any
pytest argument, runs one pytest process as given.

Prints the 20 slowest tests (pytest ``--durations=20``, unless the arguments ask
for another number), the skips (``test/conftest.py``; with ``CI=true`` a skip not
on its allow list fails the run), the total and each subpackage's line coverage,
and exits non-zero when a test fails or the total is under ``--fail-under``
percent.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = "swarm_formation"
# The least total the suite holds: 89.6 % measured (the union of runs of every test file but part of
# test_behaviour.py, on a loaded machine).
FAIL_UNDER = 85.0


def subpackage(path: str) -> str:
    """``swarm_formation/core/control/laws.py`` -> ``core``; top-level modules by name (``sim.py``)."""
    parts = Path(path).resolve().relative_to(REPO / PACKAGE).parts
    return parts[0] if len(parts) > 1 else parts[0].removesuffix(".py")


def summary(data_file: Path) -> tuple[dict[str, tuple[int, int]], tuple[int, int]]:
    """(statements, missed) per subpackage and in total, from the combined data."""
    import coverage

    cov = coverage.Coverage(data_file=str(data_file), config_file=str(REPO / "setup.cfg"))
    cov.load()
    per: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    for f in cov.get_data().measured_files():
        if not Path(f).resolve().is_relative_to(REPO / PACKAGE):
            continue
        _, statements, _, missing, _ = cov.analysis2(f)
        row = per[subpackage(f)]
        row[0] += len(statements)
        row[1] += len(missing)
    # Files no process imported count as wholly missed.
    measured = {str(Path(f).resolve()) for f in cov.get_data().measured_files()}
    for f in sorted((REPO / PACKAGE).rglob("*.py")):
        if str(f.resolve()) in measured:
            continue
        _, statements, _, missing, _ = cov.analysis2(str(f))
        if statements:
            row = per[subpackage(str(f))]
            row[0] += len(statements)
            row[1] += len(missing)
    total = (sum(r[0] for r in per.values()), sum(r[1] for r in per.values()))
    return {k: (v[0], v[1]) for k, v in sorted(per.items())}, total


def pct(statements: int, missed: int) -> float:
    return 100.0 * (statements - missed) / statements if statements else 100.0


def run_side_by_side(commands: list[list[str]]) -> int:
    """Run the commands at once (one: in the foreground); print each one's output as it ends. Returns the
    first non-zero exit status, else 0."""
    if len(commands) == 1:
        return subprocess.run(commands[0], cwd=REPO).returncode
    with tempfile.TemporaryDirectory(prefix="run_tests_") as tmp:
        logs = [open(Path(tmp) / f"part{n}.log", "w+", encoding="utf-8") for n in range(len(commands))]
        procs = [subprocess.Popen(c, cwd=REPO, stdout=log, stderr=subprocess.STDOUT) for c, log in zip(commands, logs)]
        print(f"running {len(procs)} pytest processes side by side; each one's output follows as it ends",
              flush=True)
        pending = dict(enumerate(procs))
        codes = [0] * len(procs)
        try:
            while pending:
                for n, p in list(pending.items()):
                    if p.poll() is not None:
                        codes[n] = p.returncode
                        del pending[n]
                        logs[n].seek(0)
                        print(f"\n===== {' '.join(commands[n][3:])}: exit {p.returncode}", flush=True)
                        sys.stdout.write(logs[n].read())
                        sys.stdout.flush()
                time.sleep(0.5)
        finally:
            for p in pending.values():
                p.terminate()
            for log in logs:
                log.close()
    return next((c for c in codes if c != 0), 0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fail-under", type=float, default=FAIL_UNDER, help="least total line coverage, percent "
                    "(%(default)g)")
    ap.add_argument("--serial", action="store_true", help="one pytest process for the whole suite")
    args, pytest_args = ap.parse_known_args(argv)
    for old in REPO.glob(".coverage*"):
        old.unlink()
    py = [sys.executable, "-m", "coverage"]
    halves = [[]] if args.serial or pytest_args else [["-m", "ros"], ["-m", "not ros"]]
    if not any(a.startswith("--durations") for a in pytest_args):
        pytest_args = ["--durations=20", *pytest_args]
    code = run_side_by_side([[*py, "run", "-m", "pytest", "-q", *half, *pytest_args] for half in halves])
    subprocess.run([*py, "combine", "-q"], cwd=REPO, check=True)
    per, (statements, missed) = summary(REPO / ".coverage")
    print(f"\nline coverage (statements, missed), every test process included; per file: {sys.executable} -m "
          "coverage report")
    for name, (s, m) in per.items():
        print(f"  {name + '/' if (REPO / PACKAGE / name).is_dir() else name + '.py':<14} {pct(s, m):5.1f} %"
              f"  ({s}, {m})")
    total = pct(statements, missed)
    print(f"  {'total':<14} {total:5.1f} %  ({statements}, {missed})")
    if code != 0:
        return code
    if total < args.fail_under:
        print(f"total coverage {total:.1f} % is under --fail-under {args.fail_under:g} %")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
