// A stand-in for the foftsim service that follows the HTTP contract of ARCHITECTURE.md with synthetic data.
// For working on the page without the real service: `node tests/browser/mock-server.mjs [port]`.
// The browser test itself runs against the real service (scripts/test-browser.sh).
// With FOFTSIM_BIN=path/to/foftsim, short runs use `foftsim simulate` for real validation, metrics and trajectories.

import { createServer } from 'node:http';
import { readFile } from 'node:fs/promises';
import { extname, join, normalize } from 'node:path';
import { randomUUID } from 'node:crypto';
import { spawnSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';

const WEB = fileURLToPath(new URL('../../web/', import.meta.url));
const TYPES = { '.html': 'text/html; charset=utf-8', '.js': 'text/javascript', '.css': 'text/css', '.svg': 'image/svg+xml', '.md': 'text/markdown' };
const experiments = new Map();
const listeners = new Map();

function send(res, status, body, type = 'application/json') {
  res.writeHead(status, { 'content-type': type });
  res.end(typeof body === 'string' ? body : JSON.stringify(body));
}

function normalise(spec) {
  const c = spec.controller ?? { type: 'foftntsm' };
  return {
    name: spec.name ?? null,
    controller: { type: c.type ?? 'foftntsm', ...c },
    plant: spec.plant ?? {},
    initial_state: spec.initial_state ?? { q: [0.3, 0.1], dq: [0, 0] },
    reference: spec.reference ?? { type: 'paper' },
    disturbance: spec.disturbance ?? { type: 'paper' },
    noise: spec.noise ?? null,
    solver: { dt: 1e-3, duration: 20, fractional_method: 'fast', ...(spec.solver ?? {}) },
    output: { every: 1, ...(spec.output ?? {}) },
    metrics: { transient_time: 5, settling_tolerance: 1e-3, hf_window: 0.02, ...(spec.metrics ?? {}) },
  };
}

function validate(spec) {
  const errors = [];
  const c = spec.controller;
  if (c.type === 'foftntsm' && c.beta !== undefined && !(c.beta > 0 && c.beta < 1)) {
    errors.push({ pointer: '/controller/beta', message: `must be in (0, 1); got ${c.beta}` });
  }
  if (!(spec.solver.duration > 0 && spec.solver.duration <= 600)) errors.push({ pointer: '/solver/duration', message: 'must be in (0, 600] s' });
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
