"""Load test of the meshing service on loopback: many jobs, many clients, nothing may be lost.

For each backend asked for (``embedded``; ``rq`` with its own ``redis-server`` and RQ workers),
starts the service with a fresh data folder on 127.0.0.1, then lets ``--clients`` concurrent
clients push ``--jobs`` meshing jobs through it. Each job: submit (``Prefer: wait``, with an
``Idempotency-Key`` so a retried submission can never make a second job), follow its event
stream until it ends, download the MSH 4.1 mesh. The clients use ``--keys`` API keys and the
server limits each key to ``--per-key-limit`` active jobs, so some submissions get 429 on
purpose; the clients wait the ``Retry-After`` and submit again.

Afterwards every job a client was given is looked up again, and the server's own list is
compared with them. Printed per backend: jobs/s, p50/p99 of submit-to-downloaded (from the
first submission, so with the waits the 429s imposed, and from the accepted one), 429s,
errors (any other non-2xx answer, transport error, failed job or bad download) and lost jobs
(accepted, then unknown to the server or never ended), plus jobs the server holds that no
client knows of. The whole run is bounded by ``--time-limit`` seconds per backend.

    .venv/bin/python bench/load.py                          # 2000 jobs, 50 clients, both
    .venv/bin/python bench/load.py --jobs 200 --backend embedded
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import secrets
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # for bench._common, also when loaded by file path

from bench._common import TERMINAL, ServiceStack, percentile as _percentile  # noqa: E402
from bench._common import shared_dir as _shared_dir  # noqa: E402

__all__ = ["LoadReport", "ServiceStack", "run_load", "main"]


# ------------------------------------------------------------------------------------------------
# The clients
# ------------------------------------------------------------------------------------------------
@dataclass
class LoadReport:
    """What one load run saw. ``lost`` must be 0; ``errors`` should be."""

    backend: str
    jobs: int
    clients: int
    wall_s: float = 0.0
    latencies: list[float] = field(default_factory=list)
    service_latencies: list[float] = field(default_factory=list)
    accepted: dict[str, str] = field(default_factory=dict)  # job id -> final status seen
    deliberate_429: int = 0
    errors: Counter = field(default_factory=Counter)
    lost: list[str] = field(default_factory=list)
    unknown_to_clients: int = 0
    not_started: int = 0

    @property
    def succeeded(self) -> int:
        return sum(1 for status in self.accepted.values() if status == "succeeded")

    @property
    def error_count(self) -> int:
        return sum(self.errors.values())

    def summary(self) -> dict[str, Any]:
        return {"backend": self.backend, "jobs": self.jobs, "clients": self.clients,
                "wall_s": round(self.wall_s, 2), "succeeded": self.succeeded,
                "jobs_per_s": round(self.succeeded / self.wall_s, 2) if self.wall_s else 0.0,
                "p50_s": round(_percentile(self.latencies, 50), 3),
                "p99_s": round(_percentile(self.latencies, 99), 3),
                "service_p50_s": round(_percentile(self.service_latencies, 50), 3),
                "service_p99_s": round(_percentile(self.service_latencies, 99), 3),
                "deliberate_429": self.deliberate_429, "errors": self.error_count,
                "error_kinds": dict(self.errors), "lost": len(self.lost),
                "unknown_to_clients": self.unknown_to_clients,
                "not_started": self.not_started}

    def line(self) -> str:
        s = self.summary()
        kinds = ", ".join(f"{k}: {v}" for k, v in s["error_kinds"].items()) or "-"
        return (f"{s['backend']:>8}: {s['succeeded']}/{s['jobs']} jobs in {s['wall_s']} s, "
                f"{s['jobs_per_s']} jobs/s, p50 {s['p50_s']} s, p99 {s['p99_s']} s "
                f"(from the accepted submission: {s['service_p50_s']} s, "
                f"{s['service_p99_s']} s), "
                f"429s {s['deliberate_429']}, errors {s['errors']} ({kinds}), "
                f"lost {s['lost']}, unknown to clients {s['unknown_to_clients']}, "
                f"not started {s['not_started']}")


class _Deadline(Exception):
    pass


async def _one_job(http: httpx.AsyncClient, index: int, run_tag: str, body: bytes, engine: str,
                   report: LoadReport, deadline: float) -> None:
    key = f"{run_tag}-{index}"
    started = time.monotonic()
    headers = {"Content-Type": "application/json", "Prefer": "wait=20", "Idempotency-Key": key}
    job: dict[str, Any] | None = None
    attempts = 0
    while job is None:
        if time.monotonic() > deadline:
            raise _Deadline
        attempts += 1
        accepted_attempt = time.monotonic()
        try:
            response = await http.post("/v1/mesh-jobs", params={"engine": engine},
                                       content=body, headers=headers)
        except httpx.TransportError as exc:
            report.errors[f"submit {type(exc).__name__}"] += 1
            await asyncio.sleep(0.2 * attempts)
            continue
        if response.status_code == 429:
            report.deliberate_429 += 1
            # Back off as told, with jitter so the clients of one key do not come back at once.
            wait = float(response.headers.get("retry-after", "1"))
            await asyncio.sleep(wait * random.uniform(0.5, 1.5))
            continue
        if response.status_code not in (200, 201, 202):
            report.errors[f"submit {response.status_code}"] += 1
            if response.status_code < 500 or attempts > 5:
                return
            await asyncio.sleep(0.2 * attempts)
            continue
        job = response.json()
    report.accepted[job["id"]] = job["status"]
    job = await _follow(http, job, report, deadline)
    report.accepted[job["id"]] = job["status"]
    if job["status"] != "succeeded":
        report.errors[f"job {job['status']}: {(job.get('error') or {}).get('type')}"] += 1
        return
    try:
        download = await http.get(job["links"]["mesh"]["msh41"])
    except httpx.TransportError as exc:
        report.errors[f"download {type(exc).__name__}"] += 1
        return
    if download.status_code != 200 or not download.content.startswith(b"$MeshFormat"):
        report.errors[f"download {download.status_code}"] += 1
        return
    report.latencies.append(time.monotonic() - started)
    report.service_latencies.append(time.monotonic() - accepted_attempt)


async def _follow(http: httpx.AsyncClient, job: dict[str, Any], report: LoadReport,
                  deadline: float) -> dict[str, Any]:
    """The job once it has ended: from its event stream, or by polling if the stream breaks."""
    while job["status"] not in TERMINAL:
        if time.monotonic() > deadline:
            raise _Deadline
        try:
            async with http.stream("GET", job["links"]["events"],
                                   headers={"Accept": "text/event-stream"}) as stream:
                if stream.status_code == 204:
                    pass
                elif stream.status_code != 200:
                    report.errors[f"events {stream.status_code}"] += 1
                else:
                    event = None
                    async for line in stream.aiter_lines():
                        if line.startswith("event: "):
                            event = line[7:]
                        elif line.startswith("data: ") and event == "status":
                            job = json.loads(line[6:])
                            if job["status"] in TERMINAL:
                                return job
        except httpx.TransportError as exc:
            report.errors[f"events {type(exc).__name__}"] += 1
        await asyncio.sleep(0.2)
        try:
            job = (await http.get(job["links"]["self"])).json()
        except httpx.TransportError as exc:
            report.errors[f"poll {type(exc).__name__}"] += 1
    return job


async def _client(url: str, api_key: str, todo: list[int], run_tag: str, body: bytes,
                  engine: str, report: LoadReport, deadline: float) -> None:
    async with httpx.AsyncClient(base_url=url, timeout=60,
                                 headers={"Authorization": f"Bearer {api_key}"}) as http:
        while todo:
            index = todo.pop()
            try:
                await _one_job(http, index, run_tag, body, engine, report, deadline)
            except _Deadline:
                report.not_started += 1  # counted again below if it had been accepted
                return


async def _reconcile(url: str, keys: list[str], report: LoadReport, grace_s: float) -> None:
    """Look every accepted job up again; count the lost ones and the ones nobody knows."""
    deadline = time.monotonic() + grace_s
    seen: set[str] = set()
    for api_key in keys:
        async with httpx.AsyncClient(base_url=url, timeout=60,
                                     headers={"Authorization": f"Bearer {api_key}"}) as http:
            cursor = None
            while True:
                params = {"limit": 100, **({"cursor": cursor} if cursor else {})}
                page = (await http.get("/v1/mesh-jobs", params=params)).json()
                for job in page["items"]:
                    seen.add(job["id"])
                    if job["id"] in report.accepted:
                        report.accepted[job["id"]] = job["status"]
                cursor = page["next_cursor"]
                if not cursor:
                    break
    report.unknown_to_clients = len(seen - set(report.accepted))
    async with httpx.AsyncClient(base_url=url, timeout=60) as http:
        for job_id, status in list(report.accepted.items()):
            if job_id not in seen:
                report.lost.append(job_id)
                continue
            # Unfinished jobs get until the grace period ends; if they never end, they are lost.
            while status not in TERMINAL and time.monotonic() < deadline:
                await asyncio.sleep(0.5)
                for api_key in keys:
                    response = await http.get(f"/v1/mesh-jobs/{job_id}",
                                              headers={"Authorization": f"Bearer {api_key}"})
                    if response.status_code == 200:
                        status = response.json()["status"]
                        break
            report.accepted[job_id] = status
            if status not in TERMINAL:
                report.lost.append(job_id)


def run_load(url: str, *, backend: str, jobs: int, clients: int, keys: list[str],
             body: bytes, engine: str = "frod", time_limit_s: float = 300.0,
             grace_s: float = 60.0) -> LoadReport:
    """Push ``jobs`` jobs from ``clients`` concurrent clients through the service at ``url``.

    Client ``i`` uses ``keys[i % len(keys)]``. Submissions stop ``time_limit_s`` after the
    start; accepted jobs then get ``grace_s`` more seconds to end before they count as lost.
    """
    report = LoadReport(backend=backend, jobs=jobs, clients=clients)
    todo = list(range(jobs))
    run_tag = secrets.token_hex(4)

    async def drive() -> None:
        started = time.monotonic()
        deadline = started + time_limit_s
        await asyncio.gather(*(_client(url, keys[i % len(keys)], todo, run_tag, body, engine,
                                       report, deadline) for i in range(clients)))
        report.wall_s = time.monotonic() - started
        report.not_started += len(todo)
        await _reconcile(url, keys, report, grace_s)

    asyncio.run(drive())
    return report


# ------------------------------------------------------------------------------------------------
# Command line
# ------------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2000)
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--backend", nargs="+", default=["embedded", "rq"],
                        choices=["embedded", "rq"])
    parser.add_argument("--geometry", default="square-hole",
                        help="shared geometry to mesh (default square-hole)")
    parser.add_argument("--engine", default="frod")
    parser.add_argument("--slots", type=int, default=os.cpu_count() or 1,
                        help="job processes (embedded) or RQ workers (rq); default: CPUs")
    parser.add_argument("--keys", type=int, default=5, help="API keys the clients share")
    parser.add_argument("--per-key-limit", type=int, default=8,
                        help="FROD_MAX_ACTIVE_JOBS_PER_KEY (0: none)")
    parser.add_argument("--time-limit", type=float, default=300.0,
                        help="seconds per backend after which no job is submitted any more")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)
    document = json.loads((_shared_dir() / "geometries" / f"{args.geometry}.json").read_text())
    body = json.dumps(document).encode()
    keys = [f"load-{secrets.token_hex(8)}" for _ in range(args.keys)]
    print(f"{args.jobs} jobs ({args.geometry}, {args.engine}) from {args.clients} clients on "
          f"{args.keys} keys (at most {args.per_key_limit or 'any'} active each), "
          f"{args.slots} slots, {os.cpu_count()} CPUs, loopback only")
    reports = []
    failed = False
    for backend in args.backend:
        with tempfile.TemporaryDirectory(prefix=f"frod-load-{backend}-") as folder:
            stack = ServiceStack(Path(folder), backend, keys=keys,
                                 per_key_limit=args.per_key_limit or None, slots=args.slots)
            stack.start()
            try:
                report = run_load(stack.url, backend=backend, jobs=args.jobs,
                                  clients=args.clients, keys=keys, body=body,
                                  engine=args.engine, time_limit_s=args.time_limit)
            finally:
                stack.stop()
        print(report.line(), flush=True)
        reports.append(report.summary())
        failed |= bool(report.lost or report.error_count or report.not_started)
    if args.json:
        args.json.write_text(json.dumps(reports, indent=2) + "\n")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
