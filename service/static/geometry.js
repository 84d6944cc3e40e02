// frod.geometry/1 documents in the page: parsing what the user gives, the parameter form,
// and the boundary curves to draw before there is a mesh.

const DEFAULT_TOLERANCE = 0.6;

/** Parse JSON text into a geometry document; throws an Error saying where it is broken. */
export function parseGeometry(text) {
  let document;
  try {
    document = JSON.parse(text);
  } catch (error) {
    throw new Error(`The geometry is not valid JSON: ${error.message}`);
  }
  if (!document || typeof document !== "object" || Array.isArray(document)) {
    throw new Error("The geometry must be a JSON object (a frod.geometry/1 document).");
  }
  return document;
}

/** Fill the parameter form from a document. */
export function fillForm(form, document) {
  const tolerance = typeof document.tolerance === "number" ? document.tolerance : DEFAULT_TOLERANCE;
  form.tolerance.value = String(tolerance);
  const layers = document.layers && typeof document.layers === "object" ? document.layers : null;
  form.layers.checked = Boolean(layers);
  if (layers) {
    if (typeof layers.thickness === "number") form.thickness.value = String(layers.thickness);
    if (typeof layers.max_aspect_ratio === "number") form.max_aspect_ratio.value = String(layers.max_aspect_ratio);
  }
  syncLayerFields(form);
}

/** Enable the layer fields only when layers are asked for. */
export function syncLayerFields(form) {
  form.thickness.disabled = !form.layers.checked;
  form.max_aspect_ratio.disabled = !form.layers.checked;
}

/**
 * The document with the form's parameters applied (a copy; the input is left alone).
 * Values are passed as typed; the server validates them and says what is wrong.
 */
export function applyForm(form, document) {
  const result = { ...document };
  const tolerance = form.tolerance.value.trim();
  if (tolerance === "") delete result.tolerance;
  else result.tolerance = Number(tolerance);
  if (form.layers.checked) {
    result.layers = { ...(document.layers || {}), thickness: Number(form.thickness.value),
      max_aspect_ratio: Number(form.max_aspect_ratio.value) };
  } else {
    delete result.layers;
  }
  return result;
}

/**
 * The curves of a document as drawable polylines: [{name, kind, closed, points: Float64Array}]
 * and their bounding box. Curves with unusable points are skipped (the server names them).
 */
export function boundaryOf(document) {
  const curves = [];
  let bounds = null;
  for (const curve of Array.isArray(document.curves) ? document.curves : []) {
    if (!curve || !Array.isArray(curve.points)) continue;
    const points = new Float64Array(2 * curve.points.length);
    let usable = true;
    curve.points.forEach((p, i) => {
      if (!Array.isArray(p) || !Number.isFinite(p[0]) || !Number.isFinite(p[1])) {
        usable = false;
        return;
      }
      points[2 * i] = p[0];
      points[2 * i + 1] = p[1];
    });
    if (!usable || curve.points.length === 0) continue;
    const kind = typeof curve.kind === "string" ? curve.kind : "boundary";
    const closed = typeof curve.closed === "boolean" ? curve.closed : kind !== "wake";
    curves.push({ name: String(curve.name), kind, closed, points });
    for (let i = 0; i < points.length; i += 2) {
      bounds = bounds
        ? [Math.min(bounds[0], points[i]), Math.min(bounds[1], points[i + 1]),
          Math.max(bounds[2], points[i]), Math.max(bounds[3], points[i + 1])]
        : [points[i], points[i + 1], points[i], points[i + 1]];
    }
  }
  return { curves, bounds };
}

/** Curve name and point index a JSON pointer like /curves/1/points/3 refers to. */
export function locatePointer(document, pointer) {
  const match = /^\/curves\/(\d+)(?:\/points\/(\d+))?/.exec(pointer || "");
  if (!match || !Array.isArray(document.curves)) return {};
  const curve = document.curves[Number(match[1])];
  return { curve: curve && curve.name, point: match[2] === undefined ? undefined : Number(match[2]) };
}
