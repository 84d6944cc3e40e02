// Web Worker: turns a downloaded frod.mesh/1 document into typed arrays and per-cell
// measures, off the main thread (a 10^6-triangle document is ~60 MB of JSON).
//
// In:  {id, buffer: ArrayBuffer of the JSON text}
// Out: {id, type: "progress", stage} ... then {id, type: "mesh", mesh} or {id, type: "error",
//      message}. Every array of `mesh` is transferred, not copied.

import { cellMeasures } from "./measures.js";

function decode(buffer) {
  const document = JSON.parse(new TextDecoder().decode(buffer));
  if (!document || document.format !== "frod.mesh/1") {
    throw new Error('not a frod.mesh/1 document ("format" is missing or different)');
  }
  const n = document.points.length;
  const m = document.triangles.length;
  const points = new Float64Array(2 * n);
  let xmin = Infinity, ymin = Infinity, xmax = -Infinity, ymax = -Infinity;
  for (let i = 0; i < n; i++) {
    const x = document.points[i][0], y = document.points[i][1];
    points[2 * i] = x;
    points[2 * i + 1] = y;
    if (x < xmin) xmin = x;
    if (x > xmax) xmax = x;
    if (y < ymin) ymin = y;
    if (y > ymax) ymax = y;
  }
  const triangles = new Uint32Array(3 * m);
  for (let t = 0; t < m; t++) {
    const row = document.triangles[t];
    for (let k = 0; k < 3; k++) {
      if (!(row[k] >= 0 && row[k] < n)) throw new Error(`triangle ${t} names node ${row[k]}, not one of the ${n} nodes`);
      triangles[3 * t + k] = row[k];
    }
  }
  const curves = Object.entries(document.boundaries || {}).map(([name, boundary]) => {
    const edges = new Uint32Array(2 * boundary.edges.length);
    boundary.edges.forEach((edge, i) => { edges[2 * i] = edge[0]; edges[2 * i + 1] = edge[1]; });
    return { name, kind: boundary.kind, edges };
  });
  const cellData = {};
  for (const [name, values] of Object.entries(document.cell_data || {})) {
    if (Array.isArray(values) && values.length === m) {
      cellData[name] = Float32Array.from(values, (v) => (v === null ? NaN : v));
    }
  }
  return { points, triangles, curves, cellData, info: document.info || {},
    bounds: [xmin, ymin, xmax, ymax] };
}

self.onmessage = (event) => {
  const { id, buffer } = event.data;
  try {
    self.postMessage({ id, type: "progress", stage: "reading the mesh" });
    const mesh = decode(buffer);
    self.postMessage({ id, type: "progress", stage: "measuring the cells" });
    mesh.measures = cellMeasures(mesh.points, mesh.triangles);
    const transfer = [mesh.points.buffer, mesh.triangles.buffer,
      ...mesh.curves.map((c) => c.edges.buffer),
      ...Object.values(mesh.cellData).map((a) => a.buffer),
      ...Object.values(mesh.measures).map((a) => a.buffer)];
    self.postMessage({ id, type: "mesh", mesh }, transfer);
  } catch (error) {
    self.postMessage({ id, type: "error", message: String(error && error.message || error) });
  }
};
