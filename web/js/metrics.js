// The side-by-side metrics table of the overlaid experiments, with the fixed-time bounds.

import { controllerLabel, fmt, h } from './format.js';

/** Rows of the table: [key, label, unit, note]. Per-joint metrics get one row per joint. */
export const METRIC_ROWS = [
  ['iae', 'IAE ∫|q̄| dt', 'rad·s', 'lower is better'],
  ['itae', 'ITAE ∫t|q̄| dt', 'rad·s²', 'lower is better'],
  ['rms_error_after_transient', 'RMS q̄ after transient', 'rad', 't ≥ transient time'],
  ['settling_time', 'Settling time', 's', '|q̄| stays below the tolerance'],
  ['control_tv_rate', 'Control TV rate Σ|Δτ|/T', 'N·m/s', 'chattering index'],
  ['control_hf_rms', 'HF rms of τ', 'N·m', 'τ minus its moving average'],
  ['max_abs_torque', 'max |τ|', 'N·m', ''],
];

export const BOUND_ROWS = [
  ['t1', 'T₁ reaching phase (Eq. 25)'],
  ['t2', 'T₂ sliding phase (Eq. 35)'],
  ['t3', 'T₃ error manifold'],
  ['total', 'T₁ + T₂ + T₃'],
];

const SUB = ['₁', '₂', '₃', '₄'];

function cell(value, attrs, best) {
  const text = value === null && attrs['data-metric'] === 'settling_time' ? 'never' : fmt(value);
  return h('td', { ...attrs, class: `num${best ? ' best' : ''}`, 'data-value': value === null || value === undefined ? '' : String(value) }, text);
}

/**
 * Renders the table for `items`: [{id, label, color, exp}] (exp is the API's Experiment, metrics may be null).
 */
export function renderMetrics(root, items, diffs = []) {
  if (!items.length) {
    root.replaceChildren(h('p', { class: 'empty' }, 'Metrics of the experiments on the charts appear here.'));
    return;
  }
  const joints = Math.max(2, ...items.map((it) => it.exp.metrics?.iae?.length ?? 0));
  const head = h('tr', {}, h('th', { scope: 'col' }, 'Metric'), h('th', { scope: 'col' }, 'Unit'),
    items.map((it) => h('th', { scope: 'col', class: 'exp-col', dataset: { expId: it.id } },
      h('span', { class: 'swatch', style: { background: it.color }, 'aria-hidden': 'true' }),
      h('a', { href: `#/experiments/${it.id}` }, it.label),
      h('small', {}, `${it.fullName && it.fullName !== it.label ? it.fullName : controllerLabel(it.exp.spec?.controller?.type)}${it.exp.status !== 'succeeded' ? ` · ${it.exp.status}` : ''}`))));
  const body = [];
  if (diffs.length) {
    body.push(h('tr', { class: 'section' }, h('th', { colspan: 2 + items.length, scope: 'colgroup' }, 'Parameters that differ')));
    for (const d of diffs) {
      body.push(h('tr', { class: 'param', dataset: { param: d.ptr } }, h('th', { scope: 'row' }, d.sym), h('td', { class: 'unit' }, ''),
        items.map((it, k) => h('td', { class: 'num' }, d.values[k]))));
    }
  }
  body.push(h('tr', { class: 'section' }, h('th', { colspan: 2 + items.length, scope: 'colgroup' }, 'Tracking and control (true error q̄ = q − q_d)')));
  for (const [key, label, unit, note] of METRIC_ROWS) {
    for (let j = 0; j < joints; j++) {
      const values = items.map((it) => it.exp.metrics?.[key]?.[j] ?? null);
      const finite = values.filter((v) => typeof v === 'number' && Number.isFinite(v));
      const best = items.length > 1 && finite.length > 1 ? Math.min(...finite) : null;
      body.push(h('tr', { dataset: { metric: key, joint: String(j) } },
        h('th', { scope: 'row', title: note }, `${label}`, h('span', { class: 'joint' }, ` joint ${j + 1}`)),
        h('td', { class: 'unit' }, unit),
        items.map((it, k) => cell(values[k], { 'data-metric': key, 'data-joint': String(j), 'data-exp-id': it.id },
          best !== null && values[k] === best && finite.some((v) => v !== best)))));
    }
  }
  body.push(h('tr', { class: 'section' }, h('th', { colspan: 2 + items.length, scope: 'colgroup' },
    'Fixed-time bounds (FoFtNTSM only; conservative facts about the gains, not predictions)')));
  for (const [key, label] of BOUND_ROWS) {
    body.push(h('tr', { dataset: { metric: `bound_${key}` } },
      h('th', { scope: 'row' }, label), h('td', { class: 'unit' }, 's'),
      items.map((it) => {
        const b = it.exp.metrics?.fixed_time_bounds;
        return b ? cell(b[key] ?? null, { 'data-metric': `bound_${key}`, 'data-exp-id': it.id })
          : h('td', { class: 'num na', 'data-metric': `bound_${key}`, 'data-exp-id': it.id, 'data-value': '' }, '—');
      })));
  }
  const caption = h('caption', {}, 'Lowest value per row in bold. Settling tolerance, transient time and HF window are those of each experiment’s spec.');
  root.replaceChildren(h('div', { class: 'table-scroll' }, h('table', { class: 'metrics-table' }, caption, h('thead', {}, head), h('tbody', {}, body))));
}

export { SUB };
