"""Helpers shared by the service benchmarks (``bench/service.py``, ``bench/load.py``).

Import it as ``bench._common`` with the project root on ``sys.path`` (each script puts it
there): the ``bench`` folder itself must not be on the path, or ``bench/service.py`` would
shadow the ``service`` package.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
TERMINAL = ("succeeded", "failed", "canceled")

__all__ = ["ROOT", "TERMINAL", "ServiceStack", "free_port", "percentile", "shared_dir"]


def shared_dir() -> Path:
    """The shared folder (geometries, docs): ``../shared`` beside the project, or
    ``$FROD_SHARED``."""
    candidate = ROOT.parent / "shared"
    return candidate if candidate.is_dir() else Path(os.environ.get("FROD_SHARED", candidate))


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile (q in 0..100); NaN for no values."""
    if not values:
        return float("nan")
    ordered = sorted(values)
    rank = max(1, min(len(ordered), round(q / 100 * len(ordered) + 0.5)))
    return ordered[rank - 1]


class ServiceStack:
    """The service on a free loopback port, with a private Redis and RQ workers for ``rq``.

    Parameters
    ----------
    folder : Path
        Scratch folder (data, logs, Redis files).
    backend : {"embedded", "rq"}
    keys : list of str
        API keys the server accepts (none: authentication off).
    per_key_limit : int or None
        ``FROD_MAX_ACTIVE_JOBS_PER_KEY``.
    slots : int
        Job processes at once (embedded) or RQ workers (rq).
    env : dict, optional
        More environment variables for the server and workers.
    """

    def __init__(self, folder: Path, backend: str, *, keys: list[str] | None = None,
                 per_key_limit: int | None = None, slots: int = 1,
                 env: dict[str, str] | None = None) -> None:
        self.folder = Path(folder)
        self.backend = backend
        self.slots = slots
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "FROD_DATA_DIR": str(self.folder / "data"),
                    "FROD_BACKEND": backend, "FROD_MAX_CONCURRENT_JOBS": str(slots),
                    "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT),
                                                                os.environ.get("PYTHONPATH")])),
                    **(env or {})}
        if keys:
            self.env["FROD_API_KEYS"] = ",".join(keys)
        if per_key_limit:
            self.env["FROD_MAX_ACTIVE_JOBS_PER_KEY"] = str(per_key_limit)
        self.processes: list[subprocess.Popen] = []

    def _spawn(self, args: list[str], log_name: str) -> subprocess.Popen:
        with open(self.folder / log_name, "ab") as log:
            process = subprocess.Popen(args, cwd=ROOT, env=self.env, stdout=log,
                                       stderr=subprocess.STDOUT, start_new_session=True)
        self.processes.append(process)
        return process

    def start(self, timeout: float = 60.0) -> "ServiceStack":
        """Start Redis and the workers (``rq``) and the server; return once it is ready."""
        self.folder.mkdir(parents=True, exist_ok=True)
        if self.backend == "rq":
            redis_port = free_port()
            binary = shutil.which("redis-server")
            if binary is None:
                raise RuntimeError("the rq backend needs redis-server")
            self._spawn([binary, "--port", str(redis_port), "--bind", "127.0.0.1", "--save",
                         "", "--appendonly", "no", "--dir", str(self.folder)], "redis.log")
            self.env["FROD_REDIS_URL"] = f"redis://127.0.0.1:{redis_port}/0"
            self.env["FROD_REDIS_NAMESPACE"] = "bench"
            self._wait_for_redis(redis_port, timeout)
            for index in range(self.slots):
                self._spawn([sys.executable, "-m", "service", "worker"], f"worker{index}.log")
        self.server = self._spawn([sys.executable, "-m", "service", "serve", "--host",
                                   "127.0.0.1", "--port", str(self.port), "--log-level",
                                   "warning"], "server.log")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.server.poll() is not None:
                raise RuntimeError(f"server exited with {self.server.returncode}: "
                                   + (self.folder / "server.log").read_text()[-2000:])
            try:
                ready = httpx.get(self.url + "/readyz", timeout=2)
                if ready.status_code == 200 and (self.backend != "rq" or self._workers_up()):
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError("the service did not become ready")

    def _workers_up(self) -> bool:
        metrics = httpx.get(self.url + "/metrics", timeout=2).text
        return f"frod_job_slots {self.slots}" in metrics

    @staticmethod
    def _wait_for_redis(port: int, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1) as sock:
                    sock.sendall(b"PING\r\n")
                    if sock.recv(64).startswith(b"+PONG"):
                        return
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError("redis-server did not start")

    def stop(self) -> None:
        """SIGTERM the server and workers (they shut down cleanly), then Redis."""
        for process in reversed(self.processes):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
                try:
                    process.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    os.killpg(process.pid, signal.SIGKILL)
                    process.wait(timeout=5)

    def cpu_seconds(self) -> dict[str, float]:
        """CPU time used so far (Linux ``/proc``): ``api`` by the server process itself,
        ``jobs`` by the processes that run jobs (the server's child processes - the fork
        server, whose reaped job processes count in it - or the RQ workers and their work
        horses), each with the time of its children: reaped ones (counted by the kernel in
        their parent) and those still running (the embedded backend's job processes may run
        many jobs each, so they cannot be left out until they end)."""
        def times(pid: int, children: bool) -> float:
            try:
                fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                return 0.0
            ticks = int(fields[11]) + int(fields[12])
            if children:
                ticks += int(fields[13]) + int(fields[14])
            return ticks / os.sysconf("SC_CLK_TCK")

        def children_of(pid: int) -> list[int]:
            found = []
            for entry in Path("/proc").iterdir():
                if entry.name.isdigit():
                    try:
                        parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
                    except (OSError, IndexError, ValueError):
                        continue
                    if parent == pid:
                        found.append(int(entry.name))
            return found

        def tree(pid: int) -> float:
            return times(pid, children=True) + sum(tree(child) for child in children_of(pid))

        api = times(self.server.pid, children=False)
        if self.backend == "rq":
            workers = [p.pid for p in self.processes if p is not self.server
                       and p.args and "worker" in p.args]
        else:
            workers = children_of(self.server.pid)
        return {"api": api, "jobs": sum(tree(pid) for pid in workers)}

    def __enter__(self) -> "ServiceStack":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
