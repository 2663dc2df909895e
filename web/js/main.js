// The dashboard: compose → run/compare → watch progress (SSE) → charts and metrics of the overlaid experiments;
// history with filters; permalinks /#/experiments/{id}; export. Talks only to the JSON API of the same origin.

import { api, ApiError, studies, TERMINAL, watch } from './api.js';
import { ChartGrid } from './charts.js';
import { comparisonMetricsCsv, comparisonTrajectoryCsv, download, EXPORTS, exportExperiment } from './export.js';
import { figureSvg, svgToPng } from './figure.js';
import { controllerLabel, expName, fmt, fmtTime, h, PALETTE, shortId, slug } from './format.js';
import { renderMetrics } from './metrics.js';
import { ModelPicker } from './models.js';
import { RobotView } from './robot.js';
import { loadSpecSchema } from './schema.js';
import { leaves, PRESETS, SpecForm } from './spec-form.js';
import { STUDY_PRESETS, StudyComposer } from './study-form.js';
import { StudyView } from './study.js';

// Each run on the charts gets a colour of its controller's family (PALETTE) and its own dash pattern (by its place in
// the overlay), so the runs stay apart in greyscale print.
const DASHES = [undefined, [9, 4], [2, 3], [12, 4, 3, 4], [5, 5]];

const $ = (sel) => document.querySelector(sel);

const state = {
  /** Overlaid experiments, in order: {id, exp, color, dash, traj, res, rows, loading} */
  overlay: [],
  /** Runs of this page session: id → {exp, stop, el} */
  runs: new Map(),
  history: { items: [], next: null, sort: { key: 'created', dir: -1 }, picked: new Set() },
  hashSelf: false,
};

// The form's ranges, defaults and descriptions come from the service's OpenAPI document, the one place they are
// published; without it the page cannot offer a form.
const form = new SpecForm($('#form-fields'), await loadSpecSchema());
// The robot model (issue 8): the paper arm by default; another model adds `model` to the submitted spec.
// With a URDF model the form shows its per-joint `robot` section (ndof-form.js) and the spec names the model.
const modelPicker = new ModelPicker($('#model-picker'), { onChange: (model) => form.setModel(model) });
const modelsLoaded = modelPicker.load().then(() => modelPicker.choose(modelPicker.value)).catch((err) => {
  $('#model-status').textContent = `The model list could not be read: ${err.message}`;
});
// The service's cap on the runs of one study (GET /healthz `max_study_runs`), shown next to the run count.
const maxStudyRuns = await fetch('/healthz').then((r) => r.json()).then((b) => b.max_study_runs ?? null, () => null);
const composer = new StudyComposer(form, $('#study-fields'), { maxRuns: maxStudyRuns });
const studyView = new StudyView($('#study-panel'), { symbolOf: (p) => form.symbolOf(p), say: (...a) => say(...a) });
const refetchSoon = debounce(onXRange, 250);
const robotView = new RobotView($('#robot-view'), { onTime: (t) => charts.showTime(t) });
const charts = new ChartGrid($('#charts'), {
  onXRange: (min, max, ext) => { showRange(min, max); refetchSoon(min, max, ext); },
  onExport: (indices, kind) => exportFigure(indices, kind),
  onCursor: (t) => robotView.setTime(t),
});

// ------------------------------------------------------------------ helpers

function debounce(fn, ms) {
  let t = null;
  return (...args) => { clearTimeout(t); t = setTimeout(() => fn(...args), ms); };
}

function say(message, kind = 'info') {
  const el = $('#toast');
  el.className = `toast ${kind}`;
  el.textContent = message;
  el.hidden = false;
  clearTimeout(say.timer);
  say.timer = setTimeout(() => { el.hidden = true; }, kind === 'error' ? 9000 : 4000);
}

/** A model's name as the picker lists it (an uploaded model's id is a UUID). */
function modelName(id) {
  return modelPicker.items.find((m) => m.id === id)?.name ?? id;
}

function ctlOf(exp) {
  return exp?.spec?.controller?.type ?? 'foftntsm';
}

function pickColor(ctl) {
  const fam = PALETTE[ctl] ?? PALETTE.foftntsm;
  const used = new Set(state.overlay.map((o) => o.color));
  const usedDash = new Set(state.overlay.map((o) => JSON.stringify(o.dash ?? null)));
  const color = fam.find((c) => !used.has(c)) ?? fam[state.overlay.length % fam.length];
  const dash = DASHES.find((d) => !usedDash.has(JSON.stringify(d ?? null))) ?? DASHES[state.overlay.length % DASHES.length];
  return { color, dash };
}

function totalRows(exp) {
  const every = exp.spec?.output?.every ?? 1;
  if (exp.metrics?.steps) return Math.floor(exp.metrics.steps / every) + 1;
  const s = exp.spec?.solver ?? {};
  return Math.floor((s.duration ?? 20) / (s.dt ?? 1e-3) / every) + 1;
}

function basePoints() {
  return Math.round(charts.plotWidth() * (window.devicePixelRatio || 1));
}

// ------------------------------------------------------------------ compose, run, compare

for (const [key, preset] of Object.entries(PRESETS)) {
  const btn = h('button', { type: 'button', class: 'preset', dataset: { preset: key }, onclick: () => {
    // The paper's scenarios are on the paper's arm.
    if (modelPicker.value) modelPicker.choose('');
    form.apply({ ...preset.spec, name: preset.label });
    say(`Preset “${preset.label}” applied.`);
  } }, preset.label);
  $('#presets').append(btn);
}
$('#reset-btn').addEventListener('click', () => { form.apply({}); say('Form reset to the paper’s defaults.'); });

$('#spec-form').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  await submit([form.input('/controller/type').value], false);
});
$('#compare-btn').addEventListener('click', () => submit(['foftntsm', 'ftsmc'], true));

async function submit(types, compare) {
  form.clearErrors();
  const specs = [];
  const localErrors = [];
  for (const type of types) {
    const r = form.read(type);
    if (r.errors) localErrors.push(...r.errors.map((e) => ({ ...e, ctl: e.ctl ?? type })));
    else specs.push(r.spec);
  }
  if (localErrors.length) {
    form.showErrors(localErrors, { title: 'Please fix these fields:' });
    return;
  }
  // A name the user left as the form was set (by a preset, "Edit a copy" or a permalink) gets what changed appended:
  // "Paper Scenario 1 · FoFtNTSM · β = 0.7". A name the user typed is kept as typed.
  const typed = (specs[0].name ?? '') !== (form.base?.name ?? '');
  for (const s of specs) {
    const label = controllerLabel(s.controller.type);
    const changed = typed ? [] : form.changes(s);
    let name = s.name || (compare ? 'Comparison' : '');
    const what = changed.length ? ` · ${changed.join(', ')}` : '';
    if (compare) name = `${name.replace(/ · (FoFtNTSM|FTSMC)( · .*)?$/, '')}${what} · ${label}`;
    else if (changed.length) name = `${name.includes(label) ? name : name ? `${name} · ${label}` : label}${what}`;
    if (name) s.name = name.slice(0, 200);
  }
  const buttons = [$('#run-btn'), $('#compare-btn')];
  buttons.forEach((b) => { b.disabled = true; });
  try {
    const results = await Promise.allSettled(specs.map((s) => api.create(s)));
    const errors = [];
    const created = [];
    results.forEach((r, i) => {
      if (r.status === 'fulfilled') created.push(r.value);
      else if (r.reason instanceof ApiError && r.reason.errors.length) {
        errors.push(...r.reason.errors.map((e) => ({ ...e, ctl: specs[i].controller.type })));
      } else {
        errors.push({ pointer: '', message: r.reason?.message ?? String(r.reason), ctl: specs[i].controller.type });
      }
    });
    if (errors.length) {
      // All or nothing: when either half of a comparison is rejected, the accepted half is withdrawn (cancelled and
      // deleted), so no lone run is left and the errors stay on screen.
      const withdrawn = compare && created.length ? await withdraw(created) : 0;
      const n = form.showErrors(errors, {
        title: compare ? `Nothing was started${withdrawn ? ` (the accepted half was withdrawn)` : ''}; the service rejected:` : 'The service rejected the spec:',
      });
      say(`${n} problem${n === 1 ? '' : 's'} in the spec — see the marked fields.`, 'error');
      if (compare) return;
    }
    if (compare && created.length) setOverlay([]);
    for (const exp of created) {
      addToOverlay(exp);
      trackRun(exp);
    }
    if (compare && created.length) {
      // Focus (and the view) goes to the runs and their progress, just above the charts they will fill.
      const runsH = $('#runs-h');
      runsH.focus({ preventScroll: true });
      runsH.scrollIntoView({ block: 'start' });
    }
    if (created.length) {
      say(`Submitted ${created.map((e) => `“${expName(e)}”`).join(' and ')}.`);
      refreshHistory();
    }
  } finally {
    buttons.forEach((b) => { b.disabled = false; });
  }
}

/** Cancels and deletes experiments just created; returns how many are gone. */
async function withdraw(exps) {
  let gone = 0;
  for (const e of exps) {
    try {
      // A short run may have finished already (cancel would answer 409): ask first.
      if (!TERMINAL.has((await api.get(e.id)).status)) {
        try { await api.cancel(e.id); } catch (err) { if (err.status !== 409) throw err; /* it finished meanwhile */ }
      }
      // DELETE waits for a terminal status (409 while running); the cancel takes effect within milliseconds.
      for (let i = 0; i < 100 && !TERMINAL.has((await api.get(e.id)).status); i++) await new Promise((r) => setTimeout(r, 30));
      await api.remove(e.id);
      gone += 1;
    } catch { /* it finished or went already: the history shows what is left */ }
  }
  return gone;
}

// ------------------------------------------------------------------ studies

/** Experiment or study mode: the study mode shows the "vary" controls, the study settings and "Run study". */
function setMode(mode) {
  const study = mode === 'study';
  document.body.classList.toggle('mode-study', study);
  $('#mode-study').checked = study;
  $('#mode-experiment').checked = !study;
  $('#compose-h').textContent = study ? 'Compose a study' : 'Compose an experiment';
  $('#presets').hidden = study;
  $('#study-presets').hidden = !study;
  $('#study-compose').hidden = !study;
  $('#run-btn').hidden = study;
  $('#compare-btn').hidden = study;
  $('#study-run-btn').hidden = !study;
}
for (const r of document.querySelectorAll('input[name=mode]')) r.addEventListener('change', () => setMode(r.value));

for (const [key, preset] of Object.entries(STUDY_PRESETS)) {
  $('#study-presets').append(h('button', { type: 'button', class: 'preset', dataset: { studyPreset: key }, onclick: () => {
    composer.applyPreset(preset);
    say(`Study preset “${preset.label}” applied.`);
  } }, preset.label));
}

/** A study error's field in the form: a child's problem names the variant ("cell 7, variant ftsmc: …"). */
function studyErrors(errors) {
  return errors.map((e) => {
    const v = /variant (foftntsm|ftsmc)\b/.exec(e.message ?? '')?.[1];
    return v && e.pointer?.startsWith('/controller/') ? { ...e, ctl: v } : e;
  });
}

$('#study-run-btn').addEventListener('click', async () => {
  form.clearErrors();
  composer.clearErrors();
  const r = composer.read();
  if (r.errors) {
    composer.showErrors(r.errors);
    form.showErrors(studyErrors(r.errors), { title: 'Please fix these fields:' });
    return;
  }
  const btn = $('#study-run-btn');
  btn.disabled = true;
  try {
    if (!r.spec.name) delete r.spec.name;
    const study = await studies.create(r.spec);
    say(`Submitted the study “${study.name || shortId(study.id)}” (${study.total?.toLocaleString('en') ?? r.runs} runs).`);
    openStudy(study);
  } catch (err) {
    const errors = err instanceof ApiError && err.errors.length ? err.errors : [{ pointer: '', message: err.message }];
    composer.showErrors(errors);
    const n = form.showErrors(studyErrors(errors), { title: 'The service rejected the study:' });
    say(`${n} problem${n === 1 ? '' : 's'} in the study — see the marked fields.`, 'error');
  } finally {
    btn.disabled = false;
  }
});

/** The studies of the service, newest first: name, status, runs; each opens the study. */
async function refreshStudies() {
  try {
    const page = await studies.list({ limit: 20 });
    $('#studies-list').replaceChildren(...page.items.map((st) => h('li', { dataset: { id: st.id, status: st.status } },
      h('a', { href: `#/studies/${st.id}` }, st.name || `Study ${shortId(st.id)}`), ' ',
      h('span', { class: `badge status-${st.status}` }, st.status),
      ` · ${(st.total ?? 0).toLocaleString('en')} runs · ${fmtTime(st.created_at)}`)));
    $('#studies-status').textContent = page.items.length ? '' : 'No study yet: switch the form to “Study” to compose one.';
  } catch (err) {
    $('#studies-status').textContent = `Could not load the studies: ${err.message}`;
  }
}
studyView.onFinished = () => refreshStudies();
studyView.onDeleted = () => { refreshStudies(); history.replaceState(null, '', `${location.pathname}${location.search}`); };

function openStudy(study) {
  refreshStudies();
  studyView.show(study);
  const hash = `#/studies/${study.id}`;
  if (location.hash !== hash) history.replaceState(null, '', `${location.pathname}${location.search}${hash}`);
  const head = $('#study-h');
  head.focus({ preventScroll: true });
  head.scrollIntoView({ block: 'start' });
}

// ------------------------------------------------------------------ runs and progress (SSE)

function trackRun(exp) {
  if (state.runs.has(exp.id)) return;
  const bar = h('progress', { max: '100', value: String(Math.round((exp.progress ?? 0) * 100)), 'aria-label': `Progress of ${expName(exp)}` });
  const pct = h('span', { class: 'pct', 'aria-hidden': 'true' }, `${Math.round((exp.progress ?? 0) * 100)} %`);
  const status = h('span', { class: `badge status-${exp.status}` }, exp.status);
  const cancel = h('button', { type: 'button', class: 'small danger cancel', 'aria-label': `Cancel ${expName(exp)}`,
    onclick: async () => {
      cancel.disabled = true;
      try { await api.cancel(exp.id); say(`Cancelling “${expName(exp)}”…`); } catch (err) { say(`Cancel failed: ${err.message}`, 'error'); cancel.disabled = false; }
    } }, 'Cancel');
  const color = state.overlay.find((o) => o.id === exp.id)?.color ?? '#adb5bd';
  const el = h('li', { class: 'run', dataset: { id: exp.id, status: exp.status, controller: ctlOf(exp) } },
    h('span', { class: 'swatch', style: { background: color }, 'aria-hidden': 'true' }),
    h('a', { class: 'run-name', href: `#/experiments/${exp.id}` }, expName(exp)),
    h('span', { class: 'ctl' }, controllerLabel(ctlOf(exp))), status,
    h('span', { class: 'bar' }, bar, pct), cancel);
  $('#runs-list').append(el);
  $('#runs-empty').hidden = true;
  const run = { exp, el, stop: null };
  state.runs.set(exp.id, run);
  const update = (status_, progress) => {
    const p = Math.max(0, Math.min(100, Math.round(progress * 100)));
    bar.value = p;
    bar.setAttribute('aria-valuetext', `${p} %`);
    pct.textContent = `${p} %`;
    status.textContent = status_;
    status.className = `badge status-${status_}`;
    el.dataset.status = status_;
  };
  if (TERMINAL.has(exp.status)) { finishRun(run, exp, update); return; }
  run.stop = watch(exp, {
    onProgress: (ev) => update(ev.status ?? 'running', ev.progress ?? 0),
    onDone: (final) => finishRun(run, final, update),
    onError: (err) => { update('deleted', 0); say(`Lost “${expName(exp)}”: ${err.message}`, 'error'); },
  });
}

function finishRun(run, final, update) {
  run.exp = final;
  update(final.status, final.status === 'succeeded' ? 1 : final.progress ?? 0);
  run.el.querySelector('.cancel').hidden = true;
  if (final.status === 'failed') {
    run.el.append(h('p', { class: 'run-error' }, `Failed${final.error?.sim_time != null ? ` at t = ${fmt(final.error.sim_time)} s` : ''}: ${final.error?.message ?? 'unknown error'}`));
  }
  const item = state.overlay.find((o) => o.id === final.id);
  if (item) {
    item.exp = final;
    if (final.status === 'succeeded') loadTrajectory(item);
    else renderOverlay();
  }
  refreshHistory();
}

$('#runs-clear').addEventListener('click', () => {
  for (const [id, run] of state.runs) {
    if (TERMINAL.has(run.el.dataset.status) || run.el.dataset.status === 'deleted') { run.el.remove(); state.runs.delete(id); }
  }
  $('#runs-empty').hidden = state.runs.size > 0;
});

// ------------------------------------------------------------------ overlay, charts, metrics

function addToOverlay(exp) {
  if (state.overlay.some((o) => o.id === exp.id)) return;
  const { color, dash } = pickColor(ctlOf(exp));
  const item = { id: exp.id, exp, color, dash, traj: null, res: undefined, rows: totalRows(exp), loading: false };
  state.overlay.push(item);
  if (exp.status === 'succeeded') loadTrajectory(item);
  else if (!TERMINAL.has(exp.status)) trackRun(exp);
  renderOverlay();
  updateHash();
}

function setOverlay(items) {
  state.overlay = items;
  renderOverlay();
  updateHash();
}

function removeFromOverlay(id) {
  setOverlay(state.overlay.filter((o) => o.id !== id));
}

/** Fetches the trajectory at `maxPoints` (null: full resolution), then redraws. */
async function loadTrajectory(item, maxPoints = basePoints(), { keepZoom = false } = {}) {
  item.rows = totalRows(item.exp);
  const want = maxPoints && maxPoints < item.rows ? maxPoints : null;
  item.loading = true;
  renderResolution();
  try {
    const traj = await api.trajectory(item.id, want);
    if (!state.overlay.includes(item)) return;
    item.traj = traj;
    item.res = want;
  } catch (err) {
    say(`Could not load the trajectory of “${expName(item.exp)}”: ${err.message}`, 'error');
  } finally {
    item.loading = false;
  }
  renderOverlay({ keepZoom });
}

function showRange(min, max) {
  const input = $('#range-input');
  if (document.activeElement !== input) input.value = `${fmt(min)} – ${fmt(max)}`;
}

function onXRange(min, max, extent) {
  if (!extent) return;
  const frac = Math.max(1e-9, (max - min) / (extent[1] - extent[0]));
  const base = basePoints();
  for (const item of state.overlay) {
    if (!item.traj || item.loading || item.res === null) continue;
    const needed = base / frac;
    const level = needed >= item.rows * 0.5 ? null : base * 2 ** Math.ceil(Math.log2(1 / frac));
    if (level === null || level > item.res) loadTrajectory(item, level ?? Infinity, { keepZoom: true });
  }
}

function renderResolution() {
  const el = $('#resolution');
  const withTraj = state.overlay.filter((o) => o.traj);
  if (!withTraj.length) { el.textContent = ''; return; }
  const loading = state.overlay.some((o) => o.loading);
  const parts = withTraj.map((o) => `${expName(o.exp)}: ${o.traj.t.length.toLocaleString('en')} of ${o.rows.toLocaleString('en')} points${o.res === null ? ' (full resolution)' : ' (min/max kept)'}`);
  el.textContent = `${loading ? 'Loading finer data… ' : ''}${parts.join(' · ')}`;
}

/** Labels for legends and table headers: the names, without a prefix that all of them share ("Scenario 1 · "). */
function shortLabels(items) {
  const names = items.map((o) => expName(o.exp));
  if (names.length < 2) return names;
  const parts = names.map((n) => n.split(' · '));
  let head = 0;
  while (parts.every((p) => p.length > head + 1 && p[head] === parts[0][head])) head += 1;
  let tail = 0;
  while (parts.every((p) => p.length > head + tail + 1 && p[p.length - 1 - tail] === parts[0][parts[0].length - 1 - tail])) tail += 1;
  const short = parts.map((p) => p.slice(head, p.length - tail).join(' · '));
  return new Set(short).size === short.length && short.every(Boolean) ? short : names;
}

/**
 * The parameters that differ between `exps` (MLflow's compare view), with the paper's symbols:
 * [{ptr, sym, values: [text per exp]}]. Gains are compared between runs of the same controller only.
 */
function differingParams(exps) {
  if (exps.length < 2) return [];
  const maps = exps.map((e) => leaves(e.spec ?? {}));
  const ptrs = [...new Set(maps.flatMap((m) => [...m.keys()]))].filter((p) => p !== '/name');
  const out = [];
  for (const ptr of ptrs) {
    const has = maps.map((m) => m.has(ptr));
    if (ptr.startsWith('/controller/') && ptr !== '/controller/type' && has.filter(Boolean).length < 2) continue;
    const vals = maps.map((m) => (m.has(ptr) ? JSON.stringify(m.get(ptr)) : undefined));
    const present = vals.filter((v, i) => has[i] || !ptr.startsWith('/controller/'));
    if (new Set(present).size < 2) continue;
    const ctl = ctlOf(exps[has.indexOf(true)]);
    const unit = form.unitOf(ptr, ctl);
    out.push({
      ptr, sym: ptr === '/controller/type' ? 'controller' : form.symbolOf(ptr, ctl),
      values: maps.map((m) => {
        if (!m.has(ptr)) return ptr.startsWith('/noise/') ? 'no noise' : '—';
        const v = m.get(ptr);
        if (ptr === '/controller/type') return controllerLabel(v);
        return `${typeof v === 'number' ? fmt(v) : v ?? '—'}${unit && typeof v === 'number' ? ` ${unit}` : ''}`;
      }),
    });
  }
  // Noise switched on in one run only: one row, not one per noise field.
  const noise = out.filter((d) => d.ptr.startsWith('/noise/'));
  if (noise.length && exps.some((e) => !e.spec?.noise)) {
    return [...out.filter((d) => !d.ptr.startsWith('/noise/')), { ptr: '/noise', sym: 'noise', values: exps.map((e) => (e.spec?.noise ? 'on' : 'off')) }];
  }
  return out;
}

function renderOverlay({ keepZoom = false } = {}) {
  const list = $('#overlay-list');
  const diffs = differingParams(state.overlay.map((o) => o.exp));
  list.replaceChildren(...state.overlay.map((o) => {
    const e = o.exp;
    const menu = h('details', { class: 'menu' }, h('summary', { class: 'button small', 'aria-label': `Export ${expName(e)}` }, 'Export'),
      h('div', { class: 'menu-items', role: 'group', 'aria-label': `Export ${expName(e)}` }, EXPORTS.map(([what, label]) =>
        h('button', { type: 'button', class: 'small', 'aria-label': `${label} of ${expName(e)}`, disabled: !e.metrics && what.startsWith('metrics') || (e.status !== 'succeeded' && what !== 'spec.json' && what !== 'spec.csv'),
          onclick: async () => {
            try { await exportExperiment(e, what); } catch (err) { say(`Export failed: ${err.message}`, 'error'); }
            menu.open = false;
          } }, label))));
    return h('li', { class: 'overlay-item', dataset: { id: o.id, status: e.status } },
      h('span', { class: 'swatch', style: { background: o.color }, 'aria-hidden': 'true' }, o.dash ? h('span', { class: 'dash' }) : null),
      h('div', { class: 'ov-main' },
        h('a', { href: `#/experiments/${o.id}`, class: 'ov-name' }, expName(e)),
        h('span', { class: 'ov-meta' }, `${controllerLabel(ctlOf(e))} · `, h('span', { class: `badge status-${e.status}` }, e.status),
          ` · ${e.spec?.model ? `model ${modelName(e.spec.model)}${e.metrics?.joints ? ` (${e.metrics.joints.length} joints)` : ''} · ` : ''}${(e.spec?.noise ?? e.spec?.robot?.noise) ? 'noise' : 'no noise'} · T = ${fmt(e.spec?.solver?.duration)} s · h = ${fmt(e.spec?.solver?.dt)} s · id ${shortId(o.id)}`),
        diffs.length ? h('span', { class: 'ov-diff', dataset: { role: 'differs' } },
          diffs.map((d) => `${d.sym} = ${d.values[state.overlay.indexOf(o)]}`).join(' · ')) : null,
        e.error ? h('span', { class: 'run-error' }, e.error.message) : null),
      h('div', { class: 'ov-actions' }, menu,
        h('button', { type: 'button', class: 'small', 'aria-label': `Edit a copy of ${expName(e)}`, onclick: () => { loadIntoForm(e); say(`Loaded the spec of “${expName(e)}” into the form.`); $('#compose-h').scrollIntoView({ behavior: 'smooth' }); } }, 'Edit a copy'),
        h('button', { type: 'button', class: 'small', 'aria-label': `Remove ${expName(e)} from the charts`, onclick: () => removeFromOverlay(o.id) }, 'Remove')));
  }));
  $('#overlay-clear').hidden = state.overlay.length === 0;
  const labels = new Map(shortLabels(state.overlay).map((l, i) => [state.overlay[i].id, l]));
  const chartItems = state.overlay.filter((o) => o.traj && o.exp.status === 'succeeded').map((o) => ({
    id: o.id, label: labels.get(o.id), color: o.color, dash: o.dash, traj: o.traj, joints: o.exp.metrics?.joints ?? null,
    // A run on a URDF model: its reference depends on the model (and the joints locked) too.
    refKey: JSON.stringify(o.exp.spec?.model ? [o.exp.spec.model, o.exp.spec.robot?.reference, o.exp.spec.robot?.locked] : o.exp.spec?.reference ?? null),
    eps: o.exp.spec?.metrics?.settling_tolerance, settling: o.exp.metrics?.settling_time, transient: o.exp.spec?.metrics?.transient_time,
  }));
  charts.setItems(chartItems, { keepZoom });
  $('.charts-panel .chart-toolbar').hidden = chartItems.length === 0;
  $('.charts-panel .chart-help').hidden = chartItems.length === 0;
  $('#charts').dataset.ready = String(chartItems.length);
  robotView.show(state.overlay.find((o) => o.traj && o.exp.status === 'succeeded')?.exp ?? null);
  renderMetrics($('#metrics'), state.overlay.map((o) => ({ id: o.id, label: labels.get(o.id), fullName: expName(o.exp), color: o.color, exp: o.exp })), diffs);
  renderResolution();
  for (const [id, run] of state.runs) {
    const o = state.overlay.find((x) => x.id === id);
    const sw = run.el.querySelector('.swatch');
    if (sw) sw.style.background = o ? o.color : '#adb5bd';
  }
}

$('#overlay-clear').addEventListener('click', () => setOverlay([]));
$('#log-err').addEventListener('change', (e) => charts.setLog(e.target.checked));
$('#asinh-y').addEventListener('change', (e) => charts.setAsinh(e.target.checked));
$('#zoom-in').addEventListener('click', () => charts.zoom(0.5));
$('#zoom-out').addEventListener('click', () => charts.zoom(2));
$('#pan-left').addEventListener('click', () => charts.pan(-0.25));
$('#pan-right').addEventListener('click', () => charts.pan(0.25));
$('#zoom-reset').addEventListener('click', () => charts.reset());

/** "10 – 10.1", "10-10.1 s", "10 to 10.1", "10..10.1": a time range in seconds, or null. */
function parseRange(text) {
  const m = String(text).trim().replace(/,/g, '.').match(/^([+]?[0-9]*\.?[0-9]+(?:e[-+]?[0-9]+)?)\s*(?:–|—|-|to|\.\.)\s*([+]?[0-9]*\.?[0-9]+(?:e[-+]?[0-9]+)?)\s*s?$/i);
  if (!m) return null;
  const a = Number(m[1]);
  const b = Number(m[2]);
  return Number.isFinite(a) && Number.isFinite(b) && b > a ? [a, b] : null;
}
$('#range-form').addEventListener('submit', (ev) => {
  ev.preventDefault();
  const input = $('#range-input');
  const r = parseRange(input.value);
  if (!r) {
    input.setAttribute('aria-invalid', 'true');
    say('Type a time range in seconds, e.g. “10 – 10.1”.', 'error');
    return;
  }
  input.removeAttribute('aria-invalid');
  charts.setX(r[0], r[1]);
});

// ------------------------------------------------------------------ figures and comparison data

function figureName(indices) {
  const runs = state.overlay.filter((o) => o.traj).map((o) => slug(expName(o.exp))).join('-vs-').slice(0, 60);
  const what = indices.length === 1 ? `${charts.cards[indices[0]].q.key}${charts.cards[indices[0]].j + 1}` : 'charts';
  return `foftsim-${what}-${runs}`;
}

async function exportFigure(indices, kind) {
  try {
    const title = state.overlay.filter((o) => o.traj).map((o) => expName(o.exp)).join(' vs ');
    // The n-joint grid exports as laid out on screen (three to a row); one chart or the paper arm's grid, two.
    const fig = figureSvg(charts, indices, { title, cols: indices.length > 1 ? charts.cols ?? 2 : 2 });
    if (kind === 'svg') download(`${figureName(indices)}.svg`, 'image/svg+xml', fig.svg);
    else download(`${figureName(indices)}@2x.png`, 'image/png', await svgToPng(fig, 2));
  } catch (err) {
    say(`Figure export failed: ${err.message}`, 'error');
  }
  $('#figure-menu').open = false;
}

const allCharts = () => charts.charts.map((_, i) => i);
$('#fig-svg').addEventListener('click', () => exportFigure(allCharts(), 'svg'));
$('#fig-png').addEventListener('click', () => exportFigure(allCharts(), 'png'));
$('#cmp-csv').addEventListener('click', async () => {
  const shown = state.overlay.filter((o) => o.exp.status === 'succeeded');
  try {
    const text = await comparisonTrajectoryCsv(shown.map((o) => o.exp), shown.map((o) => expName(o.exp)));
    download(`foftsim-comparison-${shown.map((o) => shortId(o.id)).join('-')}.csv`, 'text/csv', text);
  } catch (err) { say(`Export failed: ${err.message}`, 'error'); }
  $('#figure-menu').open = false;
});
$('#cmp-metrics-csv').addEventListener('click', () => {
  const shown = state.overlay.filter((o) => o.exp.metrics);
  download(`foftsim-metrics-${shown.map((o) => shortId(o.id)).join('-')}.csv`, 'text/csv',
    comparisonMetricsCsv(shown.map((o) => o.exp), shown.map((o) => expName(o.exp))));
  $('#figure-menu').open = false;
});

// ------------------------------------------------------------------ history

// Each refresh is numbered and only the newest one's answer is shown: two filter changes in a row send two lists,
// and the answer to the first can arrive after the second's (it then showed rows of the old filter).
let historyRequest = 0;
async function refreshHistory({ append = false } = {}) {
  const status = $('#filter-status').value;
  const controller = $('#filter-controller').value;
  const request = ++historyRequest;
  try {
    const page = await api.list({ status, controller, limit: 25, cursor: append ? state.history.next : undefined });
    if (request !== historyRequest) return;
    state.history.items = append ? [...state.history.items, ...page.items] : page.items;
    state.history.next = page.next_cursor;
    // Runs started elsewhere (another tab, the API, before a reload) show their progress here too.
    for (const e of page.items) if (!TERMINAL.has(e.status) && !state.runs.has(e.id)) trackRun(e);
    renderHistory();
  } catch (err) {
    if (request !== historyRequest) return;
    $('#history-status').textContent = `Could not load the history: ${err.message}`;
  }
}
const refreshHistorySoon = debounce(() => refreshHistory(), 300);

const SORT_KEYS = {
  created: (e) => e.created_at ?? '',
  name: (e) => expName(e).toLowerCase(),
  status: (e) => e.status,
  iae: (e) => (e.metrics?.iae ? e.metrics.iae[0] + e.metrics.iae[1] : Infinity),
  rms: (e) => (e.metrics?.rms_error_after_transient?.[0] ?? Infinity),
  tau: (e) => (e.metrics?.max_abs_torque ? Math.max(...e.metrics.max_abs_torque) : Infinity),
};

function renderHistory() {
  const q = $('#history-search').value.trim().toLowerCase();
  const { key, dir } = state.history.sort;
  const shown = state.history.items.filter((e) => !q || expName(e).toLowerCase().includes(q));
  const k = SORT_KEYS[key];
  shown.sort((a, b) => { const x = k(a); const y = k(b); return (x < y ? -1 : x > y ? 1 : 0) * dir; });
  for (const th of document.querySelectorAll('.history-table th[data-sort]')) {
    if (th.dataset.sort === key) th.setAttribute('aria-sort', dir > 0 ? 'ascending' : 'descending');
    else th.removeAttribute('aria-sort');
  }
  const diffs = differingParams(shown);
  const rows = shown.map((e, i) => {
    const m = e.metrics;
    const onChart = state.overlay.some((o) => o.id === e.id);
    const box = h('input', { type: 'checkbox', class: 'pick', 'aria-label': `Select ${expName(e)}`, checked: state.history.picked.has(e.id),
      onchange: (ev) => { if (ev.target.checked) state.history.picked.add(e.id); else state.history.picked.delete(e.id); syncPicked(); } });
    return h('tr', { dataset: { id: e.id, status: e.status } },
      h('td', {}, box),
      h('td', {}, h('time', { datetime: e.created_at }, fmtTime(e.created_at))),
      h('td', { class: 'name' }, h('a', { href: `#/experiments/${e.id}` }, expName(e)),
        h('small', { class: `ctl ctl-${ctlOf(e)}` }, controllerLabel(ctlOf(e)))),
      h('td', {}, h('span', { class: `badge status-${e.status}` }, e.status),
        e.status === 'running' ? ` ${Math.round((e.progress ?? 0) * 100)} %` : ''),
      h('td', { class: 'params' }, diffs.filter((d) => d.ptr !== '/controller/type').slice(0, 4).map((d) => `${d.sym} = ${d.values[i]}`).join(' · ')),
      h('td', { class: 'num' }, m ? `${fmt(m.iae?.[0])} / ${fmt(m.iae?.[1])}` : '—'),
      h('td', { class: 'num' }, m ? `${fmt(m.rms_error_after_transient?.[0])} / ${fmt(m.rms_error_after_transient?.[1])}` : '—'),
      h('td', { class: 'num' }, m ? fmt(Math.max(...(m.max_abs_torque ?? [NaN]))) : '—'),
      h('td', { class: 'actions-cell' }, h('div', { class: 'row-actions' },
        h('a', { class: 'button small', href: `#/experiments/${e.id}`, 'aria-label': `Open ${expName(e)}` }, 'Open'),
        h('button', { type: 'button', class: 'small', disabled: onChart, 'aria-label': onChart ? `On charts: ${expName(e)}` : `Overlay ${expName(e)} on the charts`,
          onclick: () => { addToOverlay(e); renderHistory(); } }, onChart ? 'On charts' : 'Overlay'),
        h('button', { type: 'button', class: 'small danger', 'aria-label': `Delete ${expName(e)}`, onclick: () => deleteExperiment(e) }, 'Delete'))));
  });
  $('#history-body').replaceChildren(...rows);
  $('#history-status').textContent = rows.length ? '' : 'No experiments match the filters.';
  $('#history-more').hidden = !state.history.next;
  syncPicked();
}

function syncPicked() {
  const n = state.history.picked.size;
  const btn = $('#history-overlay');
  btn.disabled = n === 0;
  btn.textContent = n ? `Overlay selected (${n})` : 'Overlay selected';
}

$('#history-overlay').addEventListener('click', () => {
  const picked = state.history.items.filter((e) => state.history.picked.has(e.id));
  setOverlay([]);
  for (const e of picked) addToOverlay(e);
  state.history.picked.clear();
  renderHistory();
  $('#results-h').focus();
});
$('#history-search').addEventListener('input', () => renderHistory());
for (const th of document.querySelectorAll('.history-table th[data-sort]')) {
  th.querySelector('button').addEventListener('click', () => {
    const key = th.dataset.sort;
    const cur = state.history.sort;
    state.history.sort = { key, dir: cur.key === key ? -cur.dir : key === 'created' ? -1 : 1 };
    renderHistory();
  });
}

async function deleteExperiment(e) {
  if (!window.confirm(`Delete “${expName(e)}” and its trajectory? This cannot be undone.`)) return;
  try {
    await api.remove(e.id);
    say(`Deleted “${expName(e)}”.`);
    state.runs.get(e.id)?.stop?.();
    removeFromOverlay(e.id);
  } catch (err) {
    say(`Delete failed: ${err.message}`, 'error');
  }
  refreshHistory();
}

$('#filter-status').addEventListener('change', () => refreshHistory());
$('#filter-controller').addEventListener('change', () => refreshHistory());
$('#history-refresh').addEventListener('click', () => refreshHistory());
$('#history-more').addEventListener('click', () => refreshHistory({ append: true }));

// ------------------------------------------------------------------ permalinks

function updateHash() {
  const ids = state.overlay.map((o) => o.id);
  const hash = ids.length === 0 ? '' : ids.length === 1 ? `#/experiments/${ids[0]}` : `#/compare/${ids.join(',')}`;
  if (location.hash !== hash) history.replaceState(null, '', `${location.pathname}${location.search}${hash}`);
  document.title = ids.length ? `${state.overlay.map((o) => expName(o.exp)).join(' vs ')} — foftsim` : 'foftsim dashboard';
}

async function route() {
  const sm = location.hash.match(/^#\/studies\/(.+)$/);
  if (sm) {
    const id = decodeURIComponent(sm[1]);
    if (studyView.study?.id === id) return;
    try { openStudy(await studies.get(id)); } catch (err) { say(`Study ${id}: ${err.status === 404 ? 'not found' : err.message}`, 'error'); }
    return;
  }
  const m = location.hash.match(/^#\/(experiments|compare)\/(.+)$/);
  if (!m) return;
  const ids = m[2].split(',').map(decodeURIComponent).filter(Boolean);
  if (ids.length === state.overlay.length && ids.every((id, i) => state.overlay[i].id === id)) return;
  const found = [];
  for (const id of ids) {
    try { found.push(await api.get(id)); } catch (err) { say(`Experiment ${id}: ${err.status === 404 ? 'not found' : err.message}`, 'error'); }
  }
  state.overlay = [];
  for (const exp of found) addToOverlay(exp);
  renderOverlay();
  updateHash();
  // "Run again with one change" starts from the permalink's spec: the first run's spec, and the gains of a run of the
  // other controller, go into the form.
  if (found.length) {
    await loadIntoForm(found[0]);
    const other = found.find((e) => ctlOf(e) !== ctlOf(found[0]));
    if (other) form.applyGains(other.spec.controller);
  }
  $('#results-h').scrollIntoView({ block: 'start' });
}

async function loadIntoForm(exp) {
  // The spec's model first: it decides which sections (and how many joints) the form has.
  const model = exp.spec?.model ?? '';
  if (model !== modelPicker.value) {
    await modelsLoaded;
    if (model && !modelPicker.items.some((m) => m.id === model)) say(`The model “${model}” of this run is no longer in the service.`, 'error');
    else modelPicker.choose(model);
  }
  form.apply({ ...(exp.spec ?? {}), name: exp.name ?? exp.spec?.name ?? '' });
}
window.addEventListener('hashchange', route);

// Export menus (<details>) close on Escape and on a click elsewhere, like menus do.
document.addEventListener('click', (ev) => {
  for (const m of document.querySelectorAll('details.menu[open]')) if (!m.contains(ev.target)) m.open = false;
});
document.addEventListener('keydown', (ev) => {
  if (ev.key !== 'Escape') return;
  for (const m of document.querySelectorAll('details.menu[open]')) { m.open = false; m.querySelector('summary').focus(); }
});

// ------------------------------------------------------------------ start

renderOverlay();
refreshHistory();
refreshStudies();
route();
setInterval(() => {
  if (state.history.items.some((e) => !TERMINAL.has(e.status))) refreshHistorySoon();
}, 3000);
