// A stand-in for the foftsim service that follows the HTTP contract of ARCHITECTURE.md with synthetic data.
// For working on the page without the real service: `node tests/browser/mock-server.mjs [port]`.
// The browser test itself runs against the real service (scripts/test-browser.sh).
// With FOFTSIM_BIN=path/to/foftsim, short runs use `foftsim simulate` for real validation, metrics and trajectories.

import { createServer } from 'node:http';
import { readFileSync } from 'node:fs';
import { readFile } from 'node:fs/promises';
import { extname, join, normalize } from 'node:path';
import { randomUUID } from 'node:crypto';
import { spawnSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';
import { rangeText } from '../../web/js/schema.js';

const WEB = fileURLToPath(new URL('../../web/', import.meta.url));
const TYPES = { '.html': 'text/html; charset=utf-8', '.js': 'text/javascript', '.css': 'text/css', '.svg': 'image/svg+xml', '.md': 'text/markdown' };
const experiments = new Map();
const listeners = new Map();

function send(res, status, body, type = 'application/json') {
  res.writeHead(status, { 'content-type': type });
  res.end(typeof body === 'string' ? body : JSON.stringify(body));
}

// Defaults and ranges come from the committed OpenAPI document, the copy of what the real service publishes, so the
// mock carries none of its own (a test checks that the committed document is the service's).
const OPENAPI_PATH = fileURLToPath(new URL('../../openapi/openapi.json', import.meta.url));
const OPENAPI = JSON.parse(readFileSync(OPENAPI_PATH, 'utf8'));
const SCHEMAS = OPENAPI.components.schemas;
const deref = (s) => (s?.$ref ? SCHEMAS[s.$ref.split('/').pop()] : s);

/** The defaults of the fields of an object schema (for `noise`, whose own default is null). */
function defaultsOf(prop) {
  let s = deref(prop);
  if (s?.oneOf) s = deref(s.oneOf.find((o) => o.type !== 'null'));
  return Object.fromEntries(Object.entries(s?.properties ?? {}).filter(([, p]) => p.default !== undefined).map(([k, p]) => [k, p.default]));
}

/** Each top-level field's default (from the document), shallowly overlaid with what the spec gives. */
function normalise(spec) {
  const out = {};
  for (const [key, prop] of Object.entries(SCHEMAS.ExperimentSpec.properties)) {
    const def = prop.default ?? (spec[key] ? defaultsOf(prop) : null);
    const given = spec[key];
    out[key] = given && typeof given === 'object' && !Array.isArray(given) && def && typeof def === 'object'
      ? { ...(key === 'controller' && given.type && given.type !== def.type ? {} : def), ...given }
      : given ?? def;
  }
  return out;
}

/** The numeric ranges of the document, checked along the spec; a tagged `oneOf` follows its `type`. */
function validate(value, schema = SCHEMAS.ExperimentSpec, pointer = '', errors = []) {
  let s = deref(schema);
  if (s?.oneOf) {
    const tag = s.discriminator && value?.[s.discriminator.propertyName];
    s = deref(tag ? { $ref: s.discriminator.mapping[tag] } : s.oneOf.find((o) => o.type !== 'null'));
    if (!s) return errors;
  }
  if (typeof value === 'number') {
    const lo = s.exclusiveMinimum ?? s.minimum;
    const hi = s.exclusiveMaximum ?? s.maximum;
    const ok = (lo === undefined || (s.exclusiveMinimum !== undefined ? value > lo : value >= lo))
      && (hi === undefined || (s.exclusiveMaximum !== undefined ? value < hi : value <= hi));
    if (!ok) {
      const range = rangeText(s);
      errors.push({ pointer, message: `must be ${/^[([]/.test(range) ? 'in ' : ''}${range}, got ${value}` });
    }
  } else if (Array.isArray(value) && s.items) {
    value.forEach((v, i) => validate(v, s.items, `${pointer}/${i}`, errors));
  } else if (value && typeof value === 'object' && s.properties) {
    for (const [k, v] of Object.entries(value)) if (s.properties[k]) validate(v, s.properties[k], `${pointer}/${k}`, errors);
  }
  return errors;
}

function trajectory(exp, maxPoints) {
  const { dt, duration } = exp.spec.solver;
  const n = Math.floor(duration / dt) + 1;
  const ft = exp.spec.controller.type === 'ftsmc';
  const cols = { t: [], q: [[], []], dq: [[], []], q_d: [[], []], q_err: [[], []], tau: [[], []], s: [[], []], disturbance: [[], []] };
  const stride = maxPoints && maxPoints < n ? Math.ceil(n / maxPoints) : 1;
  for (let i = 0; i < n; i += stride) {
    const t = i * dt;
    const qd = [0.3 * Math.sin(t) + 0.2, 0.3 * Math.sin(0.5 * t)];
    const e = [0.1 * Math.exp(-(ft ? 2 : 4) * t) * Math.cos(3 * t), 0.1 * Math.exp(-(ft ? 1.5 : 3) * t)];
    cols.t.push(t);
    for (let j = 0; j < 2; j++) {
      cols.q_d[j].push(qd[j]);
      cols.q_err[j].push(e[j]);
      cols.q[j].push(qd[j] + e[j]);
      cols.dq[j].push(0);
      cols.tau[j].push(20 * Math.sin(t + j) + (ft ? 3 * Math.sin(400 * t) : 0.3 * Math.sin(10 * t)));
      cols.s[j].push(e[j] * 10);
      cols.disturbance[j].push(2 * Math.sin(t));
    }
  }
  return cols;
}

/** Keeps, per bucket of rows, the rows where q_err of joint 1 is smallest and largest (a rough min/max). */
function decimate(traj, maxPoints) {
  const n = traj.t.length;
  if (!maxPoints || maxPoints >= n) return traj;
  const buckets = Math.max(1, Math.floor(maxPoints / 2));
  const size = n / buckets;
  const rows = [];
  for (let b = 0; b < buckets; b++) {
    const lo = Math.floor(b * size);
    const hi = Math.min(n, Math.floor((b + 1) * size));
    let imin = lo;
    let imax = lo;
    for (let i = lo; i < hi; i++) {
      if (traj.tau[0][i] < traj.tau[0][imin]) imin = i;
      if (traj.tau[0][i] > traj.tau[0][imax]) imax = i;
    }
    rows.push(...new Set([Math.min(imin, imax), Math.max(imin, imax)]));
  }
  const pick = (col) => rows.map((i) => col[i]);
  const out = { t: pick(traj.t) };
  for (const k of ['q', 'dq', 'q_d', 'q_err', 'tau', 's', 'disturbance']) out[k] = traj[k].map(pick);
  return out;
}

function metrics(exp) {
  const ft = exp.spec.controller.type === 'ftsmc';
  const k = ft ? 1.7 : 1;
  return {
    iae: [0.021 * k, 0.033 * k], ise: [1e-4, 2e-4], itae: [0.004 * k, 0.006 * k], rms_error: [0.01, 0.02],
    rms_error_after_transient: [1.2e-5 * k, 3.4e-5 * k], max_abs_error_after_transient: [2e-5, 5e-5],
    settling_time: ft ? [1.9, null] : [0.8, 1.1], control_effort: [400, 300], control_tv_rate: [12.5 * k * k, 8.25 * k * k],
    control_hf_rms: [0.004 * k * 10, 0.003 * k * 10], max_abs_torque: [123.4, 56.78],
    fixed_time_bounds: ft ? null : { t1: 210.3, t2: 20.4, t3: 17.1, total: 247.8 }, steps: Math.round(exp.spec.solver.duration / exp.spec.solver.dt),
  };
}

function view(exp) {
  const base = `/experiments/${exp.id}`;
  const { real, ...rest } = exp;
  void real;
  return { ...rest, links: { self: base, trajectory: `${base}/trajectory`, events: `${base}/events`, cancel: `${base}/cancel` } };
}

function emit(exp, event) {
  for (const res of listeners.get(exp.id) ?? []) {
    res.write(`event: ${event}\ndata: ${JSON.stringify(event === 'progress' ? { id: exp.id, status: exp.status, progress: exp.progress } : view(exp))}\n\n`);
    if (event === 'status') res.end();
  }
  if (event === 'status') listeners.delete(exp.id);
}

function start(exp) {
  setTimeout(() => {
    if (exp.status !== 'queued') return;
    exp.status = 'running';
    exp.started_at = new Date().toISOString();
    const tick = setInterval(() => {
      if (exp.status !== 'running') { clearInterval(tick); return; }
      exp.progress = Math.min(1, exp.progress + 0.1);
      if (exp.progress >= 1) {
        clearInterval(tick);
        exp.status = 'succeeded';
        exp.metrics = exp.real ? exp.real.metrics : metrics(exp);
        exp.finished_at = new Date().toISOString();
        emit(exp, 'status');
      } else emit(exp, 'progress');
    }, 120);
  }, 100);
}

async function body(req) {
  const chunks = [];
  for await (const c of req) chunks.push(c);
  return Buffer.concat(chunks).toString('utf8');
}

export function createMock() {
  return createServer(async (req, res) => {
    const url = new URL(req.url, 'http://x');
    const parts = url.pathname.split('/').filter(Boolean);
    try {
      if (parts[0] === 'experiments') {
        if (parts.length === 1 && req.method === 'POST') {
          const raw = (await body(req)) || '{}';
          const spec = normalise(JSON.parse(raw));
          let errors = validate(spec);
          let real = null;
          if (process.env.FOFTSIM_BIN && spec.solver.duration <= 30) {
            const out = spawnSync(process.env.FOFTSIM_BIN, ['simulate', '-'], { input: raw, maxBuffer: 1 << 30 });
            if (out.status === 0) real = JSON.parse(out.stdout.toString());
            else errors = out.stderr.toString().split('\n').map((l) => l.match(/^\s+(\/\S*): (.*)$/)).filter(Boolean)
              .map((m) => ({ pointer: m[1], message: m[2] }));
          }
          if (errors.length) return send(res, 422, { type: 'about:blank', title: 'Invalid experiment spec', status: 422, detail: `${errors.length} invalid field(s)`, errors }, 'application/problem+json');
          const exp = { id: randomUUID(), name: spec.name, status: 'queued', progress: 0, spec, metrics: null, error: null, created_at: new Date().toISOString(), started_at: null, finished_at: null };
          if (real) { exp.spec = real.spec; exp.real = real; }
          experiments.set(exp.id, exp);
          start(exp);
          res.setHeader('location', `/experiments/${exp.id}`);
          return send(res, 202, view(exp));
        }
        if (parts.length === 1 && req.method === 'GET') {
          let items = [...experiments.values()].reverse();
          const st = url.searchParams.get('status');
          const ctl = url.searchParams.get('controller');
          if (st) items = items.filter((e) => e.status === st);
          if (ctl) items = items.filter((e) => e.spec.controller.type === ctl);
          return send(res, 200, { items: items.map(view), next_cursor: null });
        }
        const exp = experiments.get(parts[1]);
        if (!exp) return send(res, 404, { type: 'about:blank', title: 'Not found', status: 404 }, 'application/problem+json');
        if (parts.length === 2 && req.method === 'GET') return send(res, 200, view(exp));
        if (parts.length === 2 && req.method === 'DELETE') { experiments.delete(exp.id); res.writeHead(204); return res.end(); }
        if (parts[2] === 'cancel') { if (!['succeeded', 'failed'].includes(exp.status)) { exp.status = 'cancelled'; emit(exp, 'status'); } return send(res, 202, view(exp)); }
        if (parts[2] === 'trajectory') {
          const mp = Number(url.searchParams.get('max_points')) || null;
          if (exp.real) return send(res, 200, decimate(exp.real.trajectory, mp));
          return send(res, 200, trajectory(exp, mp));
        }
        if (parts[2] === 'events') {
          res.writeHead(200, { 'content-type': 'text/event-stream', 'cache-control': 'no-cache' });
          if (['succeeded', 'failed', 'cancelled'].includes(exp.status)) { res.write(`event: status\ndata: ${JSON.stringify(view(exp))}\n\n`); return res.end(); }
          if (!listeners.has(exp.id)) listeners.set(exp.id, []);
          listeners.get(exp.id).push(res);
          return undefined;
        }
      }
      if (url.pathname === '/healthz') return send(res, 200, { status: 'ok' });
      if (url.pathname === '/openapi.json') return send(res, 200, OPENAPI);
      const path = normalize(join(WEB, url.pathname === '/' ? 'index.html' : url.pathname));
      if (!path.startsWith(WEB)) return send(res, 404, 'not found', 'text/plain');
      const data = await readFile(path);
      res.writeHead(200, { 'content-type': TYPES[extname(path)] ?? 'application/octet-stream' });
      return res.end(data);
    } catch (err) {
      return send(res, err.code === 'ENOENT' ? 404 : 500, String(err.message), 'text/plain');
    }
  });
}

if (process.argv[1] === fileURLToPath(import.meta.url)) {
  const port = Number(process.argv[2] ?? 8089);
  createMock().listen(port, '127.0.0.1', () => console.log(`mock foftsim on http://127.0.0.1:${port}/`));
}
