// Export of an experiment's spec, metrics and trajectory as JSON or CSV. Everything comes from the same origin.

import { api } from './api.js';
import { fmt, slug, shortId } from './format.js';

export function download(filename, mime, text) {
  const url = URL.createObjectURL(text instanceof Blob ? text : new Blob([text], { type: mime }));
  const a = document.createElement('a');
  a.href = url;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}

/** Flattens a JSON value into [pointer, value] rows (RFC 6901 pointers). */
export function flatten(value, prefix = '', out = []) {
  if (value !== null && typeof value === 'object') {
    const entries = Array.isArray(value) ? value.map((v, i) => [String(i), v]) : Object.entries(value);
    if (!entries.length) out.push([prefix || '/', Array.isArray(value) ? '[]' : '{}']);
    for (const [k, v] of entries) flatten(v, `${prefix}/${k.replace(/~/g, '~0').replace(/\//g, '~1')}`, out);
  } else {
    out.push([prefix || '/', value === null ? 'null' : String(value)]);
  }
  return out;
}

const csvCell = (s) => (/[",\n]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s);
const csv = (rows) => `${rows.map((r) => r.map((c) => csvCell(String(c))).join(',')).join('\n')}\n`;

/** Units of the metrics the API reports (per joint unless noted). */
export const METRIC_UNITS = {
  iae: 'rad·s', ise: 'rad²·s', itae: 'rad·s²', rms_error: 'rad', rms_error_after_transient: 'rad',
  max_abs_error_after_transient: 'rad', settling_time: 's', control_effort: 'N²·m²·s', control_tv_rate: 'N·m/s',
  control_hf_rms: 'N·m', max_abs_torque: 'N·m', steps: '1', fixed_time_bounds: 's',
};

const BOUND_KEYS = ['t1', 't2', 't3', 'total'];
const VIOLATION_KEYS = [['time', 's'], ['joint', '1'], ['name', ''], ['position', 'rad or m'], ['lower', 'rad or m'], ['upper', 'rad or m']];
const cellText = (x) => (x === null || x === undefined ? '' : String(x));

/**
 * Metrics as CSV: one row per metric with its unit, one column per joint (full precision). A run on a URDF model
 * (n joints, `joints` its names) has n joint columns named `joint_<i> <name>`, its per-joint fixed-time bounds as
 * rows `fixed_time_bounds_per_joint.<t1|t2|t3|total>` and its first joint-limit violation as rows
 * `joint_limit_violation.<field>` (`none` if there was none).
 */
export function metricsCsv(metrics) {
  const names = metrics?.joints ?? null;
  const n = Math.max(2, names?.length ?? 0, ...Object.values(metrics ?? {}).map((v) => (Array.isArray(v) ? v.length : 0)));
  const pad = (cells) => [...cells, ...Array(Math.max(0, n - cells.length)).fill('')];
  const rows = [['metric', 'unit', ...Array.from({ length: n }, (_, j) => (names?.[j] ? `joint_${j + 1} ${names[j]}` : `joint_${j + 1}`))]];
  for (const [k, v] of Object.entries(metrics ?? {})) {
    if (k === 'joints') continue;
    if (k === 'fixed_time_bounds_per_joint' && Array.isArray(v)) {
      for (const b of BOUND_KEYS) rows.push([`${k}.${b}`, 's', ...pad(v.map((x) => cellText(x?.[b])))]);
    } else if (k === 'joint_limit_violation') {
      if (!v) rows.push([k, '', ...pad(['none'])]);
      else for (const [f, u] of VIOLATION_KEYS) rows.push([`${k}.${f}`, u, ...pad([cellText(v[f])])]);
    } else if (Array.isArray(v)) rows.push([k, METRIC_UNITS[k] ?? '', ...pad(v.map(cellText))]);
    else if (v && typeof v === 'object') for (const [bk, bv] of Object.entries(v)) rows.push([`fixed_time_bounds.${bk}`, 's', ...pad([String(bv)])]);
    else if (v !== null && v !== undefined) rows.push([k, METRIC_UNITS[k] ?? '', ...pad([String(v)])]);
  }
  return csv(rows);
}

/**
 * The metrics of several experiments side by side: one row per metric and joint, one column per experiment (named
 * in the header, ids in a comment line).
 */
export function comparisonMetricsCsv(exps, names) {
  const keys = [...new Set(exps.flatMap((e) => Object.keys(e.metrics ?? {})))];
  const rows = [['metric', 'unit', 'joint', ...names]];
  const val = (x) => (x === null || x === undefined ? '' : String(x));
  for (const k of keys) {
    if (k === 'joints') {
      // Runs on URDF models: the joint names, one row per joint number (the rows below are by joint number too).
      const n = Math.max(...exps.map((e) => e.metrics?.joints?.length ?? 0));
      for (let j = 0; j < n; j++) rows.push(['joint_name', '', String(j + 1), ...exps.map((e) => val(e.metrics?.joints?.[j]))]);
      continue;
    }
    if (k === 'fixed_time_bounds_per_joint') {
      const n = Math.max(...exps.map((e) => e.metrics?.[k]?.length ?? 0));
      for (const b of BOUND_KEYS) for (let j = 0; j < n; j++) rows.push([`${k}.${b}`, 's', String(j + 1), ...exps.map((e) => val(e.metrics?.[k]?.[j]?.[b]))]);
      continue;
    }
    if (k === 'joint_limit_violation') {
      for (const [f, u] of VIOLATION_KEYS) {
        rows.push([`${k}.${f}`, u, '', ...exps.map((e) => {
          if (!e.metrics || !(k in e.metrics)) return '';
          return e.metrics[k] ? val(e.metrics[k][f]) : 'none';
        })]);
      }
      continue;
    }
    if (k === 'fixed_time_bounds') {
      for (const b of ['t1', 't2', 't3', 'total']) rows.push([`fixed_time_bounds.${b}`, 's', '', ...exps.map((e) => { const x = e.metrics?.fixed_time_bounds?.[b]; return x === null || x === undefined ? '' : String(x); })]);
      continue;
    }
    const joints = Math.max(1, ...exps.map((e) => (Array.isArray(e.metrics?.[k]) ? e.metrics[k].length : 1)));
    for (let j = 0; j < joints; j++) {
      rows.push([k, METRIC_UNITS[k] ?? '', Array.isArray(exps.find((e) => e.metrics?.[k] !== undefined)?.metrics?.[k]) ? String(j + 1) : '',
        ...exps.map((e) => { const v = e.metrics?.[k]; const x = Array.isArray(v) ? v[j] : j === 0 ? v : null; return x === null || x === undefined ? '' : String(x); })]);
    }
  }
  return `# foftsim metrics; experiments: ${exps.map((e, i) => `${names[i]} = ${e.id}`).join('; ')}
${csv(rows)}`;
}

/** Units of the trajectory's columns (joint columns get the joint number appended). */
const COLUMN_UNITS = { t: 's', q: 'rad', dq: 'rad/s', q_d: 'rad', q_err: 'rad', tau: 'N·m', s: '1', disturbance: 'N·m' };

/**
 * The full-resolution trajectories of several experiments in one long-format CSV: a `run` column (the name), the
 * experiment id, then the trajectory's columns. Units are in the column names ("q1 [rad]").
 */
export async function comparisonTrajectoryCsv(exps, names) {
  const trajs = await Promise.all(exps.map((e) => api.trajectory(e.id)));
  const keys = Object.keys(trajs[0] ?? {}).filter((k) => k !== 't');
  // Runs with different joint counts (URDF models) share columns by joint number, up to the largest count; a run
  // without a joint leaves its cells empty. Which joint a number is, per run, is in the comment lines.
  const width = (k) => Math.max(...trajs.map((tr) => (Array.isArray(tr[k]?.[0]) ? tr[k].length : 0)));
  const cols = ['t', ...keys.flatMap((k) => (width(k) ? Array.from({ length: width(k) }, (_, j) => `${k}${j + 1}`) : [k]))];
  const header = ['run', 'experiment_id', ...cols.map((c) => `${c} [${COLUMN_UNITS[c.replace(/[0-9]+$/, '')] ?? '1'}]`)];
  const jointLines = exps.map((e, r) => (e.metrics?.joints?.length
    ? `# joints of ${names[r]} (${e.spec?.model ?? 'model'}): ${e.metrics.joints.map((n, j) => `${j + 1} = ${n}`).join(', ')}` : null)).filter(Boolean);
  const lines = [`# foftsim comparison, long format: one row per run and sample time; ${exps.length} runs at full resolution`,
    ...(jointLines.length ? [...jointLines, '# prismatic joints: positions in m, forces in N (the units below are those of revolute joints)'] : []),
    header.map((c) => csvCell(c)).join(',')];
  trajs.forEach((tr, r) => {
    const empty = new Array(tr.t.length);
    const series = [tr.t, ...keys.flatMap((k) => (width(k) ? Array.from({ length: width(k) }, (_, j) => tr[k]?.[j] ?? empty) : [tr[k]]))];
    const run = csvCell(names[r]);
    for (let i = 0; i < tr.t.length; i++) lines.push(`${run},${exps[r].id},${series.map((s) => (s[i] === null || s[i] === undefined ? '' : s[i])).join(',')}`);
  });
  return `${lines.join('\n')}\n`;
}

export async function exportExperiment(exp, what) {
  const base = `foftsim-${slug(exp.name || exp.spec?.controller?.type || 'experiment')}-${shortId(exp.id)}`;
  switch (what) {
    case 'spec.json': return download(`${base}-spec.json`, 'application/json', `${JSON.stringify(exp.spec, null, 2)}\n`);
    case 'spec.csv': return download(`${base}-spec.csv`, 'text/csv', csv([['pointer', 'value'], ...flatten(exp.spec)]));
    case 'metrics.json': return download(`${base}-metrics.json`, 'application/json', `${JSON.stringify(exp.metrics, null, 2)}\n`);
    case 'metrics.csv': return download(`${base}-metrics.csv`, 'text/csv', metricsCsv(exp.metrics));
    case 'trajectory.json': {
      const traj = await api.trajectory(exp.id);
      return download(`${base}-trajectory.json`, 'application/json', JSON.stringify(traj));
    }
    case 'trajectory.csv': {
      const res = await fetch(api.trajectoryCsvUrl(exp.id));
      if (!res.ok) throw new Error(`trajectory CSV: HTTP ${res.status}`);
      return download(`${base}-trajectory.csv`, 'text/csv', await res.text());
    }
    case 'all.json': {
      const traj = await api.trajectory(exp.id);
      return download(`${base}.json`, 'application/json', JSON.stringify({ experiment: exp, trajectory: traj }));
    }
    default: throw new Error(`unknown export ${what}`);
  }
}

export const EXPORTS = [
  ['spec.json', 'Spec (JSON)'], ['spec.csv', 'Spec (CSV)'],
  ['metrics.json', 'Metrics (JSON)'], ['metrics.csv', 'Metrics (CSV)'],
  ['trajectory.json', 'Trajectory (JSON, full resolution)'], ['trajectory.csv', 'Trajectory (CSV, full resolution)'],
  ['all.json', 'Everything (JSON)'],
];

export { fmt };
