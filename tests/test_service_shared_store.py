"""Two server processes sharing one data folder (as ``frod serve --workers 2`` runs).

Either supervisor may claim a job; a ``Prefer: wait`` request to the server that did not run
it must still be answered soon after the job ends. Changes made by another process are found
by the queue's shared poller (one look for every waiter, four times a second); each waiter
only looks by itself every 5 s.
"""

from __future__ import annotations

import time

import httpx
import pytest

from service_conftest_helpers import (TEST_HOOK, ServiceProcess, mesher_missing, square_geometry,
                                      submit, wait_for)

pytestmark = pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing()))


def test_a_job_run_by_the_other_server_is_answered_soon_after_it_ends(tmp_path):
    data = tmp_path / "data"
    first = ServiceProcess(data, FROD_MAX_CONCURRENT_JOBS="1", FROD_TEST_HOOK=TEST_HOOK).start()
    # (The limit counts the jobs running in every server: the second one may run two.)
    second = ServiceProcess(data, FROD_MAX_CONCURRENT_JOBS="2", FROD_TEST_HOOK=TEST_HOOK).start()
    try:
        with httpx.Client(base_url=first.url, timeout=30) as a:
            # The first server's one slot is taken (its supervisor, woken by the submission,
            # claims the job at once).
            slow = submit(a, square_geometry("busy", "slow_60")).json()
            wait_for(a, slow["id"], lambda job: job["status"] == "running")
            started = time.monotonic()
            response = submit(a, square_geometry("elsewhere"), Prefer="wait=20")
            elapsed = time.monotonic() - started
            job = response.json()
            assert response.status_code == 201 and job["status"] == "succeeded", job
            # It cannot have run in the first server, whose only slot is still busy.
            assert a.get(slow["links"]["self"]).json()["status"] == "running"
            # Claimed by the second server within its claim interval (1 s), meshed in a blink,
            # seen by the first server's poller within a quarter second: far from the 5 s a
            # waiter would take on its own.
            assert elapsed < 3.0, elapsed
    finally:
        first.stop()
        second.stop()
