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
  const rows = jointRows(items);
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
    for (const [j, row] of rows.entries()) {
      const values = items.map((it, k) => (row.cols[k] < 0 ? null : it.exp.metrics?.[key]?.[row.cols[k]] ?? null));
      const finite = values.filter((v) => typeof v === 'number' && Number.isFinite(v));
      const best = items.length > 1 && finite.length > 1 ? Math.min(...finite) : null;
      body.push(h('tr', { dataset: { metric: key, joint: String(j), jointName: row.name ?? undefined } },
        h('th', { scope: 'row', title: note }, `${label}`, h('span', { class: 'joint' }, ` ${row.label}`)),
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
  // Runs on URDF models: the bound of each joint, and the first time a joint left its URDF limits.
  const perJoint = items.some((it) => it.exp.metrics?.fixed_time_bounds_per_joint?.length);
  if (perJoint) {
    for (const [j, row] of rows.entries()) {
      body.push(h('tr', { dataset: { metric: 'bound_total_joint', joint: String(j), jointName: row.name ?? undefined } },
        h('th', { scope: 'row' }, 'T₁ + T₂ + T₃', h('span', { class: 'joint' }, ` ${row.label}`)), h('td', { class: 'unit' }, 's'),
        items.map((it, k) => {
          const b = row.cols[k] < 0 ? null : it.exp.metrics?.fixed_time_bounds_per_joint?.[row.cols[k]];
          return b ? cell(b.total ?? null, { 'data-metric': 'bound_total_joint', 'data-joint': String(j), 'data-exp-id': it.id })
            : h('td', { class: 'num na', 'data-exp-id': it.id, 'data-value': '' }, '—');
        })));
    }
  }
  if (items.some((it) => it.exp.metrics && 'joint_limit_violation' in it.exp.metrics)) {
    body.push(h('tr', { class: 'section' }, h('th', { colspan: 2 + items.length, scope: 'colgroup' }, 'Joint limits (URDF)')));
    body.push(h('tr', { dataset: { metric: 'joint_limit_violation' } },
      h('th', { scope: 'row', title: 'the first sample time at which a joint is outside its URDF position limits' }, 'First joint-limit violation'),
      h('td', { class: 'unit' }, ''),
      items.map((it) => {
        const m = it.exp.metrics;
        const v = m?.joint_limit_violation;
        const text = !m || !('joint_limit_violation' in m) ? '—' : v ? violationText(v) : 'none';
        return h('td', { class: `violation${v ? ' bad' : ''}`, 'data-metric': 'joint_limit_violation', 'data-exp-id': it.id,
          'data-value': v ? String(v.time) : '' }, text);
      })));
  }
  const caption = h('caption', {}, 'Lowest value per row in bold. Settling tolerance, transient time and HF window are those of each experiment’s spec.');
  root.replaceChildren(h('div', { class: 'table-scroll' }, h('table', { class: 'metrics-table' }, caption, h('thead', {}, head), h('tbody', {}, body))));
}

/** "t = 1.234 s: elbow_joint (joint 3) at 2.1, limits [−1, 1]". */
export function violationText(v) {
  return `t = ${fmt(v.time)} s: ${v.name} (joint ${v.joint}) at ${fmt(v.position)}, limits [${fmt(v.lower)}, ${fmt(v.upper)}]`;
}

/**
 * The joint rows of the table: [{name, label, cols: [column of each item, −1 if absent]}]. The paper arm's runs
 * (no joint names) have rows by number, at least two; runs on URDF models a row per joint name of any of them, in
 * the order they first appear, so runs on different models line up by name.
 */
export function jointRows(items) {
  const named = items.some((it) => it.exp.metrics?.joints?.length);
  if (!named) {
    const n = Math.max(2, ...items.map((it) => it.exp.metrics?.iae?.length ?? 0));
    return Array.from({ length: n }, (_, j) => ({ name: null, label: `joint ${j + 1}`, cols: items.map(() => j) }));
  }
  const names = items.map((it) => it.exp.metrics?.joints ?? (it.exp.metrics?.iae ?? []).map((_, j) => `joint ${j + 1} (paper arm)`));
  const all = [...new Set(names.flat())];
  return all.map((n) => {
    const first = names.find((ns) => ns.includes(n));
    return { name: n, label: `joint ${first.indexOf(n) + 1} ${n}`, cols: names.map((ns) => ns.indexOf(n)) };
  });
}

export { SUB };
