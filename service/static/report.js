// The quality report (GET /v1/mesh-jobs/{id}/report, made by mesher_core.quality): figures,
// the certificate (the paper's bounds beside the measured values), histograms and layers;
// and the side-by-side comparison of two reports.

import { drawBars, drawHistogram } from "./charts.js";
import { formatNumber, formatShare, h } from "./dom.js";

export const SERIES_COLOURS = ["#1565c0", "#ef6c00"];

const HISTOGRAMS = [
  { key: "max_angle", title: "Maximum angle of the cells (degrees)",
    markers: (c) => [{ value: c?.bounds?.gamma, label: `γ ${formatNumber(c?.bounds?.gamma, 4)}°` }] },
  { key: "min_angle", title: "Minimum angle of the cells (degrees)",
    markers: (c) => [{ value: c?.bounds?.beta, label: `β ${formatNumber(c?.bounds?.beta, 4)}°` }] },
  { key: "area_ratio", title: "Area ratio of neighbouring cells",
    markers: (c) => [{ value: c?.bounds?.A, label: `A ${formatNumber(c?.bounds?.A, 3)}` },
      { value: c?.bounds?.B, label: `B ${formatNumber(c?.bounds?.B, 3)}` }] },
];

function table(headings, rows, attributes = {}) {
  return h("table", attributes,
    h("thead", {}, h("tr", {}, headings.map((text) => h("th", { scope: "col" }, text)))),
    h("tbody", {}, rows.map((cells) => h("tr", {}, cells.map((cell, i) =>
      (i === 0 ? h("th", { scope: "row" }, cell) : h("td", {}, cell)))))));
}

function verdict(holds, violations) {
  return h("span", { class: holds ? "pass" : "fail" },
    holds ? "✓ holds" : `✗ ${formatNumber(violations)} cell${violations === 1 ? "" : "s"}`);
}

function certificateTable(certificate) {
  const { bounds, measured, violations } = certificate;
  const slack = certificate.angle_slack ?? 0;
  const rows = [
    ["Largest angle", `γ = ${formatNumber(bounds.gamma)}° (+${slack}°)`, `${formatNumber(measured.max_angle)}°`,
      verdict(violations.gamma === 0, violations.gamma)],
    ["Smallest angle", `β = ${formatNumber(bounds.beta)}° (−${slack}°)`, `${formatNumber(measured.min_angle)}°`,
      verdict(violations.beta === 0, violations.beta)],
    ["Area ratio, case A", `A = ${formatNumber(bounds.A)}`, formatNumber(measured.max_area_ratio),
      verdict(violations.area_ratio_A === 0, violations.area_ratio_A)],
    ["Area ratio, case B", `B = ${formatNumber(bounds.B)}`, formatNumber(measured.max_area_ratio),
      verdict(violations.area_ratio_B === 0, violations.area_ratio_B)],
  ];
  return table(["", "Bound", "Measured", ""], rows, { id: "certificate", class: "certificate" });
}

/** Render one report into `container` (emptied first). */
export function renderReport(container, report) {
  container.replaceChildren();
  const { counts, angles, aspect_ratio: aspect, area_ratio: area, certificate, layers } = report;
  container.append(
    h("section", { class: "figures" },
      h("h3", {}, "Mesh"),
      table(["", ""], [
        ["Triangles", h("span", { id: "report-triangles" }, formatNumber(counts.triangles))],
        ["Nodes", formatNumber(counts.nodes)],
        ["Boundary edges", formatNumber(counts.boundary_edges)],
        ["Inverted triangles", formatNumber(counts.inverted_triangles)],
        ["Angles", `${formatNumber(angles.min)}° to ${formatNumber(angles.max)}°`],
        ["Max angle, 99th percentile", `${formatNumber(angles.max_angle_p99)}°`],
        ["Cells with an angle over 90° / 120°", `${formatShare(angles.share_max_angle_over_90)} / ${formatShare(angles.share_max_angle_over_120)}`],
        ["Aspect ratio (min, median, max)", `${formatNumber(aspect.min)}, ${formatNumber(aspect.median)}, ${formatNumber(aspect.max)}`],
        ["Neighbour area ratio (median, max)", `${formatNumber(area.median)}, ${formatNumber(area.max)}`],
        ["Neighbour pairs with a ratio over 2", formatShare(area.share_over_2)],
      ], { class: "compact" })));
  const coarse = report.coarse_faces;
  if (coarse?.count) {
    // Only the user can mend these: the mesher adds no node on a boundary.
    const listed = coarse.faces.map((f) => `${f.curve} face ${f.segment} (length ${formatNumber(f.length)}, `
      + `beside ${formatNumber(f.shortest_face_beside)}: cell ${formatNumber(f.cell_max_angle)}°)`);
    container.append(h("p", { class: "note warning", id: "coarse-faces" },
      `${formatNumber(coarse.count)} boundary face${coarse.count === 1 ? " is" : "s are"} too coarse for the mesh `,
      `around ${coarse.count === 1 ? "it" : "them"} (cells over ${coarse.angle}° under faces that are never split): `,
      `${listed.join("; ")}${coarse.count > coarse.faces.length ? "; ..." : ""}. Give these faces more points.`));
  }
  if (certificate) {
    container.append(h("section", { class: "certificate-section" },
      h("h3", {}, "Certificate"),
      h("p", { class: "note" },
        `Bounds of the Frontal Delaunay Method for spacing tolerance a = ${certificate.tolerance}, `,
        `checked over the ${formatNumber(certificate.cells)} cells the proofs cover (excluded: `,
        `${formatNumber(certificate.excluded.boundary)} touching the boundary, `,
        `${formatNumber(certificate.excluded.protected)} protected, `,
        `${formatNumber(certificate.excluded.layer)} in stretched layers).`),
      certificateTable(certificate)));
  }
  const charts = h("section", { class: "histograms" }, h("h3", {}, "Histograms"));
  container.append(charts);
  for (const spec of HISTOGRAMS) {
    const histogram = report.histograms?.[spec.key];
    if (!histogram) continue;
    const canvas = h("canvas", { id: `hist-${spec.key.replace("_", "-")}`, class: "chart", role: "img",
      "aria-label": spec.title });
    charts.append(h("figure", {}, canvas));
    drawHistogram(canvas, { title: spec.title, markers: spec.markers(certificate),
      histograms: [{ name: "", colour: SERIES_COLOURS[0], histogram }] });
  }
  if (layers) container.append(layerSection(layers));
  container.dataset.ready = "true";
}

function layerSection(layers) {
  const perLayer = layers.per_layer || [];
  const section = h("section", { class: "layers", id: "layer-report" },
    h("h3", {}, "Stretched layers"),
    h("p", { class: "note" }, `${formatNumber(layers.cells)} cells in ${perLayer.length} layers; `,
      `largest angle in the layers ${formatNumber(layers.max_angle)}°.`));
  const bare = layers.curves_without_layer || [];
  if (bare.length) {
    section.append(h("p", { class: "note warning", id: "curves-without-layer" },
      `No layer on ${bare.join(", ")}: too coarse for layers (the method reverts to isotropy at every convex corner).`));
  }
  // The report says which curves are sparse (its own threshold), not this page.
  const coverage = layers.coverage || {};
  const sparse = (layers.curves_with_sparse_layers || [])
    .filter((name) => coverage[name]).map((name) => [name, coverage[name]]);
  if (sparse.length) {
    section.append(h("p", { class: "note warning", id: "sparse-layers" },
      `Layers on only ${sparse.map(([name, c]) => `${formatNumber(c.faces_with_layer)} of ${formatNumber(c.faces)} faces of ${name}`).join(", ")}: `,
      "faces much finer than the longest wall face grow none (the first cell would be taller than they are wide)."));
  }
  if (!perLayer.length) return section;
  const aspectChart = h("canvas", { class: "chart", id: "layers-aspect", role: "img",
    "aria-label": "Median aspect ratio per layer" });
  const growthChart = h("canvas", { class: "chart", id: "layers-growth", role: "img",
    "aria-label": "Growth ratio per layer" });
  section.append(h("figure", {}, aspectChart), h("figure", {}, growthChart),
    h("details", {}, h("summary", {}, `Figures of each of the ${perLayer.length} layers`),
      table(["Layer", "Cells", "Aspect ratio, median (min – max)", "Height, median", "Growth", "Max angle"],
      perLayer.map((l) => [String(l.layer), formatNumber(l.cells),
        `${formatNumber(l.aspect_ratio_median)} (${formatNumber(l.aspect_ratio_min)} – ${formatNumber(l.aspect_ratio_max)})`,
        formatNumber(l.height_median), l.growth_ratio === null ? "–" : formatNumber(l.growth_ratio),
        `${formatNumber(l.max_angle)}°`]), { class: "compact" })));
  const labels = perLayer.map((l) => String(l.layer));
  const every = Math.max(1, Math.round(labels.length / 12));
  drawBars(aspectChart, { labels, centred: true, labelEvery: every,
    yLabel: { x: "Layer (0 at the wall)", y: "median aspect ratio" },
    series: [{ name: "aspect ratio", colour: SERIES_COLOURS[0], values: perLayer.map((l) => l.aspect_ratio_median) }],
    format: (v) => formatNumber(v, 3) });
  drawBars(growthChart, { labels, centred: true, labelEvery: every,
    yLabel: { x: "Layer (0 at the wall)", y: "height growth ratio" },
    series: [{ name: "growth", colour: SERIES_COLOURS[1], values: perLayer.map((l) => l.growth_ratio ?? NaN) }],
    format: (v) => formatNumber(v, 3) });
  return section;
}

/**
 * Two reports side by side: a table of the main figures (one column per engine) and the
 * histograms of both on the same axes.
 *
 * @param {HTMLElement} container
 * @param {{name: string, report: object, job: object}[]} entries
 */
export function renderComparison(container, entries) {
  container.replaceChildren();
  const value = (get) => entries.map((e) => {
    try {
      return get(e);
    } catch {
      return "–";
    }
  });
  const rows = [
    ["Triangles", ...value((e) => formatNumber(e.report.counts.triangles))],
    ["Nodes", ...value((e) => formatNumber(e.report.counts.nodes))],
    ["Mesher time", ...value((e) => `${formatNumber(e.job.result.mesher_s, 3)} s`)],
    ["Smallest angle", ...value((e) => `${formatNumber(e.report.angles.min)}°`)],
    ["Largest angle", ...value((e) => `${formatNumber(e.report.angles.max)}°`)],
    ["Max angle, 99th percentile", ...value((e) => `${formatNumber(e.report.angles.max_angle_p99)}°`)],
    ["Cells with an angle over 90°", ...value((e) => formatShare(e.report.angles.share_max_angle_over_90))],
    ["Neighbour area ratio, max", ...value((e) => formatNumber(e.report.area_ratio.max))],
    ["Pairs with an area ratio over 2", ...value((e) => formatShare(e.report.area_ratio.share_over_2))],
    ["Certificate: largest angle ≤ γ", ...value((e) => (e.report.certificate.gamma_holds ? "✓ holds" : `✗ ${e.report.certificate.violations.gamma} cells`))],
  ];
  container.append(table(["", ...entries.map((e) => e.name)], rows, { class: "compact comparison", id: "comparison-table" }));
  const charts = h("div", { class: "histograms" });
  container.append(charts);
  for (const spec of HISTOGRAMS) {
    if (!entries.every((e) => e.report.histograms?.[spec.key])) continue;
    const canvas = h("canvas", { class: "chart", role: "img", "aria-label": spec.title });
    charts.append(h("figure", {}, canvas));
    drawHistogram(canvas, { title: spec.title, markers: spec.markers(entries[0].report.certificate),
      histograms: entries.map((e, i) => ({ name: e.name, colour: SERIES_COLOURS[i % 2], histogram: e.report.histograms[spec.key] })) });
  }
}
