// uPlot charts per joint: q with q_d, tracking error q̄ (optionally log |q̄|), torque τ and sliding variable s.
// X axes are synced (cursor and zoom), drag selects a range to zoom, Shift+drag pans, Ctrl+wheel zooms,
// double-click resets. Any number of experiments are overlaid, each in its own colour.

import uPlot from '../vendor/uplot/uPlot.esm.js';
import { fmt, h } from './format.js';

const SUB = ['₁', '₂', '₃', '₄', '₅', '₆'];
const SYNC_KEY = 'foftsim-x';
const REF_COLOR = '#343a40';
const CHART_HEIGHT = 230;

export const QUANTITIES = [
  { key: 'q', title: 'Position', sym: (j) => `q${SUB[j]}`, unit: 'rad', ref: 'q_d' },
  { key: 'q_err', title: 'Tracking error', sym: (j) => `q̄${SUB[j]}`, unit: 'rad', logable: true },
  { key: 'tau', title: 'Control torque', sym: (j) => `τ${SUB[j]}`, unit: 'N·m', asinh: true },
  { key: 's', title: 'Sliding variable', sym: (j) => `s${SUB[j]}`, unit: '', asinh: true },
];

/** Tick labels: short, with exponent form for tiny or huge values. */
function tickValues(u, splits) {
  return splits.map((v) => (v === null || v === undefined ? '' : fmt(v)));
}

const isPow10 = (v) => v !== 0 && Math.abs(Math.log10(Math.abs(v)) - Math.round(Math.log10(Math.abs(v)))) < 1e-9;
/** On log and asinh axes keep ticks and grid lines at 0 and the powers of ten only. */
const decadeFilter = (u, splits) => splits.map((v) => (v === 0 || isPow10(v) ? v : null));

/** For asinh axes: label 0 and powers of ten only (the splits in between crowd the axis). */
function asinhTickValues(u, splits) {
  return splits.map((v) => {
    if (v === 0) return '0';
    if (!v) return '';
    const e = Math.log10(Math.abs(v));
    if (Math.abs(e - Math.round(e)) >= 1e-9) return '';
    const k = Math.round(e);
    return `${v < 0 ? '-' : ''}${k === 0 ? '1' : k === 1 ? '10' : `1e${k}`}`;
  });
}

/** The linear zone of an asinh axis: a fraction of the median magnitude, so that small values stay readable. */
function asinhThreshold(values) {
  const mags = values.filter((v) => typeof v === 'number' && v !== 0 && Number.isFinite(v)).map(Math.abs).sort((a, b) => a - b);
  if (!mags.length) return 1;
  return Math.max(mags[Math.floor(mags.length / 2)] * 0.5, 1e-12);
}

function logTickValues(u, splits) {
  return splits.map((v) => {
    if (!v) return '';
    const e = Math.log10(v);
    if (Math.abs(e - Math.round(e)) >= 1e-9) return '';
    const k = Math.round(e);
    return k === 0 ? '1' : k === 1 ? '10' : `1e${k}`;
  });
}

/** Same x grid? Then the tables can share one x array without a join. */
function sameGrid(a, b) {
  if (a === b) return true;
  if (a.length !== b.length) return false;
  const n = a.length;
  for (const i of [0, n >> 2, n >> 1, (3 * n) >> 2, n - 1]) if (n && a[i] !== b[i]) return false;
  return true;
}

function alignTables(tables) {
  if (tables.length === 1) return tables[0];
  if (tables.every((t) => sameGrid(t[0], tables[0][0]))) return [tables[0][0], ...tables.flatMap((t) => t.slice(1))];
  return uPlot.join(tables);
}

export class ChartGrid {
  /**
   * @param {HTMLElement} root where the charts go
   * @param {{onXRange?: (min:number, max:number, extent:[number, number]) => void}} opts
   */
  constructor(root, opts = {}) {
    this.root = root;
    this.opts = opts;
    this.items = [];
    this.logErr = false;
    this.asinh = false;
    this.charts = [];
    this.cards = [];
    this.syncing = false;
    this.structureKey = '';
    this.xRange = null;
    this.extent = null;
    this.resizeObs = new ResizeObserver(() => this.resize());
    this.resizeObs.observe(root);
    this.renderEmpty();
  }

  renderEmpty() {
    this.destroy();
    this.root.replaceChildren(h('div', { class: 'empty-charts' },
      h('p', {}, h('strong', {}, 'Nothing on the charts yet.')),
      h('p', {}, 'To reproduce the paper’s Figures 2–4, press “Compare FoFtNTSM vs FTSMC” with the defaults (Scenario 1). ' +
        'For Figures 5–7, apply “Paper Scenario 2 (noise)” first. Or open an experiment from the history.')));
  }

  destroy() {
    for (const u of this.charts) u.destroy();
    this.charts = [];
    this.cards = [];
  }

  /** Width in CSS pixels of one plotting area: what the trajectory's max_points is matched to. */
  plotWidth() {
    const u = this.charts[0];
    if (u) return Math.max(100, Math.round(u.bbox.width / uPlot.pxRatio));
    const w = this.root.clientWidth || 800;
    const cols = w >= 760 ? 2 : 1;
    return Math.max(100, Math.round(w / cols - 110));
  }

  /**
   * Shows `items`: [{id, label, color, dash?, traj, refKey}] where traj is the API's columnar Trajectory.
   * Rebuilds the charts when the set of series changes; otherwise swaps the data in and keeps the zoom.
   */
  setItems(items, { keepZoom = false } = {}) {
    const usable = items.filter((it) => it.traj && it.traj.t?.length);
    this.items = usable;
    if (!usable.length) { this.structureKey = ''; this.renderEmpty(); return; }
    const ext = [Math.min(...usable.map((it) => it.traj.t[0])), Math.max(...usable.map((it) => it.traj.t[it.traj.t.length - 1]))];
    this.extent = ext;
    const key = JSON.stringify([usable.map((it) => [it.id, it.color, it.label, it.dash ?? null, it.traj.q.length]), this.logErr, this.asinh]);
    if (key !== this.structureKey || !this.charts.length) {
      const keep = keepZoom ? this.xRange : null;
      this.structureKey = key;
      this.build(keep);
    } else {
      // Every chart takes the new data and redraws at the current range. setData(d, false) would keep uPlot's
      // visible-index window of the old data and not redraw at all; the range is then set on each chart, not only on
      // the first (whose sync would skip the others, already at that range).
      const range = this.xRange;
      this.syncing = true;
      try {
        this.cards.forEach((c, i) => {
          const u = this.charts[i];
          c.lens = this.lens();
          u.batch(() => {
            u.setData(this.data(c.q, c.j), true);
            if (range) u.setScale('x', { min: range[0], max: range[1] });
          });
        });
      } finally {
        this.syncing = false;
      }
      if (range) this.recordX();
    }
  }

  setAsinh(on) {
    this.asinh = on;
    if (this.items.length) this.setItems(this.items, { keepZoom: true });
  }

  setLog(on) {
    this.logErr = on;
    if (this.items.length) this.setItems(this.items, { keepZoom: true });
  }

  /** Distinct references: draw q_d once per different reference (usually once). */
  refItems() {
    const seen = new Set();
    return this.items.filter((it) => {
      if (seen.has(it.refKey)) return false;
      seen.add(it.refKey);
      return true;
    });
  }

  /**
   * Items in drawing order: the last overlaid first, so that the first (in a comparison FoFtNTSM) is drawn on top
   * and a smooth line is not buried under a chattering band.
   */
  drawOrder() {
    return [...this.items].reverse();
  }

  /** The number of samples of each drawn run, in drawing order (recorded on the card when the chart draws). */
  lens() {
    return this.drawOrder().map((it) => it.traj.t.length);
  }

  data(q, j) {
    const tables = this.drawOrder().map((it) => {
      let y = it.traj[q.key]?.[j] ?? [];
      if (q.logable && this.logErr) y = y.map((v) => (v === null || v === 0 ? null : Math.abs(v)));
      return [it.traj.t, y];
    });
    if (q.ref) for (const it of this.refItems()) tables.push([it.traj.t, it.traj[q.ref]?.[j] ?? []]);
    return alignTables(tables);
  }

  series(q, j) {
    const sym = q.sym(j);
    const log = q.logable && this.logErr;
    const out = [{ label: 't', value: (u, v) => (v === null || v === undefined ? '—' : `${fmt(v)} s`) }];
    for (const it of this.drawOrder()) {
      out.push({
        label: `${it.label}: ${log ? `|${sym}|` : sym}`, stroke: it.color, width: 1.6, dash: it.dash, spanGaps: true,
        points: { show: false }, value: (u, v) => fmt(v),
      });
    }
    if (q.ref) {
      const refs = this.refItems();
      refs.forEach((it) => out.push({
        label: refs.length > 1 ? `q_d${SUB[j]} (${it.label})` : `reference q_d${SUB[j]}`, stroke: REF_COLOR, width: 1.3,
        dash: [7, 5], spanGaps: true, points: { show: false }, value: (u, v) => fmt(v),
      }));
    }
    return out;
  }

  build(keepRange) {
    this.destroy();
    const joints = Math.max(...this.items.map((it) => it.traj.q.length));
    const grid = h('div', { class: 'chart-grid', style: { '--cols': String(Math.min(joints, 2)) } });
    this.root.replaceChildren(grid);
    for (const q of QUANTITIES) {
      for (let j = 0; j < joints; j++) {
        const log = q.logable && this.logErr;
        const ash = q.asinh && this.asinh;
        const sym = q.sym(j);
        const data = this.data(q, j);
        const yScale = log ? { distr: 3 } : ash ? { distr: 4, asinh: asinhThreshold(data.slice(1).flat()) } : {};
        const title = `${q.title} ${log ? `|${sym}|` : sym}${q.ref ? ` and q_d${SUB[j]}` : ''} · joint ${j + 1}`;
        const body = h('div', { class: 'chart-body' });
        const card = h('figure', {
          class: 'chart-card', role: 'group', 'aria-label': title,
          dataset: { quantity: q.key, joint: String(j), colors: JSON.stringify(this.items.map((it) => it.color)) },
        }, h('figcaption', {}, title), body);
        grid.append(card);
        const unit = q.unit ? ` [${q.unit}]` : '';
        const rec = { q, j, card, body, lens: this.lens() };
        const opts = {
          width: this.cardWidth(card, body), height: CHART_HEIGHT,
          cursor: { y: false, sync: { key: SYNC_KEY, setSeries: false }, drag: { x: true, y: false, setScale: true } },
          select: { show: true },
          scales: { x: { time: false }, y: yScale },
          axes: [
            { label: 't [s]', stroke: '#495057', font: '11px system-ui, sans-serif', labelFont: '600 12px system-ui, sans-serif',
              grid: { stroke: '#e9ecef', width: 1 }, ticks: { stroke: '#ced4da', width: 1 }, size: 36, labelSize: 18, values: tickValues },
            { label: `${log ? `|${sym}|` : sym}${unit}${log ? ' (log)' : ash ? ' (asinh)' : ''}`, stroke: '#495057', font: '11px system-ui, sans-serif',
              labelFont: '600 12px system-ui, sans-serif', grid: { stroke: '#e9ecef', width: 1 }, ticks: { stroke: '#ced4da', width: 1 },
              size: 62, labelSize: 20, values: log ? logTickValues : ash ? asinhTickValues : tickValues,
              ...(log || ash ? { filter: decadeFilter, grid: { stroke: '#e9ecef', width: 1, filter: decadeFilter },
                ticks: { stroke: '#ced4da', width: 1, filter: decadeFilter } } : {}) },
          ],
          series: this.series(q, j),
          legend: { live: true },
          hooks: {
            setScale: [(u, key) => this.onSetScale(u, key)],
            draw: [() => { card.dataset.drawnPoints = JSON.stringify(rec.lens); }],
          },
          plugins: [panZoomPlugin(this)],
        };
        const u = new uPlot(opts, data, body);
        this.charts.push(u);
        this.cards.push(rec);
      }
    }
    if (keepRange) this.setX(keepRange[0], keepRange[1]);
    else this.xRange = null;
  }

  cardWidth(card, body) {
    const w = body.clientWidth || card.clientWidth || this.plotWidth() + 110;
    return Math.max(220, Math.floor(w));
  }

  resize() {
    if (!this.charts.length) return;
    this.cards.forEach((c, i) => {
      const w = this.cardWidth(c.card, c.body);
      const u = this.charts[i];
      if (Math.abs(u.width - w) > 2) u.setSize({ width: w, height: CHART_HEIGHT });
    });
  }

  onSetScale(u, key) {
    if (key !== 'x' || this.syncing) return;
    const { min, max } = u.scales.x;
    if (min === null || max === null || min === undefined) return;
    this.syncing = true;
    try {
      for (const o of this.charts) if (o !== u && (o.scales.x.min !== min || o.scales.x.max !== max)) o.setScale('x', { min, max });
    } finally {
      this.syncing = false;
    }
    this.recordX();
    const ext = this.extent;
    const full = ext && min <= ext[0] + 1e-12 && max >= ext[1] - 1e-12;
    this.xRange = full ? null : [min, max];
    this.opts.onXRange?.(min, max, ext);
  }

  /** Writes each chart's x range on its card (what the browser test and the export read). */
  recordX() {
    this.cards.forEach((c, i) => {
      const x = this.charts[i]?.scales.x;
      if (x) { c.card.dataset.xMin = String(x.min); c.card.dataset.xMax = String(x.max); }
    });
  }

  /** Sets the x range of every chart (clamped to the data). */
  setX(min, max) {
    if (!this.charts.length || !this.extent) return;
    const [lo, hi] = this.extent;
    const span = Math.min(hi - lo, Math.max(max - min, (hi - lo) * 1e-6));
    let a = Math.max(lo, min);
    let b = a + span;
    if (b > hi) { b = hi; a = hi - span; }
    this.charts[0].setScale('x', { min: a, max: b });
  }

  currentX() {
    const u = this.charts[0];
    return u ? [u.scales.x.min, u.scales.x.max] : null;
  }

  zoom(factor, center) {
    const cur = this.currentX();
    if (!cur) return;
    const c = center ?? (cur[0] + cur[1]) / 2;
    this.setX(c - (c - cur[0]) * factor, c + (cur[1] - c) * factor);
  }

  pan(fraction) {
    const cur = this.currentX();
    if (!cur) return;
    const d = (cur[1] - cur[0]) * fraction;
    this.setX(cur[0] + d, cur[1] + d);
  }

  reset() {
    if (this.extent) this.setX(this.extent[0], this.extent[1]);
  }
}

/** Ctrl/⌘+wheel zooms around the cursor; Shift+drag pans. Plain drag (uPlot's own) selects a range to zoom. */
function panZoomPlugin(grid) {
  return {
    hooks: {
      ready(u) {
        const over = u.over;
        over.addEventListener('wheel', (e) => {
          if (!(e.ctrlKey || e.metaKey)) return;
          e.preventDefault();
          const rect = over.getBoundingClientRect();
          const x = u.posToVal(e.clientX - rect.left, 'x');
          grid.zoom(e.deltaY < 0 ? 0.8 : 1.25, x);
        }, { passive: false });
        u.root.addEventListener('mousedown', (e) => {
          if (!e.shiftKey || e.button !== 0 || !over.contains(e.target)) return;
          e.stopPropagation();
          e.preventDefault();
          const startX = e.clientX;
          const [a, b] = [u.scales.x.min, u.scales.x.max];
          const width = over.clientWidth || 1;
          over.classList.add('panning');
          const move = (ev) => {
            const d = ((ev.clientX - startX) / width) * (b - a);
            grid.setX(a - d, b - d);
          };
          const up = () => {
            over.classList.remove('panning');
            document.removeEventListener('mousemove', move);
            document.removeEventListener('mouseup', up);
          };
          document.addEventListener('mousemove', move);
          document.addEventListener('mouseup', up);
        }, true);
      },
    },
  };
}
