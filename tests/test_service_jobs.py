"""Job life-cycle tests over real HTTP: progress, cancellation, timeouts, crashes, limits.

The server runs with the test-only ``FROD_TEST_HOOK`` (see ``service_conftest_helpers``): jobs
whose geometry has a curve named ``slow_<tenths>`` or ``stubborn_<tenths>`` take that long, and
a curve named ``pid`` makes the job write its process id where the test can find it.
"""

from __future__ import annotations

import os
import signal
import time

import httpx
import pytest

from service_conftest_helpers import (TEST_HOOK, ServiceProcess, mesher_missing, pid_alive,
                                      read_events, square_geometry, submit, wait_finished,
                                      wait_for, wait_pid_file)

pytestmark = pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing()))

TIMEOUT_S = 2.5
MAX_TRIANGLES = 400


@pytest.fixture(scope="module")
def pid_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("pids")


@pytest.fixture(scope="module")
def server(tmp_path_factory, pid_dir):
    service = ServiceProcess(tmp_path_factory.mktemp("jobs") / "data",
                             FROD_TEST_HOOK=TEST_HOOK, FROD_TEST_PID_DIR=str(pid_dir),
                             FROD_JOB_TIMEOUT_S=str(TIMEOUT_S),
                             FROD_MAX_TRIANGLES=str(MAX_TRIANGLES),
                             FROD_MAX_CONCURRENT_JOBS="2").start()
    yield service
    service.stop()


@pytest.fixture()
def client(server):
    with httpx.Client(base_url=server.url, timeout=30) as http:
        yield http


def test_events_report_progress_while_running_and_end_with_the_job(client):
    job = submit(client, square_geometry("progress", "slow_8")).json()
    events = list(read_events(client, job["links"]["events"]))
    kinds = [event for event, _, _ in events]
    assert kinds[0] == "status" and kinds[-1] == "status"
    rows = [data["rows"] for event, data, _ in events
            if event == "progress" and data["stage"] == "scripted"]
    assert len(rows) >= 2, events
    assert rows == sorted(rows) and rows[-1] > rows[0]
    statuses = [data["status"] for event, data, _ in events if event == "status"]
    assert "running" in statuses and statuses[-1] == "succeeded"


def test_event_stream_resumes_after_last_event_id(client):
    job = submit(client, square_geometry("resume"), Prefer="wait=20").json()
    events = list(read_events(client, job["links"]["events"]))
    assert [e for e, _, _ in events] == ["status"] and events[0][1]["status"] == "succeeded"
    # An EventSource reconnecting after the final event is told to stop (204).
    response = client.get(job["links"]["events"], headers={"Last-Event-ID": events[-1][2]})
    assert response.status_code == 204


def test_results_are_409_until_the_job_succeeds(client):
    job = submit(client, square_geometry("early", "slow_10")).json()
    wait_for(client, job["id"], lambda j: j["status"] == "running")
    for link in (job["links"]["mesh"]["msh41"], job["links"]["report"]):
        response = client.get(link)
        assert response.status_code == 409
        assert response.json()["type"] == "/problems/job-not-finished"
        assert response.json()["job_status"] == "running"
    # A running job cannot be deleted, only cancelled.
    assert client.delete(job["links"]["self"]).json()["status"] == "canceled"


@pytest.mark.parametrize("behaviour", ["slow", "stubborn"])
def test_cancel_stops_the_job_process_within_a_second(client, pid_dir, behaviour):
    name = f"cancel{behaviour}"
    job = submit(client, square_geometry(name, f"{behaviour}_100", "pid")).json()
    pid = wait_pid_file(pid_dir, name)
    wait_for(client, job["id"], lambda j: j["progress"]["rows"] >= 2)
    started = time.monotonic()
    response = client.delete(job["links"]["self"])
    assert response.status_code == 200, response.text
    assert response.json()["status"] == "canceled"
    while pid_alive(pid) and time.monotonic() - started < 3:
        time.sleep(0.02)
    elapsed = time.monotonic() - started
    assert not pid_alive(pid)
    assert elapsed < 1.0, f"the {behaviour} job took {elapsed:.2f} s to stop"
    done = client.get(job["links"]["self"]).json()
    assert done["status"] == "canceled" and done["error"] is None
    assert client.get(job["links"]["mesh"]["msh41"]).json()["type"] == \
        "/problems/job-has-no-result"
    # A canceled job is finished: deleting it now removes it.
    assert client.delete(job["links"]["self"]).status_code == 204


def test_cancel_a_queued_job_is_immediate(client):
    # Two slow jobs fill both slots, so the third waits in the queue.
    blockers = [submit(client, square_geometry(f"block{i}", "slow_30")).json() for i in range(2)]
    queued = submit(client, square_geometry("waiting")).json()
    assert client.get(queued["links"]["self"]).json()["status"] == "queued"
    response = client.delete(queued["links"]["self"])
    assert response.status_code == 200 and response.json()["status"] == "canceled"
    assert response.json()["timings"]["started"] is None
    for job in blockers:
        client.delete(job["links"]["self"])


def test_a_job_over_the_time_limit_is_killed_and_fails(client, pid_dir):
    job = submit(client, square_geometry("overtime", "stubborn_100", "pid")).json()
    pid = wait_pid_file(pid_dir, "overtime")
    done = wait_finished(client, job["id"], timeout=TIMEOUT_S + 5)
    assert done["status"] == "failed"
    assert done["error"]["type"] == "/problems/job-timeout"
    assert done["timings"]["run_s"] == pytest.approx(TIMEOUT_S, abs=1.0)
    time.sleep(0.2)
    assert not pid_alive(pid)


def test_a_job_process_killed_by_sigkill_fails_with_the_reason(client, pid_dir):
    job = submit(client, square_geometry("victim", "slow_100", "pid")).json()
    pid = wait_pid_file(pid_dir, "victim")
    wait_for(client, job["id"], lambda j: j["status"] == "running")
    os.kill(pid, signal.SIGKILL)
    done = wait_finished(client, job["id"], timeout=5)
    assert done["status"] == "failed"
    assert done["error"]["type"] == "/problems/job-crashed"
    assert "SIGKILL" in done["error"]["detail"]
    # The server carries on: the next job runs normally.
    after = submit(client, square_geometry("survivor"), Prefer="wait=20")
    assert after.json()["status"] == "succeeded"


def test_a_mesh_over_the_triangle_limit_fails_cleanly(client):
    fine = square_geometry("fine", step=1 / 40)  # 160 boundary points: far over 400 triangles
    done = submit(client, fine, Prefer="wait=20").json()
    assert done["status"] == "failed"
    assert done["error"]["type"] == "/problems/mesh-limit-exceeded"
    assert done["result"] is None


def _pid_of_job(client, pid_dir, name: str, *extra: str, step: float = 0.25) -> tuple[str, int]:
    job = submit(client, square_geometry(name, "pid", *extra, step=step), Prefer="wait=20").json()
    return wait_finished(client, job["id"])["status"], wait_pid_file(pid_dir, name)


def test_a_job_process_runs_one_job_at_a_time_and_another_only_after_a_success(client,
                                                                                pid_dir):
    # A process that meshed a job successfully is given the next one (it is warm: no fork,
    # no first page faults); two jobs running at once never share one, and a process whose
    # job failed leaves with it, so whatever went wrong cannot touch another job.
    first = _pid_of_job(client, pid_dir, "turn0")
    second = _pid_of_job(client, pid_dir, "turn1")
    assert first[0] == second[0] == "succeeded"
    assert first[1] == second[1], "a warm job process was not given the next job"

    together = [submit(client, square_geometry(f"together{k}", "slow_5", "pid")).json()
                for k in range(2)]
    pids = [wait_pid_file(pid_dir, f"together{k}") for k in range(2)]
    assert all(wait_finished(client, job["id"])["status"] == "succeeded" for job in together)
    assert pids[0] != pids[1], "two running jobs shared a process"

    status, failed_pid = _pid_of_job(client, pid_dir, "toolarge", step=1 / 40)
    assert status == "failed"
    deadline = time.monotonic() + 3
    while pid_alive(failed_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not pid_alive(failed_pid), "the process of a failed job outlived it"
    status, after_pid = _pid_of_job(client, pid_dir, "afterfail")
    assert status == "succeeded" and after_pid != failed_pid


def test_a_job_process_runs_at_most_job_process_max_jobs(tmp_path):
    pid_dir = tmp_path / "pids"
    pid_dir.mkdir()
    service = ServiceProcess(tmp_path / "data", FROD_TEST_HOOK=TEST_HOOK,
                             FROD_TEST_PID_DIR=str(pid_dir), FROD_MAX_CONCURRENT_JOBS="1",
                             FROD_JOB_PROCESS_MAX_JOBS="2").start()
    try:
        with httpx.Client(base_url=service.url, timeout=30) as http:
            runs = [_pid_of_job(http, pid_dir, f"limited{k}") for k in range(3)]
    finally:
        service.stop()
    assert [status for status, _ in runs] == ["succeeded"] * 3
    pids = [pid for _, pid in runs]
    assert pids[0] == pids[1] and pids[2] != pids[1], pids


def _spare_job_processes(server_pid: int) -> list[int]:
    """Children of the server's fork server: the waiting spares, while no job runs."""
    def children(pid: int) -> list[int]:
        found = []
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                try:
                    with open(f"/proc/{entry}/stat") as handle:
                        if int(handle.read().rsplit(")", 1)[1].split()[1]) == pid:
                            found.append(int(entry))
                except (OSError, ValueError, IndexError):
                    pass
        return found

    servers = [pid for pid in children(server_pid)
               if "forkserver" in open(f"/proc/{pid}/cmdline").read()]
    return [child for fork_server in servers for child in children(fork_server)]


def test_spare_job_processes_killed_while_waiting_cost_no_job(client, server, pid_dir):
    deadline = time.monotonic() + 10
    spares = []
    while len(spares) < 2 and time.monotonic() < deadline:  # one per slot (2 here)
        spares = _spare_job_processes(server.process.pid)
        time.sleep(0.05)
    assert len(spares) >= 2, spares
    for pid in spares:
        os.kill(pid, signal.SIGKILL)
    # Dead before the job comes: a spare killed at the very moment it is handed its job is a
    # job process killed mid-job, which fails the job (tests/test_service_faults.py). A busy
    # machine can take a few milliseconds to finish a SIGKILLed process that was warming up.
    deadline = time.monotonic() + 5
    while any(pid_alive(pid) for pid in spares) and time.monotonic() < deadline:
        time.sleep(0.01)
    job = submit(client, square_geometry("after_spares", "pid"), Prefer="wait=20").json()
    assert wait_finished(client, job["id"])["status"] == "succeeded"
    assert wait_pid_file(pid_dir, "after_spares") not in spares
