// The mesh view: a renderer canvas (WebGL 2, or Canvas 2D without it) under an overlay
// canvas with the boundary curves, labels and highlights; pan and zoom with mouse, wheel,
// keyboard and touch (pointer events, two-finger pinch); fit to view; zoom to a curve.
//
// The view is {cx, cy, scale}: the world point at the centre and CSS pixels per world unit.

import { CanvasRenderer } from "./canvas-renderer.js";
import { GlRenderer } from "./gl-renderer.js";
import { CURVE_COLOURS, binColour, binValues, rgb } from "./measures.js";

const ZOOM_STEP = 1.25;
const FIT_MARGIN = 0.06;
const HIT_DISTANCE = 8; // pixels: how close the pointer must be to a curve to name it
const QUICK_ABOVE_MS = 25; // a full drawing slower than this is replaced by quick frames while moving
const REST_MS = 150; // the view is at rest (time for a full drawing) this long after it last moved

export class MeshViewer {
  /**
   * @param {HTMLElement} container - an element holding nothing yet; it gets the canvases.
   * @param {{renderer?: "auto"|"webgl2"|"2d", onViewChange?: Function}} options
   */
  constructor(container, { renderer = "auto", onViewChange } = {}) {
    this.container = container;
    container.classList.add("viewer");
    container.tabIndex = 0;
    this.meshCanvas = document.createElement("canvas");
    this.meshCanvas.className = "viewer-mesh";
    this.overlay = document.createElement("canvas");
    this.overlay.className = "viewer-overlay";
    this.tooltip = document.createElement("div");
    this.tooltip.className = "viewer-tooltip";
    this.tooltip.hidden = true;
    container.append(this.meshCanvas, this.overlay, this.tooltip);
    this.renderer = (renderer !== "2d" && GlRenderer.create(this.meshCanvas)) || new CanvasRenderer(this.meshCanvas);
    container.dataset.renderer = this.renderer.kind;
    this.onViewChange = onViewChange;
    this.view = { cx: 0, cy: 0, scale: 1 };
    this.curves = []; // [{name, kind, colour, polylines: [Float64Array x, y, ...]}]
    this.bounds = null;
    this.highlight = null;
    this.mesh = null;
    this.showEdges = true;
    this.pointers = new Map();
    this.frame = 0;
    this.fullDrawTimer = 0;
    this.linked = [];
    this.listen();
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
  }

  // ------------------------------------------------------------------ content
  /** Show the curves of a geometry (before there is a mesh, or when it failed). */
  setBoundary(curves, bounds) {
    this.mesh = null;
    this.renderer.clear();
    this.curves = curves.map((curve, i) => ({
      name: curve.name, kind: curve.kind, colour: CURVE_COLOURS[i % CURVE_COLOURS.length],
      polylines: [curve.closed ? closeLoop(curve.points) : curve.points],
      points: curve.points,
    }));
    this.bounds = bounds;
    this.highlight = null;
    this.container.dataset.triangles = "0";
    this.fit();
  }

  /** Show a mesh decoded by mesh-worker.js, coloured by `measure`. */
  setMesh(mesh, measure, scale) {
    this.mesh = mesh;
    this.renderer.setMesh(mesh.points, mesh.triangles);
    this.curves = mesh.curves.map((curve, i) => ({
      name: curve.name, kind: curve.kind, colour: CURVE_COLOURS[i % CURVE_COLOURS.length],
      polylines: chainEdges(mesh.points, curve.edges),
    }));
    this.bounds = mesh.bounds;
    this.highlight = null;
    this.container.dataset.triangles = String(mesh.triangles.length / 3);
    this.colourBy(measure, scale);
    this.fit();
  }

  /** Colour the cells by one of mesh.measures; returns the number of cells per bin. */
  colourBy(measure, scale) {
    if (!this.mesh) return null;
    const { bins, counts } = binValues(scale, this.mesh.measures[measure]);
    const colours = counts.map((_, i) => rgb(binColour(scale, i)));
    this.renderer.setBins(bins, colours);
    this.container.dataset.colourBy = measure;
    this.redraw();
    return counts;
  }

  /** Mark a curve (and a point of it) as the one at fault; null clears. */
  setHighlight(highlight) {
    this.highlight = highlight;
    this.container.dataset.highlightCurve = highlight?.curve ?? "";
    this.redraw();
  }

  // ------------------------------------------------------------------ view
  resize() {
    const dpr = window.devicePixelRatio || 1;
    const { clientWidth: width, clientHeight: height } = this.container;
    if (!width || !height) return;
    const previous = this.size;
    this.size = { width, height, dpr };
    for (const canvas of [this.meshCanvas, this.overlay]) {
      canvas.width = Math.round(width * dpr);
      canvas.height = Math.round(height * dpr);
    }
    if (!previous && this.bounds) this.fit();
    else this.redraw({ full: true });
  }

  /** Frame a world box [xmin, ymin, xmax, ymax] (the whole mesh by default). */
  fit(box = this.bounds) {
    if (!box || !this.size) return;
    const [xmin, ymin, xmax, ymax] = box;
    const spanX = Math.max(xmax - xmin, 1e-12), spanY = Math.max(ymax - ymin, 1e-12);
    const margin = 1 + 2 * FIT_MARGIN;
    this.setView({
      cx: (xmin + xmax) / 2, cy: (ymin + ymax) / 2,
      scale: Math.min(this.size.width / (spanX * margin), this.size.height / (spanY * margin)),
    });
  }

  /** Frame a curve by name (a body: "aerofoil", "flap"...). */
  zoomToCurve(name) {
    const curve = this.curves.find((c) => c.name === name);
    if (!curve) return;
    let box = null;
    for (const line of curve.polylines) {
      for (let i = 0; i < line.length; i += 2) {
        box = box ? [Math.min(box[0], line[i]), Math.min(box[1], line[i + 1]), Math.max(box[2], line[i]), Math.max(box[3], line[i + 1])]
          : [line[i], line[i + 1], line[i], line[i + 1]];
      }
    }
    if (!box) return;
    // Some room around the body, so the cells next to it show.
    const pad = 0.15 * Math.max(box[2] - box[0], box[3] - box[1]);
    this.fit([box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad]);
  }

  /**
   * Zoom by `factor` keeping the world point under screen point (sx, sy) still.
   * `moving`: part of a continuous gesture (wheel, pinch), which may be drawn quickly.
   */
  zoomAt(factor, sx, sy, { moving = false } = {}) {
    const { width, height } = this.size;
    const { cx, cy, scale } = this.view;
    const wx = cx + (sx - width / 2) / scale, wy = cy - (sy - height / 2) / scale;
    const next = Math.min(Math.max(scale * factor, 1e-9), 1e12);
    this.setView({ cx: wx - (sx - width / 2) / next, cy: wy + (sy - height / 2) / next, scale: next }, { moving });
  }

  panBy(dx, dy, { moving = false } = {}) {
    const { cx, cy, scale } = this.view;
    this.setView({ cx: cx - dx / scale, cy: cy + dy / scale, scale }, { moving });
  }

  /** Show `view`; a view reached by a jump (fit, zoom to a curve) is drawn in full at once. */
  setView(view, { fromLink = false, moving = false } = {}) {
    this.view = { ...view };
    this.redraw({ full: !moving });
    if (!fromLink) {
      for (const other of this.linked) other.setView(view, { fromLink: true, moving });
      this.onViewChange?.(this.view);
    }
  }

  /** Keep another viewer's view the same as this one's (both ways). */
  link(other) {
    if (!this.linked.includes(other)) this.linked.push(other);
    if (!other.linked.includes(this)) other.linked.push(this);
  }

  screenToWorld(sx, sy) {
    const { width, height } = this.size;
    return [this.view.cx + (sx - width / 2) / this.view.scale, this.view.cy - (sy - height / 2) / this.view.scale];
  }

  worldToScreen(x, y) {
    const { width, height } = this.size;
    return [(x - this.view.cx) * this.view.scale + width / 2, height / 2 - (y - this.view.cy) * this.view.scale];
  }

  // ------------------------------------------------------------------ drawing
  /** Draw at the next animation frame (a quick frame while moving, if full ones are slow). */
  redraw({ full = false } = {}) {
    if (!this.size) return;
    this.wantFull = this.wantFull || full;
    if (this.frame) return;
    this.frame = requestAnimationFrame(() => {
      this.frame = 0;
      this.paint();
    });
  }

  paint() {
    const view = { ...this.view, ...this.size };
    const renderer = this.renderer;
    // Quick frames only while the view moves, and only when full drawings are slow.
    const quick = this.mesh && !this.wantFull && renderer.lastCost > QUICK_ABOVE_MS && renderer.canQuick(view);
    clearTimeout(this.fullDrawTimer);
    if (quick) {
      renderer.quick(view);
      this.fullDrawTimer = setTimeout(() => this.redraw({ full: true }), REST_MS);
    } else {
      renderer.draw(view, { edges: this.showEdges ? 1 : 0 });
    }
    this.container.dataset.frame = quick ? "quick" : "full";
    this.wantFull = false;
    this.paintOverlay();
    // What is on screen, for tests and tools that wait for a drawing to be done.
    this.container.dataset.drawn = String(Number(this.container.dataset.drawn || 0) + 1);
    this.container.dataset.paintedTriangles = this.mesh ? String(this.mesh.triangles.length / 3) : "0";
  }

  paintOverlay() {
    const ctx = this.overlay.getContext("2d");
    const { width, height, dpr } = this.size;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.clearRect(0, 0, this.overlay.width, this.overlay.height);
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.lineJoin = "round";
    ctx.lineCap = "round";
    const { cx, cy, scale } = this.view;
    const ox = width / 2 - cx * scale, oy = height / 2 + cy * scale;
    const trace = (line) => {
      ctx.moveTo(ox + line[0] * scale, oy - line[1] * scale);
      for (let i = 2; i < line.length; i += 2) ctx.lineTo(ox + line[i] * scale, oy - line[i + 1] * scale);
    };
    for (const curve of this.curves) {
      const atFault = this.highlight && this.highlight.curve === curve.name;
      ctx.beginPath();
      curve.polylines.forEach(trace);
      // A white halo keeps every curve legible over any cell colour.
      ctx.strokeStyle = "rgba(255, 255, 255, 0.9)";
      ctx.lineWidth = atFault ? 8 : 4;
      ctx.stroke();
      ctx.strokeStyle = atFault ? "#d50000" : curve.colour;
      ctx.lineWidth = atFault ? 4 : 2;
      ctx.setLineDash(atFault ? [10, 6] : []);
      ctx.stroke();
      ctx.setLineDash([]);
    }
    const highlight = this.highlight;
    if (highlight?.curve !== undefined && highlight.point !== undefined) {
      const curve = this.curves.find((c) => c.name === highlight.curve);
      const source = curve && (curve.points || curve.polylines[0]);
      if (source && 2 * highlight.point + 1 < source.length) {
        const [sx, sy] = this.worldToScreen(source[2 * highlight.point], source[2 * highlight.point + 1]);
        ctx.beginPath();
        ctx.arc(sx, sy, 9, 0, 2 * Math.PI);
        ctx.lineWidth = 3;
        ctx.strokeStyle = "#d50000";
        ctx.stroke();
        ctx.font = "bold 13px system-ui, sans-serif";
        const label = `${highlight.curve}, point ${highlight.point}`;
        ctx.lineWidth = 4;
        ctx.strokeStyle = "#fff";
        ctx.strokeText(label, sx + 13, sy - 11);
        ctx.fillStyle = "#b00000";
        ctx.fillText(label, sx + 13, sy - 11);
      }
    }
  }

  // ------------------------------------------------------------------ input
  listen() {
    const el = this.container;
    el.addEventListener("wheel", (event) => {
      event.preventDefault();
      const rect = el.getBoundingClientRect();
      // Trackpads send many small deltas, wheels few large ones: scale by the delta.
      const factor = Math.exp(-event.deltaY * (event.deltaMode === 1 ? 0.05 : 0.0015));
      this.zoomAt(factor, event.clientX - rect.left, event.clientY - rect.top, { moving: true });
    }, { passive: false });
    el.addEventListener("pointerdown", (event) => {
      el.setPointerCapture(event.pointerId);
      this.pointers.set(event.pointerId, this.local(event));
      this.tooltip.hidden = true;
    });
    el.addEventListener("pointermove", (event) => {
      const here = this.local(event);
      const before = this.pointers.get(event.pointerId);
      if (!before) {
        if (event.pointerType === "mouse") this.nameCurveAt(here);
        return;
      }
      if (this.pointers.size === 1) {
        this.panBy(here[0] - before[0], here[1] - before[1], { moving: true });
      } else if (this.pointers.size === 2) {
        // Pinch: zoom by the change of the fingers' distance about their midpoint, and pan
        // by the midpoint's motion.
        const [otherId] = [...this.pointers.keys()].filter((id) => id !== event.pointerId);
        const other = this.pointers.get(otherId);
        const oldDistance = Math.hypot(before[0] - other[0], before[1] - other[1]);
        const newDistance = Math.hypot(here[0] - other[0], here[1] - other[1]);
        const mid = [(here[0] + other[0]) / 2, (here[1] + other[1]) / 2];
        this.panBy((here[0] - before[0]) / 2, (here[1] - before[1]) / 2, { moving: true });
        if (oldDistance > 0) this.zoomAt(newDistance / oldDistance, mid[0], mid[1], { moving: true });
      }
      this.pointers.set(event.pointerId, here);
    });
    const release = (event) => {
      this.pointers.delete(event.pointerId);
      if (this.pointers.size === 0) this.redraw({ full: true });
    };
    el.addEventListener("pointerup", release);
    el.addEventListener("pointercancel", release);
    el.addEventListener("pointerleave", () => { this.tooltip.hidden = true; });
    el.addEventListener("dblclick", (event) => {
      const [sx, sy] = this.local(event);
      this.zoomAt(event.shiftKey ? 1 / 2 : 2, sx, sy);
    });
    el.addEventListener("keydown", (event) => {
      const { width, height } = this.size;
      const actions = {
        "+": () => this.zoomAt(ZOOM_STEP, width / 2, height / 2),
        "=": () => this.zoomAt(ZOOM_STEP, width / 2, height / 2),
        "-": () => this.zoomAt(1 / ZOOM_STEP, width / 2, height / 2),
        "0": () => this.fit(),
        ArrowLeft: () => this.panBy(width / 10, 0),
        ArrowRight: () => this.panBy(-width / 10, 0),
        ArrowUp: () => this.panBy(0, height / 10),
        ArrowDown: () => this.panBy(0, -height / 10),
      };
      if (actions[event.key]) {
        event.preventDefault();
        actions[event.key]();
      }
    });
  }

  local(event) {
    const rect = this.container.getBoundingClientRect();
    return [event.clientX - rect.left, event.clientY - rect.top];
  }

  /** Show the name of the curve under the mouse, if one is within a few pixels. */
  nameCurveAt([sx, sy]) {
    let best = null, bestDistance = HIT_DISTANCE;
    const [wx, wy] = this.screenToWorld(sx, sy);
    for (const curve of this.curves) {
      for (const line of curve.polylines) {
        for (let i = 0; i + 3 < line.length; i += 2) {
          const d = segmentDistance(wx, wy, line[i], line[i + 1], line[i + 2], line[i + 3]) * this.view.scale;
          if (d < bestDistance) {
            bestDistance = d;
            best = curve;
          }
        }
      }
    }
    this.tooltip.hidden = !best;
    if (best) {
      this.tooltip.textContent = `${best.name} (${best.kind})`;
      this.tooltip.style.left = `${sx + 12}px`;
      this.tooltip.style.top = `${sy + 12}px`;
    }
  }
}

function segmentDistance(px, py, ax, ay, bx, by) {
  const dx = bx - ax, dy = by - ay;
  const length2 = dx * dx + dy * dy;
  const t = length2 > 0 ? Math.min(1, Math.max(0, ((px - ax) * dx + (py - ay) * dy) / length2)) : 0;
  return Math.hypot(px - (ax + t * dx), py - (ay + t * dy));
}

function closeLoop(points) {
  const closed = new Float64Array(points.length + 2);
  closed.set(points);
  closed[points.length] = points[0];
  closed[points.length + 1] = points[1];
  return closed;
}

/** A curve's edges (node pairs) as polylines of coordinates, joined where they chain. */
function chainEdges(points, edges) {
  const lines = [];
  let current = [];
  for (let e = 0; e < edges.length; e += 2) {
    const a = edges[e], b = edges[e + 1];
    if (current.length === 0 || edges[e - 1] !== a) {
      if (current.length) lines.push(Float64Array.from(current));
      current = [points[2 * a], points[2 * a + 1]];
    }
    current.push(points[2 * b], points[2 * b + 1]);
  }
  if (current.length) lines.push(Float64Array.from(current));
  return lines;
}
