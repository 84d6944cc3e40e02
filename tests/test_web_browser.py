"""The web front end in a real headless Chromium (Debian's), driven by Playwright.

The service runs on loopback in a subprocess (``service_conftest_helpers.ServiceProcess``).
Every wait is on page state (attributes the page sets when a step is done), with generous
timeouts; nothing sleeps. Screenshots of the mesh, report, comparison and error views are kept
in ``test-artifacts/web/``. The page's strict Content-Security-Policy stays on: a test fails
if the browser reports a violation or a script error.
"""

from __future__ import annotations

import base64
import copy
import json
import re
import signal
from pathlib import Path

import httpx
import numpy as np
import pytest
from mesher_core.io import read_json_mesh
from mesher_core.io._svg import _SCALES as SVG_SCALES
from mesher_core.io._svg import _cell_values as svg_cell_values

from service_conftest_helpers import (TEST_HOOK, ServiceProcess, mesher_missing,
                                      shared_geometries, square_geometry)

CHROMIUM = Path("/usr/bin/chromium")
playwright_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
expect = playwright_api.expect

pytestmark = [
    pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium (make browser)"),
    pytest.mark.skipif(bool(mesher_missing()), reason=str(mesher_missing())),
]

ARTIFACTS = Path(__file__).resolve().parents[1] / "test-artifacts" / "web"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update",
                 "--disable-sync"]
TIMEOUT_MS = 45_000
API_KEY = "open-sesame"
GEOMETRIES = shared_geometries()
expect.set_options(timeout=TIMEOUT_MS)


@pytest.fixture(scope="module")
def servers(tmp_path_factory):
    """The page's own server, and a second one on another origin that needs an API key and
    lets the first one's pages call it (CORS)."""
    folder = tmp_path_factory.mktemp("web")
    # The test hook scripts slow jobs by curve name (slow_<tenths>); other jobs mesh as usual.
    home = ServiceProcess(folder / "home", FROD_MAX_CONCURRENT_JOBS="2",
                          FROD_TEST_HOOK=TEST_HOOK).start()
    try:
        remote = ServiceProcess(folder / "remote", FROD_API_KEYS=API_KEY,
                                FROD_CORS_ORIGINS=home.url).start()
    except BaseException:
        home.stop()
        raise
    yield home, remote
    remote.stop()
    home.stop()


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


class PageLog:
    """Script errors and policy violations a page reports."""

    def __init__(self, page) -> None:
        self.errors: list[str] = []
        page.on("pageerror", lambda error: self.errors.append(f"page error: {error}"))
        page.on("console", self._console)

    def _console(self, message) -> None:
        text = message.text
        if "Content Security Policy" in text or message.type == "error" and (
                "Failed to load resource" not in text):
            self.errors.append(f"console {message.type}: {text}")


@pytest.fixture()
def page(browser, servers):
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    context.set_default_timeout(TIMEOUT_MS)
    page = context.new_page()
    page.log = PageLog(page)
    yield page
    context.close()


def _api(server, key: str | None = None) -> httpx.Client:
    headers = {"Authorization": f"Bearer {key}"} if key else {}
    return httpx.Client(base_url=server.url, timeout=30, headers=headers)


def _pixels(page, png: bytes) -> dict:
    """Size, non-white pixels and distinct colours (4 bits a channel) of a PNG, decoded by the
    browser itself in a blank page (no image library needed)."""
    blank = page.context.new_page()
    try:
        return blank.evaluate("""async (data) => {
            const bytes = Uint8Array.from(atob(data), (c) => c.charCodeAt(0));
            const image = await createImageBitmap(new Blob([bytes], {type: "image/png"}));
            const canvas = new OffscreenCanvas(image.width, image.height);
            const context = canvas.getContext("2d");
            context.drawImage(image, 0, 0);
            const rgba = context.getImageData(0, 0, image.width, image.height).data;
            let nonWhite = 0, red = 0;
            const colours = new Set();
            for (let i = 0; i < rgba.length; i += 4) {
                const [r, g, b] = [rgba[i], rgba[i + 1], rgba[i + 2]];
                if (r < 245 || g < 245 || b < 245) nonWhite++;
                if (r > 190 && g < 60 && b < 60) red++;
                colours.add((r >> 4) << 8 | (g >> 4) << 4 | (b >> 4));
            }
            return {width: image.width, height: image.height, pixels: image.width * image.height,
                    nonWhite, red, colours: colours.size};
        }""", base64.b64encode(png).decode())
    finally:
        blank.close()


def _screenshot(locator, name: str) -> bytes:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    return locator.screenshot(path=str(ARTIFACTS / name))


def _mesh_example(page, url: str, example: str, engine: str = "frod") -> dict:
    """Load the page, choose an example, mesh it; returns the finished job's id and count."""
    page.goto(url)
    expect(page.locator(f"#example option[value='{example}']")).to_be_attached()
    page.select_option("#example", example)
    expect(page.locator("#geometry-summary")).to_contain_text("curves")
    page.select_option("#engine", engine)
    page.click("#submit")
    expect(page.locator("#status")).to_have_attribute("data-state", "succeeded")
    count = int(page.get_attribute("#triangle-count", "data-count"))
    # Wait until the mesh itself is on screen, not only announced.
    expect(page.locator("#mesh-view")).to_have_attribute("data-painted-triangles", str(count))
    return {"job": page.get_attribute("#status", "data-job"), "triangles": count}


def test_mesh_an_example_and_inspect_it(page, servers, gmsh_api, tmp_path):
    home, _ = servers
    shown = _mesh_example(page, home.url, "naca0012-euler")
    with _api(home) as api:
        report = api.get(f"/v1/mesh-jobs/{shown['job']}/report").json()
        job = api.get(f"/v1/mesh-jobs/{shown['job']}").json()
    assert shown["triangles"] == report["counts"]["triangles"] == job["result"]["triangles"]
    assert page.text_content("#triangle-count") == f"{report['counts']['triangles']:,}"
    assert page.text_content("#node-count") == f"{report['counts']['nodes']:,}"
    view = page.locator("#mesh-view")
    assert view.get_attribute("data-renderer") in ("webgl2", "2d")

    pixels = _pixels(page, _screenshot(view, "mesh-view.png"))
    # The far field disc fills about half the view; cells come in several colours plus edges.
    assert pixels["nonWhite"] > 0.3 * pixels["pixels"], pixels
    assert pixels["colours"] >= 8, pixels

    # Zoom to the body: the view changes and is drawn again, still with the mesh on it.
    drawn = view.get_attribute("data-drawn")
    page.click("#zoom-to button[data-curve='aerofoil']")
    expect(view).not_to_have_attribute("data-drawn", drawn)
    zoomed = _pixels(page, _screenshot(view, "mesh-view-aerofoil.png"))
    assert zoomed["nonWhite"] > 0.5 * zoomed["pixels"], zoomed
    # Mouse wheel and drag move the view (each move is a new drawing).
    box = view.bounding_box()
    drawn = view.get_attribute("data-drawn")
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.wheel(0, -400)
    expect(view).not_to_have_attribute("data-drawn", drawn)
    drawn = view.get_attribute("data-drawn")
    page.mouse.down()
    page.mouse.move(box["x"] + box["width"] / 2 + 120, box["y"] + box["height"] / 2 + 40, steps=4)
    page.mouse.up()
    expect(view).not_to_have_attribute("data-drawn", drawn)

    # Each colouring: the legend counts the cells the page measured itself (in its worker)
    # in each bin; they are the counts of mesher_core's own measures in the same bins.
    page.click("#fit")
    with _api(home) as api:
        mesh = read_json_mesh(api.get(f"/v1/mesh-jobs/{shown['job']}/mesh",
                                      params={"format": "json"}).content)
    for measure in ("min_angle", "area_ratio", "aspect_ratio", "max_angle"):
        page.select_option("#color-by", measure)
        expect(page.locator("#legend h4")).to_have_text(SVG_SCALES[measure].title)
        expect(view).to_have_attribute("data-colour-by", measure)
        shown_counts = [int(c) for c in page.locator("#legend li").evaluate_all(
            "(items) => items.map((item) => item.dataset.count)")]
        expected = np.bincount(SVG_SCALES[measure].bins(svg_cell_values(mesh, measure)),
                               minlength=9)
        # Values within float32 rounding of a bin edge may fall on either side of it.
        assert np.abs(np.array(shown_counts) - expected).sum() <= 2, (measure, shown_counts,
                                                                       expected.tolist())
    shares = [float(s.rstrip(" %")) for s in page.locator("#legend .share").all_text_contents()]
    assert len(shares) == 9 and sum(shares) == pytest.approx(100, abs=1)

    # The report: certificate bounds beside the measured values, histograms drawn.
    page.click("#tab-report")
    expect(page.locator("#report")).to_have_attribute("data-ready", "true")
    expect(page.locator("#report-triangles")).to_have_text(f"{report['counts']['triangles']:,}")
    certificate = page.locator("#certificate tbody tr")
    expect(certificate).to_have_count(4)
    gamma = report["certificate"]["bounds"]["gamma"]
    assert f"{gamma:.4g}" in certificate.nth(0).text_content()
    assert f"{report['certificate']['measured']['max_angle']:.4g}" in (
        certificate.nth(0).text_content())
    chart = _pixels(page, page.locator("#hist-max-angle").screenshot())
    assert chart["nonWhite"] > 0.02 * chart["pixels"], chart
    _screenshot(page.locator("#panel-report"), "report-view.png")

    # Download the Gmsh file: Gmsh reads it back, with the same triangles and the curve names.
    page.click("#tab-mesh")
    with page.expect_download() as download:
        page.click("#downloads button[data-format='msh41']")
    target = tmp_path / download.value.suggested_filename
    download.value.save_as(target)
    assert target.suffix == ".msh"
    signal.signal(signal.SIGPIPE, signal.SIG_IGN)  # gmsh resets it; keep pipe errors errors
    gmsh_api.open(str(target))
    types, _, nodes = gmsh_api.model.mesh.getElements(2)
    assert list(types) == [2] and len(nodes[0]) // 3 == report["counts"]["triangles"]
    names = {gmsh_api.model.getPhysicalName(d, t) for d, t in gmsh_api.model.getPhysicalGroups()}
    assert {"aerofoil", "farfield"} <= names
    assert page.log.errors == []


def _crossing_geometry() -> dict:
    document = copy.deepcopy(GEOMETRIES["square-hole"])
    for curve in document["curves"]:
        if curve["name"] == "hole":
            curve["points"] = [[x + 0.55, y] for x, y in curve["points"]]
    return document


def _load_file(page, url: str, name: str, document: dict, summary: str) -> None:
    """Load the page and choose ``document`` as a file, as a user would; the geometry's
    summary must name ``summary``."""
    page.goto(url)
    page.set_input_files("#geometry-file", files=[{
        "name": name, "mimeType": "application/json", "buffer": json.dumps(document).encode()}])
    expect(page.locator("#geometry-summary")).to_contain_text(summary)


def test_a_bad_geometry_shows_the_problem_at_its_curve_and_point(page, servers):
    home, _ = servers
    document = _crossing_geometry()
    with _api(home) as api:
        problem = api.post("/v1/mesh-jobs", content=json.dumps(document),
                           headers={"Content-Type": "application/json"}).json()
    assert problem["curve"] == "hole"
    _load_file(page, home.url, "crossing.json", document, "outer, hole")
    page.click("#submit")
    expect(page.locator("#error")).to_be_visible()
    expect(page.locator("#status")).to_have_attribute("data-state", "error")
    expect(page.locator("#error-title")).to_have_text(problem["title"])
    expect(page.locator("#error-detail")).to_have_text(problem["detail"])
    expect(page.locator("#error-curve")).to_have_text("hole")
    expect(page.locator("#error-point")).to_have_text(str(problem["point"]))
    view = page.locator("#mesh-view")
    expect(view).to_have_attribute("data-highlight-curve", "hole")
    expect(view).to_have_attribute("data-painted-triangles", "0")
    pixels = _pixels(page, _screenshot(page.locator(".layout"), "error-view.png"))
    assert pixels["red"] > 200, "the curve at fault is drawn in red"
    # Fixing the JSON and meshing again clears the error.
    page.click("#json-details summary")
    page.fill("#geometry-json", json.dumps(GEOMETRIES["square-hole"]))
    page.click("#submit")
    expect(page.locator("#status")).to_have_attribute("data-state", "succeeded")
    expect(page.locator("#error")).to_be_hidden()
    expect(view).to_have_attribute("data-highlight-curve", "")
    assert page.log.errors == []


def test_the_report_names_boundary_faces_too_coarse_for_the_mesh(page, servers):
    home, _ = servers
    # A channel whose straight walls are one face each, around a fine cylinder.
    path = Path(__file__).parent / "data" / "geometries" / "channel-two-point-walls.json"
    _load_file(page, home.url, "channel.json", json.loads(path.read_text()), "bottom")
    page.click("#submit")
    expect(page.locator("#status")).to_have_attribute("data-state", "succeeded")
    with _api(home) as api:
        report = api.get(f"/v1/mesh-jobs/{page.get_attribute('#status', 'data-job')}/report").json()
    assert {f["curve"] for f in report["coarse_faces"]["faces"]} == {"bottom", "top"}
    page.click("#tab-report")
    expect(page.locator("#report")).to_have_attribute("data-ready", "true")
    warning = page.locator("#coarse-faces")
    expect(warning).to_be_visible()
    expect(warning).to_contain_text("bottom face 0")
    expect(warning).to_contain_text("top face 0")
    assert page.log.errors == []


def test_the_report_names_walls_the_layers_mostly_missed(page, servers):
    home, _ = servers
    # Faces alternating 20x in length at aspect ratio 10: the fine ones grow no layer.
    path = Path(__file__).parent / "data" / "geometries" / "square-alternating-x20.json"
    document = {**json.loads(path.read_text()),
                "layers": {"thickness": 0.05, "max_aspect_ratio": 10}}
    _load_file(page, home.url, "square.json", document, "body")
    page.click("#submit")
    expect(page.locator("#status")).to_have_attribute("data-state", "succeeded")
    with _api(home) as api:
        report = api.get(f"/v1/mesh-jobs/{page.get_attribute('#status', 'data-job')}/report").json()
    cover = report["layers"]["coverage"]["body"]
    assert cover["share"] < 0.5 and report["layers"]["curves_with_sparse_layers"] == ["body"]
    page.click("#tab-report")
    expect(page.locator("#report")).to_have_attribute("data-ready", "true")
    warning = page.locator("#sparse-layers")
    expect(warning).to_be_visible()
    expect(warning).to_contain_text(f"{cover['faces_with_layer']} of 210 faces of body")
    assert page.log.errors == []


def test_one_click_comparison_with_triangle(page, servers):
    home, _ = servers
    _mesh_example(page, home.url, "three-element-euler")
    page.click("#compare")
    panel = page.locator("#panel-compare")
    expect(panel).to_be_visible()
    expect(panel).to_have_attribute("data-state", "succeeded")
    right = page.locator("#compare-right-title")
    with _api(home) as api:
        other = api.get(f"/v1/mesh-jobs/{right.get_attribute('data-job')}").json()
    assert other["engine"] == "triangle" and other["status"] == "succeeded"
    assert int(right.get_attribute("data-count")) == other["result"]["triangles"]
    expect(page.locator("#compare-right")).to_have_attribute(
        "data-painted-triangles", str(other["result"]["triangles"]))
    headings = page.locator("#comparison-table thead th").all_text_contents()
    assert headings[1:] == ["frod", "triangle"]
    _screenshot(panel, "comparison-view.png")
    for side in ("#compare-left", "#compare-right"):
        pixels = _pixels(page, page.locator(side).screenshot())
        assert pixels["nonWhite"] > 0.2 * pixels["pixels"], (side, pixels)
    assert page.log.errors == []


def test_another_origin_with_an_api_key(page, servers):
    home, remote = servers
    page.goto(f"{home.url}/?api={remote.url}")
    expect(page.locator("#api-origin")).to_have_text(remote.url)
    expect(page.locator("#examples-note")).to_contain_text("API key")
    page.fill("#api-key", API_KEY)
    page.press("#api-key", "Enter")
    expect(page.locator("#example option[value='naca0012-euler']")).to_be_attached()
    stored = page.evaluate("(origins) => origins.map((o) => sessionStorage.getItem("
                           "'frod.apiKey ' + o))", [remote.url, home.url])
    assert stored == [API_KEY, None], "the key is kept for the remote origin only"
    page.select_option("#example", "naca0012-euler")
    expect(page.locator("#geometry-summary")).to_contain_text("aerofoil")
    # The form's parameters go into the submitted geometry.
    page.fill("#tolerance", "0.8")
    page.click("#submit")
    expect(page.locator("#status")).to_have_attribute("data-state", "succeeded")
    job_id = page.get_attribute("#status", "data-job")
    with _api(remote, API_KEY) as api:
        report = api.get(f"/v1/mesh-jobs/{job_id}/report").json()
    assert report["certificate"]["tolerance"] == 0.8
    with _api(home) as api:
        assert api.get(f"/v1/mesh-jobs/{job_id}").status_code == 404, "meshed remotely"
    assert int(page.get_attribute("#triangle-count", "data-count")) == (
        report["counts"]["triangles"])
    # Downloads from the other origin go through fetch with the key.
    with page.expect_download() as download:
        page.click("#downloads button[data-format='json']")
    mesh = json.loads(Path(download.value.path()).read_text())
    assert mesh["format"] == "frod.mesh/1"
    assert len(mesh["triangles"]) == report["counts"]["triangles"]
    assert page.log.errors == []


def test_canvas_2d_fallback_draws_the_mesh(page, servers):
    home, _ = servers
    _mesh_example(page, f"{home.url}/?renderer=2d", "three-element-ns")
    layers = GEOMETRIES["three-element-ns"]["layers"]
    expect(page.locator("#layers")).to_be_checked()
    assert float(page.input_value("#thickness")) == layers["thickness"]
    assert float(page.input_value("#max-aspect-ratio")) == layers["max_aspect_ratio"]
    view = page.locator("#mesh-view")
    assert view.get_attribute("data-renderer") == "2d"
    drawn = view.get_attribute("data-drawn")
    page.click("#zoom-to button[data-curve='main']")
    expect(view).not_to_have_attribute("data-drawn", drawn)
    expect(view).to_have_attribute("data-frame", "full")
    pixels = _pixels(page, _screenshot(view, "mesh-view-2d-layers.png"))
    assert pixels["nonWhite"] > 0.5 * pixels["pixels"] and pixels["colours"] >= 8, pixels
    # While the wheel turns the last drawing is shown scaled; a full drawing follows.
    box = view.bounding_box()
    page.mouse.move(box["x"] + box["width"] * 0.7, box["y"] + box["height"] / 2)
    drawn = view.get_attribute("data-drawn")
    page.mouse.wheel(0, -300)
    expect(view).not_to_have_attribute("data-drawn", drawn)
    expect(view).to_have_attribute("data-frame", "full")
    page.click("#tab-report")
    expect(page.locator("#layer-report")).to_be_visible()
    expect(page.locator("#layers-aspect")).to_be_visible()
    assert page.log.errors == []



def test_progress_of_a_running_job_shows_live(page, servers):
    home, _ = servers
    # A curve named slow_15 makes the job report scripted rows for 1.5 s before meshing.
    document = square_geometry("outer", "slow_15")
    page.goto(home.url)
    page.click("#json-details summary")
    page.fill("#geometry-json", json.dumps(document))
    page.click("#submit")
    expect(page.locator("#status")).to_have_attribute("data-state", "running")
    expect(page.locator("#status-text")).to_contain_text(re.compile(r"scripted, \d+ rows"))
    expect(page.locator("#cancel")).to_be_visible()
    expect(page.locator("#progress")).to_be_visible()
    expect(page.locator("#status")).to_have_attribute("data-state", "succeeded")
    expect(page.locator("#progress")).to_be_hidden()
    assert page.log.errors == []
