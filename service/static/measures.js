// Cell quality measures and their colour scales.
//
// The bins and colours are the ones of the server's SVG preview (mesher_core/io/_svg.py):
// keep the two in step, so a picture in a report and the page agree.
// Definitions follow mesher_core's quality module: angles in degrees; aspect ratio is the
// longest edge over the height onto it (L^2 / 2A); a cell's area ratio is its largest area
// ratio to a neighbour across an edge (1 for a cell without neighbours).

/** Bin colours from good to bad. */
export const RAMP = ["#dcebf6", "#b4d5ec", "#86bddf", "#9fd39a", "#e2f09a", "#fddc84",
  "#fba85c", "#ee6040", "#b7202d"];

/** Colours of the boundary curves, in curve order (repeating). */
export const CURVE_COLOURS = ["#c2185b", "#1565c0", "#2e7d32", "#ef6c00", "#6a1b9a",
  "#00838f", "#5d4037", "#37474f"];

/**
 * How each measure is binned: bin i is [edges[i], edges[i+1]); values beyond either end go
 * to the end bins. `higherIsWorse` orders the colours.
 */
export const SCALES = {
  max_angle: { title: "Maximum angle (degrees)", edges: [60, 70, 80, 90, 100, 110, 120, 135, 150, 180], higherIsWorse: true },
  min_angle: { title: "Minimum angle (degrees)", edges: [0, 10, 20, 25, 30, 35, 40, 45, 50, 60], higherIsWorse: false },
  area_ratio: { title: "Largest area ratio to a neighbour", edges: [1, 1.2, 1.4, 1.6, 2, 2.5, 3, 4, 6, Infinity], higherIsWorse: true },
  aspect_ratio: { title: "Aspect ratio (longest edge / height)", edges: [1, 1.5, 2, 3, 5, 10, 30, 100, 300, Infinity], higherIsWorse: true },
};

export const MEASURES = Object.keys(SCALES);

/** The colour (CSS hex) of bin `index` of a scale. */
export function binColour(scale, index) {
  return scale.higherIsWorse ? RAMP[index] : RAMP[RAMP.length - 1 - index];
}

/** `#rrggbb` as three numbers in [0, 1]. */
export function rgb(hex) {
  return [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16) / 255);
}

/**
 * Bin every value: returns the bin of each cell (Uint8Array) and the number of cells per bin.
 * NaN (a degenerate cell) counts as the worst value.
 */
export function binValues(scale, values) {
  const inner = scale.edges.slice(1, -1);
  const bins = new Uint8Array(values.length);
  const counts = new Array(inner.length + 1).fill(0);
  const worst = scale.higherIsWorse ? inner.length : 0;
  for (let i = 0; i < values.length; i++) {
    const v = values[i];
    let b;
    if (Number.isNaN(v)) {
      b = worst;
    } else {
      b = 0;
      while (b < inner.length && v >= inner[b]) b++;
    }
    bins[i] = b;
    counts[b]++;
  }
  return { bins, counts };
}

/** A bin edge for a legend: "inf" for infinity, otherwise a short number. */
export function formatEdge(value) {
  return Number.isFinite(value) ? String(+value.toPrecision(4)) : "inf";
}

/**
 * Per-cell measures of a triangle mesh.
 *
 * @param {Float64Array} points - x0, y0, x1, y1, ...
 * @param {Uint32Array} triangles - i0, j0, k0, i1, ...
 * @returns {{max_angle: Float32Array, min_angle: Float32Array, aspect_ratio: Float32Array,
 *            area_ratio: Float32Array}}
 */
export function cellMeasures(points, triangles) {
  const m = triangles.length / 3;
  const maxAngle = new Float32Array(m);
  const minAngle = new Float32Array(m);
  const aspect = new Float32Array(m);
  const areas = new Float64Array(m);
  const toDegrees = 180 / Math.PI;
  for (let t = 0; t < m; t++) {
    const a = 2 * triangles[3 * t], b = 2 * triangles[3 * t + 1], c = 2 * triangles[3 * t + 2];
    // Edge k runs from corner k to corner k + 1; the angle opposite edge k is at corner k + 2.
    const e0x = points[b] - points[a], e0y = points[b + 1] - points[a + 1];
    const e1x = points[c] - points[b], e1y = points[c + 1] - points[b + 1];
    const e2x = points[a] - points[c], e2y = points[a + 1] - points[c + 1];
    const twiceArea = Math.abs(e0x * e1y - e0y * e1x);
    const l0 = e0x * e0x + e0y * e0y, l1 = e1x * e1x + e1y * e1y, l2 = e2x * e2x + e2y * e2y;
    // -(dot of the two edges at a corner) is |u||v| cos(angle); atan2(|cross|, that) stays
    // accurate near 0 and 180 degrees, unlike acos. The largest angle faces the longest edge
    // and the smallest the shortest, so two of the three angles are enough.
    const opposite0 = -(e2x * e1x + e2y * e1y), opposite1 = -(e0x * e2x + e0y * e2y);
    const opposite2 = -(e1x * e0x + e1y * e0y);
    let longest, largest, smallest;
    if (l0 >= l1 && l0 >= l2) {
      longest = l0;
      largest = opposite0;
      smallest = l1 <= l2 ? opposite1 : opposite2;
    } else if (l1 >= l2) {
      longest = l1;
      largest = opposite1;
      smallest = l0 <= l2 ? opposite0 : opposite2;
    } else {
      longest = l2;
      largest = opposite2;
      smallest = l0 <= l1 ? opposite0 : opposite1;
    }
    maxAngle[t] = Math.atan2(twiceArea, largest) * toDegrees;
    minAngle[t] = Math.atan2(twiceArea, smallest) * toDegrees;
    aspect[t] = twiceArea > 0 ? longest / twiceArea : Infinity;
    areas[t] = twiceArea;
  }
  return { max_angle: maxAngle, min_angle: minAngle, aspect_ratio: aspect,
    area_ratio: neighbourAreaRatios(triangles, areas, points.length / 2) };
}

/**
 * The largest area ratio of each cell to the cells sharing an edge with it.
 * Edges are bucketed by their smaller node (a counting sort), so the work is linear.
 */
function neighbourAreaRatios(triangles, areas, nodeCount) {
  const m = areas.length;
  const start = new Uint32Array(nodeCount + 1);
  for (let i = 0; i < 3 * m; i += 3) {
    const a = triangles[i], b = triangles[i + 1], c = triangles[i + 2];
    start[(a < b ? a : b) + 1]++;
    start[(b < c ? b : c) + 1]++;
    start[(c < a ? c : a) + 1]++;
  }
  for (let n = 0; n < nodeCount; n++) start[n + 1] += start[n];
  const cursor = start.slice(0, nodeCount);
  const other = new Uint32Array(3 * m);
  const owner = new Uint32Array(3 * m);
  const put = (p, q, t) => {
    const slot = p < q ? cursor[p]++ : cursor[q]++;
    other[slot] = p < q ? q : p;
    owner[slot] = t;
  };
  for (let t = 0; t < m; t++) {
    const a = triangles[3 * t], b = triangles[3 * t + 1], c = triangles[3 * t + 2];
    put(a, b, t);
    put(b, c, t);
    put(c, a, t);
  }
  const ratio = new Float32Array(m).fill(1);
  for (let n = 0; n < nodeCount; n++) {
    const end = start[n + 1];
    for (let i = start[n]; i < end; i++) {
      for (let j = i + 1; j < end; j++) {
        if (other[i] !== other[j]) continue;
        const a = areas[owner[i]], b = areas[owner[j]];
        const small = a < b ? a : b;
        const r = small > 0 ? (a < b ? b : a) / small : Infinity;
        if (r > ratio[owner[i]]) ratio[owner[i]] = r;
        if (r > ratio[owner[j]]) ratio[owner[j]] = r;
      }
    }
  }
  return ratio;
}
