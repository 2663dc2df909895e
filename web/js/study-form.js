// The study composer (issue 9): a study is the experiment form's spec plus the fields to vary (picked with a "vary"
// control next to each numeric field of the form, never by typing a JSON pointer — the paper arm's or, with a URDF
// model, the robot section's: per-joint gains, gravity, initial state, noise, torque limits, lock values, the
// payload's mass), their values or distribution, the design, the replicates and the controllers compared paired
// (variants). It shows the number of runs before anything is submitted, and the service's cap on it. Reads back
// into the POST /studies body (STUDY_API.md).

import { fmt, h } from './format.js';

let uid = 0;

/** Parses "0.8, 1, 1.2" (commas, semicolons or spaces) into numbers; null if any entry is not a number. */
export function parseList(text) {
  const parts = String(text).split(/[\s;,]+/).map((x) => x.trim()).filter(Boolean);
  if (!parts.length) return null;
  const out = parts.map((x) => Number(x.replace('−', '-')));
  return out.every(Number.isFinite) ? out : null;
}

export const DISTRIBUTIONS = [
  ['values', 'values (list)'],
  ['uniform', 'uniform [a, b]'],
  ['log_uniform', 'log-uniform [a, b]'],
  ['normal', 'normal (μ, σ), optional bounds'],
];

export const DESIGNS = [
  ['grid', 'grid: every combination of the value lists'],
  ['random', 'random: independent draws'],
  ['latin_hypercube', 'Latin hypercube: stratified draws'],
];

export const VARIANTS = [['foftntsm', 'FoFtNTSM'], ['ftsmc', 'FTSMC']];

/**
 * The number of runs a composition gives: cells × variants × replicates, where cells is the product of the value
 * lists' lengths for a grid (1 without axes) and the sample count otherwise (the service draws that many cells even
 * without an axis). null if a list is not yet valid.
 */
export function runCount({ design, samples, axes, variants, replicates }) {
  let cells = 1;
  if (design === 'grid') {
    for (const a of axes) {
      if (a.kind !== 'values') return null;
      const v = parseList(a.values);
      if (!v) return null;
      cells *= v.length;
    }
  } else {
    cells = Number.isFinite(samples) ? Math.max(0, Math.floor(samples)) : 0;
  }
  return cells * Math.max(0, variants.length) * Math.max(0, Math.floor(replicates));
}

export const STUDY_PRESETS = {
  scenario2_mc: {
    label: 'Paper Scenario 2, 1000 noise seeds, FoFtNTSM vs FTSMC',
    spec: { noise: {} },
    axes: [],
    design: 'grid',
    replicates: 1000,
  },
  mass_mismatch: {
    label: 'mass mismatch ±20 % × 100 seeds',
    spec: { noise: {} },
    axes: [
      { key: '/plant/actual_scale/m1', kind: 'values', values: '0.8, 1, 1.2' },
      { key: '/plant/actual_scale/m2', kind: 'values', values: '0.8, 1, 1.2' },
    ],
    design: 'grid',
    replicates: 100,
  },
};

/** Numeric inputs of the form that can be varied: every number of the spec except the sinusoid editors' terms. */
const VARIABLE = new Set(['num', 'int', 'optnum']);

export class StudyComposer {
  /**
   * `form` is the experiment form (SpecForm) whose fields get a "vary" control; `root` an empty element for the study
   * settings; `onChange` is called when the run count may have changed.
   */
  constructor(form, root, { maxRuns = null, onChange } = {}) {
    this.form = form;
    this.root = root;
    this.maxRuns = maxRuns;
    this.onChange = onChange;
    /** field key (as in form.fields: "ftsmc:/controller/eta", "/plant/actual_scale/m2") → axis state */
    this.axes = new Map();
    this.buttons = new Map();
    this.attach();
    this.build();
    this.update();
    // The robot section of an n-joint model builds its fields when a model is picked (and again when joints are
    // locked): their "vary" controls follow, and the replicates vary the robot's noise seed.
    form.root.addEventListener('robot-fields', () => this.refresh());
  }

  /** After the form's fields changed: drops the controls and axes of fields that are gone, adds the new ones. */
  refresh() {
    // A control whose field was rebuilt (or removed) goes with the old field.
    for (const [key, btn] of [...this.buttons]) if (!this.form.fields.get(key)?.field?.contains(btn)) this.buttons.delete(key);
    // An axis on a field that is gone, or in a section the spec leaves out (the paper arm's plant with a model).
    for (const key of [...this.axes.keys()]) {
      const f = this.form.fields.get(key);
      if (!f || f.field?.closest('details.group')?.hidden) this.axes.delete(key);
    }
    this.attach();
    for (const [key, btn] of this.buttons) {
      btn.setAttribute('aria-pressed', String(this.axes.has(key)));
      btn.closest('.field, .cell-field')?.classList.toggle('varied', this.axes.has(key));
    }
    const seed = this.form.model ? '/robot/noise/seed' : '/noise/seed';
    if (this.repPointer.value !== seed) {
      this.repPointer.replaceChildren(h('option', { value: seed }, `noise seed (${seed})`));
    }
    this.renderAxes();
    this.update();
  }

  /** A "vary" toggle next to each numeric field of the form. */
  attach() {
    for (const [key, f] of this.form.fields) {
      const kind = f.input?.dataset.kind;
      // Not the sinusoid editors' terms, nor a per-joint gain's box (its joints' fields are the variables).
      if (!VARIABLE.has(kind) || key.includes('/joints/') || /\/robot\/gains\/[^/]+$/.test(key) || this.buttons.has(key)) continue;
      const sym = this.symbol(key);
      const btn = h('button', {
        type: 'button', class: 'vary tiny', 'aria-pressed': 'false', title: `Vary ${sym} in the study`,
        'aria-label': `Vary ${sym}${key.startsWith('ftsmc:') ? ' (FTSMC)' : key.startsWith('foftntsm:') ? ' (FoFtNTSM)' : ''}`,
        dataset: { varyKey: key }, onclick: () => this.toggle(key),
      }, 'vary');
      const row = f.field.querySelector('.input-row');
      if (row) row.append(btn); else f.input.after(btn);
      this.buttons.set(key, btn);
    }
  }

  symbol(key) {
    const [ctl, pointer] = key.includes(':') ? key.split(':') : [undefined, key];
    return this.form.symbolOf(pointer, ctl);
  }

  /** Adds or removes the axis of field `key`; `init` sets its distribution and values. */
  toggle(key, on = !this.axes.has(key), init = {}) {
    const btn = this.buttons.get(key);
    if (!btn) throw new Error(`no variable field ${key}`);
    if (!on) {
      this.axes.delete(key);
    } else if (!this.axes.has(key)) {
      const [ctl, pointer] = key.includes(':') ? key.split(':') : [undefined, key];
      const cur = Number(this.form.fields.get(key).input.value.trim() || (pointer.includes('/actual_scale/') ? 1 : NaN));
      const v = Number.isFinite(cur) ? cur : 1;
      const round = (x) => Number(x.toPrecision(4));
      this.axes.set(key, {
        key, pointer, ctl, sym: this.symbol(key), unit: this.form.unitOf(pointer, ctl),
        kind: 'values', values: [0.8, 1, 1.2].map((k) => round(v * k)).join(', '),
        low: String(round(v * 0.8)), high: String(round(v * 1.2)), mean: String(v), std: String(round(Math.abs(v) * 0.1 || 0.1)),
        min: '', max: '', ...init,
      });
    } else {
      Object.assign(this.axes.get(key), init);
    }
    btn.setAttribute('aria-pressed', String(this.axes.has(key)));
    btn.closest('.field, .cell-field')?.classList.toggle('varied', this.axes.has(key));
    this.renderAxes();
    this.update();
  }

  clearAxes() {
    for (const key of [...this.axes.keys()]) this.toggle(key, false);
  }

  build() {
    const id = (p) => `${p}${++uid}`;
    this.designSel = h('select', { id: id('sd'), 'aria-describedby': 'study-count' }, DESIGNS.map(([v, l]) => h('option', { value: v }, l)));
    this.samplesIn = h('input', { type: 'text', id: id('ss'), inputmode: 'numeric', value: '50', autocomplete: 'off' });
    this.designSeedIn = h('input', { type: 'text', id: id('sz'), inputmode: 'numeric', value: '1', autocomplete: 'off' });
    this.repIn = h('input', { type: 'text', id: id('sr'), inputmode: 'numeric', value: '10', autocomplete: 'off', 'aria-describedby': 'study-count' });
    this.repSeedIn = h('input', { type: 'text', id: id('sb'), inputmode: 'numeric', value: '1', autocomplete: 'off' });
    this.repPointer = h('select', { id: id('sp') }, h('option', { value: '/noise/seed' }, 'noise seed (/noise/seed)'));
    this.keepSel = h('select', { id: id('sk') }, [
      ['representatives', 'representatives: best, median, worst and nominal per cell and controller'],
      ['none', 'none: metrics and band summaries only'], ['all', 'all (large)']].map(([v, l]) => h('option', { value: v }, l)));
    this.variantBoxes = VARIANTS.map(([v, l]) => h('input', { type: 'checkbox', id: id('sv'), value: v, checked: true }));
    this.axesBox = h('div', { class: 'study-axes', 'aria-live': 'polite' });
    this.count = h('p', { id: 'study-count', class: 'study-count', 'aria-live': 'polite' });
    const fld = (input, label, hint) => h('div', { class: 'field' }, h('label', { for: input.id }, label),
      h('div', { class: 'input-row' }, input), hint ? h('small', { class: 'hint' }, hint) : null);
    this.samplesField = fld(this.samplesIn, 'samples', 'cells drawn from the distributions');
    this.seedField = fld(this.designSeedIn, 'design seed', 'same seed, same cells');
    this.root.replaceChildren(
      h('p', { class: 'group-note' }, 'Press “vary” next to any number of the form to make it an axis of the study. ' +
        'Every other field keeps the form’s value; each controller keeps its own gains.'),
      h('h3', { class: 'study-h' }, 'Axes'), this.axesBox,
      h('h3', { class: 'study-h' }, 'Design'),
      h('div', { class: 'fields' }, h('div', { class: 'field wide' }, h('label', { for: this.designSel.id }, 'design'), this.designSel),
        this.samplesField, this.seedField),
      h('h3', { class: 'study-h' }, 'Replicates'),
      h('div', { class: 'fields' }, fld(this.repIn, 'count', 'runs per cell and controller'),
        fld(this.repSeedIn, 'base seed', 'replicate i uses base + i'),
        h('div', { class: 'field wide' }, h('label', { for: this.repPointer.id }, 'seed varied'), this.repPointer)),
      h('fieldset', { class: 'study-variants' }, h('legend', {}, 'Controllers compared (paired: same cells, same seeds)'),
        this.variantBoxes.map((b, i) => h('label', { class: 'check', for: b.id }, b, VARIANTS[i][1]))),
      h('div', { class: 'fields' }, h('div', { class: 'field wide' }, h('label', { for: this.keepSel.id }, 'trajectories kept'), this.keepSel)),
      this.count);
    for (const el of [this.designSel, this.samplesIn, this.repIn, ...this.variantBoxes]) {
      el.addEventListener(el.tagName === 'SELECT' || el.type === 'checkbox' ? 'change' : 'input', () => this.update());
    }
  }

  renderAxes() {
    if (!this.axes.size) {
      this.axesBox.replaceChildren(h('p', { class: 'empty' }, 'No axis: every run uses the form’s values (a Monte Carlo over the replicate seeds).'));
      return;
    }
    this.axesBox.replaceChildren(...[...this.axes.values()].map((a) => {
      const name = `${a.sym}${a.ctl ? ` (${a.ctl === 'ftsmc' ? 'FTSMC' : 'FoFtNTSM'})` : ''}`;
      const unit = a.unit ? ` [${a.unit}]` : '';
      const kindSel = h('select', { id: `ak${++uid}`, 'aria-label': `Distribution of ${name}` },
        DISTRIBUTIONS.map(([v, l]) => h('option', { value: v, selected: v === a.kind }, l)));
      kindSel.addEventListener('change', () => { a.kind = kindSel.value; this.renderAxes(); this.update(); });
      const input = (prop, label) => {
        const inp = h('input', { type: 'text', id: `ai${++uid}`, value: a[prop], autocomplete: 'off', spellcheck: 'false', inputmode: prop === 'values' ? 'text' : 'decimal',
          'aria-label': `${label} of ${name}`, dataset: { axisProp: prop } });
        inp.addEventListener('input', () => { a[prop] = inp.value; this.update(); });
        return h('label', { class: `axis-in axis-${prop}` }, h('span', { 'aria-hidden': 'true' }, label), inp);
      };
      const params = a.kind === 'values' ? [input('values', 'values')]
        : a.kind === 'normal' ? [input('mean', 'μ'), input('std', 'σ'), input('min', 'min'), input('max', 'max')]
          : [input('low', 'a'), input('high', 'b')];
      return h('fieldset', { class: 'axis', dataset: { axis: a.key } },
        h('legend', {}, h('span', { class: 'sym' }, a.sym), a.ctl ? ` ${a.ctl === 'ftsmc' ? 'FTSMC' : 'FoFtNTSM'}` : '', unit,
          h('small', { class: 'hint' }, ` ${a.pointer}`)),
        h('div', { class: 'axis-row' }, kindSel, params,
          h('button', { type: 'button', class: 'icon', 'aria-label': `Stop varying ${name}`, onclick: () => this.toggle(a.key, false) }, '×')));
    }));
  }

  state() {
    return {
      design: this.designSel.value, samples: Number(this.samplesIn.value), replicates: Number(this.repIn.value),
      axes: [...this.axes.values()], variants: this.variantBoxes.filter((b) => b.checked).map((b) => b.value),
    };
  }

  /** Shows the run count (and whether it is over the cap) and the design fields that apply. */
  update() {
    const st = this.state();
    const random = st.design !== 'grid';
    this.samplesField.hidden = !random;
    this.seedField.hidden = !random;
    const n = runCount(st);
    const cap = this.maxRuns ? ` (the service allows at most ${this.maxRuns.toLocaleString('en')} per study)` : '';
    this.count.dataset.runs = n === null ? '' : String(n);
    if (n === null) {
      this.count.textContent = random ? 'Enter a whole sample count.' : 'A grid needs a list of numbers for every axis.';
      this.count.className = 'study-count warn';
    } else {
      const cells = st.variants.length && Math.floor(st.replicates) ? n / st.variants.length / Math.floor(st.replicates) : 0;
      this.count.textContent = `${n.toLocaleString('en')} runs = ${cells.toLocaleString('en')} cell${cells === 1 ? '' : 's'} × ` +
        `${st.variants.length} controller${st.variants.length === 1 ? '' : 's'} × ${Math.floor(st.replicates) || 0} replicate${Math.floor(st.replicates) === 1 ? '' : 's'}${cap}`;
      this.count.className = `study-count${this.maxRuns && n > this.maxRuns ? ' warn' : ''}`;
    }
    this.onChange?.(n);
  }

  /** Applies a study preset: the form takes its spec, the composer its axes, design and replicates. */
  applyPreset(p) {
    this.form.apply({ ...p.spec, name: p.label });
    this.clearAxes();
    this.designSel.value = p.design ?? 'grid';
    this.repIn.value = String(p.replicates ?? 10);
    this.repSeedIn.value = String(p.baseSeed ?? 1);
    for (const b of this.variantBoxes) b.checked = !p.variants || p.variants.includes(b.value);
    for (const a of p.axes ?? []) this.toggle(a.key, true, a);
    this.renderAxes();
    this.update();
  }

  /**
   * Reads the form and the composer into a POST /studies body. Returns {spec} or {errors} ([{pointer, message,
   * ctl?}], pointers of the form's fields or of the study (/axes/0/values, /replicates/count), as the API names them).
   */
  read() {
    const st = this.state();
    const errors = [];
    if (!st.variants.length) errors.push({ pointer: '/variants', message: 'pick at least one controller' });
    for (const a of st.axes) {
      const other = a.ctl && st.variants.find((v) => v !== a.ctl);
      if (other) {
        errors.push({ pointer: `/axes/${st.axes.indexOf(a)}/pointer`, message: `${a.sym} is a gain of ${a.ctl === 'ftsmc' ? 'FTSMC' : 'FoFtNTSM'} only: ` +
          `compare that controller alone, or vary a field both controllers share` });
      }
    }
    const specs = {};
    for (const type of st.variants.length ? st.variants : ['foftntsm']) {
      const r = this.form.read(type);
      if (r.errors) errors.push(...r.errors.map((e) => ({ ...e, ctl: e.ctl ?? type })));
      else specs[type] = r.spec;
    }
    const whole = (text, pointer, min = 0) => {
      const v = Number(String(text).trim());
      if (!Number.isInteger(v) || v < min) { errors.push({ pointer, message: `enter a whole number ≥ ${min}` }); return undefined; }
      return v;
    };
    const number = (text, pointer, optional = false) => {
      const t = String(text).trim().replace('−', '-');
      if (optional && t === '') return undefined;
      const v = Number(t);
      if (t === '' || !Number.isFinite(v)) { errors.push({ pointer, message: 'enter a number' }); return undefined; }
      return v;
    };
    const axes = st.axes.map((a, i) => {
      const p = `/axes/${i}`;
      if (a.kind === 'values') {
        if (st.design !== 'grid') errors.push({ pointer: `${p}/values`, message: 'random and Latin hypercube designs draw from a distribution: pick one, or the grid design' });
        const values = parseList(a.values);
        if (!values) errors.push({ pointer: `${p}/values`, message: 'enter numbers separated by commas' });
        return { pointer: a.pointer, values: values ?? [] };
      }
      if (st.design === 'grid') errors.push({ pointer: `${p}/distribution`, message: 'a grid needs a list of values; pick random or Latin hypercube for a distribution' });
      const dist = a.kind === 'normal'
        ? { kind: 'normal', mean: number(a.mean, `${p}/distribution/mean`), std: number(a.std, `${p}/distribution/std`),
          low: number(a.min, `${p}/distribution/low`, true), high: number(a.max, `${p}/distribution/high`, true) }
        : { kind: a.kind, low: number(a.low, `${p}/distribution/low`), high: number(a.high, `${p}/distribution/high`) };
      for (const k of Object.keys(dist)) if (dist[k] === undefined) delete dist[k];
      return { pointer: a.pointer, distribution: dist };
    });
    const design = { kind: st.design };
    if (st.design !== 'grid') {
      design.samples = whole(this.samplesIn.value, '/design/samples', 1);
      design.seed = whole(this.designSeedIn.value, '/design/seed');
    }
    const replicates = { count: whole(this.repIn.value, '/replicates/count', 1), pointer: this.repPointer.value, base_seed: whole(this.repSeedIn.value, '/replicates/base_seed') };
    if (errors.length) return { errors };
    const first = specs[st.variants[0]];
    const base = { ...first };
    delete base.name;
    // An axis under the simulated plant's values or factors needs that object in the base (the form leaves it out
    // when every entry is blank): {} is the nominal plant, so nothing else changes.
    for (const a of st.axes) {
      const part = /^\/plant\/(actual|actual_scale)\//.exec(a.pointer)?.[1];
      if (part && !base.plant?.[part]) base.plant = { ...base.plant, [part]: {} };
    }
    // The seed varied must exist in the base spec: replicates over the noise seed need the noise on.
    const noiseOn = replicates.pointer === '/robot/noise/seed' ? base.robot?.noise : base.noise;
    if (/\/noise\/seed$/.test(replicates.pointer) && !noiseOn && replicates.count > 1) {
      return { errors: [{ pointer: replicates.pointer.replace(/\/seed$/, ''), message: 'replicates vary the noise seed: switch the measurement noise on' }] };
    }
    const n = runCount(st);
    if (this.maxRuns && n > this.maxRuns) {
      return { errors: [{ pointer: '/replicates/count', message: `${n.toLocaleString('en')} runs is more than the ${this.maxRuns.toLocaleString('en')} the service allows` }] };
    }
    return {
      spec: {
        name: first.name ?? '',
        base,
        axes,
        design,
        replicates,
        variants: st.variants.map((type) => ({ name: type, set: { '/controller': specs[type].controller } })),
        keep_trajectories: this.keepSel.value,
      },
      runs: n,
    };
  }

  /** The composer's element a study pointer names (/axes/1/values → that axis), or null. */
  target(pointer) {
    const m = /^\/axes\/(\d+)/.exec(pointer ?? '');
    if (m) return this.axesBox.querySelectorAll('fieldset.axis')[Number(m[1])] ?? null;
    if (pointer?.startsWith('/design/samples')) return this.samplesField;
    if (pointer?.startsWith('/design/seed')) return this.seedField;
    if (pointer?.startsWith('/design')) return this.designSel.closest('.field');
    if (pointer?.startsWith('/replicates/count')) return this.repIn.closest('.field');
    if (pointer?.startsWith('/replicates/base_seed')) return this.repSeedIn.closest('.field');
    if (pointer?.startsWith('/replicates')) return this.repPointer.closest('.field');
    if (pointer?.startsWith('/variants')) return this.root.querySelector('.study-variants');
    if (pointer === '') return this.count;
    // A child's problem names the spec field: when it is an axis, the axis is where to fix it.
    const i = [...this.axes.values()].findIndex((a) => a.pointer === pointer);
    return i >= 0 ? this.axesBox.querySelectorAll('fieldset.axis')[i] ?? null : null;
  }

  /** Marks the composer's fields that study errors name, with the message next to them. */
  showErrors(errors) {
    for (const e of errors) {
      const el = this.target(e.pointer);
      if (!el) continue;
      el.classList.add('invalid');
      let box = [...el.children].find((c) => c.classList?.contains('error'));
      if (!box) { box = h('p', { class: 'error', role: 'alert' }); el.append(box); }
      box.textContent = box.textContent ? `${box.textContent}; ${e.message}` : e.message;
      this.root.closest('details')?.setAttribute('open', '');
    }
  }

  clearErrors() {
    this.root.querySelectorAll('.invalid').forEach((el) => el.classList.remove('invalid'));
    this.root.querySelectorAll('.error').forEach((el) => el.remove());
  }

  /** A one-line description of the composition ("β ∈ {0.8, 0.9}; 10 seeds; FoFtNTSM vs FTSMC"). */
  describe() {
    const st = this.state();
    const axes = st.axes.map((a) => (a.kind === 'values' ? `${a.sym} ∈ {${(parseList(a.values) ?? []).map(fmt).join(', ')}}` : `${a.sym} ~ ${a.kind}`));
    return [...axes, `${Math.floor(st.replicates)} seeds`, st.variants.map((v) => VARIANTS.find(([k]) => k === v)[1]).join(' vs ')].join('; ');
  }
}
