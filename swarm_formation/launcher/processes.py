"""Child processes of a run: start with prefixed logs, watch, stop without orphans."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from swarm_formation.core.resources import PACKAGE_ROOT, config_path, fastdds_profile

STOP_GRACE_S = (3.0, 2.0)  # SIGINT, then SIGTERM, then SIGKILL after these waits
FASTDDS_UDP_PROFILE_NAME = "fastdds_udp_profile.xml"  # across hosts: UDPv4 only


def ros_env(domain_id: int, base: dict[str, str] | None = None, peers: tuple[str, ...] | None = None) -> dict[str, str]:
    """The environment of every ROS process of a run: localhost only, its domain, the SHM profile.

    With ``peers`` (across hosts): discovery on the subnet and at those addresses (ROS_STATIC_PEERS),
    the UDP-only profile (shared memory cannot cross hosts; off, every sample goes over the network).
    Raises ResourceError when the Fast DDS profile is missing: without it frames do not go through shared
    memory and 16 robots do not discover each other reliably, so a run must not go on silently.
    """
    env = dict(os.environ if base is None else base)
    env.update({
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET" if peers else "LOCALHOST",
        "ROS_DOMAIN_ID": str(domain_id),
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "PYTHONUNBUFFERED": "1",
    })
    env.pop("ROS_STATIC_PEERS", None)
    if peers:
        env["ROS_STATIC_PEERS"] = ";".join(peers)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(config_path(FASTDDS_UDP_PROFILE_NAME) if peers else fastdds_profile())
    # glibc serves buffers above 128 KB with mmap and unmaps them on free, so every
    # 755 KB camera frame (built, published, taken) page-faults its memory in again.
    # Keeping such buffers in the heap: 1.82 -> 1.97 x lock-step speed at M = 4 (docs/ROS.md).
    env.setdefault("MALLOC_MMAP_THRESHOLD_", str(16 * 1024 * 1024))
    env.setdefault("MALLOC_TRIM_THRESHOLD_", str(64 * 1024 * 1024))
    pythonpath = env.get("PYTHONPATH", "")
    if str(PACKAGE_ROOT) not in pythonpath.split(os.pathsep):  # the nodes import this very package
        env["PYTHONPATH"] = str(PACKAGE_ROOT) + (os.pathsep + pythonpath if pythonpath else "")
    return env


SHM_DIR = Path("/dev/shm")


def clean_stale_shm(shm_dir: Path = SHM_DIR) -> int:
    """Remove Fast DDS shared-memory files that no live process holds; returns how many.

    A DDS process killed with SIGKILL (a crash, the recorder test, Ctrl-C twice) leaves
    its segments, ports and their locks in /dev/shm. A later participant that draws
    the same port number then fails "open_and_lock_file" and cannot receive through
    shared memory: a lock-step run waits forever for that robot's answer. Files some
    process still has open or mapped (any run in progress, any domain) are kept.
    """
    if not shm_dir.is_dir():
        return 0
    names = [p for p in shm_dir.iterdir() if p.name.startswith(("fastrtps_", "sem.fastrtps_"))]
    if not names:
        return 0
    in_use: set[str] = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            for fd in (proc / "fd").iterdir():
                try:
                    in_use.add(os.readlink(fd))
                except OSError:
                    pass
            with open(proc / "maps", encoding="utf-8", errors="replace") as f:
                for line in f:
                    if str(shm_dir) in line:
                        in_use.add(line.split(None, 5)[-1].strip())
        except OSError:  # gone, or not ours to read
            continue
    removed = 0
    for path in names:
        if str(path) in in_use:
            continue
        try:
            path.unlink()
            removed += 1
        except OSError:
            pass
    return removed


def domain_in_use(domain_id: int) -> bool:
    """True if a DDS participant already holds this domain's first unicast discovery port on localhost."""
    port = 7400 + 250 * domain_id + 10  # RTPS: PB + DG * d + d1 (participant 0's metatraffic unicast)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


def free_domain_id(rng) -> int:
    """A random domain id (1..101: ports below the Linux ephemeral range) that nobody here uses."""
    for _ in range(50):
        d = int(rng.integers(1, 102))
        if not domain_in_use(d):
            return d
    raise RuntimeError("no free ROS domain id found among 50 tries")


def _batch_scheduling() -> None:
    """In the child, before it runs: Linux's SCHED_BATCH (where there is one; else nothing)."""
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError):
        pass


class Child:
    """One node process; its output lines go to a log file and, prefixed, to ``echo``.

    ``batch``: the process runs under SCHED_BATCH: when a message wakes it, it does not take the core
    from the process that sent it. In lock-step the world is the one process every frame waits on,
    and on two cores each robot woken by its frames used to preempt it mid-publish (docs/ROS.md,
    "Processes"); a batch process still gets its fair share of CPU, after the running one's slice.
    """

    def __init__(self, name: str, argv: list[str], env: dict[str, str], log_path: Path,
                 echo: Callable[[str], None], *, batch: bool = False) -> None:
        self.name = name
        self.argv = argv
        self.log_path = log_path
        self.log_file: TextIO = open(log_path, "w", encoding="utf-8")
        self.proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True,
                                     preexec_fn=_batch_scheduling if batch else None)
        self.echo = echo
        self.thread = threading.Thread(target=self._pump, daemon=True, name=f"log-{name}")
        self.thread.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for raw in iter(self.proc.stdout.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip("\n")
            self.log_file.write(line + "\n")
            self.log_file.flush()
            self.echo(f"[{self.name}] {line}")
        self.log_file.close()

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self) -> int | None:
        return self.proc.poll()

    def signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.proc.pid, sig)  # its own session: the group id is its pid
        except (ProcessLookupError, PermissionError):
            pass


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU seconds the live process ``pid`` has used so far (None once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime (fields 14, 15)


def stop_all(children: list[Child], grace_s: tuple[float, float] = STOP_GRACE_S) -> None:
    """SIGINT every process group, then SIGTERM, then SIGKILL (after ``grace_s``); reap them all."""
    for sig, wait_s in ((signal.SIGINT, grace_s[0]), (signal.SIGTERM, grace_s[1]), (signal.SIGKILL, 1.0)):
        alive = [c for c in children if c.poll() is None]
        if not alive:
            break
        for c in alive:
            c.signal_group(sig)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and any(c.poll() is None for c in alive):
            time.sleep(0.02)
    for c in children:
        c.signal_group(signal.SIGKILL)  # anything the node itself spawned
        try:
            c.proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            pass
        c.thread.join(timeout=1.0)


def host_argv(specs: list[tuple[str, str, Path]]) -> list[str]:
    """``python -m swarm_formation.nodes.host KIND:NAMESPACE:PARAMS ...``: several robot nodes in one process."""
    return [sys.executable, "-m", "swarm_formation.nodes.host", *(f"{k}:{ns}:{path}" for k, ns, path in specs)]


def node_argv(module: str, ros_args: list[str]) -> list[str]:
    """``python -m swarm_formation.nodes.<module> --ros-args ...`` (works without installed scripts)."""
    return [sys.executable, "-m", f"swarm_formation.nodes.{module}", "--ros-args", *ros_args]
