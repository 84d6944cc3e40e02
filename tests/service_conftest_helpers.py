"""Shared helpers of the service tests (the fixtures live in the test modules).

Two roles:

* in the test process: start the real server (``python -m service serve``) in a subprocess on a
  free loopback port with a temporary data folder, talk to it, follow its event streams;
* inside job processes: :func:`scripted_generate` is the test-only ``FROD_TEST_HOOK`` that
  replaces ``mesher_core.generate``. It reads its script from the geometry's curve names, so one
  server can run normal, slow, stubborn and killable jobs:

  - a curve named ``slow_<tenths>`` makes the job report progress (stage ``scripted``) for that
    many tenths of a second, polling ``should_cancel`` between rows, before meshing for real;
  - ``stubborn_<tenths>``: the same but never looks at ``should_cancel``;
  - ``pid``: the job writes its process id to ``$FROD_TEST_PID_DIR/<first curve name>``.

Only the standard library is imported at module level, since job processes load this file.
"""

from __future__ import annotations

import functools
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Iterator

ROOT = Path(__file__).resolve().parents[1]
HELPERS_FILE = Path(__file__).resolve()
TEST_HOOK = f"{HELPERS_FILE}:scripted_generate"


def shared_dir() -> Path:
    """The shared folder of the project (test geometries), per the common brief."""
    candidate = ROOT.parent / "shared"
    if candidate.is_dir():
        return candidate
    return Path(os.environ.get("FROD_SHARED", candidate))


#: The service's packaged copies of the shared geometries (test_web_api keeps them identical).
PACKAGED_GEOMETRIES = ROOT / "service" / "examples"


def shared_geometries() -> dict[str, dict[str, Any]]:
    """Every shared test geometry by file stem: from the shared folder, or, in a clone with no
    shared folder beside it, from the service's packaged copies, as the service itself does."""
    folder = shared_dir() / "geometries"
    if not folder.is_dir():
        folder = PACKAGED_GEOMETRIES
    return {p.stem: json.loads(p.read_text()) for p in sorted(folder.glob("*.json"))}


def square_geometry(*names: str, step: float = 0.25) -> dict[str, Any]:
    """A unit square with a square hole; ``names`` become extra names of the hole curve.

    The outer curve is called ``outer`` unless a name is given, in which case the first name
    is the outer curve and the remaining ones script the hook (see the module docstring).
    """
    n = int(round(1 / step))
    outer = ([[i * step, 0.0] for i in range(n)] + [[1.0, i * step] for i in range(n)]
             + [[1 - i * step, 1.0] for i in range(n)] + [[0.0, 1 - i * step] for i in range(n)])
    curves = [{"name": names[0] if names else "outer", "kind": "boundary", "closed": True,
               "points": outer}]
    # Each script word is a tiny separate hole, so the geometry stays valid.
    for index, name in enumerate(names[1:] or ["hole"]):
        x = 0.15 + 0.12 * index
        curves.append({"name": name, "kind": "wall", "closed": True,
                       "points": [[x, 0.45], [x + 0.06, 0.45], [x + 0.06, 0.55], [x, 0.55]]})
    return {"format": "frod.geometry/1", "curves": curves}


# ------------------------------------------------------------------------------------------------
# The test hook (runs inside job processes)
# ------------------------------------------------------------------------------------------------
def scripted_generate(geometry: Any, engine: str = "frod", *, progress=None, should_cancel=None,
                      max_triangles=None):
    """``mesher_core.generate`` with scripted behaviour; see the module docstring."""
    import mesher_core

    names = [curve.name for curve in geometry.curves]
    pid_dir = os.environ.get("FROD_TEST_PID_DIR")
    if "pid" in names and pid_dir:
        target = Path(pid_dir) / names[0]
        target.write_text(str(os.getpid()))
    for name in names:
        kind, _, tenths = name.partition("_")
        if kind in ("slow", "stubborn") and tenths.isdigit():
            for row in range(int(tenths)):
                if kind == "slow" and should_cancel is not None and should_cancel():
                    raise mesher_core.MeshingCancelled("cancelled by the test")
                if progress is not None:
                    progress(mesher_core.Progress("scripted", rows=row + 1, nodes=10 * row,
                                                  triangles=20 * row))
                time.sleep(0.1)
    return mesher_core.generate(geometry, engine, progress=progress, should_cancel=should_cancel,
                                max_triangles=max_triangles)


# ------------------------------------------------------------------------------------------------
# Is the mesher there yet?
# ------------------------------------------------------------------------------------------------
def _engine_problem(engine: str) -> str | None:
    """Why ``engine`` cannot serve these tests (None when it can)."""
    import io

    import mesher_core

    try:
        geometry = mesher_core.load_geometry(square_geometry())
        mesh = mesher_core.generate(geometry, engine)
        mesher_core.write_mesh(mesh, io.BytesIO(), "msh41")
        mesher_core.quality(mesh, geometry.tolerance)
        if not mesher_core.FORMATS:
            return "mesher_core.FORMATS is empty"
    except NotImplementedError as exc:
        frame = exc.__traceback__
        while frame.tb_next is not None:
            frame = frame.tb_next
        return f"mesher_core is still a stub ({frame.tb_frame.f_code.co_name})"
    except Exception as exc:  # noqa: BLE001 - any failure means "not usable yet"
        return f"engine {engine!r} fails: {type(exc).__name__}: {exc}"
    return None


@functools.lru_cache(maxsize=None)
def engine_under_test() -> str | None:
    """The engine the service tests mesh with: ``frod`` once it works, else ``triangle``."""
    for engine in ("frod", "triangle"):
        if _engine_problem(engine) is None:
            return engine
    return None


def mesher_missing() -> str | None:
    """Why no engine of the real mesher can serve these tests yet (None when one can)."""
    if engine_under_test() is not None:
        return None
    return "; ".join(f"{e}: {_engine_problem(e)}" for e in ("frod", "triangle"))


# ------------------------------------------------------------------------------------------------
# A server in a subprocess
# ------------------------------------------------------------------------------------------------
def _die_with_parent() -> None:
    """In a child before exec: get SIGTERM when the test process dies, even by a crash."""
    import ctypes

    pr_set_pdeathsig = 1
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class ServiceProcess:
    """``python -m service serve`` on a free loopback port, with its own data folder.

    Parameters
    ----------
    data_dir : Path
        The job store folder (kept across :meth:`restart`).
    env : dict
        Extra ``FROD_*`` settings.
    """

    def __init__(self, data_dir: Path, **env: str) -> None:
        self.data_dir = Path(data_dir)
        self.env = {key: str(value) for key, value in env.items()}
        self.port = 0
        self.process: subprocess.Popen | None = None
        self.log_path = self.data_dir.parent / f"{self.data_dir.name}-server.log"

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout: float = 20.0) -> "ServiceProcess":
        import httpx

        self.port = free_port()
        env = {**os.environ, "FROD_DATA_DIR": str(self.data_dir), **self.env}
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
        log = open(self.log_path, "ab")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "service", "serve", "--host", "127.0.0.1",
             "--port", str(self.port), "--log-level", "warning"],
            cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT,
            start_new_session=True, preexec_fn=_die_with_parent)
        log.close()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"server exited with {self.process.returncode}:\n"
                                   + self.log_path.read_text(errors="replace")[-3000:])
            try:
                if httpx.get(self.url + "/readyz", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.05)
        self.stop()
        raise RuntimeError("server did not become ready:\n"
                           + self.log_path.read_text(errors="replace")[-3000:])

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 15.0) -> None:
        """Stop the server (and, with SIGKILL, nothing else: its jobs are left orphaned)."""
        if self.process is None or self.process.poll() is not None:
            return
        self.process.send_signal(sig)
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=5)

    def restart(self, sig: int = signal.SIGTERM) -> "ServiceProcess":
        self.stop(sig)
        return self.start()

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""


class WorkerProcess:
    """``python -m service worker`` (an RQ worker of the ``rq`` backend) in a subprocess."""

    def __init__(self, log_path: Path, **env: str) -> None:
        self.log_path = Path(log_path)
        self.env = {key: str(value) for key, value in env.items()}
        self.process: subprocess.Popen | None = None

    def start(self) -> "WorkerProcess":
        env = {**os.environ, **self.env}
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
        log = open(self.log_path, "ab")
        self.process = subprocess.Popen([sys.executable, "-m", "service", "worker"], cwd=ROOT,
                                        env=env, stdout=log, stderr=subprocess.STDOUT,
                                        start_new_session=True, preexec_fn=_die_with_parent)
        log.close()
        return self

    @property
    def pid(self) -> int:
        return self.process.pid

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 10.0) -> None:
        if self.process is None or self.process.poll() is not None:
            return
        self.process.send_signal(sig)
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=5)


def parent_pid(pid: int) -> int:
    """The parent of a process (from /proc)."""
    with open(f"/proc/{pid}/stat") as handle:
        return int(handle.read().rpartition(")")[2].split()[1])


def supervise_job_process(process: Any, timeout: float = 60.0) -> Any:
    """Relay a :class:`service.queue._process.JobProcess` until it ends, as a supervisor
    would (without cancelling it), and return its outcome."""
    deadline = time.monotonic() + timeout
    while not process.done and time.monotonic() < deadline:
        process.poll()
        process.enforce(cancel_requested=False)
        time.sleep(0.01)
    outcome = process.outcome()
    process.close()
    return outcome


def submit(client: Any, geometry: dict[str, Any], engine: str | None = None,
           **headers: str) -> Any:
    """POST a geometry (meshed with :func:`engine_under_test` unless ``engine`` says otherwise)."""
    return client.post("/v1/mesh-jobs", params={"engine": engine or engine_under_test()},
                       content=json.dumps(geometry),
                       headers={"Content-Type": "application/json", **headers})


def wait_for(client: Any, job_id: str, predicate, timeout: float = 20.0) -> dict[str, Any]:
    """Poll the job until ``predicate(job)`` holds; returns that job document."""
    deadline = time.monotonic() + timeout
    job: dict[str, Any] = {}
    while time.monotonic() < deadline:
        job = client.get(f"/v1/mesh-jobs/{job_id}").json()
        if predicate(job):
            return job
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not get there in {timeout} s: {job}")


def wait_finished(client: Any, job_id: str, timeout: float = 20.0) -> dict[str, Any]:
    """Poll until the job has finished."""
    return wait_for(client, job_id,
                    lambda j: j["status"] in ("succeeded", "failed", "canceled"), timeout)


def read_events(client: Any, path: str, timeout: float = 30.0,
                **headers: str) -> Iterator[tuple[str, Any, str | None]]:
    """Follow a Server-Sent Events stream: yields ``(event, data, id)`` until it ends."""
    with client.stream("GET", path, headers={"Accept": "text/event-stream", **headers},
                       timeout=timeout) as response:
        assert response.status_code == 200, response.read()
        assert response.headers["content-type"].startswith("text/event-stream")
        event, data, event_id = "message", [], None
        for line in response.iter_lines():
            if line == "":
                if data:
                    yield event, json.loads("\n".join(data)), event_id
                event, data, event_id = "message", [], None
            elif line.startswith(":"):
                continue
            else:
                field, _, value = line.partition(":")
                value = value[1:] if value.startswith(" ") else value
                if field == "event":
                    event = value
                elif field == "data":
                    data.append(value)
                elif field == "id":
                    event_id = value


def pid_alive(pid: int) -> bool:
    """Whether a process with this id exists (and is not a zombie)."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().split(") ")[-1][:1] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        # gone before the open, or between the open and the read
        return False


def wait_pid_file(folder: Path, name: str, timeout: float = 10.0) -> int:
    """Wait for a job of the hook to write its pid under ``name``."""
    path = folder / name
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().strip():
            return int(path.read_text())
        time.sleep(0.02)
    raise AssertionError(f"no job wrote {path}")
