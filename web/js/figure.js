// Figures for papers: a chart, or the whole grid, as SVG (vector) or PNG (2×), with title, axis labels with units,
// ticks, the legend and the marks (±ε band, settling times, t_tr). Drawn from the charts' own state (scales, ticks,
// data, series styles), so the figure is what the screen shows at the current zoom, without the screen's clutter.

const FONT = 'DejaVu Sans, Helvetica, Arial, sans-serif';
const W = 640;
const H = 400;
const M = { left: 78, right: 18, top: 38, bottom: 54 };
const LEGEND_ROW = 18;

const esc = (s) => String(s).replace(/&/g, '&amp;').replace(/</g, '&lt;').replace(/>/g, '&gt;').replace(/"/g, '&quot;');
const num = (v) => (Math.round(v * 100) / 100).toString();

/** The y transform of a uPlot scale (linear, log10 or asinh), as uPlot applies it. */
function yTransform(sc) {
  if (sc.distr === 3) return (v) => (v > 0 ? Math.log10(v) : NaN);
  if (sc.distr === 4) { const k = sc.asinh || 1; return (v) => Math.asinh(v / k); }
  return (v) => v;
}

/**
 * One chart as an SVG fragment of size w × h at (0, 0): `u` is the uPlot instance, `rec` the grid's record of it
 * (title, y label, marks), `items` the runs in drawing order.
 */
function chartFragment(u, rec, items, w, h) {
  const shown = u.series.map((s, i) => ({ s, i, color: s._stroke ?? (typeof s.stroke === 'function' ? s.stroke(u, i) : s.stroke) }))
    .filter(({ s, i }) => i > 0 && s.show);
  const legendRows = Math.ceil(shown.filter(({ s }) => s.inLegend !== false).length / 2);
  const plot = { x: M.left, y: M.top, w: w - M.left - M.right, h: h - M.top - M.bottom - legendRows * LEGEND_ROW };
  const xs = u.scales.x;
  const ys = u.scales.y;
  const fy = yTransform(ys);
  const y0 = fy(ys.min);
  const y1 = fy(ys.max);
  const px = (t) => plot.x + ((t - xs.min) / (xs.max - xs.min)) * plot.w;
  const py = (v) => plot.y + plot.h - ((fy(v) - y0) / (y1 - y0)) * plot.h;
  const out = [];
  out.push(`<text x="${w / 2}" y="20" text-anchor="middle" font-size="14" font-weight="600">${esc(rec.title)}</text>`);
  // Grid and ticks from the chart's own axes.
  const ticks = (axis) => (axis._splits ?? []).map((v, k) => [v, axis._values?.[k]]).filter(([v, l]) => v !== null && l !== null && l !== '' && l !== undefined);
  for (const [v, label] of ticks(u.axes[0])) {
    if (v < xs.min || v > xs.max) continue;
    const x = num(px(v));
    out.push(`<line x1="${x}" y1="${plot.y}" x2="${x}" y2="${plot.y + plot.h}" stroke="#e5e5e5" stroke-width="1"/>`);
    out.push(`<text x="${x}" y="${plot.y + plot.h + 16}" text-anchor="middle" font-size="11">${esc(label)}</text>`);
  }
  for (const [v, label] of ticks(u.axes[1])) {
    if (v < ys.min || v > ys.max) continue;
    const y = num(py(v));
    out.push(`<line x1="${plot.x}" y1="${y}" x2="${plot.x + plot.w}" y2="${y}" stroke="#e5e5e5" stroke-width="1"/>`);
    out.push(`<text x="${plot.x - 6}" y="${y}" text-anchor="end" dominant-baseline="middle" font-size="11">${esc(label)}</text>`);
  }
  out.push(`<rect x="${plot.x}" y="${plot.y}" width="${plot.w}" height="${plot.h}" fill="none" stroke="#444" stroke-width="1"/>`);
  out.push(`<text x="${plot.x + plot.w / 2}" y="${plot.y + plot.h + 36}" text-anchor="middle" font-size="12">t [s]</text>`);
  out.push(`<text transform="translate(18 ${plot.y + plot.h / 2}) rotate(-90)" text-anchor="middle" font-size="12">${esc(rec.yLabel)}</text>`);
  const clipId = `clip${Math.random().toString(36).slice(2, 9)}`;
  out.push(`<clipPath id="${clipId}"><rect x="${plot.x}" y="${plot.y}" width="${plot.w}" height="${plot.h}"/></clipPath>`);
  out.push(`<g clip-path="url(#${clipId})">`);
  // Marks: the ±ε band, the settling times, t_tr.
  const marks = JSON.parse(rec.card.dataset.marks || '{"band":[],"settling":[],"transient":[]}');
  for (const b of marks.band) {
    const top = py(b.eps);
    const bottom = ys.distr === 3 ? plot.y + plot.h : py(-b.eps);
    out.push(`<rect x="${plot.x}" y="${num(Math.min(top, bottom))}" width="${plot.w}" height="${num(Math.abs(bottom - top))}" fill="#009E73" fill-opacity="0.1"/>`);
    for (const y of ys.distr === 3 ? [top] : [top, bottom]) out.push(`<line x1="${plot.x}" y1="${num(y)}" x2="${plot.x + plot.w}" y2="${num(y)}" stroke="#007a59" stroke-dasharray="4 3"/>`);
  }
  for (const m of marks.settling) {
    const it = items.find((x) => x.id === m.id);
    const x = num(px(m.t));
    out.push(`<line x1="${x}" y1="${plot.y}" x2="${x}" y2="${plot.y + plot.h}" stroke="${it?.color ?? '#000'}" stroke-width="1.5" stroke-dasharray="2 2"/>`);
  }
  for (const m of marks.transient) {
    const x = num(px(m.t));
    out.push(`<line x1="${x}" y1="${plot.y}" x2="${x}" y2="${plot.y + plot.h}" stroke="#6c757d" stroke-dasharray="6 3 1 3"/>`);
    out.push(`<text x="${num(px(m.t) + 3)}" y="${plot.y + 12}" font-size="11" fill="#6c757d">t_tr</text>`);
  }
  // Bands (uPlot's `bands`: the fill between an upper and a lower series, as the percentile bands of a study).
  const t = u.data[0];
  for (const band of u.bands ?? []) {
    const [hi, lo] = band.series;
    if (!u.series[hi]?.show || !u.series[lo]?.show) continue;
    const upper = [];
    const lower = [];
    for (let k = 0; k < t.length; k++) {
      const a = u.data[hi][k];
      const b = u.data[lo][k];
      if (a === null || a === undefined || b === null || b === undefined || t[k] < xs.min || t[k] > xs.max) continue;
      const Ya = py(a);
      const Yb = py(b);
      if (!Number.isFinite(Ya) || !Number.isFinite(Yb)) continue;
      upper.push(`${num(px(t[k]))},${num(Ya)}`);
      lower.push(`${num(px(t[k]))},${num(Yb)}`);
    }
    const fill = typeof band.fill === 'function' ? band.fill(u, u.bands.indexOf(band)) : band.fill;
    if (upper.length && fill) out.push(`<polygon fill="${esc(fill)}" stroke="none" points="${[...upper, ...lower.reverse()].join(' ')}"/>`);
  }
  // Series: every sample in view, reduced per horizontal pixel to its first, minimum, maximum and last value, so a
  // chattering signal keeps its envelope and the file stays small.
  for (const { s, i, color } of shown) {
    const yv = u.data[i];
    const pts = [];
    let col = null;
    let bucket = [];
    const flush = () => {
      if (!bucket.length) return;
      const byY = [...bucket].sort((a, b) => a[1] - b[1]);
      const keep = new Set([bucket[0], byY[0], byY[byY.length - 1], bucket[bucket.length - 1]]);
      for (const p of bucket) if (keep.has(p)) pts.push(p);
      bucket = [];
    };
    for (let k = 0; k < t.length; k++) {
      const v = yv[k];
      if (v === null || v === undefined || t[k] < xs.min - (xs.max - xs.min) * 0.01 || t[k] > xs.max + (xs.max - xs.min) * 0.01) continue;
      const X = px(t[k]);
      const Y = py(v);
      if (!Number.isFinite(Y)) continue;
      const c = Math.round(X);
      if (c !== col) { flush(); col = c; }
      bucket.push([X, Y]);
    }
    flush();
    if (!pts.length) continue;
    const dash = s.dash?.length ? ` stroke-dasharray="${s.dash.join(' ')}"` : '';
    out.push(`<polyline fill="none" stroke="${color}" stroke-width="${s.width ?? 1.5}" stroke-linejoin="round"${dash} points="${pts.map(([X, Y]) => `${num(X)},${num(Y)}`).join(' ')}"/>`);
  }
  out.push('</g>');
  // Legend: a line sample in each series' colour and dash, two per row, runs in overlay order (as on screen).
  const n = items.length;
  // Series marked `inLegend: false` (a band's edges) are drawn but not listed.
  const listed = shown.filter(({ s }) => s.inLegend !== false);
  const legend = [...listed.filter(({ i }) => i <= n).reverse(), ...listed.filter(({ i }) => i > n)];
  legend.forEach(({ s, color }, k) => {
    const row = Math.floor(k / 2);
    const colX = plot.x + (k % 2) * (plot.w / 2);
    const y = h - legendRows * LEGEND_ROW + row * LEGEND_ROW + 2;
    const dash = s.dash?.length ? ` stroke-dasharray="${s.dash.join(' ')}"` : '';
    out.push(`<line x1="${colX}" y1="${y}" x2="${colX + 26}" y2="${y}" stroke="${color}" stroke-width="2"${dash}/>`);
    out.push(`<text x="${colX + 32}" y="${y}" dominant-baseline="middle" font-size="11">${esc(s.label)}</text>`);
  });
  return out.join('\n');
}

/** An SVG document of the charts at `indices` of `grid` (a ChartGrid), in `cols` columns, with an overall title. */
export function figureSvg(grid, indices, { title = '', cols = 2 } = {}) {
  const n = indices.length;
  const c = Math.min(cols, n);
  const rows = Math.ceil(n / c);
  const head = title ? 34 : 0;
  const width = c * W;
  const height = head + rows * H;
  const items = grid.drawOrder();
  const parts = [`<svg xmlns="http://www.w3.org/2000/svg" width="${width}" height="${height}" viewBox="0 0 ${width} ${height}" font-family="${FONT}" fill="#111">`,
    `<rect width="${width}" height="${height}" fill="#fff"/>`];
  if (title) parts.push(`<text x="${width / 2}" y="23" text-anchor="middle" font-size="17" font-weight="700">${esc(title)}</text>`);
  indices.forEach((idx, k) => {
    const x = (k % c) * W;
    const y = head + Math.floor(k / c) * H;
    parts.push(`<g transform="translate(${x} ${y})" data-chart="${esc(grid.cards[idx].q.key)}-${grid.cards[idx].j}">`);
    parts.push(chartFragment(grid.charts[idx], grid.cards[idx], items, W, H));
    parts.push('</g>');
  });
  parts.push('</svg>');
  return { svg: `${parts.join('\n')}\n`, width, height };
}

/** Renders an SVG document to a PNG blob at `scale` × its size. */
export async function svgToPng({ svg, width, height }, scale = 2) {
  const url = URL.createObjectURL(new Blob([svg], { type: 'image/svg+xml' }));
  try {
    const img = new Image();
    img.decoding = 'sync';
    await new Promise((resolve, reject) => { img.onload = resolve; img.onerror = () => reject(new Error('the SVG did not render')); img.src = url; });
    const canvas = document.createElement('canvas');
    canvas.width = Math.round(width * scale);
    canvas.height = Math.round(height * scale);
    const ctx = canvas.getContext('2d');
    ctx.setTransform(scale, 0, 0, scale, 0, 0);
    ctx.drawImage(img, 0, 0, width, height);
    return await new Promise((resolve) => canvas.toBlob(resolve, 'image/png'));
  } finally {
    URL.revokeObjectURL(url);
  }
}
