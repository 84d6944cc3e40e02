"""Security of the service: API keys kept hashed and compared in constant time, read-only keys,
per-key limits on active jobs, unguessable job ids, no internals in error responses, security
headers, and the dependency audit target.

In-process tests use FastAPI's test client; the ones that need real job processes or a real
server (the limit, the environment of job processes, a forced internal error) start
``python -m service serve`` on loopback.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import sqlite3
import subprocess
import warnings
from pathlib import Path

import httpx
import pytest
from pydantic import ValidationError

from service import security
from service.app import create_app
from service.dependencies import JOB_ID_PATTERN
from service.queue._base import new_job_id
from service.security import NON_HTML_CSP, identify_key, key_table
from service.settings import Settings
from service_conftest_helpers import (ROOT, TEST_HOOK, ServiceProcess, mesher_missing,
                                      square_geometry, submit, wait_finished, wait_for,
                                      wait_pid_file)

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*httpx2")
    from fastapi.testclient import TestClient

needs_mesher = pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing()))

GEOMETRY = square_geometry()


def _settings(tmp_path: Path, **overrides) -> Settings:
    return Settings(data_dir=tmp_path / "data", job_start_method="spawn",
                    max_concurrent_jobs=1, **overrides)


def _bearer(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def _assert_problem(response, status: int, slug: str) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["status"] == status and body["type"] == f"/problems/{slug}"
    assert body["title"] and body["detail"]
    return body


def _post(http, geometry=GEOMETRY, **headers):
    return http.post("/v1/mesh-jobs", content=json.dumps(geometry),
                     headers={"Content-Type": "application/json", **headers})


# ------------------------------------------------------------------------------------------------
# Keys: hashed, constant time, scoped
# ------------------------------------------------------------------------------------------------
def test_plain_keys_from_the_environment_are_kept_only_as_digests(monkeypatch, tmp_path):
    monkeypatch.setenv("FROD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("FROD_JOB_START_METHOD", "spawn")
    monkeypatch.setenv("FROD_API_KEYS", "alpha-s3cret,beta-s3cret:ro")
    app = create_app()
    assert "FROD_API_KEYS" not in os.environ, "job processes would inherit the keys"
    kept = app.state.settings
    assert kept.api_keys == []
    assert kept.api_key_hashes == [hashlib.sha256(b"alpha-s3cret").hexdigest() + ":rw",
                                   hashlib.sha256(b"beta-s3cret").hexdigest() + ":ro"]
    dumped = json.dumps(kept.model_dump(mode="json"), default=str) + repr(kept)
    assert "s3cret" not in dumped
    with TestClient(app) as http:
        assert http.get("/v1/mesh-jobs", headers=_bearer("alpha-s3cret")).status_code == 200
        assert http.get("/v1/mesh-jobs", headers=_bearer("beta-s3cret")).status_code == 200
        _assert_problem(http.get("/v1/mesh-jobs", headers=_bearer("gamma")), 401,
                        "unauthorized")
        # A digest is not a key: presenting the stored hash must not log anyone in.
        stored = kept.api_key_hashes[0].split(":")[0]
        _assert_problem(http.get("/v1/mesh-jobs", headers=_bearer(stored)), 401,
                        "unauthorized")


def test_pre_hashed_keys_are_accepted_and_checked(tmp_path):
    digest = hashlib.sha256(b"only-the-hash-is-configured").hexdigest()
    app = create_app(_settings(tmp_path, api_key_hashes=[digest.upper() + ":ro"]))
    with TestClient(app) as http:
        good = _bearer("only-the-hash-is-configured")
        assert http.get("/v1/mesh-jobs", headers=good).status_code == 200
        _assert_problem(_post(http, **good), 403, "key-read-only")
        _assert_problem(http.get("/v1/mesh-jobs", headers=_bearer(digest)), 401, "unauthorized")
    for bad in ("abc", digest + ":admin", digest[:-1] + "g", digest + ":rw:bad account"):
        with pytest.raises(ValidationError):
            Settings(api_key_hashes=[bad])


def test_keys_are_compared_as_digests_in_constant_time_against_every_key(monkeypatch):
    keys = key_table(Settings(api_keys=["k1", "a-much-longer-second-key", "k3:ro", "k4", "k5"]))
    calls: list[tuple[int, int]] = []
    real = security.hmac.compare_digest

    def spy(a, b):
        calls.append((len(a), len(b)))
        return real(a, b)

    monkeypatch.setattr(security.hmac, "compare_digest", spy)
    for offered, expected in [("k1", keys[0]), ("k5", keys[4]), ("k3", keys[2]),
                              ("k", None), ("", None), ("x" * 10_000, None)]:
        calls.clear()
        assert identify_key(offered, keys) == expected
        # Every key is compared, whichever matched (no early exit), and always two 32-byte
        # digests: the time does not depend on the position of the key or on its length.
        assert calls == [(32, 32)] * len(keys), offered


def test_read_only_keys_may_read_but_not_submit_or_delete(tmp_path):
    settings = _settings(tmp_path, api_keys=["writer-key:rw:team-a", "viewer-key:ro:team-a",
                                             "outsider-key"])
    app = create_app(settings)
    writer, viewer, outsider = (_bearer(k) for k in ("writer-key", "viewer-key",
                                                     "outsider-key"))
    with TestClient(app) as http:
        job = _post(http, **writer)
        assert job.status_code == 202, job.text
        link = job.headers["location"]
        # The viewer shares the writer's account: it sees the job, but may change nothing.
        assert http.get(link, headers=viewer).json()["id"] == job.json()["id"]
        assert [j["id"] for j in http.get("/v1/mesh-jobs", headers=viewer).json()["items"]] \
            == [job.json()["id"]]
        body = _assert_problem(_post(http, **viewer), 403, "key-read-only")
        assert "POST" in body["detail"]
        _assert_problem(http.delete(link, headers=viewer), 403, "key-read-only")
        assert http.get(link, headers=viewer).json()["status"] != "canceled"
        # Another account does not see it at all.
        _assert_problem(http.get(link, headers=outsider), 404, "job-not-found")
        assert http.delete(link, headers=writer).status_code in (200, 202, 204)


# ------------------------------------------------------------------------------------------------
# Per-key limit of active jobs
# ------------------------------------------------------------------------------------------------
@pytest.fixture()
def limited_server(tmp_path):
    pids = tmp_path / "pids"
    pids.mkdir()
    server = ServiceProcess(tmp_path / "data", FROD_TEST_HOOK=TEST_HOOK,
                            FROD_TEST_PID_DIR=str(pids), FROD_MAX_CONCURRENT_JOBS="1",
                            FROD_MAX_ACTIVE_JOBS_PER_KEY="2",
                            FROD_API_KEYS="key-a,key-b").start()
    server.pid_dir = pids
    yield server
    server.stop()


@needs_mesher
def test_a_key_over_its_active_job_limit_gets_429_with_retry_after(limited_server):
    key_a, key_b = _bearer("key-a"), _bearer("key-b")
    with httpx.Client(base_url=limited_server.url, timeout=30) as http:
        first = submit(http, square_geometry("limited0", "slow_100"),
                       **key_a, **{"Idempotency-Key": "first"})
        second = submit(http, square_geometry("limited1", "slow_100"), **key_a)
        assert first.status_code == second.status_code == 202
        refused = submit(http, square_geometry("limited2"), **key_a)
        body = _assert_problem(refused, 429, "too-many-jobs")
        assert body["limit"] == 2 and int(refused.headers["retry-after"]) >= 1
        ids = {j["id"] for j in http.get("/v1/mesh-jobs", headers=key_a).json()["items"]}
        assert ids == {first.json()["id"], second.json()["id"]}, "the refused job was stored"
        # A replay creates nothing, so the limit does not apply to it.
        replay = submit(http, square_geometry("limited0", "slow_100"),
                        **key_a, **{"Idempotency-Key": "first"})
        assert replay.status_code == 200 and replay.json()["id"] == first.json()["id"]
        # The limit is per key.
        other = submit(http, square_geometry("other"), **key_b)
        assert other.status_code == 202
        # A finished job frees its place.
        assert http.delete(second.headers["location"], headers=key_a).status_code == 200
        third = submit(http, square_geometry("limited3"), **key_a)
        assert third.status_code == 202
        for response, key in ((first, key_a), (third, key_a), (other, key_b)):
            http.delete(response.headers["location"], headers=key)


def test_rq_store_counts_active_jobs_per_key_atomically():
    redis = pytest.importorskip("redis")
    pytest.importorskip("rq")
    from service.queue import TooManyActiveJobs
    from service.queue._rq import _RedisJobs

    connection = redis.Redis.from_url("redis://127.0.0.1:6379/0", socket_connect_timeout=1)
    try:
        connection.ping()
    except redis.RedisError as exc:
        pytest.skip(f"no Redis at 127.0.0.1:6379: {exc}")
    namespace = f"frodsec-{new_job_id()}"
    jobs = _RedisJobs(connection, namespace)
    try:
        made = [jobs.submit(new_job_id(), "key:a", "frod", "fp", None, b"{}", max_active=2)
                for _ in range(2)]
        assert all(created for created, _ in made)
        with pytest.raises(TooManyActiveJobs) as refused:
            jobs.submit(new_job_id(), "key:a", "frod", "fp", "idem-1", b"{}", max_active=2)
        assert refused.value.active == 2 and refused.value.limit == 2
        # The refused submission left nothing behind, not even its idempotency key.
        assert not connection.exists(f"{namespace}:idem:key:a:idem-1")
        assert connection.zcard(f"{namespace}:jobs:key:a") == 2
        assert jobs.submit(new_job_id(), "key:b", "frod", "fp", None, b"{}",
                           max_active=2)[0]
        assert jobs.cancel(made[0][1], "key:a") == "canceled"
        assert jobs.submit(new_job_id(), "key:a", "frod", "fp", None, b"{}", max_active=2)[0]
    finally:
        keys = list(connection.scan_iter(match=f"{namespace}:*"))
        if keys:
            connection.delete(*keys)


# ------------------------------------------------------------------------------------------------
# Job ids
# ------------------------------------------------------------------------------------------------
def test_job_ids_carry_128_uniform_random_bits():
    samples = 4000
    ids = [new_job_id() for _ in range(samples)]
    assert len(set(ids)) == samples
    assert all(JOB_ID_PATTERN.fullmatch(i) for i in ids)
    raw = [base64.urlsafe_b64decode(i + "==") for i in ids]
    assert {len(r) for r in raw} == {16}
    # Each of the 128 bits is set in half the ids (5 sigma band): no counter, clock or
    # constant part an attacker could predict.
    sigma = (0.25 / samples) ** 0.5
    for bit in range(128):
        share = sum((r[bit // 8] >> (bit % 8)) & 1 for r in raw) / samples
        assert abs(share - 0.5) < 5 * sigma, f"bit {bit} is set in {share:.3f} of the ids"
    # Byte values are uniform (chi-square with 255 degrees of freedom, far tail).
    counts = [0] * 256
    for r in raw:
        for byte in r:
            counts[byte] += 1
    expected = samples * 16 / 256
    chi2 = sum((c - expected) ** 2 / expected for c in counts)
    assert chi2 < 255 + 8 * (2 * 255) ** 0.5, chi2
    # Consecutive ids differ in about half their bits.
    distances = [bin(int.from_bytes(a, "big") ^ int.from_bytes(b, "big")).count("1")
                 for a, b in zip(raw, raw[1:])]
    assert 60 < sum(distances) / len(distances) < 68


# ------------------------------------------------------------------------------------------------
# Errors without internals, security headers
# ------------------------------------------------------------------------------------------------
def _assert_no_internals(response, *secrets: str) -> None:
    text = response.text
    for leak in ("Traceback", 'File "', ".py", "line ", "Error:", str(ROOT), *secrets):
        assert leak not in text, f"{leak!r} leaked into {text}"


@needs_mesher
def test_an_internal_error_answers_a_bare_500_problem(tmp_path):
    server = ServiceProcess(tmp_path / "data").start()
    try:
        with httpx.Client(base_url=server.url, timeout=30) as http:
            job = submit(http, GEOMETRY, Prefer="wait=20").json()
            assert job["status"] == "succeeded"
            # Damage the job's record behind the server's back: reading it now raises deep
            # inside the store (a JSON decoding error), which no handler expects.
            with sqlite3.connect(server.data_dir / "jobs.sqlite3") as db:
                db.execute("UPDATE jobs SET progress = 'secret-internal{' WHERE id = ?",
                           (job["id"],))
            response = http.get(job["links"]["self"])
            body = _assert_problem(response, 500, "internal-error")
            assert body["instance"] == f"/v1/mesh-jobs/{job['id']}"
            assert set(body) == {"type", "title", "status", "detail", "instance"}
            _assert_no_internals(response, "secret-internal", "JSONDecodeError", "sqlite",
                                 str(server.data_dir))
            assert response.headers["x-content-type-options"] == "nosniff"
            # The server drops the connection after an unhandled error: it must say so.
            assert response.headers["connection"] == "close"
            # The server is fine otherwise, and the traceback went to its log.
            assert http.get("/readyz").status_code == 200
            assert submit(http, GEOMETRY, Prefer="wait=20").status_code == 201
        assert "JSONDecodeError" in server.log() and "Traceback" in server.log()
    finally:
        server.stop()


def test_every_response_carries_the_security_headers(tmp_path):
    from service.queue import EmbeddedJobQueue

    class BrokenQueue(EmbeddedJobQueue):
        def list_jobs(self, *args, **kwargs):
            raise RuntimeError("boom")

    settings = _settings(tmp_path, max_body_bytes=2048)
    app = create_app(settings, queue=BrokenQueue(settings))
    with TestClient(app, raise_server_exceptions=False) as http:
        responses = {
            "health": http.get("/healthz"),
            "problem 404": http.get("/v1/mesh-jobs/AAAAAAAAAAAAAAAAAAAAAA"),
            "problem 413": http.post("/v1/mesh-jobs", content=b"x" * 4096,
                                     headers={"Content-Type": "application/json"}),
            "problem 500": http.get("/v1/mesh-jobs"),
            "metrics": http.get("/metrics"),
            "openapi": http.get("/openapi.json"),
        }
        assert responses["problem 500"].status_code == 500
        assert responses["problem 413"].status_code == 413
        for name, response in responses.items():
            assert response.headers.get("x-content-type-options") == "nosniff", name
            assert response.headers.get("referrer-policy") == "no-referrer", name
            assert response.headers.get("content-security-policy") == NON_HTML_CSP, name
        page = http.get("/")
        if page.status_code == 200 and page.headers["content-type"].startswith("text/html"):
            # The page sets its own policy (it must load its scripts): it is left alone.
            assert page.headers["content-security-policy"] != NON_HTML_CSP
            assert page.headers["x-content-type-options"] == "nosniff"


@needs_mesher
def test_job_processes_never_see_the_api_keys(tmp_path):
    pids = tmp_path / "pids"
    pids.mkdir()
    server = ServiceProcess(tmp_path / "data", FROD_API_KEYS="env-s3cret-key",
                            FROD_TEST_HOOK=TEST_HOOK, FROD_TEST_PID_DIR=str(pids)).start()
    try:
        with httpx.Client(base_url=server.url, timeout=30,
                          headers=_bearer("env-s3cret-key")) as http:
            assert "server" not in http.get("/healthz").headers, "no Server header"
            job = submit(http, square_geometry("envcheck", "slow_30", "pid")).json()
            pid = wait_pid_file(pids, "envcheck")
            wait_for(http, job["id"], lambda j: j["status"] == "running")
            environment = Path(f"/proc/{pid}/environ").read_bytes()
            assert b"FROD_DATA_DIR" in environment  # the file is the one expected
            assert b"FROD_API_KEYS" not in environment and b"env-s3cret-key" not in environment
            http.delete(job["links"]["self"])
            wait_finished(http, job["id"])
    finally:
        server.stop()


# ------------------------------------------------------------------------------------------------
# Dependency audit
# ------------------------------------------------------------------------------------------------
def test_make_audit_runs_pip_audit_on_the_project_environment():
    dry_run = subprocess.run(["make", "-n", "audit"], cwd=ROOT, capture_output=True, text=True,
                             timeout=60)
    assert dry_run.returncode == 0, dry_run.stderr
    commands = dry_run.stdout
    assert ".venv/bin/python -m pip_audit" in commands
    assert "pip install --quiet pip-audit" in commands
