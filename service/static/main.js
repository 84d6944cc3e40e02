// The page: choose or give a geometry, mesh it, follow the job, look at the mesh and its
// quality, compare with the other engine, download the files.
//
// URL parameters: ?api=<origin> talks to the API of another origin (CORS must allow this
// page there); ?renderer=2d draws with Canvas 2D even where WebGL 2 works.

import { Api, ApiError } from "./api.js";
import { formatNumber, h } from "./dom.js";
import { applyForm, boundaryOf, fillForm, locatePointer, parseGeometry, syncLayerFields } from "./geometry.js";
import { MEASURES, SCALES, binColour, formatEdge } from "./measures.js";
import { renderComparison, renderReport } from "./report.js";
import { MeshViewer } from "./viewer.js";

const params = new URLSearchParams(location.search);
const api = new Api(params.get("api") || "");
const rendererChoice = params.get("renderer") === "2d" ? "2d" : "auto";
const $ = (id) => document.getElementById(id);
const TERMINAL = ["succeeded", "failed", "canceled"];
const FORMAT_LABELS = { msh41: "Gmsh 4.1", msh22: "Gmsh 2.2", vtu: "VTK .vtu", vtk: "VTK legacy",
  json: "JSON", openfoam: "OpenFOAM", su2: "SU2" };

/** A job that ended without a mesh; `problem` is the job's error document. */
class JobFailed extends Error {
  constructor(job) {
    super(job.error?.detail || `The job ${job.status}.`);
    this.job = job;
    this.problem = job.error || { title: `Job ${job.status}`, detail: `The job ${job.status}.` };
  }
}

const form = $("job-form");
const viewer = new MeshViewer($("mesh-view"), { renderer: rendererChoice });
const state = {
  document: null, // the geometry as given (before the form's parameters)
  run: null, // {job, mesh, report, engine, document} of the last successful run
  controller: null,
  compareViewers: null,
  typing: 0, // timer of the redraw after an edit of the JSON
  documentText: null, // the JSON text `document` was read from
};

// ---------------------------------------------------------------------- mesh decoding worker
const worker = new Worker(new URL("./mesh-worker.js", import.meta.url), { type: "module" });
const pending = new Map();
let nextRequest = 1;
worker.onmessage = ({ data }) => {
  const request = pending.get(data.id);
  if (!request) return;
  if (data.type === "progress") {
    request.onStage(data.stage);
    return;
  }
  pending.delete(data.id);
  if (data.type === "mesh") request.resolve(data.mesh);
  else request.reject(new Error(`The mesh could not be read: ${data.message}`));
};

function decodeMesh(buffer, onStage) {
  return new Promise((resolve, reject) => {
    const id = nextRequest++;
    pending.set(id, { resolve, reject, onStage });
    worker.postMessage({ id, buffer }, [buffer]);
  });
}

// ---------------------------------------------------------------------- a meshing run
/**
 * Submit, follow, fetch: resolves to {job, mesh, report}. `onStatus({state, job, progress,
 * detail})` is told each step; errors are ApiError (the request), JobFailed (the job) or
 * AbortError.
 */
async function runJob(document, engine, { onStatus, signal }) {
  // The page's own "succeeded" comes once the mesh is on screen: until then a succeeded job
  // is still "loading" here.
  const phase = (status) => (status === "succeeded" ? "loading" : status);
  onStatus({ state: "submitting" });
  let job = await api.submit(document, engine);
  onStatus({ state: phase(job.status), job, detail: "fetching the mesh" });
  if (!TERMINAL.includes(job.status)) {
    await api.follow(job.links.events, (name, data) => {
      if (name === "status") {
        job = data;
        onStatus({ state: phase(job.status), job, progress: job.progress, detail: "fetching the mesh" });
      } else if (name === "progress") {
        onStatus({ state: "running", job, progress: data });
      }
    }, { signal });
    job = await api.json(job.links.self, { signal });
  }
  if (job.status !== "succeeded") throw new JobFailed(job);
  onStatus({ state: "loading", job, detail: "downloading the mesh" });
  const [buffer, report] = await Promise.all([
    api.download(job.links.mesh.json, { signal, onProgress: (received, total) => {
      const share = total ? ` ${Math.round((100 * received) / total)} %` : "";
      onStatus({ state: "loading", job, detail: `downloading the mesh${share}` });
    } }),
    api.json(job.links.report, { signal }),
  ]);
  const mesh = await decodeMesh(buffer, (stage) => onStatus({ state: "loading", job, detail: stage }));
  return { job, mesh, report };
}

function describeProgress({ state: phase, job, progress, detail }) {
  if (phase === "submitting") return "Submitting…";
  if (phase === "queued") return "Queued…";
  if (phase === "loading") return `Meshed: ${detail}…`;
  if (phase === "running") {
    const p = progress || job?.progress || {};
    const parts = [p.stage, p.rows ? `${formatNumber(p.rows)} rows` : null,
      p.nodes ? `${formatNumber(p.nodes)} nodes` : null,
      p.triangles ? `${formatNumber(p.triangles)} triangles` : null].filter(Boolean);
    return `Meshing${parts.length ? `: ${parts.join(", ")}` : "…"}`;
  }
  return phase;
}

// ---------------------------------------------------------------------- the status and errors
let startedAt = 0;

function showStatus(update) {
  const status = $("status");
  status.dataset.state = update.state;
  if (update.job) status.dataset.job = update.job.id;
  $("status-text").textContent = describeProgress(update);
  const busy = !TERMINAL.includes(update.state) && update.state !== "idle" && update.state !== "error";
  $("progress").hidden = !busy;
  $("cancel").hidden = !(update.job && ["queued", "running"].includes(update.state));
  const seconds = ((performance.now() - startedAt) / 1000).toFixed(1);
  $("progress-text").textContent = busy ? `${seconds} s` : "";
}

function clearError() {
  $("error").hidden = true;
  viewer.setHighlight(null);
}

/** Show an error as the problem document says it, and point at the curve and point. */
function showError(error, document) {
  const problem = error.problem || { title: "Error", detail: error.message };
  const status = $("status");
  status.dataset.state = error instanceof JobFailed ? error.job.status : "error";
  $("status-text").textContent = error instanceof JobFailed ? `The job ${error.job.status}.` : "Not meshed.";
  $("progress").hidden = true;
  $("cancel").hidden = true;
  $("progress-text").textContent = "";
  $("error").hidden = false;
  $("error-title").textContent = problem.title || "Error";
  $("error-detail").textContent = problem.detail || "";
  const located = document ? locatePointer(document, problem.pointer) : {};
  const curve = problem.curve ?? located.curve;
  const point = problem.point ?? located.point;
  $("error-where").hidden = curve === undefined || curve === null;
  $("error-curve").textContent = curve ?? "";
  $("error-point-part").hidden = point === undefined || point === null;
  $("error-point").textContent = point ?? "";
  $("error-pointer").textContent = problem.pointer ? ` (${problem.pointer})` : "";
  // The list adds something only when there is more than the one error already said.
  const others = (problem.errors || []).length > 1 ? problem.errors : [];
  $("error-list").replaceChildren(...others.map((e) => h("li", {}, e.pointer ? `${e.pointer}: ` : "", e.detail)));
  if (error instanceof ApiError && error.status === 401) $("api-key").focus();
  if (curve !== undefined && curve !== null) {
    viewer.setHighlight({ curve, point: point ?? undefined });
    viewer.zoomToCurve(curve);
  }
}

// ---------------------------------------------------------------------- geometry input
function prettyJson(document) {
  // One point per line: readable, and still short for a few hundred points.
  return JSON.stringify(document, null, 1).replace(/\[\s+(-?[\d.eE+-]+),\s+(-?[\d.eE+-]+)\s+\]/g, "[$1, $2]");
}

/**
 * Make `document` the geometry: draw it, and fill the form from it unless `fill` is false
 * (the form then keeps what the user typed into it).
 */
function setDocument(document, { text, fill = true } = {}) {
  state.document = document;
  if (text !== undefined) $("geometry-json").value = text;
  state.documentText = $("geometry-json").value;
  if (fill) fillForm(form, document);
  const { curves, bounds } = boundaryOf(document);
  viewer.setBoundary(curves, bounds);
  showCurves(viewer.curves);
  const points = curves.reduce((sum, c) => sum + c.points.length / 2, 0);
  $("geometry-summary").textContent = curves.length
    ? `${curves.length} curves (${curves.map((c) => c.name).join(", ")}), ${formatNumber(points)} points`
    : "No drawable curves.";
  clearError();
}

async function loadExamples() {
  const select = $("example");
  const note = $("examples-note");
  try {
    const { items } = await api.json("/v1/examples");
    select.replaceChildren(h("option", { value: "" }, "Choose an example…"),
      ...items.map((item) => h("option", { value: item.name },
        `${item.name} (${formatNumber(item.points)} points${item.layers ? ", layers" : ""})`)));
    note.hidden = true;
  } catch (error) {
    note.hidden = false;
    note.textContent = error instanceof ApiError && error.status === 401
      ? "This server needs an API key: enter it above." : `Examples unavailable: ${error.message}`;
  }
}

async function loadExample(name) {
  if (!name) return;
  try {
    const document = await api.json(`/v1/examples/${encodeURIComponent(name)}`);
    setDocument(document, { text: prettyJson(document) });
  } catch (error) {
    showError(error, null);
  }
}

// ---------------------------------------------------------------------- results
function currentScale() {
  return SCALES[$("color-by").value];
}

function showLegend(counts) {
  const scale = currentScale();
  const total = counts ? counts.reduce((a, b) => a + b, 0) || 1 : 1;
  $("legend").replaceChildren(h("h4", {}, scale.title),
    h("ol", {}, scale.edges.slice(0, -1).map((low, i) => h("li", { dataset: { count: counts ? counts[i] : "" } },
      h("span", { class: "swatch", dataset: { colour: binColour(scale, i) } }),
      `${formatEdge(low)} – ${formatEdge(scale.edges[i + 1])}`,
      counts ? h("span", { class: "share" }, `${((100 * counts[i]) / total).toFixed(counts[i] && counts[i] / total < 0.01 ? 2 : 0)} %`) : null))));
  // Colours are set from script: the style sheet policy allows no inline style attributes.
  for (const swatch of $("legend").querySelectorAll(".swatch")) swatch.style.background = swatch.dataset.colour;
}

function showCurves(curves) {
  $("curve-legend").replaceChildren(...curves.map((curve) => {
    const swatch = h("span", { class: "line-swatch" });
    swatch.style.background = curve.colour;
    const button = h("button", { type: "button", class: "link", title: `Zoom to ${curve.name}` }, curve.name);
    button.addEventListener("click", () => viewer.zoomToCurve(curve.name));
    return h("li", {}, swatch, button, h("span", { class: "kind" }, curve.kind));
  }));
  // Bodies (walls) get their own zoom buttons in the toolbar.
  $("zoom-to").replaceChildren(...curves.filter((c) => c.kind === "wall").map((curve) => {
    const button = h("button", { type: "button", dataset: { curve: curve.name } }, `Zoom to ${curve.name}`);
    button.addEventListener("click", () => viewer.zoomToCurve(curve.name));
    return button;
  }));
}

function showDownloads(job) {
  const buttons = Object.entries(job.links.mesh).map(([format, href]) =>
    downloadButton(FORMAT_LABELS[format] || format, href, { format }));
  const preview = () => {
    const query = new URLSearchParams({ color_by: $("color-by").value });
    return `/v1/mesh-jobs/${job.id}/preview.svg?${query}`;
  };
  buttons.push(downloadButton("SVG picture", preview, { format: "preview.svg" }));
  $("downloads").replaceChildren(...buttons);
}

function downloadButton(label, href, dataset) {
  const button = h("button", { type: "button", class: "small", dataset }, label);
  button.addEventListener("click", async () => {
    button.disabled = true;
    try {
      const url = typeof href === "function" ? href() : href;
      const response = await api.request(url);
      const disposition = response.headers.get("Content-Disposition") || "";
      const match = /filename="?([^";]+)"?/.exec(disposition);
      const name = match ? match[1] : url.split("/").pop().split("?")[0];
      const link = h("a", { href: URL.createObjectURL(await response.blob()), download: name });
      document.body.append(link);
      link.click();
      link.remove();
      setTimeout(() => URL.revokeObjectURL(link.href), 60_000);
    } catch (error) {
      showError(error, null);
    } finally {
      button.disabled = false;
    }
  });
  return button;
}

function showRun(run) {
  state.run = run;
  const { mesh, report, job } = run;
  const triangles = mesh.triangles.length / 3;
  viewer.setMesh(mesh, $("color-by").value, currentScale());
  showLegend(viewer.colourBy($("color-by").value, currentScale()));
  showCurves(viewer.curves);
  $("triangle-count").textContent = formatNumber(triangles);
  $("triangle-count").dataset.count = String(triangles);
  $("node-count").textContent = formatNumber(mesh.points.length / 2);
  showDownloads(job);
  renderReport($("report"), report);
  $("tab-report").disabled = false;
  const other = run.engine === "frod" ? "triangle" : "frod";
  $("compare").textContent = `Compare with ${other === "frod" ? "FroD" : "Triangle"}`;
  $("compare").dataset.engine = other;
  $("compare").disabled = false;
  const seconds = job.result?.mesher_s;
  showStatus({ state: "succeeded", job });
  $("status-text").textContent = `Meshed with ${job.engine}: ${formatNumber(triangles)} triangles` +
    (seconds !== undefined ? ` in ${formatNumber(seconds, 3)} s.` : ".");
}

// ---------------------------------------------------------------------- actions
async function submit(event) {
  event.preventDefault();
  // The text is read now: a redraw still pending from typing would only clear what follows.
  clearTimeout(state.typing);
  state.controller?.abort();
  const controller = new AbortController();
  state.controller = controller;
  clearError();
  let document = state.document;
  if (!document || $("geometry-json").value !== state.documentText) {
    try {
      document = parseGeometry($("geometry-json").value);
    } catch (error) {
      showError(error, null);
      return;
    }
    setDocument(document, { fill: false });
  }
  const submitted = applyForm(form, document);
  const engine = form.engine.value;
  startedAt = performance.now();
  $("submit").disabled = true;
  $("compare").disabled = true;
  $("tab-compare").disabled = true;
  try {
    const run = await runJob(submitted, engine, { onStatus: showStatus, signal: controller.signal });
    if (controller.signal.aborted) return;
    showRun({ ...run, engine, document: submitted });
  } catch (error) {
    if (error.name !== "AbortError") showError(error, submitted);
  } finally {
    if (state.controller === controller) $("submit").disabled = false;
  }
}

async function compare() {
  const run = state.run;
  if (!run) return;
  const other = $("compare").dataset.engine;
  $("compare").disabled = true;
  $("tab-compare").disabled = false;
  selectTab("compare");
  if (!state.compareViewers) {
    const left = new MeshViewer($("compare-left"), { renderer: rendererChoice });
    const right = new MeshViewer($("compare-right"), { renderer: rendererChoice });
    left.link(right);
    state.compareViewers = { left, right };
  }
  const { left, right } = state.compareViewers;
  const panel = $("panel-compare");
  panel.dataset.state = "running";
  $("compare-left-title").textContent = `${run.engine}: ${formatNumber(run.mesh.triangles.length / 3)} triangles`;
  $("compare-right-title").textContent = `${other}: meshing…`;
  left.setMesh(run.mesh, $("color-by").value, currentScale());
  right.setBoundary(boundaryOf(run.document).curves, left.bounds);
  $("comparison").replaceChildren();
  try {
    const result = await runJob(run.document, other, { signal: state.controller?.signal, onStatus: (update) => {
      $("compare-status").textContent = `${other}: ${describeProgress(update)}`;
    } });
    right.setMesh(result.mesh, $("color-by").value, currentScale());
    right.setView(left.view);
    const triangles = result.mesh.triangles.length / 3;
    $("compare-right-title").textContent = `${other}: ${formatNumber(triangles)} triangles`;
    $("compare-right-title").dataset.count = String(triangles);
    $("compare-right-title").dataset.job = result.job.id;
    $("compare-status").textContent = "Same geometry, same colours; pan and zoom move both views.";
    renderComparison($("comparison"), [{ name: run.engine, report: run.report, job: run.job },
      { name: other, report: result.report, job: result.job }]);
    panel.dataset.state = "succeeded";
  } catch (error) {
    if (error.name === "AbortError") return;
    panel.dataset.state = "failed";
    const problem = error.problem || { detail: error.message };
    $("compare-status").textContent = `${other} failed: ${problem.detail || problem.title}`;
  } finally {
    $("compare").disabled = false;
  }
}

function selectTab(name) {
  for (const tab of ["mesh", "report", "compare"]) {
    $(`tab-${tab}`).setAttribute("aria-selected", String(tab === name));
    $(`panel-${tab}`).hidden = tab !== name;
  }
}

function recolour() {
  const measure = $("color-by").value;
  showLegend(viewer.colourBy(measure, currentScale()));
  if (state.compareViewers) {
    state.compareViewers.left.colourBy(measure, currentScale());
    state.compareViewers.right.colourBy(measure, currentScale());
  }
}

// ---------------------------------------------------------------------- wiring
function start() {
  $("api-origin").textContent = api.origin || location.origin;
  $("api-key").value = api.key;
  const saveKey = () => {
    api.key = $("api-key").value.trim();
    loadExamples();
  };
  $("api-key").addEventListener("change", saveKey);
  $("key-form").addEventListener("submit", (event) => {
    event.preventDefault();
    saveKey();
  });
  $("color-by").replaceChildren(...MEASURES.map((m) => h("option", { value: m }, SCALES[m].title)));
  $("color-by").addEventListener("change", recolour);
  $("show-edges").addEventListener("change", () => {
    viewer.showEdges = $("show-edges").checked;
    viewer.redraw({ full: true });
  });
  $("fit").addEventListener("click", () => viewer.fit());
  $("example").addEventListener("change", () => loadExample($("example").value));
  $("geometry-file").addEventListener("change", async () => {
    const file = $("geometry-file").files[0];
    if (!file) return;
    const text = await file.text();
    try {
      setDocument(parseGeometry(text), { text });
      $("example").value = "";
    } catch (error) {
      $("geometry-json").value = text;
      showError(error, null);
    }
  });
  $("geometry-json").addEventListener("input", () => {
    clearTimeout(state.typing);
    state.typing = setTimeout(() => {
      try {
        setDocument(parseGeometry($("geometry-json").value));
      } catch {
        // Half-typed JSON: say nothing until it is submitted.
      }
    }, 400);
  });
  form.layers.addEventListener("change", () => syncLayerFields(form));
  form.addEventListener("submit", submit);
  $("cancel").addEventListener("click", async () => {
    const id = $("status").dataset.job;
    if (id) await api.request(`/v1/mesh-jobs/${id}`, { method: "DELETE" }).catch(() => {});
  });
  $("compare").addEventListener("click", compare);
  for (const tab of ["mesh", "report", "compare"]) $(`tab-${tab}`).addEventListener("click", () => selectTab(tab));
  syncLayerFields(form);
  showLegend(null);
  loadExamples();
}

start();
