"""Property-based conformance of the service to its OpenAPI document, with schemathesis.

Schemathesis reads the committed ``openapi/openapi.json`` (``test_service_api`` checks that it
equals the app's own ``/openapi.json``), generates requests for every operation from it - valid
ones from the documented schemas and examples, deliberately invalid ones, and undocumented
methods - sends them to the app in process over ASGI and checks each response:

* no 5xx (``not_a_server_error``);
* the status code is one the operation documents (``status_code_conformance``);
* the content type is one documented for that status (``content_type_conformance``);
* the body matches the documented schema, problem documents included
  (``response_schema_conformance``);
* documented response headers are present and well formed (``response_headers_conformance``).

A second test sends the job operations about a real, finished job (generated ids never name
one). The app runs with a temporary data folder and a single job slot; jobs that a generated valid
geometry starts run in spawned processes, and ``max_wait_s=0`` keeps ``Prefer: wait=N`` from
holding responses. Mismatches found and not fixed yet would be listed in
:data:`KNOWN_MISMATCHES` (none are).
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import pytest

schemathesis = pytest.importorskip("schemathesis")

from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.checks import not_a_server_error  # noqa: E402
from schemathesis.core.failures import Failure, FailureGroup  # noqa: E402
from schemathesis.specs.openapi.checks import (  # noqa: E402
    content_type_conformance,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from service.app import create_app  # noqa: E402
from service.settings import Settings  # noqa: E402
from tests.service_conftest_helpers import engine_under_test, square_geometry  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

CONFORMANCE_CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    response_headers_conformance,
]

# Mismatches schemathesis has found and the service does not fix yet: "METHOD path" -> (code of
# the schemathesis failure, why). Only that failure is tolerated (as xfail); any other one fails.
# None are known: the download documents every media type it serves (one per format group, with
# an example per format), and the event stream documents each event (status, progress, deleted)
# with its JSON data (contentMediaType/contentSchema).
KNOWN_MISMATCHES: dict[str, tuple[str, str]] = {}


def _call_and_validate(case, app) -> object:
    """Send ``case`` to ``app`` and run the conformance checks, tolerating only known mismatches."""
    operation = f"{case.method.upper()} {case.path}"
    try:
        return case.call_and_validate(checks=CONFORMANCE_CHECKS, app=app)
    except (Failure, FailureGroup) as error:
        failures = error.exceptions if isinstance(error, FailureGroup) else (error,)
        known = KNOWN_MISMATCHES.get(operation)
        if known is not None and all(failure.code == known[0] for failure in failures):
            pytest.xfail(known[1])
        raise


# The committed document, so the operations are known at collection time; it equals the app's
# own /openapi.json (test_service_api.test_committed_openapi_document_matches_the_app).
schema = schemathesis.openapi.from_path(ROOT / "openapi" / "openapi.json")


def _settings(data_dir: Path, **overrides) -> Settings:
    fields = dict(data_dir=data_dir, job_start_method="spawn", max_concurrent_jobs=1,
                  max_wait_s=0, max_body_bytes=64 * 1024)
    return Settings(**{**fields, **overrides})


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("schemathesis") / "data"


@pytest.fixture(scope="module")
def finished_job_id(data_dir: Path) -> str:
    """A job of a tiny geometry that has run to its end in ``data_dir``.

    It is made by a first app (with a real ``Prefer: wait``) whose lifespan ends before the app
    under test starts on the same store, as after a restart of the service.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*httpx2")
        from fastapi.testclient import TestClient

    with TestClient(create_app(_settings(data_dir, max_wait_s=20))) as client:
        response = client.post("/v1/mesh-jobs", params={"engine": engine_under_test() or "frod"},
                               json=square_geometry(step=0.5), headers={"Prefer": "wait=20"})
        assert response.status_code in (201, 202), response.text
        job = response.json()
        deadline = time.monotonic() + 20
        while job["status"] not in ("succeeded", "failed", "canceled"):
            assert time.monotonic() < deadline, f"job did not finish: {job}"
            time.sleep(0.1)
            job = client.get(f"/v1/mesh-jobs/{job['id']}").json()
    return job["id"]


@pytest.fixture(scope="module")
def service_app(data_dir: Path):
    """The app on a temporary data folder; schemathesis drives its lifespan over ASGI."""
    return create_app(_settings(data_dir))


@schema.parametrize()
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
def test_responses_conform_to_the_openapi_document(case, service_app):
    _call_and_validate(case, service_app)


# Generated job ids are almost never real ones, so the test above sees the job operations answer
# 404 and 422 only. This one sends the same operations about a real, finished job. DELETE stays
# out: it would take the job away from the operations after it.
job_operations = schema.include(path_regex=r"\{job_id\}").exclude(method="DELETE")


@job_operations.parametrize()
@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
def test_responses_about_a_real_job_conform_to_the_openapi_document(case, service_app,
                                                                    finished_job_id):
    case.path_parameters = {**(case.path_parameters or {}), "job_id": finished_job_id}
    response = _call_and_validate(case, service_app)
    # The id is real, so "no such job" would mean the store lost it across the restart.
    assert response.status_code != 404, (case.method, case.path, response.text)


# Generated cases pick a few formats only: every format is checked here, each served under a
# media type the document lists for it, with a body that matches the documented schema.
@pytest.mark.parametrize("fmt", ["msh41", "msh22", "vtu", "vtk", "json", "openfoam", "su2"])
def test_every_download_format_conforms_to_the_openapi_document(fmt, service_app,
                                                                finished_job_id):
    import mesher_core

    operation = schema["/v1/mesh-jobs/{job_id}/mesh"]["GET"]
    case = operation.Case(path_parameters={"job_id": finished_job_id}, query={"format": fmt})
    response = case.call_and_validate(checks=CONFORMANCE_CHECKS, app=service_app)
    assert response.status_code == 200
    served = response.headers["content-type"][0].split(";")[0]
    assert served == mesher_core.FORMATS[fmt].media_type.split(";")[0]
    documented = operation.definition.raw["responses"]["200"]["content"][served]
    assert fmt in documented["examples"], f"{fmt} has no example under {served}"


def test_the_event_stream_of_a_real_job_conforms_to_the_openapi_document(service_app,
                                                                         finished_job_id):
    operation = schema["/v1/mesh-jobs/{job_id}/events"]["GET"]
    case = operation.Case(path_parameters={"job_id": finished_job_id})
    response = case.call_and_validate(checks=CONFORMANCE_CHECKS, app=service_app)
    assert response.status_code == 200
    assert b"event: status" in response.content
