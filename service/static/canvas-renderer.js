// Canvas 2D mesh renderer, for browsers without WebGL 2.
//
// A full drawing culls the cells outside the view, fills the rest with one path per colour
// bin, paints cells smaller than a pixel and a half as the pixel they fall in, and outlines
// cells big enough for their edges to show. That takes up to a second for 10^6 cells, so
// while the view moves the last drawing is shown moved and scaled instead (`quick`) once a
// full drawing is seen to be slow (`lastCost`), and the viewer asks for a full drawing when
// the view rests.

// Cells at least this high on screen (CSS pixels) get outlines of these opacities.
const OUTLINE_HEIGHTS = [3, 5, 8];
const OUTLINE_ALPHAS = [0.12, 0.25, 0.4];

export class CanvasRenderer {
  constructor(canvas) {
    this.kind = "2d";
    this.canvas = canvas;
    this.context = canvas.getContext("2d", { alpha: false });
    this.snapshot = document.createElement("canvas");
    this.snapshotView = null;
    this.points = null;
    this.lastCost = 0;
  }

  setMesh(points, triangles) {
    this.points = points;
    this.triangles = triangles;
    this.snapshotView = null;
  }

  setBins(bins, colours) {
    this.bins = bins;
    this.colours = colours.map(([r, g, b]) => `rgb(${Math.round(255 * r)} ${Math.round(255 * g)} ${Math.round(255 * b)})`);
    this.snapshotView = null;
  }

  clear() {
    this.points = null;
    this.snapshotView = null;
  }

  /** Whether `quick` can stand in for a full drawing of `view`. */
  canQuick(view) {
    return Boolean(this.snapshotView && this.snapshotView.dpr === view.dpr);
  }

  /** The last full drawing, moved and scaled to `view`. */
  quick(view) {
    const ctx = this.context;
    const from = this.snapshotView;
    const k = view.scale / from.scale;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, this.canvas.width, this.canvas.height);
    // Where the old drawing's top left corner lands in the new view, in device pixels.
    const left = ((from.cx - from.width / 2 / from.scale - view.cx) * view.scale + view.width / 2) * view.dpr;
    const top = (view.height / 2 - (from.cy + from.height / 2 / from.scale - view.cy) * view.scale) * view.dpr;
    ctx.drawImage(this.snapshot, left, top, this.snapshot.width * k, this.snapshot.height * k);
  }

  draw(view, { edges = 1 } = {}) {
    const start = performance.now();
    this.paint(view, edges);
    this.lastCost = performance.now() - start;
  }

  paint(view, edges) {
    const ctx = this.context;
    const { dpr } = view;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, this.canvas.width, this.canvas.height);
    if (!this.points || !this.bins) return;
    const scale = view.scale * dpr;
    const ox = view.width / 2 * dpr - view.cx * scale;
    const oy = view.height / 2 * dpr + view.cy * scale;
    const width = this.canvas.width, height = this.canvas.height;
    const bins = this.colours.length;
    const fills = Array.from({ length: bins }, () => new Path2D());
    const pixels = Array.from({ length: bins }, () => new Path2D());
    const outlines = OUTLINE_HEIGHTS.map(() => new Path2D());
    const p = this.points, t = this.triangles, cellBins = this.bins;
    const pixelSize = 1.5 * dpr;
    for (let c = 0, m = t.length / 3; c < m; c++) {
      const a = 2 * t[3 * c], b = 2 * t[3 * c + 1], d = 2 * t[3 * c + 2];
      const x0 = ox + p[a] * scale, y0 = oy - p[a + 1] * scale;
      const x1 = ox + p[b] * scale, y1 = oy - p[b + 1] * scale;
      const x2 = ox + p[d] * scale, y2 = oy - p[d + 1] * scale;
      const xmin = Math.min(x0, x1, x2), xmax = Math.max(x0, x1, x2);
      const ymin = Math.min(y0, y1, y2), ymax = Math.max(y0, y1, y2);
      if (xmax < 0 || ymax < 0 || xmin > width || ymin > height) continue;
      const bin = cellBins[c];
      const size = Math.max(xmax - xmin, ymax - ymin);
      if (size < pixelSize) {
        pixels[bin].rect(Math.floor((x0 + x1 + x2) / 3), Math.floor((y0 + y1 + y2) / 3), Math.ceil(pixelSize), Math.ceil(pixelSize));
        continue;
      }
      const fill = fills[bin];
      fill.moveTo(x0, y0);
      fill.lineTo(x1, y1);
      fill.lineTo(x2, y2);
      fill.closePath();
      if (edges > 0 && size >= OUTLINE_HEIGHTS[0] * dpr) {
        // Edges darken with the cell's height on screen, so thin cells (stretched layers) and
        // crowds of small ones do not merge into dark bands.
        const twiceArea = Math.abs((x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0));
        const longest = Math.sqrt(Math.max((x1 - x0) ** 2 + (y1 - y0) ** 2, (x2 - x1) ** 2 + (y2 - y1) ** 2,
          (x0 - x2) ** 2 + (y0 - y2) ** 2));
        const height = twiceArea / longest / dpr;
        let level = -1;
        while (level + 1 < OUTLINE_HEIGHTS.length && height >= OUTLINE_HEIGHTS[level + 1]) level++;
        if (level >= 0) {
          const outline = outlines[level];
          outline.moveTo(x0, y0);
          outline.lineTo(x1, y1);
          outline.lineTo(x2, y2);
          outline.closePath();
        }
      }
    }
    ctx.lineJoin = "round";
    for (let bin = 0; bin < bins; bin++) {
      ctx.fillStyle = this.colours[bin];
      ctx.strokeStyle = this.colours[bin];
      ctx.lineWidth = 0.6 * dpr;
      // A stroke of the fill colour closes the seams anti-aliasing leaves between cells.
      ctx.fill(fills[bin]);
      ctx.stroke(fills[bin]);
      ctx.fill(pixels[bin]);
    }
    ctx.lineWidth = 0.6 * dpr;
    outlines.forEach((path, level) => {
      ctx.strokeStyle = `rgba(30, 30, 30, ${OUTLINE_ALPHAS[level] * edges})`;
      ctx.stroke(path);
    });
    this.snapshot.width = width;
    this.snapshot.height = height;
    this.snapshot.getContext("2d").drawImage(this.canvas, 0, 0);
    this.snapshotView = { ...view };
  }
}
