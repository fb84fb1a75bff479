"""A Ray cluster of several nodes on this machine, for tests and benchmarks: every node (a raylet with
its own CPUs and a small object store) on its own loopback address (127.0.0.2, 127.0.0.3, …), so no
connection leaves the loopback range. Token authentication is on (RAY_AUTH_MODE=token): every node
reads the cluster's own random token from `token_file` (RAY_AUTH_TOKEN_PATH), a 0600 file in its
temporary folder, and a driver needs the same file (RayExecutor's `token_file`). Its processes are
found by the cluster's own temporary folder (every Ray daemon names it on its command line; workers
are the daemons' children) and stopped by process id, leaving any other Ray on the machine alone."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

NODE_OPTIONS = ["--object-store-memory", "200000000", "--disable-usage-stats"]


class LoopbackRayCluster:
    def __init__(self, node_cpus: list[int], first_ip: int = 2):
        """node_cpus[0] is the head's CPUs, the rest one worker node each; addresses 127.0.0.<first_ip>…"""
        self.node_cpus = node_cpus
        self.ips = [f"127.0.0.{first_ip + k}" for k in range(len(node_cpus))]
        self.head_ip = self.ips[0]
        self.temp_dir = tempfile.mkdtemp(prefix="rt-", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
        self.address = f"{self.head_ip}:{_free_port(self.head_ip)}"
        self.token_file = Path(self.temp_dir) / "auth_token"
        with os.fdopen(os.open(self.token_file, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600), "w") as out:
            out.write(secrets.token_hex(32))

    def start(self) -> LoopbackRayCluster:
        try:
            self._ray("start", "--head", "--node-ip-address", self.head_ip, "--port", self.address.rsplit(":", 1)[1],
                      "--num-cpus", str(self.node_cpus[0]), "--include-dashboard=false")
            for ip, cpus in zip(self.ips[1:], self.node_cpus[1:]):
                self._ray("start", "--address", self.address, "--node-ip-address", ip, "--num-cpus", str(cpus))
        except BaseException:
            self.stop()
            raise
        return self

    def _ray(self, *args: str) -> None:
        ray = Path(sys.executable).with_name("ray")
        env = dict(os.environ, EGL_PLATFORM="surfaceless", RAY_USAGE_STATS_ENABLED="0", RAY_AUTH_MODE="token",
                   RAY_AUTH_TOKEN_PATH=str(self.token_file))
        env.pop("RAY_AUTH_TOKEN", None)  # it would take precedence over the file
        subprocess.run([str(ray), *args, "--temp-dir", self.temp_dir, *NODE_OPTIONS], check=True, capture_output=True,
                       timeout=120, env=env)

    def processes(self) -> list[int]:
        """Every live (not zombie) process naming this cluster's temporary folder, and their
        descendants."""
        parents, marked = {}, set()
        for entry in Path("/proc").iterdir():
            if not entry.name.isdigit():
                continue
            try:
                command = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                parents[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            if self.temp_dir in command:
                marked.add(int(entry.name))
        grown = True
        while grown:
            children = {pid for pid, parent in parents.items() if parent in marked} - marked
            marked |= children
            grown = bool(children)
        return sorted(pid for pid in marked - {os.getpid()} if _alive(pid))

    def stop(self, grace_s: float = 10.0) -> None:
        """SIGTERM every process of the cluster, SIGKILL what is left after `grace_s`, and again
        for processes started meanwhile (a raylet may start a worker while it is stopped), until
        none is alive or twice the grace has passed."""
        ray = sys.modules.get("ray")
        if ray is not None and ray.is_initialized():
            ray.shutdown()
        start = time.monotonic()
        while pids := self.processes():
            waited = time.monotonic() - start
            if waited > 2 * grace_s:
                break
            for pid in pids:
                _signal(pid, signal.SIGTERM if waited < grace_s else signal.SIGKILL)
            time.sleep(0.2)
        shutil.rmtree(self.temp_dir, ignore_errors=True)


def _free_port(host: str) -> int:
    with socket.socket() as probe:
        probe.bind((host, 0))
        return probe.getsockname()[1]


def _signal(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"
