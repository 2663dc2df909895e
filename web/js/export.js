// Export of an experiment's spec, metrics and trajectory as JSON or CSV. Everything comes from the same origin.

import { api } from './api.js';
import { fmt, slug, shortId } from './format.js';

function download(filename, mime, text) {
  const url = URL.createObjectURL(new Blob([text], { type: mime }));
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

/** Metrics as CSV: one row per metric, one column per joint (full precision). */
export function metricsCsv(metrics) {
  const rows = [['metric', 'joint_1', 'joint_2']];
  for (const [k, v] of Object.entries(metrics ?? {})) {
    if (Array.isArray(v)) rows.push([k, ...v.map((x) => (x === null ? '' : String(x)))]);
    else if (v && typeof v === 'object') for (const [bk, bv] of Object.entries(v)) rows.push([`fixed_time_bounds.${bk}`, String(bv), '']);
    else if (v !== null && v !== undefined) rows.push([k, String(v), '']);
  }
  return csv(rows);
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
