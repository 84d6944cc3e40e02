"""End-to-end tests of the meshing service over real HTTP on loopback (embedded backend).

The server runs as ``python -m service serve`` in a subprocess with a temporary data folder.
Meshes are read back with Gmsh and VTK's own readers.
"""

from __future__ import annotations

import json
import signal
import socket
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from service_conftest_helpers import (ServiceProcess, mesher_missing, read_events,
                                      shared_geometries, square_geometry, submit,
                                      engine_under_test, wait_finished)

pytestmark = pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing()))

GEOMETRIES = shared_geometries()
MAX_BODY = 64 * 1024


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    service = ServiceProcess(tmp_path_factory.mktemp("e2e") / "data",
                             FROD_MAX_BODY_BYTES=str(MAX_BODY), FROD_MAX_POINTS="1000",
                             FROD_MAX_CONCURRENT_JOBS="2").start()
    yield service
    service.stop()


@pytest.fixture()
def client(server):
    with httpx.Client(base_url=server.url, timeout=30) as http:
        yield http


@pytest.fixture(scope="module")
def gmsh_session():
    gmsh = pytest.importorskip("gmsh")
    gmsh.initialize(readConfigFiles=False, interruptible=False)
    # Gmsh resets SIGPIPE to its default (terminate) behind Python's back; a write to a socket
    # the server closed (the 413 test) would then kill the test process instead of raising.
    signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    gmsh.option.setNumber("General.Terminal", 0)
    yield gmsh
    gmsh.finalize()


def _assert_problem(response: httpx.Response, status: int, slug: str | None = None) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["status"] == status
    assert body["title"] and body["detail"]
    if slug is not None:
        assert body["type"] == f"/problems/{slug}"
    assert "Traceback" not in response.text
    return body


def _read_gmsh(gmsh, path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """Nodes (by tag), triangles (node tags) and physical group names -> dimension."""
    gmsh.open(str(path))
    try:
        tags, coords, _ = gmsh.model.mesh.getNodes(-1, -1, includeBoundary=True)
        order = np.argsort(tags)
        nodes = coords.reshape(-1, 3)[order, :2]
        types, _, element_nodes = gmsh.model.mesh.getElements(2)
        assert list(types) == [2], f"only 3-node triangles expected, got types {types}"
        triangles = element_nodes[0].reshape(-1, 3)
        groups = {gmsh.model.getPhysicalName(dim, tag): dim
                  for dim, tag in gmsh.model.getPhysicalGroups()}
        return nodes, triangles, groups
    finally:
        gmsh.clear()


def _read_vtk(path: Path, fmt: str) -> tuple[int, int]:
    """Points and triangle cells of a VTK file, read with VTK's own reader."""
    import vtk

    reader = vtk.vtkXMLUnstructuredGridReader() if fmt == "vtu" else \
        vtk.vtkUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    grid = reader.GetOutput()
    cell_types = [grid.GetCellType(i) for i in range(grid.GetNumberOfCells())]
    return grid.GetNumberOfPoints(), cell_types.count(vtk.VTK_TRIANGLE)


def test_health_readiness_and_metrics(client):
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz")
    assert ready.status_code == 200
    assert set(ready.json()["checks"].values()) == {"ok"}
    metrics = client.get("/metrics")
    assert metrics.headers["content-type"].startswith("text/plain; version=0.0.4")
    text = metrics.text
    for family in ("frod_jobs", "frod_queue_depth", "frod_job_duration_seconds"):
        assert f"# TYPE {family} " in text
    assert 'frod_job_duration_seconds_bucket{le="+Inf"}' in text


@pytest.mark.parametrize("name", sorted(GEOMETRIES))
def test_shared_geometry_meshes_streams_and_downloads(name, client, gmsh_session, tmp_path):
    geometry = GEOMETRIES[name]
    response = submit(client, geometry)
    assert response.status_code == 202, response.text
    job = response.json()
    assert response.headers["location"] == f"/v1/mesh-jobs/{job['id']}"
    assert int(response.headers["retry-after"]) >= 1
    assert job["status"] in ("queued", "running")

    events = list(read_events(client, job["links"]["events"]))
    statuses = [data["status"] for event, data, _ in events if event == "status"]
    assert statuses[-1] == "succeeded", events[-1]
    assert statuses == sorted(set(statuses), key=statuses.index), "a status repeats"
    event_ids = [int(eid) for _, _, eid in events]
    assert event_ids == sorted(event_ids) and len(set(event_ids)) == len(event_ids)

    done = client.get(job["links"]["self"]).json()
    result = done["result"]
    assert result["points"] > 0 and result["triangles"] > 0
    assert done["timings"]["started"] and done["timings"]["finished"]
    assert done["timings"]["run_s"] >= 0 and done["progress"]["stage"] == "succeeded"

    curve_names = {c["name"] for c in geometry["curves"]}
    files = {}
    for fmt, link in done["links"]["mesh"].items():
        download = client.get(link)
        assert download.status_code == 200, download.text
        disposition = download.headers["content-disposition"]
        assert disposition.startswith("attachment;") and job["id"] in disposition
        # Readers go by the file name's extension: keep the one the server gave.
        suffix = Path(disposition.partition('filename="')[2].rstrip('"')).suffix
        files[fmt] = tmp_path / f"{name}-{fmt}{suffix}"
        files[fmt].write_bytes(download.content)

    for fmt in ("msh41", "msh22"):
        nodes, triangles, groups = _read_gmsh(gmsh_session, files[fmt])
        assert len(triangles) == result["triangles"]
        assert len(np.unique(triangles)) == result["points"], "every node is in a triangle"
        assert groups.get("fluid") == 2
        assert {n for n, dim in groups.items() if dim == 1} == curve_names
    for fmt in ("vtu", "vtk"):
        assert _read_vtk(files[fmt], fmt) == (result["points"], result["triangles"])
    mesh_json = json.loads(files["json"].read_text())
    assert len(mesh_json["points"]) == result["points"]
    assert len(mesh_json["triangles"]) == result["triangles"]

    report = client.get(done["links"]["report"])
    assert report.status_code == 200 and isinstance(report.json(), dict)
    assert report.json()["mesher_s"] == pytest.approx(result["mesher_s"])


def test_invalid_geometry_names_the_curve_and_point(client):
    geometry = square_geometry()
    points = geometry["curves"][1]["points"]
    points.insert(2, list(points[1]))  # a zero-length segment after point 1
    body = _assert_problem(submit(client, geometry), 422, "geometry-invalid")
    assert body["curve"] == "hole"
    assert body["point"] in (1, 2)
    assert body["pointer"].startswith("/curves/1")
    assert body["errors"][0]["curve"] == "hole"
    assert "hole" in body["detail"]


def test_too_many_points_is_refused_before_meshing(client):
    geometry = square_geometry(step=1 / 300)  # 1204 points, over the server's 1000
    body = _assert_problem(submit(client, geometry), 422, "geometry-too-large")
    assert body["max_points"] == 1000 and body["points"] > 1000


def test_oversized_body_gets_413_without_reading_it(client, server):
    big = b'{"format": "frod.geometry/1", "curves": [], "pad": "' + b"x" * MAX_BODY + b'"}'
    response = client.post("/v1/mesh-jobs", content=big,
                           headers={"Content-Type": "application/json"})
    _assert_problem(response, 413, "body-too-large")

    # A chunked body declares no length: it is counted as it arrives. Sent by hand so the
    # client keeps the body coming even though the server answers before the end.
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
        sock.sendall(b"POST /v1/mesh-jobs HTTP/1.1\r\nHost: x\r\n"
                     b"Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n")
        chunk = b"x" * 8192
        reply = b""
        try:
            for _ in range(2 * MAX_BODY // len(chunk)):
                sock.sendall(b"%x\r\n%s\r\n" % (len(chunk), chunk))
        except (BrokenPipeError, ConnectionResetError):
            pass  # the server answered and closed: expected
        try:
            while b"\r\n\r\n" not in reply:
                data = sock.recv(65536)
                if not data:
                    break
                reply += data
        except ConnectionResetError:
            pass
    assert reply.startswith(b"HTTP/1.1 413"), reply[:200]
    assert b"application/problem+json" in reply


def test_wrong_media_type_and_malformed_json(client):
    response = client.post("/v1/mesh-jobs", content=b"<xml/>",
                           headers={"Content-Type": "application/xml"})
    _assert_problem(response, 415, "unsupported-media-type")
    for bad in (b"{not json", b'{"format": NaN}', b"[" * 20_000):
        response = client.post("/v1/mesh-jobs", content=bad,
                               headers={"Content-Type": "application/json"})
        _assert_problem(response, 400, "malformed-json")
    response = submit(client, square_geometry(), engine="gmsh")
    body = _assert_problem(response, 422, "request-invalid")
    assert body["errors"][0]["in"] == "query" and body["errors"][0]["name"] == "engine"


def test_unknown_jobs_routes_and_methods_are_problems(client):
    _assert_problem(client.get("/v1/mesh-jobs/AAAAAAAAAAAAAAAAAAAAAA"), 404, "job-not-found")
    _assert_problem(client.get("/v1/mesh-jobs/not-a-job-id"), 404, "job-not-found")
    _assert_problem(client.get("/v1/mesh-jobs/..%2F..%2Fjobs.sqlite3"), 404)
    _assert_problem(client.get("/v1/mesh-jobs/%2E%2E/mesh"), 404)
    _assert_problem(client.get("/no/such/route"), 404)
    response = client.put("/v1/mesh-jobs")
    _assert_problem(response, 405)
    assert set(response.headers["allow"].replace(" ", "").split(",")) >= {"GET", "POST"}


def test_job_resource_etag_and_conditional_get(client):
    job = submit(client, square_geometry(), Prefer="wait=20").json()
    first = client.get(job["links"]["self"])
    assert first.status_code == 200 and first.headers["etag"]
    again = client.get(job["links"]["self"], headers={"If-None-Match": first.headers["etag"]})
    assert again.status_code == 304 and again.content == b""
    stale = client.get(job["links"]["self"], headers={"If-None-Match": '"stale"'})
    assert stale.status_code == 200


def test_prefer_wait_returns_the_finished_job(client):
    response = submit(client, square_geometry(), Prefer="wait=20")
    assert response.status_code == 201, response.text
    assert response.headers["preference-applied"] == "wait=20"
    assert response.json()["status"] == "succeeded"
    assert response.headers["location"].endswith(response.json()["id"])
    # Longer waits than the server allows are cut to its limit, and it says so.
    response = submit(client, square_geometry(), Prefer="respond-async, wait=600")
    assert response.headers["preference-applied"] == "wait=60"


def test_idempotency_key_replays_the_first_job(client):
    geometry = square_geometry()
    first = submit(client, geometry, **{"Idempotency-Key": "abc-123"})
    assert first.status_code == 202
    # Same request, reformatted JSON: still the same request.
    again = client.post("/v1/mesh-jobs", params={"engine": engine_under_test()},
                        content=json.dumps(geometry, indent=3),
                        headers={"Content-Type": "application/json",
                                 "Idempotency-Key": "abc-123"})
    assert again.status_code == 200
    assert again.json()["id"] == first.json()["id"]
    assert again.headers["idempotent-replayed"] == "true"
    other = submit(client, square_geometry(step=0.5),
                   **{"Idempotency-Key": "abc-123"})
    body = _assert_problem(other, 422, "idempotency-key-reused")
    assert body["job"] == f"/v1/mesh-jobs/{first.json()['id']}"
    other = "triangle" if engine_under_test() == "frod" else "frod"
    other_engine = submit(client, geometry, other, **{"Idempotency-Key": "abc-123"})
    _assert_problem(other_engine, 422, "idempotency-key-reused")


def test_download_negotiation_and_errors(client):
    job = submit(client, square_geometry(), Prefer="wait=20").json()
    mesh_link = f"/v1/mesh-jobs/{job['id']}/mesh"
    default = client.get(mesh_link)
    assert default.status_code == 200
    assert default.text.startswith("$MeshFormat\n4.1")
    assert default.headers["content-disposition"] == \
        f'attachment; filename="{job["id"]}.msh"'
    vtu_type = client.get(mesh_link, params={"format": "vtu"}).headers["content-type"]
    negotiated = client.get(mesh_link, headers={"Accept": f"text/html;q=0.9, {vtu_type}"})
    assert negotiated.headers["content-type"] == vtu_type
    assert negotiated.headers["content-disposition"].endswith('.vtu"')
    _assert_problem(client.get(mesh_link, headers={"Accept": "image/png"}), 406)
    _assert_problem(client.get(mesh_link, params={"format": "stl"}), 422, "request-invalid")
    # The same bytes every time (written once, then served from the cache).
    assert client.get(mesh_link, params={"format": "msh41"}).content == default.content


def test_listing_is_paginated_newest_first(client):
    ids = [submit(client, square_geometry()).json()["id"] for _ in range(3)]
    page = client.get("/v1/mesh-jobs", params={"limit": 2})
    assert page.status_code == 200
    body = page.json()
    assert [j["id"] for j in body["items"]] == ids[::-1][:2]
    assert body["next_cursor"] and page.headers["link"].endswith('rel="next"')
    second = client.get(body["links"]["next"]).json()
    assert second["items"][0]["id"] == ids[0]
    seen = [j["id"] for j in body["items"] + second["items"]]
    assert len(seen) == len(set(seen))
    _assert_problem(client.get("/v1/mesh-jobs", params={"cursor": "bogus!"}), 400,
                    "cursor-invalid")
    for job_id in ids:
        wait_finished(client, job_id)
    succeeded = client.get("/v1/mesh-jobs", params={"status": "succeeded", "limit": 100})
    assert {j["status"] for j in succeeded.json()["items"]} == {"succeeded"}


def test_delete_finished_job_removes_it_and_its_files(client, server):
    job = submit(client, square_geometry(), Prefer="wait=20").json()
    assert client.get(job["links"]["mesh"]["vtk"]).status_code == 200
    folder = server.data_dir / "jobs" / job["id"]
    assert (folder / "mesh.npz").exists()
    response = client.delete(job["links"]["self"])
    assert response.status_code == 204
    assert not folder.exists()
    _assert_problem(client.get(job["links"]["self"]), 404, "job-not-found")
    _assert_problem(client.delete(job["links"]["self"]), 404, "job-not-found")


def test_metrics_count_finished_jobs(client):
    def succeeded_total() -> float:
        for line in client.get("/metrics").text.splitlines():
            if line.startswith('frod_jobs_finished_total{status="succeeded"}'):
                return float(line.split()[-1])
        raise AssertionError("no finished counter")

    before = succeeded_total()
    submit(client, square_geometry(), Prefer="wait=20")
    deadline = time.monotonic() + 5
    while succeeded_total() < before + 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert succeeded_total() == before + 1


def test_a_damaged_result_is_refused_not_served(client, server):
    job = submit(client, square_geometry(), Prefer="wait=20").json()
    stored = server.data_dir / "jobs" / job["id"] / "mesh.npz"
    data = bytearray(stored.read_bytes())
    data[len(data) // 2] ^= 0xFF
    stored.write_bytes(bytes(data))
    _assert_problem(client.get(job["links"]["mesh"]["vtu"]), 500, "result-corrupted")
    # The MSH 4.1 file, written by the job process itself, is checked the same way.
    ready = server.data_dir / "jobs" / job["id"] / "formats" / "mesh.msh41"
    assert client.get(job["links"]["mesh"]["msh41"]).status_code == 200
    ready.write_bytes(ready.read_bytes().replace(b"$Nodes", b"$Nodez", 1))
    _assert_problem(client.get(job["links"]["mesh"]["msh41"]), 500, "result-corrupted")
