"""What runs inside a job process: mesh one geometry, report progress, obey cancellation.

:func:`run_mesh_job` is the whole meshing work of a job, built only on ``mesher_core``'s public
API; :func:`execute_job` wraps it into an outcome message that any backend can carry (a pipe for
the embedded backend, Redis for RQ), and :func:`job_process_main` is the entry point of an
embedded job process.
"""

from __future__ import annotations

import importlib.util
import io
import json
import logging
import os
import queue as _queue
import sys
import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import mesher_core
from mesher_core import Mesh, Progress

from ..problems import problem_body
from ._base import file_signature, is_storage_full, no_room_reason, write_atomically
from ._results import pack_mesh, unpack_mesh

__all__ = ["GenerateFunction", "execute_job", "job_process_main", "load_test_hook",
           "mesher_problem", "run_mesh_job", "spare_process_main", "warm_up",
           "warm_up_idle"]

GenerateFunction = Callable[..., Mesh]
ProgressCallback = Callable[[Progress], None]

_log = logging.getLogger("service.job")

# Exit status of a job process that noticed its supervisor is gone (EX_SOFTWARE would lie).
_EXIT_ORPHANED = 75


def run_mesh_job(geometry_doc: dict | mesher_core.Geometry, engine: str,
                 progress_cb: ProgressCallback | None,
                 should_cancel: Callable[[], bool] | None, *, max_triangles: int | None = None,
                 generate: GenerateFunction | None = None) -> tuple[Mesh, dict]:
    """Mesh one geometry document.

    Parameters
    ----------
    geometry_doc : dict or mesher_core.Geometry
        A ``frod.geometry/1`` document, or one already validated by
        :func:`mesher_core.load_geometry` (the job then spares itself doing it again).
    engine : str
        ``"frod"`` or ``"triangle"``.
    progress_cb : callable or None
        Receives :class:`mesher_core.Progress` reports from the engine.
    should_cancel : callable or None
        Polled by the engine between rows; True makes it raise ``MeshingCancelled``.
    max_triangles : int, optional
        Mesh size budget; the engine raises ``MeshLimitExceeded`` past it.
    generate : callable, optional
        Replacement for :func:`mesher_core.generate` (the test hook); same signature.

    Returns
    -------
    mesh : mesher_core.Mesh
    summary : dict
        ``points``, ``triangles``, ``mesher_s`` (the wall time spent in the engine) and
        ``tolerance`` (the geometry's spacing tolerance, which the quality report needs: see
        :func:`service.queue._results.mesh_report`).

    Raises
    ------
    mesher_core.MesherError
        Whatever the mesher raises on purpose (invalid geometry, cancellation, limits...).
    """
    geometry = (geometry_doc if isinstance(geometry_doc, mesher_core.Geometry)
                else mesher_core.load_geometry(geometry_doc))
    mesh_function = generate or mesher_core.generate
    if progress_cb is not None:
        progress_cb(Progress("meshing"))
    started = time.perf_counter()
    mesh = mesh_function(geometry, engine, progress=progress_cb, should_cancel=should_cancel,
                         max_triangles=max_triangles)
    mesher_s = time.perf_counter() - started
    if max_triangles is not None and mesh.n_triangles > max_triangles:
        # An engine that does not enforce the budget itself must not get past it either.
        raise mesher_core.MeshLimitExceeded(
            f"the mesh has {mesh.n_triangles} triangles, more than the limit of {max_triangles}")
    return mesh, {"points": mesh.n_points, "triangles": mesh.n_triangles, "mesher_s": mesher_s,
                  "tolerance": float(geometry.tolerance)}


def mesher_problem(exc: BaseException) -> dict[str, Any]:
    """The problem document describing why a job failed with ``exc``."""
    if isinstance(exc, mesher_core.MeshLimitExceeded):
        return problem_body(422, "mesh-limit-exceeded", str(exc), title="Mesh too large")
    if isinstance(exc, mesher_core.GeometryError):
        return problem_body(422, "geometry-invalid", exc.detail, title="Invalid geometry",
                            pointer=exc.pointer, curve=exc.curve, point=exc.point)
    if isinstance(exc, mesher_core.EngineUnavailable):
        return problem_body(422, "engine-unavailable", str(exc), title="Engine unavailable")
    if isinstance(exc, mesher_core.TriangulationError):
        return problem_body(500, "triangulation-failed", str(exc), title="Triangulation failed")
    if isinstance(exc, mesher_core.MesherError):
        return problem_body(500, "meshing-failed", str(exc), title="Meshing failed")
    if isinstance(exc, MemoryError):
        return problem_body(422, "memory-limit-exceeded",
                            "The job needed more memory than a job may use (FROD_JOB_MEMORY_MB); "
                            "coarsen the boundary spacing or lower the triangle count.",
                            title="Mesh too large for the memory budget")
    # A bug: name the exception class, keep the traceback in the server log only.
    return problem_body(500, "internal-error",
                        f"The mesher failed unexpectedly ({type(exc).__name__}).",
                        title="Internal error")


def load_test_hook(spec: str | None) -> GenerateFunction | None:
    """Load the test-only ``generate`` replacement named ``path/to/file.py:function``."""
    if not spec:
        return None
    path, _, name = spec.rpartition(":")
    if not path or not name:
        raise ValueError(f"test hook {spec!r} is not of the form path/to/file.py:function")
    module_spec = importlib.util.spec_from_file_location("_frod_test_hook", path)
    if module_spec is None or module_spec.loader is None:
        raise ValueError(f"test hook file {path!r} cannot be loaded")
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return getattr(module, name)


def execute_job(geometry_doc: dict, engine: str, *, progress_cb: ProgressCallback | None,
                should_cancel: Callable[[], bool] | None, max_triangles: int | None,
                test_hook: str | None = None) -> tuple[str, dict[str, Any], dict[str, bytes]]:
    """Run a job and describe how it ended; never raises for a meshing failure.

    Returns
    -------
    status : {"succeeded", "failed", "canceled"}
    details : dict
        ``summary`` (points, triangles, mesher_s, tolerance) when it succeeded, ``error`` (a
        problem document) when it failed.
    files : dict of str to bytes
        ``mesh`` (canonical ``.npz``) when it succeeded, else empty.
    """
    status, details, files, _ = _execute(geometry_doc, engine, progress_cb=progress_cb,
                                         should_cancel=should_cancel,
                                         max_triangles=max_triangles, test_hook=test_hook)
    return status, details, files


def _execute(geometry_doc: dict, engine: str, *, progress_cb: ProgressCallback | None,
             should_cancel: Callable[[], bool] | None, max_triangles: int | None,
             test_hook: str | None = None
             ) -> tuple[str, dict[str, Any], dict[str, bytes], Mesh | None]:
    """:func:`execute_job`, and the mesh itself when it succeeded (for the writers)."""
    try:
        mesh, summary = run_mesh_job(geometry_doc, engine, progress_cb, should_cancel,
                                     max_triangles=max_triangles,
                                     generate=load_test_hook(test_hook))
    except mesher_core.MeshingCancelled:
        return "canceled", {}, {}, None
    except Exception as exc:  # noqa: BLE001 - every failure becomes a problem document
        if not isinstance(exc, mesher_core.MesherError):
            _log.error("job failed unexpectedly\n%s", traceback.format_exc())
        return "failed", {"error": mesher_problem(exc)}, {}, None
    return "succeeded", {"summary": summary}, {"mesh": pack_mesh(mesh)}, mesh


def warm_up() -> None:
    """Target of a do-nothing process: starting it readies the job process machinery."""


class _Throttle:
    """Lets a progress report through at most every ``interval`` seconds, or at a new stage."""

    def __init__(self, interval: float) -> None:
        self.interval = interval
        self._last = 0.0
        self._stage: str | None = None

    def ready(self, stage: str) -> bool:
        now = time.monotonic()
        if stage != self._stage or now - self._last >= self.interval:
            self._last, self._stage = now, stage
            return True
        return False


def limit_memory(megabytes: int) -> None:
    """Cap this process's address space (0: no cap), so a runaway job fails with MemoryError
    instead of pushing the machine into swap or the kernel's OOM killer."""
    if megabytes <= 0:
        return
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = megabytes * 1024 * 1024
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))


def job_process_main(job_dir: str, engine: str, max_triangles: int | None,
                     test_hook: str | None, control: Any, reports: Any,
                     ready_formats: tuple[str, ...] = (), memory_mb: int = 0) -> None:
    """Entry point of a job process started for one job.

    Parameters
    ----------
    job_dir : str
        The job's folder: ``geometry.json`` is read from it, results are written into it.
    engine, max_triangles, test_hook
        As for :func:`execute_job`.
    control : multiprocessing.connection.Connection
        Read end from the supervisor: ``"cancel"`` asks the job to stop; end of file means the
        supervisor died, and the process exits at once rather than run unsupervised.
    reports : multiprocessing.connection.Connection
        Write end to the supervisor: ``("progress", dict)`` messages, then one
        ``(status, details)`` message with status ``succeeded``, ``failed`` or ``canceled``.
    ready_formats : tuple of str
        Download formats to write at once into ``formats/`` (where the server caches them),
        so the most requested one costs the server nothing when it is asked for.
    memory_mb : int
        Address-space limit of the process in MiB (0: none).
    """
    logging.basicConfig(stream=sys.stderr, level=logging.INFO)
    _run_job(job_dir, engine, max_triangles, test_hook, _SupervisorLink(control), reports,
             ready_formats, memory_mb)
    _leave()


#: A job process whose address space grew by more than this (MiB) over the jobs it ran is
#: not given another: a large mesh leaves the heap grown, and the memory limit
#: (``limit_memory``) would leave the next job that much less.
REUSE_GROWTH_MB = 512


def spare_process_main(control: Any, reports: Any, max_jobs: int = 1) -> None:
    """Entry point of a spare job process, started before there is a job for it.

    It waits on ``control`` for
    ``("job", {job_dir, engine, max_triangles, test_hook, ready_formats, memory_mb, geometry,
    validated})`` (``geometry``: the document's JSON, or None to read ``geometry.json``;
    ``validated``, optional: the document already validated, a :class:`mesher_core.Geometry`)
    and runs that job as :func:`job_process_main` would, on the same pipes. ``"warm"`` before
    it (sent only while no job waits) has it run :func:`warm_up_idle` first. End of file on
    ``control`` (the supervisor is gone, or stopped it), or any other message, ends the
    process.

    With ``max_jobs`` above 1 the process may run several jobs, one after the other: after a
    job that succeeded it offers to take another (``"reusable": True`` in its outcome's
    details) unless it has run ``max_jobs`` or its address space grew by more than
    :data:`REUSE_GROWTH_MB`, and waits for the next message. Jobs never share a process at
    the same time, so a crash or a time limit still ends only the job that was running; what
    reuse saves is a fork and a fresh process's first page faults (12 ms of CPU a job), and
    the first mesh of a fresh process running slower.
    """
    logging.basicConfig(stream=sys.stderr, level=logging.INFO)
    # The thread that reads the control pipe starts now, while the spare waits: started
    # after the job arrives, it held the job up by a thread start (a millisecond or more
    # when the other core is busy).
    supervisor = _SupervisorLink(control)
    started_size = _address_space_mb()
    done = 0
    while True:
        message = supervisor.next_message()
        if message == "warm":
            warm_up_idle(supervisor.has_message)
            continue
        if not (isinstance(message, tuple) and len(message) == 2 and message[0] == "job"):
            _leave()
        job = message[1]
        supervisor.begin(job["job_dir"])
        done += 1

        def may_stay(status: str) -> bool:
            return (status == "succeeded" and done < max_jobs
                    and _address_space_mb() - started_size <= REUSE_GROWTH_MB)

        stays = _run_job(job["job_dir"], job["engine"], job["max_triangles"], job["test_hook"],
                         supervisor, reports, tuple(job["ready_formats"]), job["memory_mb"],
                         job.get("geometry"), job.get("validated"), may_stay=may_stay)
        if not stays:
            _leave()


def _address_space_mb() -> float:
    """This process's virtual size in MiB (what ``limit_memory`` caps)."""
    try:
        with open("/proc/self/statm", "rb") as statm:
            pages = int(statm.read().split()[0])
    except (OSError, ValueError, IndexError):
        return float("inf")  # cannot tell: do not reuse
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _leave() -> None:
    """End a job process whose outcome is on its way: at once, rather than through the
    interpreter's and multiprocessing's shutdown (milliseconds the supervisor would wait)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(0)


class _SupervisorLink:
    """The read end of the control pipe, read by a thread of its own for the process's life.

    ``("cancel", job_dir)`` sets :attr:`cancel` when ``job_dir`` is the job running (a process
    that runs several jobs in turn must not let a late request for one stop the next), and a
    bare ``"cancel"`` sets it whatever runs; any other message waits for
    :meth:`next_message`. End of file (the supervisor is gone) ends the process at once rather
    than let it run unsupervised.
    """

    def __init__(self, control: Any) -> None:
        self.cancel = threading.Event()
        self._messages: _queue.SimpleQueue = _queue.SimpleQueue()
        self._control = control
        self._job: str | None = None
        self._lock = threading.Lock()
        threading.Thread(target=self._read, name="frod-job-control", daemon=True).start()

    def begin(self, job: str) -> None:
        """A new job runs from now: cancellation requests name it."""
        with self._lock:
            self._job = job
            self.cancel.clear()

    def _read(self) -> None:
        while True:
            try:
                message = self._control.recv()
            except (EOFError, OSError):
                os._exit(_EXIT_ORPHANED)
            if message == "cancel":
                self.cancel.set()
            elif isinstance(message, tuple) and len(message) == 2 and message[0] == "cancel":
                with self._lock:
                    if message[1] == self._job:
                        self.cancel.set()
            else:
                self._messages.put(message)

    def next_message(self) -> Any:
        return self._messages.get()

    def has_message(self) -> bool:
        return not self._messages.empty()


def _warm_up_geometry() -> dict:
    """A cylinder in a box: about 8,000 triangles, the size of a small real job."""
    import numpy as np

    turn = np.linspace(0.0, 2.0 * np.pi, 160, endpoint=False)
    cylinder = np.column_stack([0.5 * np.cos(-turn), 0.5 * np.sin(-turn)])
    side = np.linspace(-5.0, 5.0, 21)[:-1]
    box = np.concatenate([np.column_stack([side, np.full(20, -5.0)]),
                          np.column_stack([np.full(20, 5.0), side]),
                          np.column_stack([-side, np.full(20, 5.0)]),
                          np.column_stack([np.full(20, -5.0), -side])])
    return {"format": "frod.geometry/1",
            "curves": [{"name": "box", "kind": "farfield", "points": box.tolist()},
                       {"name": "cylinder", "kind": "wall", "points": cylinder.tolist()}]}


def warm_up_idle(job_arrived: Callable[[], bool]) -> bool:
    """Do, in an idle spare, what a job will do: mesh, pack and write a mid-sized geometry.

    A process fresh from the fork server runs its first mesh about a third slower than a warm
    one: every page it writes is copied or zeroed first, and the allocator grows its heap.
    Spent while the machine has nothing queued, this takes that cost off the next job's
    path. ``job_arrived`` is polled between rows: a job cuts the warm-up short.

    Returns
    -------
    bool
        Whether the warm-up ran to its end.
    """
    try:
        mesh, _ = run_mesh_job(_warm_up_geometry(), "frod", None, job_arrived)
        if job_arrived():
            return False
        pack_mesh(mesh)
        mesher_core.write_mesh(mesh, io.BytesIO(), "msh41")
    except mesher_core.MeshingCancelled:
        return False
    except Exception:  # noqa: BLE001 - a warm-up must never cost the job that follows
        _log.warning("warming up an idle job process failed", exc_info=True)
        return False
    return True


def _run_job(job_dir: str, engine: str, max_triangles: int | None, test_hook: str | None,
             supervisor: _SupervisorLink, reports: Any, ready_formats: tuple[str, ...],
             memory_mb: int, geometry: bytes | None = None,
             validated: mesher_core.Geometry | None = None,
             may_stay: Callable[[str], bool] | None = None) -> bool:
    """Run one job and send its outcome; whether the process offered to take another (what
    ``may_stay``, given the job's status, says; without it, never)."""
    limit_memory(memory_mb)
    throttle = _Throttle(0.1)

    def send_progress(progress: Progress) -> None:
        if throttle.ready(progress.stage):
            reports.send(("progress", {"stage": progress.stage, "rows": int(progress.rows),
                                       "nodes": int(progress.nodes),
                                       "triangles": int(progress.triangles)}))

    folder = Path(job_dir)
    document = validated if validated is not None else json.loads(
        geometry if geometry is not None else (folder / "geometry.json").read_bytes())
    status, details, files, mesh = _execute(document, engine, progress_cb=send_progress,
                                            should_cancel=supervisor.cancel.is_set,
                                            max_triangles=max_triangles, test_hook=test_hook)
    if status == "succeeded":
        try:
            details["files"] = _store_results(folder, files, ready_formats, mesh)
        except OSError as exc:
            if not is_storage_full(exc):
                raise
            # write_atomically left nothing partial; the job fails and says why.
            status, details = "failed", {"error": problem_body(
                507, "storage-full", f"The mesh could not be stored: {no_room_reason(exc)}.",
                title="Insufficient storage")}
    stays = may_stay is not None and may_stay(status)
    if stays:
        details["reusable"] = True
    reports.send((status, details))
    if not stays:
        reports.close()
    return stays


def _store_results(folder: Path, files: dict[str, bytes],
                   ready_formats: tuple[str, ...], mesh: Mesh | None = None) -> dict[str, Any]:
    """Write a succeeded job's files atomically; their ``{file, sha256, bytes}`` records.

    The durable files are written by a thread while this one formats the ready formats: an
    fsync waits for the disk without the GIL, so the wait and the formatting overlap.
    """
    def write_durable() -> dict[str, Any]:
        records = {}
        for name, data in files.items():
            file_name = f"{name}.npz"
            checksum = write_atomically(folder / file_name, data)
            records[name] = {"file": file_name, "sha256": checksum, "bytes": len(data)}
        return records

    derived: dict[str, Any] = {}
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="frod-job-store") as pool:
        durable = pool.submit(write_durable)
        if ready_formats:
            if mesh is None:
                mesh = unpack_mesh(files["mesh"])
            (folder / "formats").mkdir(parents=True, exist_ok=True)
            for fmt in ready_formats:
                buffer = io.BytesIO()
                mesher_core.write_mesh(mesh, buffer, fmt)
                data = buffer.getvalue()
                file_name = f"formats/mesh.{fmt}"
                # Not fsynced: the server writes it again from mesh.npz if it is ever damaged.
                checksum = write_atomically(folder / file_name, data, durable=False)
                # The file's signature now lets the supervisor's server skip hashing it again
                # on its first download (see _VerifiedDigests.remember); it is not stored.
                derived[f"format:{fmt}"] = {"file": file_name, "bytes": len(data),
                                            "sha256": checksum,
                                            "signature": file_signature(folder / file_name)}
        return {**durable.result(), **derived}  # raises what the durable write raised
