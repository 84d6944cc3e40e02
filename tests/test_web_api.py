"""The web front end's server side: the page and its files with their security headers, the
example geometries, and the SVG preview of a job (over real HTTP, against a real job)."""

from __future__ import annotations

import json
import re
import warnings
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path

import httpx
import pytest

from service.app import create_app
from service.routers.examples import examples_folder
from service.routers.web import STATIC_DIR
from service.settings import Settings
from service_conftest_helpers import (ServiceProcess, mesher_missing, shared_dir,
                                      shared_geometries, submit, wait_finished)

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=".*httpx2")
    from fastapi.testclient import TestClient

ROOT = Path(__file__).resolve().parents[1]
PACKAGED_EXAMPLES = ROOT / "service" / "examples"
SVG = "{http://www.w3.org/2000/svg}"


def _app(tmp_path: Path, **overrides) -> TestClient:
    settings = Settings(data_dir=tmp_path / "data", job_start_method="spawn",
                        max_concurrent_jobs=1, **overrides)
    return TestClient(create_app(settings))


@pytest.fixture()
def client(tmp_path):
    with _app(tmp_path) as http:
        yield http


def _policy(response) -> dict[str, list[str]]:
    """The Content-Security-Policy header as directive -> sources."""
    directives = {}
    for part in response.headers["content-security-policy"].split(";"):
        name, *sources = part.split()
        directives[name] = sources
    return directives


# ------------------------------------------------------------------------------- the page
def test_page_and_files_carry_a_strict_policy_and_hardening_headers(client):
    for path in ["/", "/static/main.js", "/static/app.css", "/static/mesh-worker.js"]:
        response = client.get(path)
        assert response.status_code == 200, path
        policy = _policy(response)
        assert policy["default-src"] == ["'none'"]
        assert policy["script-src"] == ["'self'"], "no inline or eval'd scripts"
        assert policy["style-src"] == ["'self'"]
        assert policy["frame-ancestors"] == ["'none'"]
        assert policy["connect-src"] == ["'self'"]
        assert policy["base-uri"] == ["'none'"]
        assert response.headers["x-content-type-options"] == "nosniff"
        assert response.headers["referrer-policy"] == "no-referrer"
        assert response.headers["x-frame-options"] == "DENY"
    assert client.get("/").headers["content-type"] == "text/html; charset=utf-8"
    # Module scripts are refused by browsers unless served with a JavaScript media type.
    assert client.get("/static/main.js").headers["content-type"].startswith("text/javascript")
    assert client.get("/static/app.css").headers["content-type"].startswith("text/css")


class _MarkupAudit(HTMLParser):
    """Collects what a strict policy would block: inline scripts, handlers, style attributes."""

    def __init__(self) -> None:
        super().__init__()
        self.problems: list[str] = []
        self.scripts: list[str] = []
        self._in_script = False

    def handle_starttag(self, tag, attrs):
        names = dict(attrs)
        for name in names:
            if name.startswith("on") or name == "style":
                self.problems.append(f"<{tag} {name}=...>")
        if tag == "script":
            self.scripts.append(names.get("src") or "")
            self._in_script = True

    def handle_endtag(self, tag):
        if tag == "script":
            self._in_script = False

    def handle_data(self, data):
        if self._in_script and data.strip():
            self.problems.append("inline <script> code")


def test_the_page_has_no_inline_code_and_uses_no_unsafe_dom_calls():
    audit = _MarkupAudit()
    audit.feed((STATIC_DIR / "index.html").read_text(encoding="utf-8"))
    assert audit.problems == []
    assert audit.scripts == ["/static/main.js"]
    assert "<style" not in (STATIC_DIR / "index.html").read_text(encoding="utf-8")
    for module in STATIC_DIR.glob("*.js"):
        source = module.read_text(encoding="utf-8")
        for unsafe in (r"\.(inner|outer)HTML\s*=", r"insertAdjacentHTML\(", r"document\.write",
                       r"\beval\(", r"new Function\(", r"setAttribute\(\s*.style"):
            assert not re.search(unsafe, source), f"{module.name} matches {unsafe}"


def test_every_module_the_page_imports_is_served(client):
    served = {"main.js"}
    queue = ["main.js"]
    while queue:
        source = client.get(f"/static/{queue.pop()}").text
        for name in re.findall(r'from "\./([\w-]+\.js)"|URL\("\./([\w-]+\.js)"', source):
            name = next(filter(None, name))
            if name not in served:
                assert client.get(f"/static/{name}").status_code == 200, name
                served.add(name)
                queue.append(name)
    assert {"api.js", "viewer.js", "gl-renderer.js", "canvas-renderer.js", "mesh-worker.js",
            "measures.js", "report.js", "charts.js"} <= served


def test_static_files_revalidate_and_nothing_outside_the_folder_is_served(client):
    first = client.get("/static/viewer.js")
    again = client.get("/static/viewer.js", headers={"If-None-Match": first.headers["etag"]})
    assert again.status_code == 304 and again.content == b""
    assert first.headers["cache-control"] == "no-cache"
    for path in ["/static/..%2Fapp.py", "/static/../app.py", "/static/nothing.js",
                 "/static/.hidden.js", "/static/app.py", "/static/%2e%2e%2fsettings.py"]:
        response = client.get(path)
        assert response.status_code == 404, path
        assert response.headers["content-type"] == "application/problem+json"


def test_an_api_origin_in_the_url_is_the_only_one_added_to_connect_src(client):
    response = client.get("/", params={"api": "https://mesh.example:8443/"})
    assert _policy(response)["connect-src"] == ["'self'", "https://mesh.example:8443"]
    assert response.headers["cache-control"] == "no-store"
    for hostile in ["https://x.example; script-src *", "javascript:alert(1)",
                    "https://a.example/path", "*", "https://user@a.example"]:
        response = client.get("/", params={"api": hostile})
        assert _policy(response)["connect-src"] == ["'self'"], hostile
        assert _policy(response)["script-src"] == ["'self'"], hostile


# ------------------------------------------------------------------------------- examples
def test_examples_are_the_shared_geometries(client):
    shared = shared_geometries()
    listing = client.get("/v1/examples").json()["items"]
    assert [item["name"] for item in listing] == sorted(shared)
    for item in listing:
        document = shared[item["name"]]
        assert item["points"] == sum(len(c["points"]) for c in document["curves"])
        assert [c["name"] for c in item["curves"]] == [c["name"] for c in document["curves"]]
        assert item["layers"] == document.get("layers")
        response = client.get(item["href"])
        assert response.status_code == 200
        assert response.headers["content-type"] == "application/json"
        assert response.json() == document
    etag = client.get("/v1/examples/naca0012-euler").headers["etag"]
    assert client.get("/v1/examples/naca0012-euler",
                      headers={"If-None-Match": etag}).status_code == 304


def test_packaged_examples_match_the_shared_ones():
    # An installed service serves the packaged copies: they must not drift from the originals.
    shared = shared_dir() / "geometries"
    if not shared.is_dir():
        pytest.skip("no shared folder")
    packaged = sorted(p.name for p in PACKAGED_EXAMPLES.glob("*.json"))
    assert packaged == sorted(p.name for p in shared.glob("*.json"))
    for name in packaged:
        assert json.loads((PACKAGED_EXAMPLES / name).read_text()) == json.loads(
            (shared / name).read_text()), name


def test_examples_folder_comes_from_the_setting_then_the_checkout(tmp_path):
    assert examples_folder(tmp_path) == tmp_path
    assert examples_folder(None) in (shared_dir() / "geometries", PACKAGED_EXAMPLES)
    (tmp_path / "tiny.json").write_text(json.dumps(
        {"format": "frod.geometry/1", "curves": [
            {"name": "box", "kind": "boundary", "points": [[0, 0], [1, 0], [1, 1]]}]}))
    (tmp_path / "Not An Example.json").write_text("{}")
    (tmp_path / "broken.json").write_text("{")
    (tmp_path / "list.json").write_text("[1, 2]")
    with _app(tmp_path, examples_dir=tmp_path) as http:
        names = [item["name"] for item in http.get("/v1/examples").json()["items"]]
        assert names == ["tiny"]
        assert http.get("/v1/examples/tiny").json()["curves"][0]["name"] == "box"


def test_unknown_examples_are_404_problems(client):
    for name in ["nope", "..%2Fsettings", "NACA0012-EULER", "a" * 80]:
        response = client.get(f"/v1/examples/{name}")
        assert response.status_code == 404, name
        assert response.headers["content-type"] == "application/problem+json"


def test_examples_need_the_api_key_when_keys_are_on(tmp_path):
    with _app(tmp_path, api_keys=["sesame"]) as http:
        assert http.get("/v1/examples").status_code == 401
        assert http.get("/v1/examples/naca0012-euler").status_code == 401
        ok = http.get("/v1/examples", headers={"Authorization": "Bearer sesame"})
        assert ok.status_code == 200 and ok.json()["items"]
        # The page itself is public: it is where the key is typed in.
        assert http.get("/").status_code == 200


# ------------------------------------------------------------------------------- preview
@pytest.fixture(scope="module")
def finished_job(tmp_path_factory):
    if mesher_missing():
        pytest.skip(mesher_missing())
    server = ServiceProcess(tmp_path_factory.mktemp("web-api") / "data").start()
    try:
        with httpx.Client(base_url=server.url, timeout=30) as http:
            job = submit(http, shared_geometries()["naca0012-euler"]).json()
            job = wait_finished(http, job["id"])
            assert job["status"] == "succeeded", job
            yield http, job
    finally:
        server.stop()


def _view_box(svg: bytes) -> tuple[float, float, float, float]:
    panel = ET.fromstring(svg).find(f"{SVG}svg[@id='mesh']")
    x0, minus_y1, width, height = map(float, panel.get("viewBox").split())
    return x0, -minus_y1 - height, x0 + width, -minus_y1


def test_preview_of_a_job_is_an_svg_zoomable_onto_a_curve(finished_job):
    http, job = finished_job
    url = f"/v1/mesh-jobs/{job['id']}/preview.svg"
    full = http.get(url)
    assert full.status_code == 200
    assert full.headers["content-type"] == "image/svg+xml"
    assert _policy(full)["default-src"] == ["'none'"]
    root = ET.fromstring(full.content)
    assert root.get("data-color-by") == "max_angle"
    assert f"{job['result']['triangles']} triangles" in "".join(root.itertext())
    fx0, fy0, fx1, fy1 = _view_box(full.content)
    assert fx1 - fx0 > 40  # the far field's diameter is 41 chords

    zoomed = http.get(url, params={"zoom": "aerofoil", "color_by": "min_angle"})
    assert zoomed.status_code == 200
    zx0, zy0, zx1, zy1 = _view_box(zoomed.content)
    assert zx0 < 0 and zx1 > 1 and zy0 < -0.06 and zy1 > 0.06  # the whole chord, thickness
    assert zx1 - zx0 < 2
    assert ET.fromstring(zoomed.content).get("data-color-by") == "min_angle"
    assert zoomed.headers["etag"] != full.headers["etag"]

    box = http.get(url, params={"zoom": "0.9,-0.05,1.1,0.05"})
    bx0, _, bx1, _ = _view_box(box.content)
    assert (bx0, bx1) == pytest.approx((0.9, 1.1))


def test_preview_refuses_unknown_curves_and_measures(finished_job):
    http, job = finished_job
    url = f"/v1/mesh-jobs/{job['id']}/preview.svg"
    unknown = http.get(url, params={"zoom": "flap"})
    assert unknown.status_code == 422
    body = unknown.json()
    assert body["type"] == "/problems/request-invalid" and "flap" in body["detail"]
    assert body["errors"][0]["name"] == "zoom"
    assert http.get(url, params={"color_by": "beauty"}).status_code == 422
    assert http.get("/v1/mesh-jobs/AAAAAAAAAAAAAAAAAAAAAA/preview.svg").status_code == 404
