// uPlot charts per joint: q with q_d, tracking error q̄ (optionally log |q̄|), torque τ and sliding variable s.
// X axes are synced (cursor and zoom), drag selects a range to zoom, Shift+drag pans, Ctrl+wheel zooms,
// double-click resets. Any number of experiments are overlaid, each in its own colour.

import uPlot from '../vendor/uplot/uPlot.esm.js';
import { fmt, h, sub } from './format.js';

const SYNC_KEY = 'foftsim-x';
const REF_COLOR = '#343a40';
const REF_DASH = [2, 3];
const BAND_FILL = 'rgba(0, 158, 115, 0.10)';
const BAND_STROKE = '#007a59';
const TRANSIENT_STROKE = '#6c757d';
const CHART_HEIGHT = 230;
/** Charts of a run on a URDF model with more than two joints: smaller, three to a row (small multiples). */
const SMALL_HEIGHT = 190;
const SMALL_COLS = 3;

export const QUANTITIES = [
  { key: 'q', title: 'Position', sym: (j) => `q${sub(j + 1)}`, unit: 'rad', ref: 'q_d' },
  { key: 'q_err', title: 'Tracking error', sym: (j) => `q̄${sub(j + 1)}`, unit: 'rad', logable: true },
  { key: 'tau', title: 'Control torque', sym: (j) => `τ${sub(j + 1)}`, unit: 'N·m', asinh: true },
  { key: 's', title: 'Sliding variable', sym: (j) => `s${sub(j + 1)}`, unit: '', asinh: true },
];

/** Tick labels: short, with exponent form for tiny or huge values. */
export function tickValues(u, splits) {
  return splits.map((v) => (v === null || v === undefined ? '' : fmt(v)));
}

const isPow10 = (v) => v !== 0 && Math.abs(Math.log10(Math.abs(v)) - Math.round(Math.log10(Math.abs(v)))) < 1e-9;
/** On log and asinh axes keep ticks and grid lines at 0 and the powers of ten only. */
export const decadeFilter = (u, splits) => splits.map((v) => (v === 0 || isPow10(v) ? v : null));

/**
 * Splits of an asinh axis: 0, then ±10^k, ±5·10^k and ±2·10^k in that order of preference, each kept only if it lies
 * at least MIN_TICK_GAP pixels from every split already kept. uPlot's own asinh splits are powers of ten only, which
 * on a τ axis with a wide linear zone leave a single "0".
 */
const MIN_TICK_GAP = 24;
/** uPlot's default filter on log and asinh axes keeps powers of ten only; asinhSplits has already chosen. */
const allSplits = (u, splits) => splits;
function asinhSplits(u, axisIdx, min, max) {
  const scaleKey = u.axes[axisIdx].scale;
  const cand = [];
  if (min <= 0 && max >= 0) cand.push(0);
  const top = Math.max(Math.abs(min), Math.abs(max));
  if (!(top > 0) || !Number.isFinite(top)) return cand;
  const hiExp = Math.ceil(Math.log10(top));
  for (const m of [1, 5, 2]) {
    for (let k = hiExp; k >= hiExp - 14; k--) {
      const v = m * 10 ** k;
      for (const x of [v, -v]) if (x >= min && x <= max) cand.push(Number(x.toPrecision(12)));
    }
  }
  // Positions in CSS pixels from the asinh transform itself: valToPos may still see the previous range here.
  const thr = u.scales[scaleKey].asinh || 1;
  const f = (v) => Math.asinh(v / thr);
  const plotH = u.bbox.height > 0 ? u.bbox.height / uPlot.pxRatio : CHART_HEIGHT - 70;
  const span = f(max) - f(min) || 1;
  const kept = [];
  for (const v of cand) {
    const px = ((f(v) - f(min)) / span) * plotH;
    if (kept.every(([, p]) => Math.abs(p - px) >= MIN_TICK_GAP)) kept.push([v, px]);
  }
  return kept.map(([v]) => v).sort((a, b) => a - b);
}

/** The linear zone of an asinh axis: a fraction of the median magnitude, so that small values stay readable. */
function asinhThreshold(values) {
  const mags = values.filter((v) => typeof v === 'number' && v !== 0 && Number.isFinite(v)).map(Math.abs).sort((a, b) => a - b);
  if (!mags.length) return 1;
  return Math.max(mags[Math.floor(mags.length / 2)] * 0.5, 1e-12);
}

export function logTickValues(u, splits) {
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

export function alignTables(tables) {
  if (tables.length === 1) return tables[0];
  if (tables.every((t) => sameGrid(t[0], tables[0][0]))) return [tables[0][0], ...tables.flatMap((t) => t.slice(1))];
  return uPlot.join(tables);
}

/**
 * The joints that several runs can share on one chart: [{key, name, number, cols: Map(run id → column)}] and the
 * names left out. Runs on the paper arm carry no joint names and share joints by number, as before; runs on URDF
 * models (`joints`: their names in q order) share the joints they have in common by name, in the first run's order.
 */
export function jointSlots(items) {
  if (!items.some((it) => it.joints?.length)) {
    const n = Math.max(0, ...items.map((it) => it.traj?.q?.length ?? 0));
    return { named: false, slots: Array.from({ length: n }, (_, j) => ({ key: String(j), name: null, number: j + 1, cols: new Map(items.map((it) => [it.id, j])) })), left: [] };
  }
  const names = items.map((it) => (it.joints?.length ? it.joints : (it.traj?.q ?? []).map((_, j) => `joint ${j + 1} (paper arm)`)));
  const shared = names[0].filter((n) => names.every((ns) => ns.includes(n)));
  const left = [...new Set(names.flat())].filter((n) => !shared.includes(n));
  return {
    named: true,
    slots: shared.map((n) => ({ key: n, name: n, number: names[0].indexOf(n) + 1, cols: new Map(items.map((it, i) => [it.id, names[i].indexOf(n)])) })),
    left,
  };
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
    /** Ids of runs hidden by a legend click. */
    this.hidden = new Set();
    /** Joints switched off in the joint selector (by name; runs on URDF models only). */
    this.hiddenJoints = new Set();
    this.slotInfo = { named: false, slots: [], left: [] };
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
    this.slotInfo = jointSlots(usable);
    const key = JSON.stringify([usable.map((it) => [it.id, it.color, it.label, it.dash ?? null, it.traj.q.length, it.joints ?? null]),
      this.logErr, this.asinh, [...this.hiddenJoints]]);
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
            u.setData(this.data(c.q, c.slot), true);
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

  /** The column of run `it` that holds joint slot `slot`. */
  col(it, slot) {
    return slot.cols.get(it.id) ?? -1;
  }

  data(q, slot) {
    const tables = this.drawOrder().map((it) => {
      let y = it.traj[q.key]?.[this.col(it, slot)] ?? [];
      if (q.logable && this.logErr) y = y.map((v) => (v === null || v === 0 ? null : Math.abs(v)));
      return [it.traj.t, y];
    });
    if (q.ref) for (const it of this.refItems()) tables.push([it.traj.t, it.traj[q.ref]?.[this.col(it, slot)] ?? []]);
    return alignTables(tables);
  }

  series(q, slot) {
    const j = slot.number - 1;
    const sym = q.sym(j);
    const log = q.logable && this.logErr;
    const out = [{ label: 't', value: (u, v) => (v === null || v === undefined ? '—' : `${fmt(v)} s`) }];
    for (const it of this.drawOrder()) {
      out.push({
        // Small multiples of one run: the run is named once above the charts, the legend gives the symbol only.
        label: this.slotInfo.named && this.items.length === 1 ? (log ? `|${sym}|` : sym) : `${it.label}: ${log ? `|${sym}|` : sym}`,
        stroke: it.color, width: 1.6, dash: it.dash, spanGaps: true,
        show: !this.hidden.has(it.id), points: { show: false }, value: (u, v) => fmt(v),
      });
    }
    if (q.ref) {
      const refs = this.refItems();
      refs.forEach((it) => out.push({
        label: refs.length > 1 ? `q_d${sub(j + 1)} (${it.label})` : `reference q_d${sub(j + 1)}`, stroke: REF_COLOR, width: 1.3,
        dash: REF_DASH, spanGaps: true, points: { show: false }, value: (u, v) => fmt(v),
      }));
    }
    return out;
  }

  /** The y range of a chart: the one a box or vertical drag chose (rec.yRange), else uPlot's automatic one. */
  yRangeFn(rec, kind) {
    return (u, dmin, dmax) => {
      if (rec.yRange) return rec.yRange;
      if (!Number.isFinite(dmin) || !Number.isFinite(dmax)) return kind === 'log' ? [1e-3, 1] : [-1, 1];
      if (kind === 'log') return uPlot.rangeLog(dmin, dmax, 10, true);
      if (kind === 'asinh') return uPlot.rangeNum(dmin, dmax, 0.05, true);
      return uPlot.rangeNum(dmin, dmax, 0.1, true);
    };
  }

  /**
   * Marks drawn over a chart: on the tracking-error charts the settling band ±ε (ε of each run's spec; one band if they
   * agree) and each run's settling time, and on every chart the start of the steady-state window t_tr. What is drawn
   * is written on the card (`data-marks`) for the browser test and the text alternative.
   */
  drawMarks(u, rec) {
    const { q, card } = rec;
    const ctx = u.ctx;
    const { left, top, width, height } = u.bbox;
    const log = q.logable && this.logErr;
    const visible = this.drawOrder().filter((it) => !this.hidden.has(it.id));
    const marks = { band: [], settling: [], transient: [] };
    const xPx = (t) => u.valToPos(t, 'x', true);
    const yPx = (v) => u.valToPos(v, 'y', true);
    const inX = (t) => t >= u.scales.x.min && t <= u.scales.x.max;
    ctx.save();
    ctx.beginPath();
    ctx.rect(left, top, width, height);
    ctx.clip();
    if (q.key === 'q_err') {
      for (const eps of [...new Set(visible.map((it) => it.eps).filter((e) => typeof e === 'number' && e > 0))]) {
        const y1 = yPx(eps);
        const y0 = log ? top + height : yPx(-eps);
        ctx.fillStyle = BAND_FILL;
        ctx.fillRect(left, Math.min(y0, y1), width, Math.max(1, Math.abs(y0 - y1)));
        ctx.strokeStyle = BAND_STROKE;
        ctx.lineWidth = uPlot.pxRatio;
        ctx.setLineDash([4 * uPlot.pxRatio, 3 * uPlot.pxRatio]);
        for (const y of log ? [y1] : [y1, y0]) { ctx.beginPath(); ctx.moveTo(left, y); ctx.lineTo(left + width, y); ctx.stroke(); }
        marks.band.push({ eps, px: [Math.round(y1 / uPlot.pxRatio), Math.round(y0 / uPlot.pxRatio)] });
      }
      for (const it of visible) {
        const ts = it.settling?.[this.col(it, rec.slot)];
        if (typeof ts !== 'number' || !inX(ts)) continue;
        const x = xPx(ts);
        ctx.strokeStyle = it.color;
        ctx.fillStyle = it.color;
        ctx.lineWidth = 1.5 * uPlot.pxRatio;
        ctx.setLineDash([2 * uPlot.pxRatio, 2 * uPlot.pxRatio]);
        ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, top + height); ctx.stroke();
        const r = 5 * uPlot.pxRatio;
        ctx.setLineDash([]);
        ctx.beginPath(); ctx.moveTo(x - r, top); ctx.lineTo(x + r, top); ctx.lineTo(x, top + 1.6 * r); ctx.closePath(); ctx.fill();
        marks.settling.push({ id: it.id, t: ts, px: Math.round(x / uPlot.pxRatio) });
      }
    }
    for (const tr of [...new Set(visible.map((it) => it.transient).filter((t) => typeof t === 'number'))]) {
      if (!inX(tr)) continue;
      const x = xPx(tr);
      ctx.strokeStyle = TRANSIENT_STROKE;
      ctx.lineWidth = uPlot.pxRatio;
      ctx.setLineDash([6 * uPlot.pxRatio, 3 * uPlot.pxRatio, 1 * uPlot.pxRatio, 3 * uPlot.pxRatio]);
      ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, top + height); ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = TRANSIENT_STROKE;
      ctx.font = `${11 * uPlot.pxRatio}px system-ui, sans-serif`;
      ctx.fillText('t_tr', x + 3 * uPlot.pxRatio, top + 12 * uPlot.pxRatio);
      marks.transient.push({ t: tr, px: Math.round(x / uPlot.pxRatio) });
    }
    ctx.restore();
    card.dataset.marks = JSON.stringify(marks);
  }

  /**
   * The chart's text alternative: a sentence and a table of the key figures of each run in the visible range (min,
   * max and the value at the end of the view, plus the settling time on the error charts).
   */
  describe(u, rec) {
    const { min, max } = u.scales.x;
    const key = `${min}|${max}|${JSON.stringify(rec.lens)}|${[...this.hidden].join()}`;
    if (rec.described === key) return;
    rec.described = key;
    const t = u.data[0];
    let i0 = 0;
    while (i0 < t.length - 1 && t[i0] < min) i0++;
    let i1 = t.length - 1;
    while (i1 > i0 && t[i1] > max) i1--;
    const unit = rec.q.unit ? ` ${rec.q.unit}` : '';
    const rows = u.series.slice(1).map((s, k) => {
      if (!s.show) return null;
      const y = u.data[k + 1];
      let lo = Infinity;
      let hi = -Infinity;
      let last = null;
      for (let i = i0; i <= i1; i++) { const v = y[i]; if (v === null || v === undefined) continue; if (v < lo) lo = v; if (v > hi) hi = v; last = v; }
      const it = this.drawOrder()[k];
      const settle = rec.q.key === 'q_err' && it ? it.settling?.[this.col(it, rec.slot)] : undefined;
      return h('tr', {}, h('th', { scope: 'row' }, s.label), h('td', {}, `${fmt(lo)}${unit}`), h('td', {}, `${fmt(hi)}${unit}`),
        h('td', {}, `${fmt(last)}${unit}`), rec.q.key === 'q_err' ? h('td', {}, settle === null || settle === undefined ? 'never' : `${fmt(settle)} s`) : null);
    }).filter(Boolean);
    rec.summary.replaceChildren(
      h('p', {}, `${rec.title}, from t = ${fmt(min)} s to ${fmt(max)} s; ${rows.length} series.`),
      h('table', {}, h('caption', {}, `Key figures of ${rec.title}`),
        h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'series'), h('th', { scope: 'col' }, 'minimum'), h('th', { scope: 'col' }, 'maximum'),
          h('th', { scope: 'col' }, `at t = ${fmt(max)} s`), rec.q.key === 'q_err' ? h('th', { scope: 'col' }, 'settling time') : null)),
        h('tbody', {}, rows)));
  }

  /** A drag selected a box: zoom x on every chart (if the box is narrower than the plot), y on this one (if lower). */
  onSelect(u, rec) {
    const { left, top, width, height } = u.select;
    // The cursor sync copies a selection to every chart; only the chart dragged on acts on it.
    if (u !== this.dragSource) {
      if (width > 0 || height > 0) u.setSelect({ left: 0, top: 0, width: 0, height: 0 }, false);
      return;
    }
    this.dragSource = null;
    if (width < 2 && height < 2) return;
    const fullW = u.over.clientWidth;
    const fullH = u.over.clientHeight;
    u.setSelect({ left: 0, top: 0, width: 0, height: 0 }, false);
    if (height >= 2 && height < fullH - 1) {
      const lo = u.posToVal(top + height, 'y');
      const hi = u.posToVal(top, 'y');
      rec.yRange = [Math.min(lo, hi), Math.max(lo, hi)];
      rec.card.dataset.yZoom = 'true';
    }
    if (width >= 2 && width < fullW - 1) this.setX(u.posToVal(left, 'x'), u.posToVal(left + width, 'x'));
    else u.setScale('y', {});
    this.recordY();
  }

  /** Writes each chart's y range on its card. */
  recordY() {
    this.cards.forEach((c, i) => {
      const y = this.charts[i]?.scales.y;
      if (y) { c.card.dataset.yMin = String(y.min); c.card.dataset.yMax = String(y.max); }
    });
  }

  /** Forgets the y zoom of every chart (double-click, Reset zoom). */
  resetY() {
    for (const c of this.cards) { c.yRange = null; delete c.card.dataset.yZoom; }
  }

  /** A legend click hides or shows a run: in every chart, and across rebuilds. */
  onSetSeries(u, sidx, opts) {
    if (this.syncing || sidx === null || opts?.show === undefined) return;
    const it = this.drawOrder()[sidx - 1];
    if (!it) return;
    if (opts.show) this.hidden.delete(it.id); else this.hidden.add(it.id);
    this.syncing = true;
    try {
      for (const o of this.charts) if (o !== u && o.series[sidx]?.show !== opts.show) o.setSeries(sidx, { show: opts.show });
    } finally {
      this.syncing = false;
    }
    this.opts.onHidden?.(new Set(this.hidden));
  }

  /**
   * The joint selector of runs on URDF models: a checkbox per joint (all on by default), “All” and “None”; a joint
   * switched off has no charts (and is left out of the figure export). Also says which joints the runs do not share.
   */
  jointPicker() {
    const { slots, left } = this.slotInfo;
    const boxes = slots.map((s) => h('label', { class: 'joint-chip' },
      h('input', { type: 'checkbox', checked: !this.hiddenJoints.has(s.name), dataset: { joint: s.name }, onchange: (ev) => {
        if (ev.target.checked) this.hiddenJoints.delete(s.name); else this.hiddenJoints.add(s.name);
        this.setItems(this.items, { keepZoom: true });
      } }), ` ${s.number} ${s.name}`));
    const all = (on) => () => {
      this.hiddenJoints = on ? new Set() : new Set(slots.map((s) => s.name));
      this.setItems(this.items, { keepZoom: true });
    };
    return h('div', { class: 'joint-picker' },
      h('div', { class: 'joint-chips', role: 'group', 'aria-label': 'Joints on the charts' },
        h('span', { class: 'joint-picker-title' }, 'Joints:'), boxes,
        h('button', { type: 'button', class: 'tiny', onclick: all(true) }, 'All'),
        h('button', { type: 'button', class: 'tiny', onclick: all(false) }, 'None')),
      left.length ? h('p', { class: 'help joint-left', role: 'status' },
        `Showing the ${slots.length} joint${slots.length === 1 ? '' : 's'} all runs share by name; not on the charts: ${left.join(', ')}.`) : null);
  }

  build(keepRange) {
    this.destroy();
    const { named, slots } = this.slotInfo;
    if (named && !slots.length) {
      const models = this.items.map((it) => `${it.label}: ${it.joints?.length ? it.joints.join(', ') : 'the paper arm (joint 1, joint 2)'}`);
      this.root.replaceChildren(h('div', { class: 'empty-charts joint-mismatch', role: 'status' },
        h('p', {}, h('strong', {}, 'These runs share no joint by name, so they cannot share a chart.')),
        h('p', {}, `Remove runs from the overlay until the rest are on models with joints in common. Joints: ${models.join('; ')}.`)));
      return;
    }
    const shown = slots.filter((s) => !named || !this.hiddenJoints.has(s.name));
    // Up to two joints: the paper arm's layout (a row per quantity). More: small multiples, three to a row.
    const small = named && slots.length > 2;
    this.cols = small ? Math.min(SMALL_COLS, Math.max(1, shown.length)) : Math.min(Math.max(1, shown.length), 2);
    this.height = small ? SMALL_HEIGHT : CHART_HEIGHT;
    const grid = h('div', { class: 'chart-grid' });
    // A custom property needs setProperty (an assignment to style['--cols'] is ignored).
    if (small) grid.style.setProperty('--cols', String(this.cols));
    this.root.replaceChildren(...(named ? [this.jointPicker()] : []), grid);
    if (!shown.length) {
      grid.append(h('p', { class: 'empty', role: 'status' }, 'Every joint is switched off: tick one above to see its charts.'));
    }
    for (const q of QUANTITIES) {
      for (const slot of shown) {
        const j = slot.number - 1;
        const log = q.logable && this.logErr;
        const ash = q.asinh && this.asinh;
        const sym = q.sym(j);
        const data = this.data(q, slot);
        const index = this.charts.length;
        const cardId = `chart-${q.key}-${j}`;
        const title = `${q.title} ${log ? `|${sym}|` : sym}${q.ref ? ` and q_d${sub(j + 1)}` : ''} · ${slot.name ? `joint ${j + 1} ${slot.name}` : `joint ${j + 1}`}`;
        const body = h('div', { class: 'chart-body' });
        const card = h('figure', {
          class: 'chart-card', role: 'group', 'aria-label': title,
          dataset: { quantity: q.key, joint: String(j), jointName: slot.name ?? undefined, colors: JSON.stringify(this.items.map((it) => it.color)) },
        }, h('figcaption', { id: `${cardId}-cap` }, h('span', { class: 'fig-title' }, title),
          h('span', { class: 'fig-actions' },
            h('button', { type: 'button', class: 'tiny', 'aria-label': `Export “${title}” as SVG`, onclick: () => this.opts.onExport?.([index], 'svg') }, 'SVG'),
            h('button', { type: 'button', class: 'tiny', 'aria-label': `Export “${title}” as PNG (2×)`, onclick: () => this.opts.onExport?.([index], 'png') }, 'PNG'))), body);
        const summary = h('div', { class: 'visually-hidden chart-summary', id: `${cardId}-sum` });
        card.append(summary);
        card.setAttribute('aria-describedby', `${cardId}-sum`);
        grid.append(card);
        const unit = q.unit ? ` [${q.unit}]` : '';
        const yLabel = `${log ? `|${sym}|` : sym}${unit}${log ? ' (log)' : ash ? ' (asinh)' : ''}`;
        const rec = { q, j, slot, card, body, summary, lens: this.lens(), yRange: null, title, yLabel };
        const yScale = { range: this.yRangeFn(rec, log ? 'log' : ash ? 'asinh' : 'lin'),
          ...(log ? { distr: 3 } : ash ? { distr: 4, asinh: asinhThreshold(data.slice(1).flat()) } : {}) };
        const axisStyle = { stroke: '#495057', font: '11px system-ui, sans-serif', labelFont: '600 12px system-ui, sans-serif',
          grid: { stroke: '#e9ecef', width: 1 }, ticks: { stroke: '#ced4da', width: 1 } };
        const opts = {
          width: this.cardWidth(card, body), height: this.height,
          cursor: { y: false, sync: { key: SYNC_KEY, setSeries: false }, drag: { x: true, y: true, uni: 30, setScale: false } },
          select: { show: true },
          scales: { x: { time: false }, y: yScale },
          axes: [
            { ...axisStyle, label: 't [s]', size: 36, labelSize: 18, values: tickValues },
            { ...axisStyle, label: yLabel, size: 62, labelSize: 20,
              ...(log ? { values: logTickValues, filter: decadeFilter, grid: { ...axisStyle.grid, filter: decadeFilter },
                ticks: { ...axisStyle.ticks, filter: decadeFilter } }
                : ash ? { values: tickValues, splits: asinhSplits, filter: allSplits, grid: { ...axisStyle.grid, filter: allSplits },
                  ticks: { ...axisStyle.ticks, filter: allSplits } } : { values: tickValues }) },
          ],
          series: this.series(q, slot),
          legend: { live: true },
          hooks: {
            setScale: [(u, key) => this.onSetScale(u, key)],
            setSelect: [(u) => this.onSelect(u, rec)],
            setSeries: [(u, sidx, o) => this.onSetSeries(u, sidx, o)],
            setCursor: [(u) => { if (u.cursor.idx === null || u.cursor.idx === undefined) restLegend(u); else this.onCursor(u); }],
            draw: [(u) => {
              this.drawMarks(u, rec);
              restLegend(u);
              this.describe(u, rec);
              card.dataset.xMin = String(u.scales.x.min);
              card.dataset.xMax = String(u.scales.x.max);
              card.dataset.yMin = String(u.scales.y.min);
              card.dataset.yMax = String(u.scales.y.max);
              card.dataset.drawnPoints = JSON.stringify(rec.lens);
              card.dataset.yTicks = JSON.stringify((u.axes[1]._values ?? []).filter((v) => v !== '' && v !== null));
            }],
          },
          plugins: [panZoomPlugin(this, rec)],
        };
        const u = new uPlot(opts, data, body);
        orderLegend(u, this.items.length);
        this.charts.push(u);
        this.cards.push(rec);
      }
    }
    if (keepRange) this.setX(keepRange[0], keepRange[1]);
    else this.xRange = null;
    this.recordX();
    this.recordY();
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
      if (Math.abs(u.width - w) > 2) u.setSize({ width: w, height: this.height ?? CHART_HEIGHT });
    });
  }

  /** The time under the (synced) cursor, once per move for all charts, to `opts.onCursor` (e.g. the robot view). */
  onCursor(u) {
    const left = u.cursor.left;
    if (this.cursorFromOutside || !(left >= 0)) return;
    const t = u.posToVal(left, 'x');
    if (!Number.isFinite(t) || t === this.cursorT) return;
    this.cursorT = t;
    this.root.dataset.cursorT = String(t);
    this.opts.onCursor?.(t);
  }

  /** Moves every chart's cursor to time `t` (s), e.g. from the robot view's slider; nothing when `t` is out of view. */
  showTime(t) {
    const u = this.charts[0];
    if (!u || !Number.isFinite(t)) return;
    const left = u.valToPos(t, 'x');
    if (!(left >= 0 && left <= u.over.clientWidth)) return;
    this.cursorFromOutside = true;
    try {
      u.setCursor({ left, top: u.over.clientHeight / 2 }, true, true);
    } finally {
      this.cursorFromOutside = false;
    }
    this.cursorT = t;
    this.root.dataset.cursorT = String(t);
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
    this.resetY();
    if (this.extent) this.setX(this.extent[0], this.extent[1]);
    for (const u of this.charts) u.setScale('y', {});
    this.recordY();
  }
}

/**
 * Series are drawn last-overlaid first (so the first run is on top); the legend lists them in overlay order. uPlot
 * keeps references to its legend cells, so moving the rows leaves the live values working.
 */
function orderLegend(u, n) {
  const rows = [...u.root.querySelectorAll('.u-legend .u-series')];
  if (rows.length < 3 || n < 2) return;
  const parent = rows[0].parentNode;
  const runs = rows.slice(1, n + 1).reverse();
  for (const r of [rows[0], ...runs, ...rows.slice(n + 1)]) parent.append(r);
}

/** With the cursor away, the legend shows each series' value at the right edge of the view, not "—". */
export function restLegend(u) {
  if (u.cursor.left >= 0 && u.cursor.idx !== null && u.cursor.idx !== undefined) return;
  const t = u.data[0];
  if (!t?.length) return;
  let i = t.length - 1;
  while (i > 0 && t[i] > u.scales.x.max) i--;
  if (u.legend.idx === i) return;
  u.setLegend({ idx: i }, false);
}

/** Ctrl/⌘+wheel zooms around the cursor; Shift+drag pans. Plain drag (uPlot's own) selects a range to zoom. */
function panZoomPlugin(grid, rec) {
  return {
    hooks: {
      ready(u) {
        const over = u.over;
        // uPlot's double-click resets x (and so every chart through the sync); it also forgets this chart's y zoom.
        over.addEventListener('dblclick', () => { rec.yRange = null; delete rec.card.dataset.yZoom; u.setScale('y', {}); grid.recordY(); });
        over.addEventListener('mousedown', () => { grid.dragSource = u; });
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
