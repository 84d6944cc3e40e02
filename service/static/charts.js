// Bar charts on canvas: the report's histograms (one or two meshes side by side) and the
// per-layer figures. Bars show shares of the cells, so meshes of different sizes compare.

const FONT = "12px system-ui, sans-serif";
const SMALL_FONT = "10px system-ui, sans-serif";

// Charts are drawn again whenever their canvas changes size, which also draws those made
// while their panel was hidden (no size yet) once it is shown.
const resized = new ResizeObserver((entries) => {
  for (const { target } of entries) if (target.clientWidth && target.chartPainter) target.chartPainter();
});

function keepDrawn(canvas, paint) {
  canvas.chartPainter = paint;
  resized.observe(canvas);
  if (canvas.clientWidth) paint();
}

/** Size the canvas's drawing buffer to its CSS box; returns the 2D context and the CSS size. */
function prepare(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const width = canvas.clientWidth, height = canvas.clientHeight;
  canvas.width = Math.round(width * dpr);
  canvas.height = Math.round(height * dpr);
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.clearRect(0, 0, width, height);
  return { ctx, width, height };
}

function niceStep(maximum, ticks) {
  const raw = maximum / ticks;
  const power = 10 ** Math.floor(Math.log10(raw));
  const unit = [1, 2, 2.5, 5, 10].find((m) => m * power >= raw) * power;
  return unit;
}

/**
 * Grouped bar chart.
 *
 * @param {HTMLCanvasElement} canvas
 * @param {object} chart
 * @param {string[]} chart.labels - one per group of bars (x axis)
 * @param {{name: string, values: number[], colour: string}[]} chart.series
 * @param {string} chart.yLabel
 * @param {(v: number) => string} [chart.format] - y tick labels
 * @param {{at: number, label: string}[]} [chart.markers] - vertical lines, at fractional
 *   group positions (0 = left edge of the first group)
 * @param {number} [chart.labelEvery] - label every n-th group only
 * @param {boolean} [chart.centred] - labels under the middle of their group (categories)
 *   rather than at its left edge (bin edges)
 */
export function drawBars(canvas, chart) {
  keepDrawn(canvas, () => paintBars(canvas, chart));
}

function paintBars(canvas, { labels, series, yLabel, format = (v) => String(v), markers = [], labelEvery = 1, centred = false }) {
  const { ctx, width, height } = prepare(canvas);
  const left = 48, right = 10, top = series.length > 1 ? 24 : 10, bottom = 34;
  const plotWidth = width - left - right, plotHeight = height - top - bottom;
  const maximum = Math.max(1e-12, ...series.flatMap((s) => s.values.filter(Number.isFinite)));
  const step = niceStep(maximum, 4);
  const yMax = Math.ceil(maximum / step) * step;
  const y = (v) => top + plotHeight * (1 - v / yMax);
  ctx.font = SMALL_FONT;
  ctx.fillStyle = "#555";
  ctx.strokeStyle = "#e3e3e3";
  ctx.lineWidth = 1;
  ctx.textAlign = "right";
  ctx.textBaseline = "middle";
  for (let v = 0; v <= yMax + step / 2; v += step) {
    ctx.beginPath();
    ctx.moveTo(left, Math.round(y(v)) + 0.5);
    ctx.lineTo(width - right, Math.round(y(v)) + 0.5);
    ctx.stroke();
    ctx.fillText(format(v), left - 4, y(v));
  }
  const group = plotWidth / Math.max(labels.length, 1);
  const barWidth = Math.max(1, (group * 0.84) / series.length);
  series.forEach((s, k) => {
    ctx.fillStyle = s.colour;
    s.values.forEach((v, i) => {
      if (!Number.isFinite(v) || v <= 0) return;
      const x = left + i * group + group * 0.08 + k * barWidth;
      ctx.fillRect(x, y(v), barWidth, top + plotHeight - y(v));
    });
  });
  ctx.strokeStyle = "#444";
  ctx.beginPath();
  ctx.moveTo(left, top + plotHeight + 0.5);
  ctx.lineTo(width - right, top + plotHeight + 0.5);
  ctx.stroke();
  ctx.fillStyle = "#333";
  ctx.textAlign = "center";
  ctx.textBaseline = "top";
  labels.forEach((label, i) => {
    if (i % labelEvery === 0) ctx.fillText(label, left + (i + (centred ? 0.5 : 0)) * group, top + plotHeight + 4);
  });
  ctx.font = FONT;
  ctx.fillText(yLabel.x || "", left + plotWidth / 2, height - 14);
  for (const marker of markers) {
    const x = left + marker.at * group;
    if (x < left || x > width - right) continue;
    ctx.strokeStyle = "#c62828";
    ctx.setLineDash([4, 3]);
    ctx.beginPath();
    ctx.moveTo(x, top);
    ctx.lineTo(x, top + plotHeight);
    ctx.stroke();
    ctx.setLineDash([]);
    ctx.fillStyle = "#c62828";
    ctx.textAlign = x > width - 80 ? "right" : "left";
    ctx.textBaseline = "top";
    ctx.font = SMALL_FONT;
    ctx.fillText(marker.label, x + (ctx.textAlign === "left" ? 3 : -3), top + 2);
  }
  if (series.length > 1) {
    ctx.font = SMALL_FONT;
    ctx.textBaseline = "middle";
    ctx.textAlign = "left";
    let x = left;
    for (const s of series) {
      ctx.fillStyle = s.colour;
      ctx.fillRect(x, 8, 10, 10);
      ctx.fillStyle = "#333";
      ctx.fillText(s.name, x + 14, 13);
      x += 24 + ctx.measureText(s.name).width;
    }
  }
  ctx.save();
  ctx.translate(11, top + plotHeight / 2);
  ctx.rotate(-Math.PI / 2);
  ctx.font = SMALL_FONT;
  ctx.fillStyle = "#555";
  ctx.textAlign = "center";
  ctx.fillText(yLabel.y || "", 0, 0);
  ctx.restore();
}

/**
 * A histogram of the quality report ({bin_edges, counts, overflow?}) for one or more meshes,
 * as the share of cells in each bin; `markers` are values on the x axis (a bound).
 */
export function drawHistogram(canvas, { title, histograms, markers = [] }) {
  const edges = histograms[0].histogram.bin_edges;
  const withOverflow = histograms.some((h) => h.histogram.overflow !== undefined);
  const labels = edges.slice(0, -1).map((e) => String(+e.toFixed(2)));
  if (withOverflow) labels.push(`≥${+edges[edges.length - 1].toFixed(2)}`);
  const series = histograms.map(({ name, colour, histogram }) => {
    const counts = [...histogram.counts, ...(withOverflow ? [histogram.overflow || 0] : [])];
    const total = counts.reduce((a, b) => a + b, 0) || 1;
    return { name, colour, values: counts.map((c) => (100 * c) / total) };
  });
  const binWidth = edges[1] - edges[0];
  drawBars(canvas, {
    labels, series, yLabel: { x: title, y: "% of cells" },
    format: (v) => `${+v.toFixed(1)}`,
    labelEvery: Math.max(1, Math.round(labels.length / 9)),
    markers: markers.filter((m) => Number.isFinite(m.value)).map((m) => ({
      at: (m.value - edges[0]) / binWidth, label: m.label })),
  });
}
