"""Restart recovery of the embedded backend, over real HTTP.

A server is stopped (gracefully, or with SIGKILL) with one job running and others queued, then
started again on the same data folder: every job must end, none stays ``running``, finished
results survive.
"""

from __future__ import annotations

import signal
import time

import httpx
import pytest

from service_conftest_helpers import (TEST_HOOK, ServiceProcess, mesher_missing, pid_alive,
                                      square_geometry, submit, wait_finished, wait_for,
                                      wait_pid_file)

pytestmark = pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing()))


@pytest.fixture()
def pid_dir(tmp_path):
    folder = tmp_path / "pids"
    folder.mkdir()
    return folder


@pytest.fixture()
def service(tmp_path, pid_dir):
    server = ServiceProcess(tmp_path / "data", FROD_TEST_HOOK=TEST_HOOK,
                            FROD_TEST_PID_DIR=str(pid_dir), FROD_MAX_CONCURRENT_JOBS="1")
    yield server
    server.stop(signal.SIGKILL)


@pytest.mark.parametrize("stop_signal", [signal.SIGKILL, signal.SIGTERM],
                         ids=["sigkill", "sigterm"])
def test_jobs_survive_a_server_restart(service, pid_dir, stop_signal):
    service.start()
    with httpx.Client(base_url=service.url, timeout=30) as client:
        finished = submit(client, square_geometry("early"), Prefer="wait=20").json()
        assert finished["status"] == "succeeded"
        early_mesh = client.get(finished["links"]["mesh"]["msh41"]).content
        running = submit(client, square_geometry("interrupted", "slow_15", "pid")).json()
        queued = [submit(client, square_geometry(f"queued{i}")).json() for i in range(2)]
        pid = wait_pid_file(pid_dir, "interrupted")
        wait_for(client, running["id"], lambda j: j["status"] == "running")
        assert all(client.get(j["links"]["self"]).json()["status"] == "queued" for j in queued)

    service.stop(stop_signal)
    # Without its server, the job process must not linger (it would run unsupervised).
    deadline = time.monotonic() + 3
    while pid_alive(pid) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not pid_alive(pid)
    (pid_dir / "interrupted").unlink()

    service.start()
    with httpx.Client(base_url=service.url, timeout=30) as client:
        rerun = wait_finished(client, running["id"], timeout=20)
        assert rerun["status"] == "succeeded", rerun
        # A crash costs the job its one re-run; a graceful stop puts it back without penalty.
        assert rerun["attempts"] == (2 if stop_signal == signal.SIGKILL else 1)
        assert (pid_dir / "interrupted").exists(), "the job ran again after the restart"
        for job in queued:
            assert wait_finished(client, job["id"])["status"] == "succeeded"
        again = client.get(finished["links"]["mesh"]["msh41"])
        assert again.status_code == 200 and again.content == early_mesh
        statuses = {j["status"] for j in
                    client.get("/v1/mesh-jobs", params={"limit": 100}).json()["items"]}
        assert statuses == {"succeeded"}
