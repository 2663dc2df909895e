// The JSON API of the service (ARCHITECTURE.md, "HTTP contract"). Same origin only: every URL here is relative.

export class ApiError extends Error {
  constructor(status, problem, fallback) {
    super(problem?.detail || problem?.title || fallback || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
    /** Field errors of a 422: [{pointer, message}]. */
    this.errors = Array.isArray(problem?.errors) ? problem.errors : [];
  }
}

const TOKEN_KEY = 'foftsim-api-token';

/**
 * The service may require a bearer token for POST and DELETE (`--api-token`; reads stay open). The page asks for it
 * once, on the first 401, and keeps it for the browser tab's session only.
 */
function token() {
  try { return sessionStorage.getItem(TOKEN_KEY); } catch { return null; }
}

async function request(method, url, body, retried = false) {
  const init = { method, headers: { accept: 'application/json, application/problem+json' } };
  const mutating = method !== 'GET';
  if (mutating && token()) init.headers.authorization = `Bearer ${token()}`;
  if (body !== undefined) {
    init.headers['content-type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(url, init);
  } catch (err) {
    throw new ApiError(0, null, `The service did not answer (${err.message}).`);
  }
  const type = res.headers.get('content-type') || '';
  if (res.status === 401 && mutating && !retried) {
    const t = window.prompt('This foftsim service needs an API token to start, cancel or delete experiments. Token:');
    if (t) {
      try { sessionStorage.setItem(TOKEN_KEY, t.trim()); } catch { /* private mode: the request below still uses it */ }
      return request(method, url, body, true);
    }
  }
  if (!res.ok) {
    let problem = null;
    if (type.includes('json')) {
      try { problem = await res.json(); } catch { /* an empty or broken body: keep the status only */ }
    }
    throw new ApiError(res.status, problem, `${res.status} ${res.statusText}`);
  }
  if (res.status === 204 || res.headers.get('content-length') === '0') return null;
  if (type.includes('json')) return res.json();
  return res.text();
}

const enc = encodeURIComponent;
export const experimentUrl = (id) => `/experiments/${enc(id)}`;
export const TERMINAL = new Set(['succeeded', 'failed', 'cancelled']);

export const api = {
  create: (spec) => request('POST', '/experiments', spec),
  get: (id) => request('GET', experimentUrl(id)),
  list({ status, controller, limit = 50, cursor } = {}) {
    const p = new URLSearchParams();
    if (status) p.set('status', status);
    if (controller) p.set('controller', controller);
    if (limit) p.set('limit', String(limit));
    if (cursor) p.set('cursor', cursor);
    return request('GET', `/experiments?${p}`);
  },
  /** The trajectory; `maxPoints` null or undefined means full resolution. */
  trajectory(id, maxPoints) {
    const p = new URLSearchParams({ format: 'json' });
    if (maxPoints) p.set('max_points', String(Math.round(maxPoints)));
    return request('GET', `${experimentUrl(id)}/trajectory?${p}`);
  },
  trajectoryCsvUrl: (id) => `${experimentUrl(id)}/trajectory?format=csv`,
  cancel: (id) => request('POST', `${experimentUrl(id)}/cancel`),
  remove: (id) => request('DELETE', experimentUrl(id)),
};

export const studyUrl = (id) => `/studies/${enc(id)}`;
const query = (o) => {
  const p = new URLSearchParams();
  for (const [k, v] of Object.entries(o)) if (v !== undefined && v !== null && v !== '') p.set(k, String(v));
  const s = p.toString();
  return s ? `?${s}` : '';
};

/** Studies (issue 9): a base spec with axes, a design, replicates and variants; its children are experiments. */
export const studies = {
  create: (spec) => request('POST', '/studies', spec),
  get: (id) => request('GET', studyUrl(id)),
  list: ({ limit = 25, cursor } = {}) => request('GET', `/studies${query({ limit, cursor })}`),
  summary: (id) => request('GET', `${studyUrl(id)}/summary`),
  /** Percentile bands over time of `signal` for one cell and variant. */
  bands: (id, { cell, variant, signal }) => request('GET', `${studyUrl(id)}/bands${query({ cell, variant, signal })}`),
  runs: (id, { cell, variant, sort, limit, cursor } = {}) => request('GET', `${studyUrl(id)}/runs${query({ cell, variant, sort, limit, cursor, format: 'json' })}`),
  runsCsvUrl: (id, { cell, variant, sort } = {}) => `${studyUrl(id)}/runs${query({ cell, variant, sort, format: 'csv' })}`,
  cancel: (id) => request('POST', `${studyUrl(id)}/cancel`),
  remove: (id) => request('DELETE', studyUrl(id)),
};

/** The model registry (issue 8): built-in and uploaded URDF models. */
export const models = {
  list: ({ limit = 100, cursor } = {}) => request('GET', `/models${query({ limit, cursor })}`),
  get: (id) => request('GET', `/models/${enc(id)}`),
  /** `{name?, urdf}`: the URDF text as a JSON string. */
  upload: (body) => request('POST', '/models', body),
  remove: (id) => request('DELETE', `/models/${enc(id)}`),
};

/**
 * Follows an experiment (or, with `get` and `eventsUrl`, a study) until it ends: `progress` events from the SSE
 * stream, then the final resource. If the stream breaks before the final `status` event, falls back to polling.
 * Returns a function that stops.
 */
export function watch(exp, { onProgress, onDone, onError, get = api.get, eventsUrl = `${experimentUrl(exp.id)}/events` }) {
  let stopped = false;
  let timer = null;
  let es = null;
  const url = exp.links?.events || eventsUrl;
  const finish = (final) => {
    if (stopped) return;
    stopped = true;
    es?.close();
    clearTimeout(timer);
    onDone(final);
  };
  const poll = async () => {
    if (stopped) return;
    try {
      const cur = await get(exp.id);
      if (TERMINAL.has(cur.status)) return finish(cur);
      onProgress({ ...cur, id: cur.id, status: cur.status, progress: cur.progress });
    } catch (err) {
      if (err.status === 404) { stopped = true; onError?.(err); return; }
    }
    timer = setTimeout(poll, 700);
  };
  es = new EventSource(url);
  es.addEventListener('progress', (ev) => {
    try { onProgress(JSON.parse(ev.data)); } catch { /* ignore a malformed frame */ }
  });
  es.addEventListener('status', (ev) => {
    let final = null;
    try { final = JSON.parse(ev.data); } catch { /* fall through to polling */ }
    es.close();
    if (final && TERMINAL.has(final.status)) finish(final);
    else if (!stopped) poll();
  });
  es.onerror = () => {
    // The stream ended or broke before the final event: ask the resource itself instead of reconnecting.
    if (stopped) return;
    es.close();
    poll();
  };
  return () => { stopped = true; es?.close(); clearTimeout(timer); };
}
