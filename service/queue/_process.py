"""One supervised job process: start it, relay its messages, cancel it, time it out, end it.

Both backends use :class:`JobProcess`: the embedded supervisor for each job it runs, the RQ work
horse for its one job. The process runs :func:`service.queue._runner.job_process_main` in the
job's local folder.
"""

from __future__ import annotations

import multiprocessing.connection
import select
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..problems import problem_body
from ._runner import job_process_main, spare_process_main

__all__ = ["JobOutcome", "JobProcess", "describe_exit"]


def _readable(fd: int) -> bool:
    """Whether reading ``fd`` would not block now (data, end of file, or an exited process's
    sentinel): one ``poll`` call. ``Connection.poll`` and ``Process.is_alive`` ask the same
    through ``multiprocessing.connection.wait``, which builds a selector each time; the
    supervisor asks a few dozen times a job, and that was a tenth of the server's CPU."""
    watch = select.poll()
    watch.register(fd, select.POLLIN)
    return bool(watch.poll(0))


def describe_exit(exitcode: int | None) -> str:
    """Human description of how a job process ended without reporting a result."""
    if exitcode is None:
        return "the job process vanished"
    if exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        return f"the job process was killed by {name}"
    return f"the job process exited with status {exitcode} before reporting a result"


@dataclass(frozen=True)
class JobOutcome:
    """How a job process ended.

    ``files`` (for a success) maps ``mesh``/``report`` to ``{file, sha256, bytes}`` records of
    files in the job folder; ``error`` (for a failure) is a problem document.
    """

    status: str
    error: dict[str, Any] | None
    summary: dict[str, Any] | None
    files: dict[str, Any] | None
    progress: dict[str, Any]


class JobProcess:
    """A running job process and what its supervisor knows about it.

    Parameters
    ----------
    context : multiprocessing context
        How to start the process (``forkserver``, ``spawn`` or ``fork``).
    job_dir : Path or None
        Folder holding ``geometry.json``; the results are written into it. None starts a
        spare (see :meth:`spare`).
    engine, max_triangles, test_hook
        Passed to :func:`~service.queue._runner.execute_job`.
    timeout_s : float
        Run time after which the process is killed and the job fails.
    cancel_grace_s : float
        How long a cancelled job may take to stop by itself before it is killed.
    ready_formats : tuple of str
        Download formats the job process writes itself (see ``job_process_main``).
    memory_mb : int
        Address-space limit of the job process in MiB (0: none).
    max_jobs : int
        For a spare: how many jobs it may run, one after the other (see :meth:`recycle`).
    """

    def __init__(self, context: Any, job_dir: Path | None, *, engine: str = "frod",
                 max_triangles: int | None = None, test_hook: str | None = None,
                 timeout_s: float = 0.0, cancel_grace_s: float = 0.3,
                 ready_formats: tuple[str, ...] = (), memory_mb: int = 0,
                 max_jobs: int = 1) -> None:
        control_r, self._control = context.Pipe(duplex=False)
        self._reports, reports_w = context.Pipe(duplex=False)
        if job_dir is None:
            # A spare: started now, given its job later by assign().
            self.process = context.Process(target=spare_process_main, name="frod-job-spare",
                                           daemon=True, args=(control_r, reports_w, max_jobs))
        else:
            self.process = context.Process(
                target=job_process_main, name=f"frod-job-{Path(job_dir).name}", daemon=True,
                args=(str(job_dir), engine, max_triangles, test_hook, control_r, reports_w,
                      ready_formats, memory_mb))
        self.process.start()
        # Our copies of the child's ends must go, or end-of-file would never be seen.
        control_r.close()
        reports_w.close()
        self.assigned = job_dir is not None
        self.warming = False
        self.timeout_s = timeout_s
        self.deadline = time.monotonic() + timeout_s
        self.cancel_grace_s = cancel_grace_s
        self._message: tuple[str, dict] | None = None
        self._kill_reason: str | None = None
        self._cancel_sent_at: float | None = None
        self._reports_closed = False
        self.latest_progress: dict[str, Any] = {}
        self._unreported_progress = False
        # A spare names the job a cancellation is for: it may run another one by then.
        self._cancel_message: Any = "cancel"
        #: Whether the process offered, with its outcome, to run another job (see recycle).
        self.reusable = False
        #: Jobs given to this process so far, and how many it may run.
        self.jobs = 0 if job_dir is None else 1
        self.max_jobs = max_jobs if job_dir is None else 1

    @classmethod
    def spare(cls, context: Any, max_jobs: int = 1) -> "JobProcess":
        """A job process started ahead of its job, waiting: :meth:`assign` gives it one.

        Starting a process (a fork from the fork server, the child's first page faults) then
        happens while the slot is still busy with the previous job, not after the next job has
        been claimed. With ``max_jobs`` above 1 it may run that many jobs in turn.
        """
        return cls(context, None, max_jobs=max_jobs)

    def warm(self) -> None:
        """Have a waiting spare warm itself up (see
        :func:`~service.queue._runner.warm_up_idle`); the job it is given later cuts that
        short. Only worth it while nothing is queued: a warm-up takes a job's CPU time."""
        if self.assigned or self.warming:
            return
        try:
            self._control.send("warm")
        except OSError:
            return  # gone: assign() will say so
        self.warming = True

    def assign(self, job_dir: Path, *, engine: str, max_triangles: int | None,
               test_hook: str | None, timeout_s: float, cancel_grace_s: float = 0.3,
               ready_formats: tuple[str, ...] = (), memory_mb: int = 0,
               geometry: bytes | None = None, validated: Any = None) -> None:
        """Give a spare its job; the time limit runs from now.

        ``geometry`` is the document's JSON, sent with the job; without it the process reads
        ``geometry.json`` in ``job_dir``. ``validated``, when given, is the document already
        validated (a :class:`mesher_core.Geometry`): the process meshes it without reading or
        checking the document again.

        Raises
        ------
        RuntimeError
            The spare is already assigned, or is gone (start a new process instead).
        """
        if self.assigned:
            raise RuntimeError("this job process has a job already")
        if not self.is_alive():
            raise RuntimeError("the spare job process is gone")
        try:
            self._control.send(("job", {"job_dir": str(job_dir), "engine": engine,
                                        "max_triangles": max_triangles, "test_hook": test_hook,
                                        "ready_formats": tuple(ready_formats),
                                        "memory_mb": memory_mb, "geometry": geometry,
                                        "validated": validated}))
        except OSError as exc:
            raise RuntimeError("the spare job process is gone") from exc
        self.assigned = True
        self.jobs += 1
        self._cancel_message = ("cancel", str(job_dir))
        self.process.name = f"frod-job-{Path(job_dir).name}"
        self.timeout_s = timeout_s
        self.deadline = time.monotonic() + timeout_s
        self.cancel_grace_s = cancel_grace_s

    def is_alive(self) -> bool:
        """Whether the process is still running: ``Process.is_alive`` (which also reaps it) only
        once its sentinel says it may have ended."""
        return not _readable(self.process.sentinel) or self.process.is_alive()

    # What to wait on --------------------------------------------------------------------------
    def waitables(self) -> list[Any]:
        """Objects for :func:`multiprocessing.connection.wait` that wake on news of this job."""
        items: list[Any] = [self.process.sentinel]
        if not self._reports_closed:
            items.append(self._reports)
        return items

    # News -------------------------------------------------------------------------------------
    def poll(self) -> dict[str, Any] | None:
        """Read what the process sent; the newest progress not yet returned, if any."""
        while not self._reports_closed:
            try:
                if not _readable(self._reports.fileno()):
                    break
                kind, payload = self._reports.recv()
            except (EOFError, OSError):
                self._reports_closed = True
                break
            if kind == "progress":
                self.latest_progress = payload
                self._unreported_progress = True
            else:
                if isinstance(payload, dict):
                    self.reusable = bool(payload.pop("reusable", False))
                self._message = (kind, payload)
        if self._unreported_progress:
            self._unreported_progress = False
            return self.latest_progress
        return None

    def enforce(self, *, cancel_requested: bool, now: float | None = None) -> None:
        """Apply the time limit and a pending cancellation (ask first, then kill)."""
        now = time.monotonic() if now is None else now
        if self._message is not None or self._kill_reason is not None:
            return
        if now > self.deadline:
            self._kill_reason = "timeout"
            self.kill()
        elif cancel_requested:
            if self._cancel_sent_at is None:
                self._cancel_sent_at = now
                try:
                    self._control.send(self._cancel_message)
                except OSError:
                    pass
            elif now - self._cancel_sent_at > self.cancel_grace_s:
                # It did not notice in time (a long row, or it ignores the flag): end it.
                self._kill_reason = "canceled"
                self.kill()

    @property
    def done(self) -> bool:
        """Whether the job has an outcome (the process reported one, or is gone)."""
        return self._message is not None or not self.is_alive()

    def kill(self) -> None:
        """SIGKILL the process (no-op once it is gone)."""
        try:
            self.process.kill()
        except (OSError, AttributeError, ValueError):
            pass

    def outcome(self, *, wait: bool = True) -> JobOutcome:
        """Say how the job ended, and end the process if it lingers after reporting.

        With ``wait=False`` a process that has reported its outcome is not waited for (it is
        leaving by itself): the caller reaps it later with :meth:`reap`. A process that
        offered to run another job (:attr:`reusable`) is left running, its pipes open, for the
        caller to :meth:`recycle` or :meth:`retire`.
        """
        self.poll()  # a final message may sit in the pipe after the process exited
        if self.reusable and self._message is not None and self.is_alive():
            return self._outcome()
        self.reusable = False
        if wait or self._message is None:
            if self.process.is_alive():
                self.process.join(timeout=1.0)
                if self.process.is_alive():
                    self.kill()
            self.process.join(timeout=2.0)
        self.close()
        return self._outcome()

    def _outcome(self) -> JobOutcome:
        error = summary = files = None
        status = "failed"
        if self._kill_reason == "timeout":
            error = problem_body(504, "job-timeout", f"The job ran longer than the limit of "
                                 f"{self.timeout_s:g} s and was stopped.", title="Job timed out")
        elif self._message is not None:
            status, details = self._message
            error = details.get("error")
            summary = details.get("summary")
            files = details.get("files")
        elif self._kill_reason == "canceled":
            status = "canceled"
        else:
            error = problem_body(500, "job-crashed", describe_exit(self.process.exitcode) + ".",
                                 title="Job process crashed")
        return JobOutcome(status=status, error=error, summary=summary, files=files,
                          progress=dict(self.latest_progress))

    @property
    def may_return(self) -> bool:
        """Whether, once its job succeeds, the process may offer to run another."""
        return self.jobs < self.max_jobs and self.is_alive()

    def recycle(self) -> None:
        """Make a process that has reported its job's outcome (and offered to stay) a spare
        again, waiting for its next job; it is warm already."""
        if not self.reusable:
            raise RuntimeError("this job process did not offer to run another job")
        self.assigned = False
        self.warming = True  # nothing left to warm: it has just meshed
        self.reusable = False
        self._message = None
        self._kill_reason = None
        self._cancel_sent_at = None
        self._cancel_message = "cancel"
        self.latest_progress = {}
        self._unreported_progress = False

    def retire(self) -> None:
        """Tell a waiting process to leave (it exits by itself; reap it)."""
        try:
            self._control.send("exit")
        except OSError:
            pass
        self.reusable = False
        self.close()

    def reap(self, *, kill: bool = False) -> bool:
        """Whether the process is gone (joined); with ``kill``, SIGKILL it first if not."""
        if self.is_alive():
            if not kill:
                return False
            self.kill()
            self.process.join(timeout=2.0)
        else:
            self.process.join(timeout=0)
        return not self.process.is_alive()

    def close(self) -> None:
        """Release the pipes."""
        for conn in (self._control, self._reports):
            try:
                conn.close()
            except OSError:
                pass


def wait_any(processes: list[JobProcess], extra: list[Any], timeout: float) -> None:
    """Sleep until one of the processes has news, an ``extra`` object is ready, or timeout."""
    waitables = list(extra)
    for process in processes:
        waitables.extend(process.waitables())
    multiprocessing.connection.wait(waitables, timeout=timeout)
