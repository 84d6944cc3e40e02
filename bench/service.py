"""Throughput and latency of the HTTP meshing service, on loopback only.

Starts ``python -m service serve`` (embedded backend, fresh data folder) once per job-slot
setting, lets ``--clients`` concurrent clients push ``--jobs`` meshing jobs through it (each:
submit with ``Prefer: wait``, then download the MSH 4.1 file), and prints for each setting:

* jobs/s over the whole run;
* p50 / p99 of submit-to-downloadable (from the POST to the end of the mesh download);
* the mesher's own time per job as the job reports it, and the same geometry meshed in this
  process without the service, so the service's overhead shows as a ratio.

Every request goes to 127.0.0.1; the run is bounded by ``--time-limit`` seconds per setting.

    .venv/bin/python bench/service.py                       # 200 jobs, 20 clients, slots 1 and 2
    .venv/bin/python bench/service.py --jobs 50 --slots 2   # quicker
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # run from a checkout without `pip install -e .`


def _shared_dir() -> Path:
    candidate = ROOT.parent / "shared"
    return candidate if candidate.is_dir() else Path(os.environ.get("FROD_SHARED", candidate))


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _percentile(values: list[float], q: float) -> float:
    """Nearest-rank percentile (q in 0..100)."""
    ordered = sorted(values)
    rank = max(1, min(len(ordered), round(q / 100 * len(ordered) + 0.5)))
    return ordered[rank - 1]


class _Server:
    """The service in a subprocess on a free loopback port."""

    def __init__(self, data_dir: Path, slots: int) -> None:
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {**os.environ, "FROD_DATA_DIR": str(data_dir),
               "FROD_MAX_CONCURRENT_JOBS": str(slots), "FROD_BACKEND": "embedded",
               "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT),
                                                           os.environ.get("PYTHONPATH")]))}
        self.log = open(data_dir.parent / f"server-{slots}.log", "wb")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "service", "serve", "--host", "127.0.0.1", "--port",
             str(self.port), "--log-level", "warning"], cwd=ROOT, env=env, stdout=self.log,
            stderr=subprocess.STDOUT)

    def wait_ready(self, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited with {self.process.returncode}")
            try:
                if httpx.get(self.url + "/readyz", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise RuntimeError("server did not become ready")

    def stop(self) -> None:
        self.process.send_signal(signal.SIGTERM)
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.log.close()


@dataclass
class _Run:
    slots: int
    latencies: list[float] = field(default_factory=list)
    mesher_s: list[float] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    abandoned: int = 0


async def _client(http: httpx.AsyncClient, body: bytes, engine: str, todo: list[int],
                  run: _Run, deadline: float) -> None:
    while todo and time.monotonic() < deadline:
        todo.pop()
        started = time.monotonic()
        response = await http.post("/v1/mesh-jobs", params={"engine": engine}, content=body,
                                   headers={"Content-Type": "application/json",
                                            "Prefer": "wait=30"})
        job = response.json()
        if response.status_code not in (201, 202):
            run.failures.append(f"submit {response.status_code}: {job.get('detail')}")
            continue
        while job["status"] in ("queued", "running"):
            if time.monotonic() > deadline:
                run.abandoned += 1
                return
            await asyncio.sleep(0.05)
            job = (await http.get(job["links"]["self"])).json()
        if job["status"] != "succeeded":
            run.failures.append(f"job {job['status']}: {(job.get('error') or {}).get('detail')}")
            continue
        download = await http.get(job["links"]["mesh"]["msh41"])
        if download.status_code != 200 or not download.content:
            run.failures.append(f"download {download.status_code}")
            continue
        run.latencies.append(time.monotonic() - started)
        run.mesher_s.append(job["result"]["mesher_s"])


async def _drive(url: str, body: bytes, engine: str, jobs: int, clients: int,
                 time_limit: float, run: _Run) -> None:
    todo = list(range(jobs))
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(base_url=url, timeout=60, limits=limits) as http:
        started = time.monotonic()
        deadline = started + time_limit
        await asyncio.gather(*(_client(http, body, engine, todo, run, deadline)
                               for _ in range(clients)))
        run.wall_s = time.monotonic() - started
    run.abandoned += len(todo)


def _in_process_mesher_s(document: dict, engine: str, repeats: int) -> float:
    import mesher_core

    geometry = mesher_core.load_geometry(document)
    mesher_core.generate(geometry, engine)  # warm caches and lazy imports
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        mesher_core.generate(geometry, engine)
        times.append(time.perf_counter() - started)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=200)
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--slots", default="1,2", help="job-slot settings to compare")
    parser.add_argument("--geometry", default="naca0012-euler")
    parser.add_argument("--engine", default="frod")
    parser.add_argument("--time-limit", type=float, default=180.0,
                        help="seconds per setting before the remaining jobs are abandoned")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)
    slot_settings = [int(s) for s in args.slots.split(",")]
    path = _shared_dir() / "geometries" / f"{args.geometry}.json"
    document = json.loads(path.read_text())
    body = json.dumps(document).encode()

    in_process = _in_process_mesher_s(document, args.engine, repeats=10)
    print(f"geometry {args.geometry}, engine {args.engine}, {args.jobs} jobs, "
          f"{args.clients} clients, {os.cpu_count()} CPUs")
    print(f"in-process mesher (no service): {in_process * 1000:.1f} ms per mesh (median of 10)")
    runs = []
    with tempfile.TemporaryDirectory(prefix="frod-bench-") as folder:
        for slots in slot_settings:
            data = Path(folder) / f"data-{slots}"
            server = _Server(data, slots)
            try:
                server.wait_ready()
                run = _Run(slots)
                asyncio.run(_drive(server.url, body, args.engine, args.jobs, args.clients,
                                   args.time_limit, run))
                runs.append(run)
            finally:
                server.stop()

    print(f"{'slots':>5} {'done':>5} {'fail':>4} {'left':>4} {'jobs/s':>7} {'p50 s':>7} "
          f"{'p99 s':>7} {'mesher ms':>9} {'ideal jobs/s':>12} {'efficiency':>10}")
    report = {"geometry": args.geometry, "engine": args.engine, "jobs": args.jobs,
              "clients": args.clients, "in_process_mesher_s": in_process, "runs": []}
    for run in runs:
        done = len(run.latencies)
        rate = done / run.wall_s if run.wall_s else 0.0
        p50 = _percentile(run.latencies, 50) if done else float("nan")
        p99 = _percentile(run.latencies, 99) if done else float("nan")
        mesher = statistics.median(run.mesher_s) if done else float("nan")
        # What the slots could do if a job cost only its in-process meshing time.
        ideal = min(run.slots, os.cpu_count() or 1) / in_process
        print(f"{run.slots:>5} {done:>5} {len(run.failures):>4} {run.abandoned:>4} "
              f"{rate:>7.2f} {p50:>7.3f} {p99:>7.3f} {mesher * 1000:>9.1f} {ideal:>12.1f} "
              f"{rate / ideal:>10.1%}")
        for failure in sorted(set(run.failures))[:5]:
            print(f"      failure: {failure}")
        report["runs"].append({"slots": run.slots, "done": done, "failed": len(run.failures),
                               "abandoned": run.abandoned, "wall_s": run.wall_s,
                               "jobs_per_s": rate, "p50_s": p50, "p99_s": p99,
                               "median_job_mesher_s": mesher})
    if len(runs) >= 2 and runs[0].latencies and runs[-1].latencies:
        first, last = runs[0], runs[-1]
        speedup = (len(last.latencies) / last.wall_s) / (len(first.latencies) / first.wall_s)
        print(f"throughput {last.slots} slots / {first.slots} slot(s): {speedup:.2f}x")
        report["speedup"] = speedup
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 0 if all(not r.failures and not r.abandoned for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
