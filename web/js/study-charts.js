// A study's pictures: percentile band plots over time (uPlot bands: median line, p25–p75 and p5–p95 fills, one colour
// per variant, overlaid), box plots of a metric per cell and variant (SVG, from the summary's percentiles), and the
// heatmap of a metric's median over a 2-axis grid (a table, so it reads without the colours). The band plots expose
// the ChartGrid shape (charts, cards, drawOrder) so figure.js exports them as SVG/PNG like the other charts.

import uPlot from '../vendor/uplot/uPlot.esm.js';
import { alignTables, decadeFilter, logTickValues, restLegend, tickValues } from './charts.js';
import { controllerLabel, fmt, h, PALETTE } from './format.js';

const SUB = ['₁', '₂', '₃', '₄', '₅', '₆'];
const HEIGHT = 250;
const EXTRA = ['#009E73', '#CC79A7', '#E69F00', '#56B4E9', '#000000'];

/** Colour of variant `name` (FoFtNTSM blue, FTSMC vermilion, others the next Okabe–Ito colours). */
export function variantColor(name, index) {
  return PALETTE[name]?.[0] ?? EXTRA[index % EXTRA.length];
}

export function variantLabel(name) {
  return name === 'foftntsm' || name === 'ftsmc' ? controllerLabel(name) : String(name);
}

/** "#0072B2" + alpha in [0, 1] → "#0072B233". */
const alpha = (hex, a) => `${hex}${Math.round(a * 255).toString(16).padStart(2, '0')}`;

export const SIGNALS = [
  { key: 'abs_q_err', title: 'Tracking error', sym: (j) => `|q̄${SUB[j]}|`, unit: 'rad', log: true },
  { key: 'tau', title: 'Control torque', sym: (j) => `τ${SUB[j]}`, unit: 'N·m', log: false },
];
const PCTS = ['p50', 'p25', 'p75', 'p5', 'p95'];

export class BandGrid {
  constructor(root) {
    this.root = root;
    this.charts = [];
    this.cards = [];
    this.resizeObs = new ResizeObserver(() => this.resize());
    this.resizeObs.observe(root);
  }

  /** figure.js reads the runs of a chart in drawing order (for settling marks); a band plot has none. */
  drawOrder() { return []; }

  destroy() {
    for (const u of this.charts) u.destroy();
    this.charts = [];
    this.cards = [];
  }

  /**
   * `bands`: {signalKey: [{variant, data}]} where data is the API's bands answer {t, n, joints: [{p5, …, p95}]}.
   * One chart per signal and joint; in each, every variant's median and its two bands.
   */
  set(bands, { cellLabel = '' } = {}) {
    this.destroy();
    const grid = h('div', { class: 'chart-grid', style: { '--cols': '2' } });
    this.root.replaceChildren(grid);
    for (const sig of SIGNALS) {
      const per = bands[sig.key] ?? [];
      if (!per.length) continue;
      const joints = Math.max(...per.map((p) => p.data.joints.length));
      for (let j = 0; j < joints; j++) {
        const sym = sig.sym(j);
        const title = `${sig.title} ${sym} · joint ${j + 1}${cellLabel ? ` · ${cellLabel}` : ''}: median, p25–p75, p5–p95`;
        const tables = per.map(({ data }) => {
          const b = data.joints[j] ?? {};
          // On the log axis a zero (a bucket exactly on the reference) has no place: it is left out.
          return [data.t, ...PCTS.map((k) => (b[k] ?? []).map((v) => (sig.log && !(v > 0) ? null : v)))];
        });
        const data = alignTables(tables);
        const series = [{ label: 't', value: (u, v) => (v === null || v === undefined ? '—' : `${fmt(v)} s`) }];
        const bandOpts = [];
        per.forEach(({ variant, index, n }, k) => {
          const color = variantColor(variant, index);
          const base = 1 + k * PCTS.length;
          const name = variantLabel(variant);
          series.push({ label: `${name} median (n = ${n})`, stroke: color, width: 2, points: { show: false }, spanGaps: true, value: (u, v) => fmt(v) });
          for (const p of PCTS.slice(1)) {
            series.push({ label: `${name} ${p}`, stroke: alpha(color, 0.45), width: 0.75, points: { show: false }, spanGaps: true, inLegend: false, value: (u, v) => fmt(v) });
          }
          bandOpts.push({ series: [base + 2, base + 1], fill: alpha(color, 0.28) }, { series: [base + 4, base + 3], fill: alpha(color, 0.12) });
        });
        const cardId = `band-${sig.key}-${j}`;
        const body = h('div', { class: 'chart-body' });
        const summary = h('div', { class: 'visually-hidden chart-summary', id: `${cardId}-sum` });
        const card = h('figure', { class: 'chart-card band-card', role: 'group', 'aria-label': title, 'aria-describedby': `${cardId}-sum`,
          dataset: { signal: sig.key, joint: String(j), variants: JSON.stringify(per.map((p) => p.variant)), colors: JSON.stringify(per.map((p) => variantColor(p.variant, p.index))) } },
        h('figcaption', {}, h('span', { class: 'fig-title' }, title),
          h('span', { class: 'fig-actions' },
            h('button', { type: 'button', class: 'tiny', 'aria-label': `Export “${title}” as SVG`, onclick: () => this.onExport?.([this.cards.indexOf(rec)], 'svg') }, 'SVG'),
            h('button', { type: 'button', class: 'tiny', 'aria-label': `Export “${title}” as PNG (2×)`, onclick: () => this.onExport?.([this.cards.indexOf(rec)], 'png') }, 'PNG'))),
        body, summary);
        grid.append(card);
        const yLabel = `${sym}${sig.unit ? ` [${sig.unit}]` : ''}${sig.log ? ' (log)' : ''}`;
        const rec = { q: { key: sig.key }, j, card, body, summary, title, yLabel };
        const axis = { stroke: '#495057', font: '11px system-ui, sans-serif', labelFont: '600 12px system-ui, sans-serif',
          grid: { stroke: '#e9ecef', width: 1 }, ticks: { stroke: '#ced4da', width: 1 } };
        const u = new uPlot({
          width: Math.max(220, Math.floor(body.clientWidth || 500)), height: HEIGHT,
          cursor: { y: false, drag: { x: true, y: false } },
          scales: { x: { time: false }, y: sig.log ? { distr: 3 } : {} },
          axes: [{ ...axis, label: 't [s]', size: 36, labelSize: 18, values: tickValues },
            { ...axis, label: yLabel, size: 62, labelSize: 20,
              ...(sig.log ? { values: logTickValues, filter: decadeFilter, grid: { ...axis.grid, filter: decadeFilter }, ticks: { ...axis.ticks, filter: decadeFilter } } : { values: tickValues }) }],
          series,
          bands: bandOpts,
          legend: { live: true },
          hooks: {
            // At rest the legend shows the values at the right edge of the view, as the experiment charts do.
            setCursor: [(x) => { if (x.cursor.idx === null || x.cursor.idx === undefined) restLegend(x); }],
            draw: [(x) => { restLegend(x); card.dataset.yMin = String(x.scales.y.min); card.dataset.yMax = String(x.scales.y.max); }],
          },
        }, data, body);
        // The legend lists the medians; the band edges are drawn but not listed.
        u.root.querySelectorAll('.u-legend .u-series').forEach((row, i) => { if (series[i]?.inLegend === false) row.hidden = true; });
        this.describe(rec, per, j, sig);
        this.charts.push(u);
        this.cards.push(rec);
      }
    }
  }

  /** Text alternative: per variant, the median and the p5–p95 range at the start, the middle and the end. */
  describe(rec, per, j, sig) {
    const unit = sig.unit ? ` ${sig.unit}` : '';
    const rows = per.map(({ variant, data, n }) => {
      const b = data.joints[j] ?? {};
      const at = (i) => `${fmt(b.p50?.[i])}${unit} [${fmt(b.p5?.[i])}, ${fmt(b.p95?.[i])}]`;
      const last = data.t.length - 1;
      return h('tr', { dataset: { variant } }, h('th', { scope: 'row' }, `${variantLabel(variant)} (n = ${n})`),
        h('td', {}, at(0)), h('td', {}, at(last >> 1)), h('td', {}, at(last)));
    });
    const t = per[0]?.data.t ?? [];
    rec.summary.replaceChildren(h('p', {}, `${rec.title}; ${t.length} time buckets from t = ${fmt(t[0])} s to ${fmt(t[t.length - 1])} s.`),
      h('table', {}, h('caption', {}, `Median [p5, p95] of ${rec.title}`),
        h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'variant'), h('th', { scope: 'col' }, `t = ${fmt(t[0])} s`),
          h('th', { scope: 'col' }, `t = ${fmt(t[(t.length - 1) >> 1])} s`), h('th', { scope: 'col' }, `t = ${fmt(t[t.length - 1])} s`))),
        h('tbody', {}, rows)));
  }

  resize() {
    this.cards.forEach((c, i) => {
      const w = Math.max(220, Math.floor(c.body.clientWidth || 500));
      const u = this.charts[i];
      if (u && Math.abs(u.width - w) > 2) u.setSize({ width: w, height: HEIGHT });
    });
  }
}

/**
 * Box plots of one metric and joint: one row per cell and variant, whiskers p5–p95, box p25–p75, median line, mean
 * dot, on a shared axis (log when the values span more than two decades and are positive). `rows`: [{label, variant,
 * index, s}] where s is the summary's {n, n_valid, mean, p5, p25, median, p75, p95, min, max}.
 */
export function boxPlotSvg(rows, { title, unit }) {
  const W = 560;
  const rowH = 22;
  const M = { left: 150, right: 16, top: 8, bottom: 34 };
  const H = M.top + M.bottom + rows.length * rowH;
  const valid = rows.filter((r) => r.s && r.s.n_valid > 0);
  const lo = Math.min(...valid.map((r) => r.s.p5));
  const hi = Math.max(...valid.map((r) => r.s.p95));
  const log = lo > 0 && hi / lo > 100;
  const f = log ? Math.log10 : (v) => v;
  let a = f(lo);
  let b = f(hi);
  if (!(b > a)) { a -= 0.5; b += 0.5; }
  const pad = (b - a) * 0.05;
  a -= pad; b += pad;
  const x = (v) => M.left + ((f(v) - a) / (b - a)) * (W - M.left - M.right);
  const n2 = (v) => Math.round(v * 10) / 10;
  const ticks = log
    ? Array.from({ length: Math.floor(b) - Math.ceil(a) + 1 }, (_, k) => 10 ** (Math.ceil(a) + k))
    : Array.from({ length: 5 }, (_, k) => a + ((b - a) * k) / 4).map((v) => Number(v.toPrecision(2)));
  const out = [`<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 ${W} ${H}" width="${W}" height="${H}" font-family="system-ui, sans-serif" font-size="11">`];
  for (const t of ticks) {
    const X = n2(x(t));
    out.push(`<line x1="${X}" y1="${M.top}" x2="${X}" y2="${H - M.bottom}" stroke="#e9ecef"/>`,
      `<text x="${X}" y="${H - M.bottom + 14}" text-anchor="middle" fill="#495057">${fmt(t)}</text>`);
  }
  out.push(`<text x="${(M.left + W - M.right) / 2}" y="${H - 6}" text-anchor="middle" fill="#343a40" font-weight="600">${title}${unit ? ` [${unit}]` : ''}${log ? ' (log)' : ''}</text>`);
  rows.forEach((r, k) => {
    const y = M.top + k * rowH + rowH / 2;
    const color = variantColor(r.variant, r.index);
    out.push(`<text x="${M.left - 6}" y="${y}" text-anchor="end" dominant-baseline="middle" fill="#343a40">${r.label}</text>`);
    const s = r.s;
    if (!s || !(s.n_valid > 0)) {
      out.push(`<text x="${M.left + 4}" y="${y}" dominant-baseline="middle" fill="#5f6b7a">no value (${s?.n ?? 0} runs)</text>`);
      return;
    }
    out.push(`<line x1="${n2(x(s.p5))}" y1="${y}" x2="${n2(x(s.p95))}" y2="${y}" stroke="${color}" stroke-width="1.5"/>`,
      `<line x1="${n2(x(s.p5))}" y1="${y - 5}" x2="${n2(x(s.p5))}" y2="${y + 5}" stroke="${color}"/>`,
      `<line x1="${n2(x(s.p95))}" y1="${y - 5}" x2="${n2(x(s.p95))}" y2="${y + 5}" stroke="${color}"/>`,
      `<rect x="${n2(x(s.p25))}" y="${y - 7}" width="${n2(Math.max(1, x(s.p75) - x(s.p25)))}" height="14" fill="${alpha(color, 0.25)}" stroke="${color}"/>`,
      `<line x1="${n2(x(s.median))}" y1="${y - 7}" x2="${n2(x(s.median))}" y2="${y + 7}" stroke="${color}" stroke-width="2.5"/>`,
      `<circle cx="${n2(x(s.mean))}" cy="${y}" r="2.5" fill="#fff" stroke="${color}"/>`);
  });
  out.push('</svg>');
  return out.join('');
}

/** Black or white text, whichever reads on `rgb` (WCAG contrast ≥ 4.5 either way at this threshold). */
function inkOn([r, g, b]) {
  const lin = (c) => { const x = c / 255; return x <= 0.03928 ? x / 12.92 : ((x + 0.055) / 1.055) ** 2.4; };
  return 0.2126 * lin(r) + 0.7152 * lin(g) + 0.0722 * lin(b) > 0.179 ? '#000' : '#fff';
}

/** A sequential scale from pale to dark blue (lower is better for every metric: darker is worse). */
function shade(t) {
  const from = [240, 246, 252];
  const to = [8, 48, 107];
  return from.map((c, i) => Math.round(c + (to[i] - c) * Math.max(0, Math.min(1, t))));
}

/**
 * The heatmap of a 2-axis grid: a table, rows the first axis' values, columns the second's, each cell the median of
 * the chosen metric with its colour. `grid`: {rowAxis, colAxis, rows: [v], cols: [v], value: (ri, ci) => number|null}.
 */
export function heatmapTable({ rowLabel, colLabel, rows, cols, value, caption }) {
  const vals = [];
  for (let r = 0; r < rows.length; r++) for (let c = 0; c < cols.length; c++) { const v = value(r, c); if (typeof v === 'number' && Number.isFinite(v)) vals.push(v); }
  const lo = Math.min(...vals);
  const hi = Math.max(...vals);
  return h('table', { class: 'heatmap' }, h('caption', {}, caption),
    h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, `${rowLabel} ↓ · ${colLabel} →`), cols.map((c) => h('th', { scope: 'col', class: 'num' }, fmt(c))))),
    h('tbody', {}, rows.map((rv, r) => h('tr', {}, h('th', { scope: 'row', class: 'num' }, fmt(rv)), cols.map((cv, c) => {
      const v = value(r, c);
      if (typeof v !== 'number' || !Number.isFinite(v)) return h('td', { class: 'num na', dataset: { value: '' } }, '—');
      const rgb = shade(hi > lo ? (v - lo) / (hi - lo) : 0.5);
      return h('td', { class: 'num', dataset: { value: String(v) }, style: { background: `rgb(${rgb.join(',')})`, color: inkOn(rgb) } }, fmt(v));
    })))));
}
