// The study view: progress of the whole study (counts per status, a bar; SSE with polling fallback), then its results:
// percentile band plots per variant, box plots of a metric per cell and variant, a heatmap for a 2-axis grid, the
// paired comparison in words and numbers, and the sortable runs table (CSV export; a run opens as an experiment).

import { studies, TERMINAL, watch } from './api.js';
import { download, METRIC_UNITS } from './export.js';
import { figureSvg, svgToPng } from './figure.js';
import { fmt, h, shortId, slug } from './format.js';
import { METRIC_ROWS } from './metrics.js';
import { BandGrid, boxPlotSvg, heatmapTable, SIGNALS, variantColor, variantLabel } from './study-charts.js';

const STATUSES = ['queued', 'running', 'succeeded', 'failed', 'cancelled'];

/** Every per-joint metric of the API, with the label of the metrics table where it has one. */
export const STUDY_METRICS = [
  ['settling_time', 'Settling time'], ['iae', 'IAE ∫|q̄| dt'], ['ise', 'ISE ∫q̄² dt'], ['itae', 'ITAE ∫t|q̄| dt'],
  ['rms_error', 'RMS q̄'], ['rms_error_after_transient', 'RMS q̄ after transient'],
  ['max_abs_error_after_transient', 'max |q̄| after transient'], ['control_effort', 'Control effort ∫τ² dt'],
  ['control_tv_rate', 'Control TV rate Σ|Δτ|/T'], ['control_hf_rms', 'HF rms of τ'], ['max_abs_torque', 'max |τ|'],
].map(([k, l]) => [k, METRIC_ROWS.find((r) => r[0] === k)?.[1] ?? l, METRIC_UNITS[k] ?? '']);

/** What "better" means for a metric, in words (lower is better for every one). */
const BETTER = {
  settling_time: 'settles faster', iae: 'has a lower IAE', ise: 'has a lower ISE', itae: 'has a lower ITAE',
  rms_error: 'has a lower RMS error', rms_error_after_transient: 'has a lower steady-state RMS error',
  max_abs_error_after_transient: 'has a lower steady-state peak error', control_effort: 'uses less control effort',
  control_tv_rate: 'chatters less (TV rate of τ)', control_hf_rms: 'chatters less (HF rms of τ)', max_abs_torque: 'needs less peak torque',
};
const SUB = ['₁', '₂', '₃', '₄'];

/** −0.2612 with an interval of half-width 0.0089 → "−0.261": as many decimals as the interval's first digit. */
export function roundTo(v, halfWidth) {
  if (typeof v !== 'number' || !Number.isFinite(v)) return fmt(v);
  if (!(halfWidth > 0)) return fmt(v);
  const d = Math.max(0, Math.min(12, -Math.floor(Math.log10(halfWidth))));
  return (Math.abs(v) >= 1e5 || (Math.abs(v) < 1e-3 && v !== 0) ? fmt(v) : v.toFixed(d)).replace(/^-/, '−');
}

const pct = (x) => `${(x * 100).toFixed(1)} %`;

/**
 * The paired comparison of one metric and joint in words: "FoFtNTSM settles faster in 97.3 % of 1000 paired runs;
 * mean difference −0.26 s [−0.27, −0.25]". The subject is the variant that is better in more pairs; the difference is
 * subject − other.
 */
export function comparisonSentence(c, unit = '') {
  if (!c || !(c.n_pairs > 0)) return `${variantLabel(c?.a)} vs ${variantLabel(c?.b)}: no pair has both values.`;
  const aWins = c.a_better >= c.b_better;
  const [who, other, frac] = aWins ? [c.a, c.b, c.a_better] : [c.b, c.a, c.b_better];
  const sign = aWins ? 1 : -1;
  const mean = sign * c.mean_difference;
  const ci = c.ci95 ? [sign * c.ci95[0], sign * c.ci95[1]].sort((x, y) => x - y) : null;
  const half = ci ? (ci[1] - ci[0]) / 2 : 0;
  const u = unit ? ` ${unit}` : '';
  const what = BETTER[c.metric] ?? `has a lower ${c.metric}`;
  const p = c.wilcoxon_p === null || c.wilcoxon_p === undefined ? '' : `; Wilcoxon p = ${c.wilcoxon_p < 1e-4 ? c.wilcoxon_p.toExponential(1).replace('e', 'e') : fmt(c.wilcoxon_p)}`;
  return `${variantLabel(who)} ${what} than ${variantLabel(other)} in ${pct(frac)} of ${c.n_pairs.toLocaleString('en')} paired runs; ` +
    `mean difference ${roundTo(mean, half)}${u}${ci ? ` [${roundTo(ci[0], half)}, ${roundTo(ci[1], half)}]` : ''}${p}`;
}

function axisText(axes, symbolOf) {
  return Object.entries(axes ?? {}).map(([p, v]) => `${symbolOf(p)} = ${fmt(v)}`).join(', ');
}

export class StudyView {
  /**
   * `root` is the study panel; `symbolOf(pointer)` gives the paper's symbol of a spec field (the form's);
   * `say(message, kind)` shows a toast.
   */
  constructor(root, { symbolOf = (p) => p, say = () => {} } = {}) {
    this.root = root;
    this.symbolOf = symbolOf;
    this.say = say;
    this.study = null;
    this.stop = null;
    this.sort = 'index';
    this.cell = 0;
    this.metric = 'settling_time';
    this.runs = { items: [], next: null };
    this.build();
  }

  build() {
    const $ = (id) => this.root.querySelector(id);
    this.el = {
      title: $('#study-title'), status: $('#study-status'), bar: $('#study-bar'), counts: $('#study-counts'), text: $('#study-progress-text'),
      cancel: $('#study-cancel'), results: $('#study-results'), cellSel: $('#study-cell'), bands: $('#study-bands'),
      comparison: $('#study-comparison'), metricSel: $('#study-metric'), boxes: $('#study-boxes'), heat: $('#study-heatmap'),
      heatBox: $('#study-heatmap-box'), heatVariant: $('#study-heat-variant'), heatJoint: $('#study-heat-joint'),
      runsBody: $('#study-runs-body'), runsHead: $('#study-runs-head'), more: $('#study-runs-more'), csv: $('#study-csv'),
      figSvg: $('#study-fig-svg'), figPng: $('#study-fig-png'), remove: $('#study-delete'),
    };
    this.bandGrid = new BandGrid(this.el.bands);
    this.bandGrid.onExport = (indices, kind) => this.exportFigure(indices, kind);
    this.el.metricSel.replaceChildren(...STUDY_METRICS.map(([k, l, u]) => h('option', { value: k }, `${l}${u ? ` [${u}]` : ''}`)));
    this.el.metricSel.addEventListener('change', () => { this.metric = this.el.metricSel.value; this.renderSummary(); });
    this.el.cellSel.addEventListener('change', () => { this.cell = Number(this.el.cellSel.value); this.renderSummary(); this.loadBands(); });
    for (const s of [this.el.heatVariant, this.el.heatJoint]) s.addEventListener('change', () => this.renderHeatmap());
    this.el.cancel.addEventListener('click', async () => {
      this.el.cancel.disabled = true;
      try { await studies.cancel(this.study.id); this.say('Cancelling the study…'); } catch (err) { this.say(`Cancel failed: ${err.message}`, 'error'); this.el.cancel.disabled = false; }
    });
    this.el.remove.addEventListener('click', () => this.deleteStudy());
    this.el.more.addEventListener('click', () => this.loadRuns({ append: true }));
    this.el.csv.addEventListener('click', () => this.exportCsv());
    this.el.figSvg.addEventListener('click', () => this.exportFigure(this.bandGrid.cards.map((_, i) => i), 'svg'));
    this.el.figPng.addEventListener('click', () => this.exportFigure(this.bandGrid.cards.map((_, i) => i), 'png'));
  }

  /** Shows `study` (the API's Study) and follows it until it is final. */
  show(study) {
    this.stop?.();
    this.study = study;
    this.summary = null;
    this.cell = 0;
    this.sort = 'index';
    this.root.hidden = false;
    this.el.results.hidden = true;
    this.root.dataset.id = study.id;
    this.el.title.textContent = study.name || `Study ${shortId(study.id)}`;
    this.progress(study);
    if (TERMINAL.has(study.status)) { this.finish(study); return; }
    this.stop = watch(study, {
      get: studies.get,
      eventsUrl: `/studies/${encodeURIComponent(study.id)}/events`,
      onProgress: (ev) => this.progress({ ...this.study, ...ev }),
      onDone: (final) => this.finish(final),
      onError: (err) => this.say(`Lost the study: ${err.message}`, 'error'),
    });
  }

  hide() {
    this.stop?.();
    this.study = null;
    this.root.hidden = true;
    this.bandGrid.destroy();
  }

  progress(st) {
    const total = st.total ?? STATUSES.reduce((s, k) => s + (st.counts?.[k] ?? 0), 0);
    const c = st.counts ?? {};
    const done = (c.succeeded ?? 0) + (c.failed ?? 0) + (c.cancelled ?? 0);
    const p = Math.round((st.progress ?? (total ? done / total : 0)) * 1000) / 10;
    this.root.dataset.status = st.status;
    this.el.status.textContent = st.status;
    this.el.status.className = `badge status-${st.status}`;
    this.el.bar.max = 1000;
    this.el.bar.value = Math.round(p * 10);
    this.el.bar.setAttribute('aria-valuetext', `${p} %`);
    this.el.text.textContent = `${done.toLocaleString('en')} of ${total.toLocaleString('en')} runs finished (${p.toFixed(1)} %)`;
    this.el.counts.replaceChildren(...STATUSES.map((s) => h('li', { dataset: { status: s, count: String(c[s] ?? 0) } },
      h('span', { class: `badge status-${s}` }, s), ` ${(c[s] ?? 0).toLocaleString('en')}`)));
    this.el.cancel.hidden = TERMINAL.has(st.status);
    this.el.cancel.disabled = false;
    this.el.remove.hidden = !TERMINAL.has(st.status);
  }

  async finish(final) {
    this.study = final;
    this.progress(final);
    try {
      this.summary = final.summary ?? await studies.summary(final.id);
    } catch (err) {
      this.say(`Could not load the study's summary: ${err.message}`, 'error');
      return;
    }
    const cells = this.summary.cells ?? [];
    this.el.cellSel.replaceChildren(...cells.map((c) => h('option', { value: String(c.index) },
      `cell ${c.index}${Object.keys(c.axes ?? {}).length ? `: ${axisText(c.axes, this.symbolOf)}` : ''}`)));
    this.el.cellSel.closest('.field').hidden = cells.length < 2;
    const variants = this.summary.variants ?? [];
    this.el.heatVariant.replaceChildren(...variants.map((v) => h('option', { value: v }, variantLabel(v))));
    this.el.results.hidden = false;
    this.renderSummary();
    await Promise.all([this.loadBands(), this.loadRuns()]);
    this.root.dataset.ready = 'true';
    this.onFinished?.(final);
  }

  variants() {
    return this.summary?.variants ?? this.study?.variants ?? [];
  }

  async loadBands() {
    const id = this.study.id;
    const cell = this.cell;
    try {
      const out = {};
      for (const sig of SIGNALS) {
        out[sig.key] = await Promise.all(this.variants().map(async (variant, index) => {
          const data = await studies.bands(id, { cell, variant, signal: sig.key });
          return { variant, index, n: data.n, data };
        }));
        out[sig.key] = out[sig.key].filter((p) => p.n > 0 && p.data.t?.length);
      }
      if (this.study?.id !== id || this.cell !== cell) return;
      const c = this.summary.cells?.find((x) => x.index === cell);
      this.bandGrid.set(out, { cellLabel: this.summary.cells?.length > 1 ? `cell ${cell}: ${axisText(c?.axes, this.symbolOf)}` : '' });
      this.el.bands.dataset.ready = String(this.bandGrid.charts.length);
    } catch (err) {
      this.say(`Could not load the bands: ${err.message}`, 'error');
    }
  }

  /** The comparison sentences (of the chosen cell), the box plots and the heatmap. */
  renderSummary() {
    const s = this.summary;
    if (!s) return;
    const unitOf = (m) => METRIC_UNITS[m] ?? '';
    const cmp = (s.comparisons ?? []).filter((c) => c.cell === this.cell);
    const key = ['settling_time', 'rms_error_after_transient', 'control_hf_rms', 'iae'];
    const lines = [];
    for (const m of key) {
      for (const c of cmp.filter((x) => x.metric === m).sort((x, y) => x.joint - y.joint)) {
        lines.push(h('li', { dataset: { metric: c.metric, joint: String(c.joint), a: c.a, b: c.b } },
          h('strong', {}, `joint ${c.joint}: `), comparisonSentence(c, unitOf(c.metric))));
      }
    }
    const settled = (s.settled ?? []).filter((x) => x.cell === this.cell && x.fraction !== null && x.fraction !== undefined).map((x) => h('li', { dataset: { variant: x.variant, joint: String(x.joint) } },
      `${variantLabel(x.variant)}, joint ${x.joint}: settled in ${x.settled.toLocaleString('en')} of ${x.n.toLocaleString('en')} runs (${pct(x.fraction)}` +
      `${x.ci95 ? `, 95 % CI ${pct(x.ci95[0])} – ${pct(x.ci95[1])}` : ''})`));
    this.el.comparison.replaceChildren(
      lines.length ? h('ul', { class: 'comparison-lines' }, lines) : h('p', { class: 'empty' }, 'One controller only: nothing to compare in pairs.'),
      settled.length ? h('ul', { class: 'settled-lines' }, settled) : null,
      this.statsTable(cmp));
    this.renderBoxes();
    this.renderHeatmap();
  }

  /** Every metric and joint of the chosen cell: mean [95 % CI] per variant, and the paired difference. */
  statsTable(cmp) {
    const s = this.summary;
    const variants = this.variants();
    const agg = (v, m, j) => s.metrics?.find((x) => x.cell === this.cell && x.variant === v && x.metric === m && x.joint === j)?.summary;
    const rows = [];
    for (const [m, label, unit] of STUDY_METRICS) {
      for (const j of [1, 2]) {
        const c = cmp.find((x) => x.metric === m && x.joint === j);
        rows.push(h('tr', { dataset: { metric: m, joint: String(j) } }, h('th', { scope: 'row' }, `${label} `, h('span', { class: 'joint' }, `joint ${j}`)), h('td', { class: 'unit' }, unit),
          variants.map((v) => {
            const a = agg(v, m, j);
            const half = a?.ci95 ? (a.ci95[1] - a.ci95[0]) / 2 : 0;
            return h('td', { class: 'num', dataset: { variant: v, mean: a?.mean ?? '' } }, a && a.mean !== null ? `${roundTo(a.mean, half)}${a.ci95 ? ` [${roundTo(a.ci95[0], half)}, ${roundTo(a.ci95[1], half)}]` : ''}` : '—');
          }),
          variants.length > 1 ? h('td', { class: 'num' }, c && c.n_pairs > 0 ? `${roundTo(c.mean_difference, c.ci95 ? (c.ci95[1] - c.ci95[0]) / 2 : 0)} · ${pct(c.a_better)} / ${pct(c.b_better)}` : '—') : null));
      }
    }
    return h('details', { class: 'study-stats-box' }, h('summary', {}, 'Every metric: means with 95 % intervals and the paired differences'),
      h('div', { class: 'table-scroll', tabindex: '0', role: 'region', 'aria-label': 'Every metric of the cell' }, h('table', { class: 'metrics-table study-stats' },
      h('caption', {}, `Means with their 95 % confidence intervals (Student t)${variants.length > 1 ? `; paired difference ${variantLabel(variants[0])} − ${variantLabel(variants[1])} and the share of pairs in which each is better` : ''}.`),
      h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Metric'), h('th', { scope: 'col' }, 'Unit'),
        variants.map((v) => h('th', { scope: 'col', class: 'num' }, h('span', { class: 'swatch', style: { background: variantColor(v, variants.indexOf(v)) }, 'aria-hidden': 'true' }), ` ${variantLabel(v)}`)),
        variants.length > 1 ? h('th', { scope: 'col', class: 'num' }, 'difference · better in') : null)),
      h('tbody', {}, rows))));
  }

  renderBoxes() {
    const s = this.summary;
    const [m, label, unit] = STUDY_METRICS.find(([k]) => k === this.metric);
    const variants = this.variants();
    const cells = s.cells ?? [];
    const many = cells.length > 1;
    this.el.boxes.replaceChildren(...[1, 2].map((j) => {
      const rows = [];
      for (const c of cells) {
        variants.forEach((v, index) => {
          const a = s.metrics?.find((x) => x.cell === c.index && x.variant === v && x.metric === m && x.joint === j)?.summary;
          rows.push({ label: `${many ? `c${c.index} ` : ''}${variantLabel(v)}`, variant: v, index, s: a, cell: c.index });
        });
      }
      const title = `${label} joint ${j}`;
      const desc = rows.map((r) => (r.s && r.s.n_valid > 0 ? `${r.label}: median ${fmt(r.s.median)}, p25–p75 ${fmt(r.s.p25)}–${fmt(r.s.p75)}, p5–p95 ${fmt(r.s.p5)}–${fmt(r.s.p95)}` : `${r.label}: no value`)).join('; ');
      const fig = h('figure', { class: 'box-card', dataset: { metric: m, joint: String(j) } }, h('figcaption', {}, `${title}: box p25–p75, line median, whiskers p5–p95, dot mean`));
      const holder = h('div', { role: 'img', 'aria-label': `${title}. ${desc}` });
      holder.innerHTML = boxPlotSvg(rows, { title: `${label}${SUB[j - 1] ? ` (joint ${j})` : ''}`, unit });
      fig.append(holder);
      return fig;
    }));
  }

  /** A heatmap of the chosen metric's median over the two axes of a 2-axis grid (hidden otherwise). */
  renderHeatmap() {
    const s = this.summary;
    const spec = this.study?.spec ?? {};
    const axes = spec.axes ?? [];
    const grid = (spec.design?.kind ?? 'grid') === 'grid' && axes.length === 2 && axes.every((a) => Array.isArray(a.values));
    this.el.heatBox.hidden = !grid;
    if (!grid) return;
    const [ra, ca] = axes;
    const variant = this.el.heatVariant.value || this.variants()[0];
    const j = Number(this.el.heatJoint.value || 1);
    const [m, label, unit] = STUDY_METRICS.find(([k]) => k === this.metric);
    // Cells of a grid: the first axis varies slowest.
    const value = (r, c) => {
      const cell = r * ca.values.length + c;
      return s.metrics?.find((x) => x.cell === cell && x.variant === variant && x.metric === m && x.joint === j)?.summary?.median ?? null;
    };
    this.el.heat.replaceChildren(heatmapTable({
      rowLabel: this.symbolOf(ra.pointer), colLabel: this.symbolOf(ca.pointer), rows: ra.values, cols: ca.values, value,
      caption: `Median ${label}${unit ? ` [${unit}]` : ''}, joint ${j}, ${variantLabel(variant)}: darker is higher (worse).`,
    }));
  }

  runColumns() {
    const axes = (this.study?.spec?.axes ?? []).map((a) => a.pointer);
    const metrics = [['settling_time', 'settling'], ['iae', 'IAE'], ['rms_error_after_transient', 'RMS after t_tr'], ['control_hf_rms', 'HF rms τ'], ['max_abs_torque', 'max |τ|']];
    return { axes, metrics };
  }

  async loadRuns({ append = false } = {}) {
    const id = this.study.id;
    try {
      const page = await studies.runs(id, { sort: this.sort, limit: 100, cursor: append ? this.runs.next : undefined });
      if (this.study?.id !== id) return;
      this.runs = { items: append ? [...this.runs.items, ...page.items] : page.items, next: page.next_cursor };
      this.renderRuns();
    } catch (err) {
      this.say(`Could not load the runs: ${err.message}`, 'error');
    }
  }

  renderRuns() {
    const { axes, metrics } = this.runColumns();
    const sortable = (key, label, cls = '') => {
      const cur = this.sort.replace(/^-/, '');
      const dir = this.sort.startsWith('-') ? 'descending' : 'ascending';
      return h('th', { scope: 'col', class: cls, 'aria-sort': cur === key ? dir : undefined },
        h('button', { type: 'button', class: 'sort', onclick: () => { this.sort = cur === key && !this.sort.startsWith('-') ? `-${key}` : key; this.loadRuns(); } }, label));
    };
    this.el.runsHead.replaceChildren(h('tr', {},
      sortable('index', 'cell · controller · replicate'), h('th', { scope: 'col', class: 'num' }, 'seed'),
      axes.map((p) => h('th', { scope: 'col', class: 'num' }, this.symbolOf(p))),
      h('th', { scope: 'col' }, 'status'),
      metrics.flatMap(([k, l]) => [1, 2].map((j) => sortable(`${k}${j}`, `${l} ${j} [${METRIC_UNITS[k]}]`, 'num'))),
      h('th', { scope: 'col' }, 'open')));
    this.el.runsBody.replaceChildren(...this.runs.items.map((r) => h('tr', { dataset: { id: r.experiment_id, variant: r.variant, cell: String(r.cell), replicate: String(r.replicate) } },
      h('td', {}, h('span', { class: 'swatch', style: { background: variantColor(r.variant, this.variants().indexOf(r.variant)) }, 'aria-hidden': 'true' }),
        ` c${r.cell} · ${variantLabel(r.variant)} · r${r.replicate}`, r.representative?.length ? h('small', { class: 'rep' }, ` ${r.representative.join(', ')}`) : null),
      h('td', { class: 'num' }, r.seed ?? '—'),
      axes.map((p) => h('td', { class: 'num' }, fmt(r.axes?.[p]))),
      h('td', {}, h('span', { class: `badge status-${r.status}` }, r.status)),
      metrics.flatMap(([k]) => [0, 1].map((j) => h('td', { class: 'num', dataset: { metric: `${k}${j + 1}` } },
        r.metrics ? (r.metrics[k]?.[j] === null && k === 'settling_time' ? 'never' : fmt(r.metrics[k]?.[j])) : '—'))),
      h('td', {}, h('a', { href: `#/experiments/${r.experiment_id}`, class: 'button small', 'aria-label': `Open run c${r.cell} ${variantLabel(r.variant)} r${r.replicate} as an experiment` },
        r.has_trajectory ? 'Open' : 'Open (metrics)')))));
    this.el.more.hidden = !this.runs.next;
  }

  async exportCsv() {
    try {
      const res = await fetch(studies.runsCsvUrl(this.study.id, { sort: this.sort }));
      if (!res.ok) throw new Error(`runs CSV: HTTP ${res.status}`);
      download(`foftsim-study-${slug(this.study.name || 'study')}-${shortId(this.study.id)}-runs.csv`, 'text/csv', await res.text());
    } catch (err) {
      this.say(`Export failed: ${err.message}`, 'error');
    }
    this.root.querySelector('details.menu')?.removeAttribute('open');
  }

  async exportFigure(indices, kind) {
    try {
      const title = `${this.study.name || `Study ${shortId(this.study.id)}`}: percentile bands`;
      const fig = figureSvg(this.bandGrid, indices, { title });
      const what = indices.length === 1 ? `${this.bandGrid.cards[indices[0]].q.key}${this.bandGrid.cards[indices[0]].j + 1}` : 'bands';
      const name = `foftsim-study-${what}-${slug(this.study.name || 'study')}`;
      if (kind === 'svg') download(`${name}.svg`, 'image/svg+xml', fig.svg);
      else download(`${name}@2x.png`, 'image/png', await svgToPng(fig, 2));
    } catch (err) {
      this.say(`Figure export failed: ${err.message}`, 'error');
    }
    this.root.querySelector('details.menu')?.removeAttribute('open');
  }

  async deleteStudy() {
    const st = this.study;
    if (!st || !window.confirm(`Delete the study “${st.name || shortId(st.id)}” and its ${st.total} runs? This cannot be undone.`)) return;
    try {
      await studies.remove(st.id);
      this.say('Study deleted.');
      this.hide();
      this.onDeleted?.(st);
    } catch (err) {
      this.say(`Delete failed: ${err.message}`, 'error');
    }
  }
}
