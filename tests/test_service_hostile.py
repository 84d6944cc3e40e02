"""Hostile requests against a real server (``python -m service serve`` on loopback).

Every request here is one a careless or malicious client could send: broken or non-standard JSON,
wrong types, a million points, JSON nested a hundred thousand levels deep, oversized bodies,
wrong media types, unknown formats, job ids that try to walk out of the data folder, event
streams dropped half way, and a thousand idle connections. Each must get the right 4xx
``application/problem+json`` answer, and the server must stay ready (``/readyz``) for the next
request, with no task, stream or file descriptor left behind.
"""

from __future__ import annotations

import json
import socket
import struct
import time
from pathlib import Path

import httpx
import pytest

from service_conftest_helpers import (TEST_HOOK, ServiceProcess, mesher_missing,
                                      square_geometry, submit, wait_finished, wait_for)

pytestmark = pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing()))

MAX_BODY = 16 * 1024 * 1024  # the default limit
MAX_POINTS = 200_000  # the default limit


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    pids = tmp_path_factory.mktemp("hostile-pids")
    service = ServiceProcess(tmp_path_factory.mktemp("hostile") / "data",
                             FROD_TEST_HOOK=TEST_HOOK, FROD_TEST_PID_DIR=str(pids),
                             FROD_MAX_CONCURRENT_JOBS="2").start()
    yield service
    service.stop()


@pytest.fixture()
def client(server):
    with httpx.Client(base_url=server.url, timeout=60) as http:
        yield http


@pytest.fixture(scope="module")
def finished_job(server):
    with httpx.Client(base_url=server.url, timeout=60) as http:
        job = submit(http, square_geometry(), Prefer="wait=30").json()
    assert job["status"] == "succeeded", job
    return job


def _refused(client: httpx.Client, response: httpx.Response, status: int,
             slug: str | None) -> dict:
    """Assert the answer is the problem expected, then that the server is still ready."""
    assert response.status_code == status, response.text[:500]
    assert response.headers["content-type"] == "application/problem+json", response.headers
    body = response.json()
    assert body["status"] == status and body["title"] and body["detail"]
    assert body["type"] == (f"/problems/{slug}" if slug else "about:blank"), body
    assert "Traceback" not in response.text
    assert client.get("/readyz").status_code == 200
    return body


def _post(client: httpx.Client, body: bytes, content_type: str | None = "application/json"):
    headers = {"Content-Type": content_type} if content_type else {}
    return client.post("/v1/mesh-jobs", content=body, headers=headers)


def _job_count(client: httpx.Client) -> int:
    total = 0
    for line in client.get("/metrics").text.splitlines():
        if line.startswith("frod_jobs{"):
            total += int(line.split()[-1])
    return total


def _metric(client: httpx.Client, name: str) -> float:
    for line in client.get("/metrics").text.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[-1])
    raise AssertionError(f"no metric {name}")


def _raw(port: int, request: bytes, timeout: float = 30.0) -> tuple[int, dict[str, str], bytes]:
    """Send bytes exactly as given (no client-side path clean-up) and read the whole answer."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout) as sock:
        sock.sendall(request)
        data = b""
        while True:
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    status = int(lines[0].split()[1])
    headers = {}
    for line in lines[1:]:
        name, _, value = line.partition(":")
        headers[name.strip().lower()] = value.strip()
    return status, headers, body


# ------------------------------------------------------------------------------------------------
# Bodies that are not JSON, or not the JSON a geometry is
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("body", [
    b"", b"{not json", b'{"format": "frod.geometry/1",', b"{'format': 1}", b'{"a": 1} {"b": 2}',
    b"\xff\xfe\x00garbage", b'{"format": "frod.geometry/1", "curves": [1, 2,]}',
    b'{"x": 1' + b"9" * 5000 + b"}",  # an integer longer than the parser takes
], ids=["empty", "unterminated", "truncated", "single-quotes", "two-documents", "not-utf",
        "trailing-comma", "5000-digit-int"])
def test_malformed_json_is_400(client, body):
    _refused(client, _post(client, body), 400, "malformed-json")


@pytest.mark.parametrize("literal", [b"NaN", b"Infinity", b"-Infinity"])
def test_nan_and_infinity_literals_are_not_json(client, literal):
    geometry = json.dumps(square_geometry()).encode().replace(b"0.25", literal, 1)
    assert literal in geometry
    body = _refused(client, _post(client, geometry), 400, "malformed-json")
    assert literal.decode().lstrip("-") in body["detail"]


def test_a_number_overflowing_to_infinity_is_an_invalid_coordinate(client):
    geometry = json.dumps(square_geometry()).encode().replace(b"0.25", b"1e999", 1)
    body = _refused(client, _post(client, geometry), 422, "geometry-invalid")
    assert body["pointer"] == "/curves/0/points/1/0" and "finite" in body["detail"]


@pytest.mark.parametrize("document, pointer", [
    (None, ""), ([], ""), ("a string", ""), (42, ""), (True, ""),
    ({"format": "frod.geometry/1", "curves": "all of them"}, "/curves"),
    ({"format": ["frod.geometry/1"], "curves": []}, "/format"),
    ({"format": "frod.geometry/1", "curves": [None]}, "/curves/0"),
    ({"format": "frod.geometry/1", "curves": [{"name": 7, "kind": "wall", "closed": True,
                                              "points": [[0, 0], [1, 0], [1, 1]]}]},
     "/curves/0/name"),
    ({"format": "frod.geometry/1", "curves": [{"name": "a", "kind": "wall", "closed": "yes",
                                              "points": [[0, 0], [1, 0], [1, 1]]}]},
     "/curves/0/closed"),
    ({"format": "frod.geometry/1", "curves": [{"name": "a", "kind": "wall", "closed": True,
                                              "points": [["0", "0"], [1, 0], [1, 1]]}]},
     "/curves/0/points/0/0"),
    ({"format": "frod.geometry/1", "curves": [{"name": "a", "kind": "wall", "closed": True,
                                              "points": {"x": [0, 1], "y": [0, 1]}}]},
     "/curves/0/points"),
    ({**square_geometry(), "tolerance": "high"}, "/tolerance"),
    ({**square_geometry(), "layers": {"thickness": [], "max_aspect_ratio": 5}},
     "/layers/thickness"),
], ids=["null", "array", "string", "number", "true", "curves-string", "format-list",
        "curve-null", "name-int", "closed-string", "coordinate-string", "points-object",
        "tolerance-string", "thickness-list"])
def test_wrong_types_are_422_with_a_pointer(client, document, pointer):
    body = _refused(client, _post(client, json.dumps(document).encode()), 422,
                    "geometry-invalid")
    assert body["pointer"] == pointer


def test_a_million_points_are_refused_by_the_points_limit_not_meshed(client):
    side = 250_000  # a square of a million points with integer coordinates: ~10 MB of JSON
    points = ([[i, 0] for i in range(side)] + [[side, i] for i in range(side)]
              + [[side - i, side] for i in range(side)] + [[0, side - i] for i in range(side)])
    document = {"format": "frod.geometry/1",
                "curves": [{"name": "huge", "kind": "boundary", "closed": True,
                            "points": points}]}
    body = json.dumps(document, separators=(",", ":")).encode()
    assert len(body) < MAX_BODY, "the size limit would answer first"
    before = _job_count(client)
    started = time.monotonic()
    problem = _refused(client, _post(client, body), 422, "geometry-too-large")
    elapsed = time.monotonic() - started
    assert problem["points"] == 1_000_000 and problem["max_points"] == MAX_POINTS
    assert _job_count(client) == before, "a job was stored"
    print(f"1e6 points refused in {elapsed:.2f} s")  # reported, not asserted (loaded machine)


def test_many_tiny_json_values_are_refused_before_parsing(client):
    # Not points, but millions of values all the same: the parser would build them all.
    body = b'{"format": "frod.geometry/1", "curves": [' + b"{}," * 2_000_000 + b"{}]}"
    assert len(body) < MAX_BODY
    problem = _refused(client, _post(client, body), 422, "geometry-too-large")
    assert problem["max_points"] == MAX_POINTS


DEPTH = 100_000


@pytest.mark.parametrize("body", [
    b"[" * DEPTH + b"]" * DEPTH,
    b'{"a":' * DEPTH + b"1" + b"}" * DEPTH,
    (b'{"format": "frod.geometry/1", "curves": [], "layers": ' + b"[" * DEPTH + b"]" * DEPTH
     + b"}"),
], ids=["arrays", "objects", "inside-a-geometry"])
def test_json_nested_100k_deep_is_422_without_exhausting_the_stack(client, body):
    body_json = _refused(client, _post(client, body), 422, "json-too-deep")
    assert "deeper" in body_json["detail"]


def test_json_opened_100k_deep_and_never_closed_is_malformed(client):
    _refused(client, _post(client, b"[" * DEPTH), 400, "malformed-json")


# ------------------------------------------------------------------------------------------------
# Size and media type
# ------------------------------------------------------------------------------------------------
def test_a_declared_body_over_the_limit_is_413_before_it_is_sent(client, server):
    status, headers, body = _raw(server.port, (
        b"POST /v1/mesh-jobs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: %d\r\n\r\n" % (MAX_BODY + 1)))
    assert status == 413 and headers["content-type"] == "application/problem+json"
    assert json.loads(body)["type"] == "/problems/body-too-large"
    assert client.get("/readyz").status_code == 200


def test_a_body_over_the_limit_is_413(client):
    body = b'{"pad": "' + b"x" * MAX_BODY + b'"}'
    try:
        response = _post(client, body)
    except httpx.WriteError:
        pytest.skip("the server closed the connection before the client read the answer")
    problem = _refused(client, response, 413, "body-too-large")
    assert problem["max_body_bytes"] == MAX_BODY


@pytest.mark.parametrize("content_type", [
    None, "text/plain", "application/x-www-form-urlencoded",
    "multipart/form-data; boundary=x", "application/jsonx", "application/json-seq",
    "text/json", "application/xml",
])
def test_bodies_that_are_not_declared_json_are_415(client, content_type):
    response = _post(client, json.dumps(square_geometry()).encode(), content_type)
    _refused(client, response, 415, "unsupported-media-type")
    assert response.headers["accept-post"] == "application/json"


# ------------------------------------------------------------------------------------------------
# Formats and job ids
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["stl", "../../etc/passwd", "MSH41", "", "msh41\x00"])
def test_unknown_formats_are_422(client, finished_job, fmt):
    response = client.get(finished_job["links"]["self"] + "/mesh", params={"format": fmt})
    body = _refused(client, response, 422, "request-invalid")
    assert body["errors"][0]["name"] == "format"


def test_an_accept_header_naming_no_mesh_format_is_406(client, finished_job):
    response = client.get(finished_job["links"]["self"] + "/mesh",
                          headers={"Accept": "image/png, text/html;q=0.5"})
    body = _refused(client, response, 406, "format-not-acceptable")
    assert "msh41" in body["formats"]


NOT_IDS = [
    "..%2F..%2Fetc%2Fpasswd", "..%2F..%2Fjobs.sqlite3", "%2E%2E%2F%2E%2E%2Fetc%2Fpasswd",
    "..", "...", "%2E%2E", "..%5C..%5Cjobs.sqlite3", "AAAAAAAAAAAAAAAAAAAA%00A",
    "AAAAAAAAAAAAAAAAAAAA.A", "%C3%A9" * 22, "A" * 21, "A" * 23, "A" * 4000,
    "AAAAAAAAAAAAAAAAAAAAA%0A", "%252E%252E%252Fjobs.sqlite3",
]


@pytest.mark.parametrize("job_id", NOT_IDS)
@pytest.mark.parametrize("method, suffix", [("GET", ""), ("GET", "/mesh"), ("GET", "/report"),
                                            ("GET", "/events"), ("DELETE", "")],
                         ids=["job", "mesh", "report", "events", "delete"])
def test_job_ids_that_are_not_ids_are_404_problems(client, server, job_id, method, suffix):
    request = (f"{method} /v1/mesh-jobs/{job_id}{suffix} HTTP/1.1\r\nHost: x\r\n"
               f"Connection: close\r\n\r\n").encode()
    status, headers, body = _raw(server.port, request)
    assert status == 404, body[:300]
    assert headers["content-type"] == "application/problem+json"
    problem = json.loads(body)
    assert problem["status"] == 404 and problem["type"] in ("/problems/job-not-found",
                                                            "about:blank")
    assert b"root:" not in body and b"SQLite" not in body
    assert client.get("/readyz").status_code == 200


def test_literal_dot_segments_do_not_leave_the_api(client, server):
    for path in ("/v1/mesh-jobs/../../etc/passwd", "/v1/mesh-jobs/../../../jobs.sqlite3",
                 "/v1/mesh-jobs/./../jobs.sqlite3"):
        status, headers, body = _raw(server.port, f"GET {path} HTTP/1.1\r\nHost: x\r\n"
                                                  f"Connection: close\r\n\r\n".encode())
        assert status == 404 and headers["content-type"] == "application/problem+json", path
        assert b"root:" not in body and b"SQLite" not in body
    assert client.get("/readyz").status_code == 200


# ------------------------------------------------------------------------------------------------
# Event streams dropped half way, and many idle connections
# ------------------------------------------------------------------------------------------------
def _open_stream(port: int, path: str) -> socket.socket:
    """An event stream request; returns once the first event has arrived."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=30)
    sock.sendall(f"GET {path} HTTP/1.1\r\nHost: x\r\nAccept: text/event-stream\r\n\r\n"
                 .encode())
    data = b""
    while b"event: status" not in data:
        chunk = sock.recv(65536)
        assert chunk, "the stream closed before its first event"
        data += chunk
    assert data.startswith(b"HTTP/1.1 200")
    return sock


def _wait_metric(client: httpx.Client, name: str, predicate, timeout: float = 20.0) -> float:
    deadline = time.monotonic() + timeout
    value = _metric(client, name)
    while not predicate(value) and time.monotonic() < deadline:
        time.sleep(0.1)
        value = _metric(client, name)
    return value


def test_event_stream_clients_that_disconnect_leave_nothing_behind(client, server):
    baseline_tasks = _metric(client, "frod_server_tasks")
    assert _metric(client, "frod_event_streams") == 0
    running = submit(client, square_geometry("streamed", "slow_40")).json()
    wait_for(client, running["id"], lambda j: j["status"] == "running")
    # One job that sits in the queue: its streams only ever wait (no progress to send).
    blockers = [submit(client, square_geometry(f"blocker{i}", "slow_40")).json()
                for i in range(2)]
    queued = submit(client, square_geometry("waiting")).json()
    sockets = []
    for index in range(40):
        job = running if index % 2 else queued
        sockets.append(_open_stream(server.port, job["links"]["events"]))
    assert _wait_metric(client, "frod_event_streams", lambda v: v >= 40) == 40
    for index, sock in enumerate(sockets):
        if index % 3 == 0:
            # An abortive close (RST), as from a client that crashed.
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        sock.close()
    assert _wait_metric(client, "frod_event_streams", lambda v: v == 0) == 0
    assert _wait_metric(client, "frod_server_tasks",
                        lambda v: v <= baseline_tasks + 2) <= baseline_tasks + 2
    # Jobs and the next streams are unaffected.
    for job in (running, *blockers, queued):
        client.delete(job["links"]["self"])
    finished = submit(client, square_geometry("after-streams"), Prefer="wait=30").json()
    assert finished["status"] == "succeeded"
    with client.stream("GET", finished["links"]["events"]) as response:
        assert response.status_code == 200
        assert "succeeded" in response.read().decode()
    assert client.get("/readyz").status_code == 200


def _open_fds(pid: int) -> int:
    return len(list(Path(f"/proc/{pid}/fd").iterdir()))


def test_a_thousand_idle_connections_do_not_lock_others_out(client, server):
    pid = server.process.pid
    before = _open_fds(pid)
    idle: list[socket.socket] = []
    try:
        for index in range(1000):
            sock = socket.create_connection(("127.0.0.1", server.port), timeout=30)
            if index % 10 == 0:
                # Some send half a request and stop (the slow-headers attack).
                sock.sendall(b"POST /v1/mesh-jobs HTTP/1.1\r\nHost: x\r\nContent-Le")
            idle.append(sock)
        deadline = time.monotonic() + 30
        while _open_fds(pid) < before + 900 and time.monotonic() < deadline:
            time.sleep(0.1)  # the server accepts them in batches
        with httpx.Client(base_url=server.url, timeout=60) as fresh:
            assert fresh.get("/readyz").status_code == 200
            job = submit(fresh, square_geometry("among-idle"), Prefer="wait=30")
            assert job.status_code == 201 and job.json()["status"] == "succeeded"
            assert fresh.get(job.json()["links"]["mesh"]["msh41"]).status_code == 200
    finally:
        for sock in idle:
            sock.close()
    deadline = time.monotonic() + 30
    while _open_fds(pid) > before + 10 and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _open_fds(pid) <= before + 10, "connections were not released"
    assert client.get("/readyz").status_code == 200
    done = wait_finished(client, submit(client, square_geometry("after-idle")).json()["id"])
    assert done["status"] == "succeeded"
