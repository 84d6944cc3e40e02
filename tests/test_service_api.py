"""In-process tests of the HTTP layer: configuration, authentication, CORS, problem documents,
content negotiation and the committed OpenAPI document. None of these needs the mesher."""

from __future__ import annotations

import json
import os
import re
import warnings
from pathlib import Path

import pytest
from pydantic import ValidationError

from service.app import create_app
from service.dependencies import JOB_ID_PATTERN
from service.metrics import render_metrics
from service.openapi_export import openapi_text
from service.queue import EmbeddedJobQueue
from service.queue._base import new_job_id
from service.routers.mesh_jobs import _format_from_accept, _parse_wait
from service.settings import Settings

with warnings.catch_warnings():
    # Starlette asks for httpx2 behind its test client; httpx still works for these tests.
    warnings.filterwarnings("ignore", message=".*httpx2")
    from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parents[1]


def _settings(tmp_path: Path, **overrides) -> Settings:
    # spawn: no fork server to warm up, since these tests run no job to completion.
    return Settings(data_dir=tmp_path / "data", job_start_method="spawn",
                    max_concurrent_jobs=1, **overrides)


@pytest.fixture()
def client(tmp_path):
    with TestClient(create_app(_settings(tmp_path, max_body_bytes=4096))) as http:
        yield http


def _assert_problem(response, status: int, slug: str | None = None) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["status"] == status and body["title"] and body["detail"]
    if slug:
        assert body["type"] == f"/problems/{slug}"
    return body


def test_committed_openapi_document_matches_the_app():
    committed = (ROOT / "openapi" / "openapi.json").read_text(encoding="utf-8")
    assert openapi_text() == committed, (
        "openapi/openapi.json is stale: run `python -m service.openapi_export "
        "openapi/openapi.json` and commit it")


def test_openapi_documents_every_operation_with_problem_errors():
    document = json.loads(openapi_text())
    assert document["paths"]["/v1/mesh-jobs"]["post"]["requestBody"]["content"][
        "application/json"]["examples"]
    for path, operations in document["paths"].items():
        for method, operation in operations.items():
            assert operation.get("summary"), f"{method} {path} has no summary"
            for code, response in operation["responses"].items():
                if code.startswith(("4", "5")):
                    assert "application/problem+json" in response["content"], (method, path,
                                                                                code)
    assert "HTTPValidationError" not in document["components"]["schemas"]


def test_settings_come_from_frod_environment_variables(monkeypatch, tmp_path):
    monkeypatch.setenv("FROD_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("FROD_API_KEYS", "alpha, beta")
    monkeypatch.setenv("FROD_CORS_ORIGINS", "https://a.example,https://b.example")
    monkeypatch.setenv("FROD_JOB_TIMEOUT_S", "12.5")
    monkeypatch.delenv("FROD_MAX_CONCURRENT_JOBS", raising=False)
    settings = Settings()
    assert settings.data_dir == tmp_path
    assert [k.get_secret_value() for k in settings.api_keys] == ["alpha", "beta"]
    assert "alpha" not in repr(settings), "keys must not leak into logs"
    assert settings.cors_origins == ["https://a.example", "https://b.example"]
    assert settings.job_timeout_s == 12.5
    assert settings.max_concurrent_jobs == (os.cpu_count() or 1)
    assert settings.auth_enabled
    monkeypatch.setenv("FROD_BACKEND", "celery")
    with pytest.raises(ValidationError):
        Settings()


def test_every_error_is_a_problem_document(client):
    body = _assert_problem(client.get("/v1/mesh-jobs", params={"limit": "many"}), 422,
                           "request-invalid")
    assert body["errors"] == [{"in": "query", "name": "limit", "pointer": "/limit",
                               "detail": body["errors"][0]["detail"]}]
    _assert_problem(client.get("/nowhere"), 404)
    _assert_problem(client.delete("/v1/mesh-jobs"), 405)
    _assert_problem(client.post("/v1/mesh-jobs", content=b"x" * 5000,
                                headers={"Content-Type": "application/json"}), 413,
                    "body-too-large")
    _assert_problem(client.post("/v1/mesh-jobs", content=b"{}",
                                headers={"Content-Type": "text/plain"}), 415)
    _assert_problem(client.post("/v1/mesh-jobs", content=b"[1, 2]",
                                headers={"Content-Type": "application/json"}), 422,
                    "geometry-invalid")
    _assert_problem(client.post("/v1/mesh-jobs", content=b"{}",
                                headers={"Content-Type": "application/json",
                                         "Idempotency-Key": "x" * 300}), 400)
    described = client.get("/problems/job-timeout").json()
    assert described["type"] == "/problems/job-timeout" and described["description"]


def test_unexpected_errors_are_500_problems_without_internals(tmp_path):
    class BrokenQueue(EmbeddedJobQueue):
        def list_jobs(self, *args, **kwargs):
            raise RuntimeError("secret internal detail")

    settings = _settings(tmp_path)
    app = create_app(settings, queue=BrokenQueue(settings))
    with TestClient(app, raise_server_exceptions=False) as http:
        response = http.get("/v1/mesh-jobs")
    body = _assert_problem(response, 500, "internal-error")
    assert "secret" not in response.text and "Traceback" not in response.text
    assert body["instance"] == "/v1/mesh-jobs"


def test_api_keys_guard_v1_and_scope_jobs_to_their_key(tmp_path):
    app = create_app(_settings(tmp_path, api_keys=["key-a", "key-b"]))
    with TestClient(app) as http:
        anonymous = http.get("/v1/mesh-jobs")
        _assert_problem(anonymous, 401, "unauthorized")
        assert anonymous.headers["www-authenticate"].startswith("Bearer")
        wrong = http.get("/v1/mesh-jobs", headers={"Authorization": "Bearer nope"})
        _assert_problem(wrong, 401, "unauthorized")
        assert 'error="invalid_token"' in wrong.headers["www-authenticate"]
        assert http.get("/healthz").status_code == 200
        assert http.get("/metrics").status_code == 200

        as_a = {"Authorization": "Bearer key-a"}
        as_b = {"Authorization": "Bearer key-b"}
        assert http.get("/v1/mesh-jobs", headers=as_a).json()["items"] == []
        # Queue a job as key A straight through the queue (no mesher needed for this).
        from service.dependencies import get_principal

        principal_a = get_principal(app.state.settings, _Credentials("key-a"))
        job = app.state.queue.submit({"format": "frod.geometry/1", "curves": []}, "frod",
                                     principal=principal_a).job
        assert http.get(f"/v1/mesh-jobs/{job.id}", headers=as_a).status_code == 200
        _assert_problem(http.get(f"/v1/mesh-jobs/{job.id}", headers=as_b), 404,
                        "job-not-found")
        assert http.get("/v1/mesh-jobs", headers=as_b).json()["items"] == []
        _assert_problem(http.delete(f"/v1/mesh-jobs/{job.id}", headers=as_b), 404)


class _Credentials:
    scheme = "Bearer"

    def __init__(self, key: str) -> None:
        self.credentials = key


def test_cors_is_off_by_default_and_configurable(tmp_path, client):
    preflight = {"Origin": "https://app.example", "Access-Control-Request-Method": "POST",
                 "Access-Control-Request-Headers": "content-type,idempotency-key"}
    assert "access-control-allow-origin" not in client.options(
        "/v1/mesh-jobs", headers=preflight).headers
    app = create_app(_settings(tmp_path, cors_origins=["https://app.example"]))
    with TestClient(app) as http:
        response = http.options("/v1/mesh-jobs", headers=preflight)
        assert response.status_code == 200
        assert response.headers["access-control-allow-origin"] == "https://app.example"
        simple = http.get("/v1/mesh-jobs", headers={"Origin": "https://app.example"})
        assert "Location" in simple.headers["access-control-expose-headers"]
        other = http.get("/v1/mesh-jobs", headers={"Origin": "https://evil.example"})
        assert "access-control-allow-origin" not in other.headers


def test_job_ids_are_random_and_strictly_shaped():
    ids = {new_job_id() for _ in range(2000)}
    assert len(ids) == 2000
    assert all(JOB_ID_PATTERN.fullmatch(i) for i in ids)
    for bad in ("../../etc", "a" * 21, "a" * 23, "a" * 21 + "/", "a" * 21 + "."):
        assert not JOB_ID_PATTERN.fullmatch(bad)


def test_prefer_header_parsing():
    assert _parse_wait(None) is None
    assert _parse_wait("wait=5") == 5
    assert _parse_wait("respond-async, wait=2.5") == 2.5
    assert _parse_wait('Wait="7"; foo') == 7
    assert _parse_wait("wait=-1") is None
    assert _parse_wait("wait=soon") is None
    assert _parse_wait("return=minimal") is None


def test_accept_negotiation_follows_quality_values(monkeypatch):
    import mesher_core
    from mesher_core.io import FormatInfo

    formats = {
        "msh41": FormatInfo("msh41", ".msh", "text/plain; charset=utf-8", False, ""),
        "msh22": FormatInfo("msh22", ".msh", "text/plain; charset=utf-8", False, ""),
        "vtu": FormatInfo("vtu", ".vtu", "application/xml", False, ""),
        "vtk": FormatInfo("vtk", ".vtk", "text/plain; charset=utf-8", False, ""),
        "json": FormatInfo("json", ".json", "application/json", False, ""),
    }
    monkeypatch.setattr(mesher_core, "FORMATS", formats)
    assert _format_from_accept(None) == "msh41"
    assert _format_from_accept("*/*") == "msh41"
    assert _format_from_accept("application/json") == "json"
    assert _format_from_accept("application/xml;q=0.5, application/json;q=0.9") == "json"
    assert _format_from_accept("image/png, application/*;q=0.1") == "vtu"
    assert _format_from_accept("text/plain") == "msh41"
    assert _format_from_accept("image/png") is None
    assert _format_from_accept("application/json;q=0") is None


def test_metrics_page_is_valid_prometheus_text(tmp_path):
    queue = EmbeddedJobQueue(_settings(tmp_path))
    queue.data_dir.mkdir(parents=True)
    from service.queue._store import JobStore

    queue.store = JobStore(queue.data_dir / "jobs.sqlite3")
    text = render_metrics(queue.stats())
    sample = re.compile(r'^[a-z_]+(\{[a-z]+="[^"]*"(,[a-z]+="[^"]*")*\})? -?[0-9.e+]+$')
    families = set()
    for line in text.splitlines():
        if line.startswith("# TYPE"):
            families.add(line.split()[2])
        elif not line.startswith("#"):
            assert sample.match(line), line
    assert {"frod_jobs", "frod_queue_depth", "frod_job_slots", "frod_jobs_finished_total",
            "frod_job_duration_seconds"} <= families
    assert text.endswith("\n")
