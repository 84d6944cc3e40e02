"""Throughput, latency and overhead of the HTTP meshing service, on loopback only.

For each backend (``embedded``; ``rq`` with its own ``redis-server`` and one RQ worker per
slot) and each job-slot setting, starts a service with a fresh data folder on 127.0.0.1 and:

1. **unloaded**: ``--sequential`` jobs one after the other from a single client (nothing
   queues), each submitted with ``Prefer: wait`` and its MSH 4.1 file downloaded. The service
   overhead of a job is its submit-to-downloaded time minus the mesher's own time for the same
   geometry measured in this process without the service (timed right before and right after
   the phase, as the machine's speed drifts); its p50 is the overhead figure (target: <= 20 ms
   on the embedded backend). The clients are aiohttp sessions: they share the machine with
   the service, and cost it a third of what httpx clients do.
2. **loaded**: ``--jobs`` jobs from ``--clients`` concurrent clients: jobs/s, p50/p99 of
   submit-to-downloaded (mostly time spent queued behind the other clients' jobs), the p50 of
   the same less the job's time queued and the in-process mesher time (the overhead that
   remains under load), and the slot time per job (slots / jobs/s). The ratio of the throughput
   of the last slot setting to the first is printed per backend (target: >= 1.7 for 2 slots
   over 1 on the embedded backend). Every slot setting has its own service, all started
   together, and the loaded jobs go in ``--rounds`` chunks with the settings taking turns, so
   that a drift in the machine's speed falls on every setting alike; the ratio is also
   printed round by round.

Each chunk of jobs is bounded by ``--time-limit`` seconds.

    .venv/bin/python bench/service.py                 # 200 jobs, 20 clients, slots 1 and 2, both
    .venv/bin/python bench/service.py --jobs 50 --backend embedded   # quicker
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import resource
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import aiohttp

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # for bench._common and mesher_core from a checkout

from bench._common import ServiceStack, percentile, shared_dir  # noqa: E402


@dataclass
class _Run:
    backend: str
    slots: int
    clients: int
    latencies: list[float] = field(default_factory=list)
    queued: list[float] = field(default_factory=list)
    mesher_s: list[float] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    abandoned: int = 0
    cpu: dict = field(default_factory=dict)  # CPU seconds used during the phase, by part
    in_process_s: float = float("nan")  # the mesher's time in this process around the phase
    round_rates: list[float] = field(default_factory=list)  # jobs/s of each chunk of jobs

    @property
    def done(self) -> int:
        return len(self.latencies)

    @property
    def rate(self) -> float:
        return self.done / self.wall_s if self.wall_s else 0.0


async def _one_job(http: aiohttp.ClientSession, body: bytes, engine: str, run: _Run,
                   deadline: float) -> bool:
    """Submit, wait, download; False once past the deadline."""
    started = time.monotonic()
    async with http.post("/v1/mesh-jobs", params={"engine": engine}, data=body,
                         headers={"Content-Type": "application/json",
                                  "Prefer": "wait=30"}) as response:
        job = await response.json(content_type=None)
        status = response.status
    if status not in (201, 202):
        run.failures.append(f"submit {status}: {job.get('detail')}")
        return True
    while job["status"] in ("queued", "running"):
        if time.monotonic() > deadline:
            run.abandoned += 1
            return False
        await asyncio.sleep(0.01)
        async with http.get(job["links"]["self"]) as response:
            job = await response.json(content_type=None)
    if job["status"] != "succeeded":
        run.failures.append(f"job {job['status']}: {(job.get('error') or {}).get('detail')}")
        return True
    async with http.get(job["links"]["mesh"]["msh41"]) as download:
        content = await download.read()
        status = download.status
    if status != 200 or not content.startswith(b"$MeshFormat"):
        run.failures.append(f"download {status}")
        return True
    run.latencies.append(time.monotonic() - started)
    run.queued.append(job["timings"]["queued_s"] or 0.0)
    run.mesher_s.append(job["result"]["mesher_s"])
    return True


async def _drive(url: str, body: bytes, engine: str, jobs: int, time_limit: float,
                 run: _Run) -> None:
    todo = list(range(jobs))
    # aiohttp (C HTTP parser) rather than httpx: the clients share the service's two cores,
    # and httpx spent ~3x the CPU per job (3.5 against 1 ms for a submission and a download).
    connector = aiohttp.TCPConnector(limit=run.clients)
    async with aiohttp.ClientSession(base_url=url, connector=connector,
                                     timeout=aiohttp.ClientTimeout(total=60)) as http:
        # One job first, not counted: the first request of a connection pays for its set-up.
        await _one_job(http, body, engine, _Run(run.backend, run.slots, 1), time.monotonic() + 60)

        async def client() -> None:
            while todo and time.monotonic() < deadline:
                todo.pop()
                if not await _one_job(http, body, engine, run, deadline):
                    return

        started = time.monotonic()
        deadline = started + time_limit
        await asyncio.gather(*(client() for _ in range(run.clients)))
        run.wall_s += time.monotonic() - started
    run.abandoned += len(todo)


def _in_process_mesher_times(document: dict, engine: str, repeats: int) -> list[float]:
    import mesher_core

    geometry = mesher_core.load_geometry(document)
    mesher_core.generate(geometry, engine)  # warm caches and lazy imports
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        mesher_core.generate(geometry, engine)
        times.append(time.perf_counter() - started)
    return times


_TICK = os.sysconf("SC_CLK_TCK")


def _machine_cpu() -> tuple[int, int]:
    """(busy, total) CPU ticks of the whole machine so far, from ``/proc/stat``."""
    try:
        fields = [int(v) for v in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    except (OSError, ValueError):
        return 0, 0
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle + iowait
    return sum(fields[:8]) - idle, sum(fields[:8])


def _own_cpu_s() -> float:
    """CPU seconds of this process (the benchmark's clients)."""
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _ms(value: float) -> str:
    return f"{value * 1000:.1f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=200)
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--sequential", type=int, default=40,
                        help="jobs sent one at a time for the unloaded overhead (0: none)")
    parser.add_argument("--slots", default="1,2", help="job-slot settings to compare")
    parser.add_argument("--backend", nargs="+", default=["embedded", "rq"],
                        choices=["embedded", "rq"])
    parser.add_argument("--geometry", default="naca0012-euler")
    parser.add_argument("--engine", default="frod")
    parser.add_argument("--rounds", type=int, default=4,
                        help="the loaded jobs of each slot setting are sent in this many "
                             "chunks, the settings taking turns")
    parser.add_argument("--time-limit", type=float, default=180.0,
                        help="seconds per chunk of jobs before the rest are abandoned")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)
    slot_settings = [int(s) for s in args.slots.split(",")]
    path = shared_dir() / "geometries" / f"{args.geometry}.json"
    document = json.loads(path.read_text())
    body = json.dumps(document).encode()

    load_at_start = os.getloadavg()[0]
    in_process = statistics.median(_in_process_mesher_times(document, args.engine, repeats=15))
    print(f"geometry {args.geometry}, engine {args.engine}, {args.jobs} jobs, "
          f"{args.clients} clients, {os.cpu_count()} CPUs, loopback")
    print(f"in-process mesher (no service): {_ms(in_process)} ms per mesh (median of 15)")
    report: dict = {"geometry": args.geometry, "engine": args.engine, "jobs": args.jobs,
                    "clients": args.clients, "in_process_mesher_s": in_process,
                    "load_average_at_start": load_at_start, "runs": []}
    failed = False
    header = (f"{'backend':>8} {'slots':>5} {'clients':>7} {'done':>5} {'fail':>4} {'left':>4} "
              f"{'jobs/s':>7} {'p50 ms':>8} {'p99 ms':>8} {'ovh p50':>8} {'ovh p99':>8} "
              f"{'slot ms/job':>11} {'in-proc':>7} {'job mesher':>10} {'api CPU':>7} "
              f"{'job CPU':>7} "
              f"{'clt CPU':>7} {'busy':>5} {'ours':>5}")
    lines = []

    def measure(stack: ServiceStack, run: _Run, jobs: int) -> None:
        """Send ``jobs`` jobs to ``stack`` from ``run.clients`` clients; add to ``run``."""
        done_before = run.done
        wall_before = run.wall_s
        before = stack.cpu_seconds()
        before["client"] = _own_cpu_s()
        machine_before = _machine_cpu()
        asyncio.run(_drive(stack.url, body, args.engine, jobs, args.time_limit, run))
        machine_after = _machine_cpu()
        time.sleep(0.3)  # let the last job processes be reaped
        after = stack.cpu_seconds()
        after["client"] = _own_cpu_s()
        # (The uncounted warm-up job of each chunk is included in the CPU time.)
        for part in after:
            run.cpu[part] = run.cpu.get(part, 0.0) + after[part] - before[part]
        run.cpu["jobs_counted"] = run.cpu.get("jobs_counted", 0) + run.done - done_before + 1
        busy, total = (b - a for a, b in zip(machine_before, machine_after))
        run.cpu["busy_ticks"] = run.cpu.get("busy_ticks", 0) + busy
        run.cpu["total_ticks"] = run.cpu.get("total_ticks", 0) + total
        run.round_rates.append((run.done - done_before) / (run.wall_s - wall_before)
                               if run.wall_s > wall_before else 0.0)

    for backend in args.backend:
        phases: list[tuple[int, _Run]] = []
        with contextlib.ExitStack() as cleanup:
            # Every slot setting has its own service, all started at once: the loaded phases
            # alternate between them in rounds, so that a drift in the machine's speed (a
            # shared host) falls on every setting alike instead of on whichever ran last.
            stacks = {}
            for slots in slot_settings:
                folder = cleanup.enter_context(
                    tempfile.TemporaryDirectory(prefix=f"frod-bench-{backend}-{slots}-"))
                stacks[slots] = ServiceStack(Path(folder), backend, slots=slots)
                cleanup.callback(stacks[slots].stop)
                stacks[slots].start()
            runs = {}
            for slots in slot_settings:
                if args.sequential:
                    run = runs[slots, 1] = _Run(backend, slots, 1)
                    mesher_times = _in_process_mesher_times(document, args.engine, 10)
                    measure(stacks[slots], run, args.sequential)
                    mesher_times += _in_process_mesher_times(document, args.engine, 10)
                    run.in_process_s = statistics.median(mesher_times)
                    phases.append((slots, run))
            loaded_times = _in_process_mesher_times(document, args.engine, 10)
            for round_index in range(args.rounds):
                share = args.jobs // args.rounds + (round_index < args.jobs % args.rounds)
                for slots in slot_settings:
                    run = runs.setdefault((slots, args.clients),
                                          _Run(backend, slots, args.clients))
                    measure(stacks[slots], run, share)
            loaded_times += _in_process_mesher_times(document, args.engine, 10)
            for slots in slot_settings:
                run = runs[slots, args.clients]
                run.in_process_s = statistics.median(loaded_times)
                phases.append((slots, run))
        rates = {}
        for slots, run in phases:
            # Unloaded: all of submit-to-downloaded is service overhead but the meshing;
            # loaded: the time queued behind other jobs is taken out as well.
            overhead = [lat - run.in_process_s - (q if run.clients > 1 else 0.0)
                        for lat, q in zip(run.latencies, run.queued)]
            counted = run.cpu.get("jobs_counted", 0) or 1
            figures = {
                "backend": backend, "slots": slots, "clients": run.clients,
                "done": run.done, "failed": len(run.failures), "abandoned": run.abandoned,
                "wall_s": run.wall_s, "jobs_per_s": run.rate, "round_rates": run.round_rates,
                "p50_s": percentile(run.latencies, 50), "p99_s": percentile(run.latencies, 99),
                "in_process_mesher_s": run.in_process_s,
                "overhead_p50_s": percentile(overhead, 50),
                "overhead_p99_s": percentile(overhead, 99),
                "slot_s_per_job": slots / run.rate if run.rate else float("nan"),
                "api_cpu_s_per_job": run.cpu.get("api", float("nan")) / counted,
                "job_cpu_s_per_job": run.cpu.get("jobs", float("nan")) / counted,
                "client_cpu_s_per_job": run.cpu.get("client", float("nan")) / counted,
                "machine_busy": (run.cpu["busy_ticks"] / run.cpu["total_ticks"]
                                 if run.cpu.get("total_ticks") else float("nan")),
                "benchmark_share_of_machine": (
                    sum(run.cpu.get(p, 0.0) for p in ("api", "jobs", "client"))
                    / (run.cpu["total_ticks"] / _TICK) if run.cpu.get("total_ticks")
                    else float("nan")),
                "median_job_mesher_s": statistics.median(run.mesher_s) if run.done
                else float("nan")}
            report["runs"].append(figures)
            f = figures
            lines.append(f"{backend:>8} {slots:>5} {run.clients:>7} {run.done:>5} "
                         f"{f['failed']:>4} {run.abandoned:>4} {run.rate:>7.2f} "
                         f"{_ms(f['p50_s']):>8} {_ms(f['p99_s']):>8} "
                         f"{_ms(f['overhead_p50_s']):>8} {_ms(f['overhead_p99_s']):>8} "
                         f"{_ms(f['slot_s_per_job']):>11} "
                         f"{_ms(f['in_process_mesher_s']):>7} "
                         f"{_ms(f['median_job_mesher_s']):>10} "
                         f"{_ms(f['api_cpu_s_per_job']):>7} "
                         f"{_ms(f['job_cpu_s_per_job']):>7} "
                         f"{_ms(f['client_cpu_s_per_job']):>7} "
                         f"{f['machine_busy']:>5.0%} {f['benchmark_share_of_machine']:>5.0%}")
            print(lines[-1], flush=True)
            if run.clients > 1:
                lines.append(f"{'':>8} rounds' jobs/s: "
                             + ", ".join(f"{r:.2f}" for r in run.round_rates))
                print(lines[-1], flush=True)
                rates[slots] = run
            for failure in sorted(set(run.failures))[:5]:
                print(f"      failure: {failure}")
            failed |= bool(run.failures or run.abandoned)
        if len(slot_settings) >= 2 and slot_settings[0] in rates and rates[slot_settings[0]].rate:
            first, last = rates[slot_settings[0]], rates[slot_settings[-1]]
            speedup = last.rate / first.rate
            # each round's settings ran back to back: their ratio, round by round
            by_round = [b / a for a, b in zip(first.round_rates, last.round_rates) if a]
            report.setdefault("speedup", {})[backend] = speedup
            report.setdefault("speedup_by_round", {})[backend] = by_round
            lines.append(f"{backend}: throughput {last.slots} slots / {first.slots} slot(s): "
                         f"{speedup:.2f}x (round by round: "
                         + ", ".join(f"{r:.2f}" for r in by_round) + ")")
            print(lines[-1], flush=True)
    print()
    print("ms; ovh = submit-to-downloaded minus the in-process mesher time (in-proc, timed "
          "around each phase; job mesher: the engine's time inside the jobs) (and, with many "
          "clients, minus the time queued); slot ms/job = slots / jobs/s; api/job CPU = CPU "
          "time per job of the server process / of the job processes (fork server or RQ "
          "workers) / of the clients; busy = the machine's CPUs busy during the phase, ours = "
          "the part of all CPU time the benchmark used; load average at the start: %.2f, at "
          "the end: %.2f"
          % (load_at_start, os.getloadavg()[0]))
    print(header)
    for line in lines:
        print(line)
    if args.json:
        args.json.write_text(json.dumps(report, indent=2))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
