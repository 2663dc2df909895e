// The compose form: every field of the experiment spec (src/spec/), grouped, labelled with symbol and unit,
// with the allowed range, default and description that the service's OpenAPI document gives (schema.js), so none is
// copied here. Reads back into an ExperimentSpec and shows the API's 422 field errors next to the field whose JSON
// pointer they name.

import { fmt, h } from './format.js';
import { RobotSection } from './ndof-form.js';

/**
 * A message as a reader of the paper writes it: code names become symbols ("omega2·beta" → "ω₂·β") and numbers with
 * many digits are rounded to 4 significant ones ("1.0050251256281406" → "1.005").
 */
export function humanize(message) {
  return String(message)
    .replace(CODE_NAME, (m) => SYMBOLS[m])
    .replace(/-?\d+\.\d{5,}(?:e[-+]?\d+)?/g, (m) => fmt(Number(m)));
}

// A field: its key in the spec, its symbol, a short label, its unit, and `note`, a rule between fields to show
// beside the range (the service checks it; the schema describes it in words).
const num = (key, sym, desc, unit, extra = {}) => ({ kind: 'num', key, sym, desc, unit, ...extra });
const int = (key, sym, desc, unit, extra = {}) => ({ kind: 'int', key, sym, desc, unit, ...extra });
const sel = (key, sym, desc, options) => ({ kind: 'select', key, sym, desc, options });

/** FoFtNTSM gains, paper Table 2 (Eqs. 10 and 13). */
const FOFTNTSM = [
  num('k1', 'k₁', 'sliding-surface gain', ''),
  num('k2', 'k₂', 'sliding-surface gain', ''),
  num('kbar1', 'k̄₁', 'error-manifold gain', ''),
  num('kbar2', 'k̄₂', 'error-manifold gain', ''),
  num('psi1', 'ψ₁', 'surface exponent', ''),
  num('psi2', 'ψ₂', 'surface exponent', ''),
  num('psi11', 'ψ₁₁', 'manifold exponent', ''),
  num('psi22', 'ψ₂₂', 'manifold exponent', ''),
  num('beta', 'β', 'fractional order', '', { note: 'ω₂·β < 1' }),
  num('big_k1', 'K₁', 'reaching-law gain', ''),
  num('big_k2', 'K₂', 'reaching-law gain', ''),
  num('omega1', 'ω₁', 'reaching-law exponent', ''),
  num('omega2', 'ω₂', 'reaching-law exponent', '', { note: 'ω₂·β < 1' }),
  num('zeta', 'ζ', 'disturbance bound ‖M⁻¹d‖', 'rad/s²'),
  sel('robust_term', 'ζ term', 'how ζ enters Eq. 13', [
    ['constant', 'ζ·[1, …, 1] (as printed)'], ['sign', 'ζ·sign(s)']]),
  sel('fractional_definition', 'D^β', 'derivative in Eq. 10', [
    ['riemann_liouville', 'Riemann–Liouville (paper)'], ['caputo', 'Caputo D^β(e − e(0)): no start-up spike (ours)']]),
  sel('singular_term', '|q̄|^(ψ₁₁−1) q̄̇', 'singular term of Eq. 13', [
    ['paper', '0 only at q̄ = 0 (paper)'], ['step_averaged', 'step-averaged slope (bounded)']]),
];

/** FTSMC comparator gains: s = q̄ + a⌈q̄⌋^γ₁ + b⌈q̄̇⌋^γ₂. */
const FTSMC = [
  num('a', 'a', 'surface gain', ''),
  num('b', 'b', 'surface gain', ''),
  num('gamma1', 'γ₁', 'surface exponent', '', { note: '> γ₂' }),
  num('gamma2', 'γ₂', 'surface exponent', ''),
  num('eta', 'η', 'margin above ζ', 'rad/s²'),
  num('zeta', 'ζ', 'disturbance bound', 'rad/s²'),
];

/** The metrics' settings that have a symbol. */
const METRICS_FIELDS = [
  num('transient_time', 't_tr', 'start of the steady-state window', 's', { note: 'metrics after it are null if ≥ T' }),
  num('settling_tolerance', 'ε', 'settling-time tolerance', 'rad'),
  num('hf_window', 'w_hf', 'moving-average width for HF rms of τ', 's'),
];

/** Code names in the service's messages → the paper's symbols, from the field tables above (a name that is its own
 * symbol, as FTSMC's a and b, stays as it is). */
const SYMBOLS = Object.fromEntries([...FOFTNTSM, ...FTSMC, ...METRICS_FIELDS]
  .filter((d) => d.kind === 'num' && d.sym !== d.key).map((d) => [d.key, d.sym]));
const CODE_NAME = new RegExp(`\\b(${Object.keys(SYMBOLS).sort((a, b) => b.length - a.length).join('|')})\\b`, 'g');

/** The sections of the paper arm that a URDF model's `robot` section replaces. */
const PAPER_GROUPS = ['plant', 'initial', 'reference', 'disturbance', 'noise'];

/** Plant parameters, paper Table 1. */
const PLANT = [
  ['m1', 'm₁', 'mass of link 1', 'kg'],
  ['m2', 'm₂', 'mass of link 2', 'kg'],
  ['r1', 'r₁', 'centroid distance of link 1', 'm'],
  ['r2', 'r₂', 'centroid distance of link 2', 'm'],
  ['l1', 'l₁', 'length of link 1', 'm'],
  ['l2', 'l₂', 'length of link 2 (not in the printed model)', 'm'],
  ['j1', 'J₁', 'moment of inertia 1', 'kg·m²'],
  ['j2', 'J₂', 'moment of inertia 2', 'kg·m²'],
  ['g', 'g', 'gravitational acceleration', 'm/s²'],
];

/** The paper's reference and disturbance written as sums of sinusoids, to start the editor from. */
const PAPER_REFERENCE = [
  [{ amplitude: 0.3, omega: 1, phase: 0, offset: 0.2 }],
  [{ amplitude: 0.3, omega: 0.5, phase: 0, offset: 0 }],
];
const PAPER_DISTURBANCE = [
  [{ amplitude: 2, omega: 1, phase: 0, offset: 0 }, { amplitude: 0.5, omega: 10, phase: 0, offset: 0 }],
  [{ amplitude: 1, omega: 2, phase: Math.PI / 2, offset: 0 }, { amplitude: 0.5, omega: 10, phase: 0, offset: 0 }],
];

export const PRESETS = {
  scenario1: { label: 'Paper Scenario 1', spec: {} },
  // The noise defaults are the paper's Scenario 2, so an empty noise object is that scenario.
  scenario2: { label: 'Paper Scenario 2 (noise)', spec: { noise: {} } },
};

let uid = 0;

/** The leaves of a JSON value as a Map pointer → value. */
export function leaves(v, prefix = '', out = new Map()) {
  if (v !== null && typeof v === 'object') for (const [k, x] of Object.entries(v)) leaves(x, `${prefix}/${k}`, out);
  else out.set(prefix, v);
  return out;
}

/** The compose form. `root` is an empty element; the form's buttons are wired by the caller. */
export class SpecForm {
  /** `schema` is the service's spec schema (schema.js `loadSpecSchema`). */
  constructor(root, schema) {
    this.root = root;
    this.schema = schema;
    /** pointer (or "ctl:pointer" for controller gains) → {field, input, error, group} */
    this.fields = new Map();
    this.build();
    this.apply({});
  }

  // ---------------------------------------------------------------- building

  /** `d` with the range, default and description of `component.key` (entry `index` of an array field). */
  from(component, d, key = d.key, index = undefined) {
    const f = this.schema.field(component, key, index);
    return { ...d, range: d.note ? `${f.range}, ${d.note}` : f.range, def: f.def, title: f.description };
  }

  build() {
    const r = this.root;
    const s = this.schema;
    r.replaceChildren();

    r.append(this.group('experiment', 'Experiment', null, true, [
      this.textField('/name', 'Name', 'label shown in lists and charts', s.prop('ExperimentSpec', 'name')),
      this.selectField('/controller/type', 'Controller', 'used by “Run”', [
        ['foftntsm', 'FoFtNTSM (paper, Eqs. 10 and 13)'], ['ftsmc', 'FTSMC (comparator)']],
      s.prop('ExperimentSpec', 'controller').default?.type ?? 'foftntsm'),
    ]));

    r.append(this.group('foftntsm', 'FoFtNTSM gains', 'Paper Table 2. s = D^β e + k₁D^(β−1)⌈e⌋^ψ₁ + k₂D^(β−1)⌈e⌋^ψ₂, ' +
      'e = q̄̇ + k̄₁⌈q̄⌋^ψ₁₁ + k̄₂⌈q̄⌋^ψ₂₂; reaching law D^(−β)(K₁⌈s⌋^ω₁ + K₂⌈s⌋^ω₂).', true,
    FOFTNTSM.map((d) => this.descField(this.from('ControllerSpecFoftntsm', d), `/controller/${d.key}`, 'foftntsm'))));

    r.append(this.group('ftsmc', 'FTSMC gains (comparator)', 'Non-singular fast terminal SMC, our choice of form ' +
      '(the paper cites ref. 48 only): s = q̄ + a⌈q̄⌋^γ₁ + b⌈q̄̇⌋^γ₂ with a (ζ + η)·sign(s) reaching term.', false,
    FTSMC.map((d) => this.descField(this.from('ControllerSpecFtsmc', d), `/controller/${d.key}`, 'ftsmc'))));

    // The robot section of a URDF model (issue 8, ndof-form.js): empty and hidden while the paper arm is picked.
    this.robotGroup = h('details', { class: 'group group-robot', open: true, hidden: true, dataset: { group: 'robot' } });
    r.append(this.robotGroup);

    r.append(this.plantGroup());

    const init = s.prop('ExperimentSpec', 'initial_state').default ?? {};
    r.append(this.group('initial', 'Initial state', `Paper Table 2: q(0) = [${init.q?.join(', ')}] rad, ` +
      `q̇(0) = [${init.dq?.join(', ')}] rad/s.`, false, [
      this.descField(this.from('InitialState', num('q0', 'q₁(0)', 'joint 1 position', 'rad'), 'q', 0), '/initial_state/q/0'),
      this.descField(this.from('InitialState', num('q1', 'q₂(0)', 'joint 2 position', 'rad'), 'q', 1), '/initial_state/q/1'),
      this.descField(this.from('InitialState', num('dq0', 'q̇₁(0)', 'joint 1 velocity', 'rad/s'), 'dq', 0), '/initial_state/dq/0'),
      this.descField(this.from('InitialState', num('dq1', 'q̇₂(0)', 'joint 2 velocity', 'rad/s'), 'dq', 1), '/initial_state/dq/1'),
    ]));

    r.append(this.signalGroup('reference', 'Reference q_d(t)', 'rad', [
      ['paper', 'Paper: [0.3 sin t + 0.2, 0.3 sin 0.5t] rad'], ['sinusoids', 'Sum of sinusoids per joint']],
    PAPER_REFERENCE));

    r.append(this.signalGroup('disturbance', 'Disturbance d(t)', 'N·m', [
      ['paper', 'Paper: [2 sin t + 0.5 sin 10t, cos 2t + 0.5 sin 10t] N·m'], ['none', 'None'],
      ['sinusoids', 'Sum of sinusoids per joint']], PAPER_DISTURBANCE));

    r.append(this.noiseGroup());

    r.append(this.group('solver', 'Solver', 'Zero-order-hold control with an RK4 plant step.', true, [
      this.descField(this.from('SolverSpec', num('dt', 'h', 'control period and RK4 step', 's')), '/solver/dt'),
      this.descField(this.from('SolverSpec', num('duration', 'T', 'simulated time', 's')), '/solver/duration'),
      this.selectField('/solver/fractional_method', 'D^α method', 'fractional operators', [
        ['fast', 'fast: recent lags + sum of exponentials, O(1)/step'], ['exact', 'exact: full-memory Grünwald–Letnikov, O(n)/step']],
      s.prop('SolverSpec', 'fractional_method').default),
    ]));

    r.append(this.group('output', 'Output and metrics', null, false, [
      this.descField(this.from('OutputSpec', int('every', 'every', 'keep every n-th step', '')), '/output/every'),
      ...METRICS_FIELDS.map((d) => this.descField(this.from('MetricsSpec', d), `/metrics/${d.key}`)),
    ]));

    const ctl = this.input('/controller/type');
    ctl.addEventListener('change', () => this.syncControllerGroups());
    this.robot = new RobotSection(this, this.robotGroup);
  }

  /** The model whose `robot` section the form shows (the API's Model), or null for the paper arm's form. */
  setModel(model) {
    if ((this.robot.model?.id ?? null) === (model?.id ?? null)) return;
    for (const g of PAPER_GROUPS) this.root.querySelector(`.group-${g}`).hidden = !!model;
    this.robot.setModel(model);
    this.robot.apply({});
    if (this.base) this.base.specs = { foftntsm: this.read('foftntsm').spec, ftsmc: this.read('ftsmc').spec };
  }

  /** The picked URDF model (the API's Model), or null. */
  get model() { return this.robot?.model ?? null; }

  group(key, title, note, open, children) {
    return h('details', { class: `group group-${key}`, open, dataset: { group: key } },
      h('summary', {}, h('span', { class: 'group-title' }, title)),
      note ? h('p', { class: 'group-note' }, note) : null,
      h('div', { class: 'fields' }, children));
  }

  /** One labelled input. `ctl` tags controller gains so that errors of a comparison find the right one. */
  descField(d, pointer, ctl) {
    if (d.kind === 'select') return this.selectField(pointer, d.sym, d.desc, d.options, d.def, ctl, d.title);
    const id = `f${++uid}`;
    const input = h('input', {
      id, name: pointer, type: 'text', inputmode: d.kind === 'int' ? 'numeric' : 'decimal', autocomplete: 'off',
      spellcheck: 'false', 'aria-describedby': `${id}-hint ${id}-err`,
      dataset: { kind: d.kind, pointer, default: d.def === null || d.def === undefined ? '' : String(d.def) },
    });
    const unit = d.unit ? h('span', { class: 'unit' }, d.unit) : null;
    return this.wrap(pointer, ctl, id, input, h('label', { for: id },
      h('span', { class: 'sym' }, d.sym), ' ', h('span', { class: 'desc' }, d.desc)), unit,
    `${d.range}${d.unit ? ` ${d.unit}` : ''}${d.def === null || d.def === undefined ? '' : ` · default ${d.def}`}`, '', d.title);
  }

  /** A text field; `schema` gives its length limit and description. */
  textField(pointer, sym, desc, schema) {
    const id = `f${++uid}`;
    const max = schema.maxLength;
    const input = h('input', { id, name: pointer, type: 'text', maxlength: max, autocomplete: 'off',
      'aria-describedby': `${id}-hint ${id}-err`, placeholder: 'optional', dataset: { kind: 'text', pointer, default: schema.default ?? '' } });
    return this.wrap(pointer, null, id, input, h('label', { for: id }, h('span', { class: 'sym' }, sym), ' ',
      h('span', { class: 'desc' }, desc)), null, max ? `at most ${max} characters` : '', 'wide', schema.description);
  }

  selectField(pointer, sym, desc, options, def, ctl, title) {
    const id = `f${++uid}`;
    const input = h('select', { id, name: pointer, 'aria-describedby': `${id}-hint ${id}-err`, dataset: { kind: 'select', pointer, default: def } },
      options.map(([v, label]) => h('option', { value: v }, label)));
    return this.wrap(pointer, ctl, id, input, h('label', { for: id }, h('span', { class: 'sym' }, sym), ' ',
      h('span', { class: 'desc' }, desc)), null, `default ${options.find(([v]) => v === def)?.[0] ?? def}`, 'wide', title);
  }

  /** `title`, the schema's description of the field, shows as the hint's tooltip. */
  wrap(pointer, ctl, id, input, label, unit, hint, cls = '', title = undefined) {
    const error = h('p', { class: 'error', id: `${id}-err`, hidden: true, role: 'alert' });
    const field = h('div', { class: `field ${cls}`, dataset: { pointer } },
      label, h('div', { class: 'input-row' }, input, unit), h('small', { class: 'hint', id: `${id}-hint`, title }, hint), error);
    this.fields.set(ctl ? `${ctl}:${pointer}` : pointer, { field, input, error });
    input.addEventListener('input', () => this.clearError(field));
    return field;
  }

  plantGroup() {
    const rows = PLANT.map(([key, sym, desc, unit]) => {
      const { range, def, description } = this.schema.field('PlantParams', key);
      const cells = ['params', 'actual', 'actual_scale'].map((part) => {
        const pointer = `/plant/${part}/${key}`;
        const id = `f${++uid}`;
        const what = part === 'params' ? 'nominal' : part === 'actual' ? 'simulated value' : 'simulated factor';
        const input = h('input', {
          id, name: pointer, type: 'text', inputmode: 'decimal', autocomplete: 'off', spellcheck: 'false',
          'aria-label': `${sym} ${what}${part === 'actual_scale' ? '' : ` in ${unit}`}`, 'aria-describedby': `${id}-err`,
          placeholder: part === 'params' ? '' : part === 'actual' ? 'nominal' : '1',
          dataset: { kind: part === 'params' ? 'num' : 'optnum', pointer, default: part === 'params' ? String(def) : '' },
        });
        const error = h('p', { class: 'error', id: `${id}-err`, hidden: true, role: 'alert' });
        const td = h('td', { class: 'cell-field', dataset: { pointer } }, input, error);
        this.fields.set(pointer, { field: td, input, error });
        input.addEventListener('input', () => this.clearError(td));
        return td;
      });
      return h('tr', {}, h('th', { scope: 'row' }, h('span', { class: 'sym' }, sym), h('span', { class: 'desc' }, ` ${desc}`),
        h('small', { class: 'hint', title: description }, ` ${unit} · ${range} · default ${def}`)), cells);
    });
    const table = h('table', { class: 'plant-table' },
      h('caption', {}, 'Nominal parameters are what the controller uses. Leave “simulated” blank to simulate the nominal plant; ' +
        `give a value or a factor (${this.schema.field('PlantFactors', 'm1').range}, not both) to simulate model uncertainty.`),
      h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'Parameter'), h('th', { scope: 'col' }, 'Nominal'),
        h('th', { scope: 'col' }, 'Simulated value'), h('th', { scope: 'col' }, 'Simulated factor'))),
      h('tbody', {}, rows));

    const limitToggle = h('input', { type: 'checkbox', id: `f${++uid}`, dataset: { role: 'torque-limit-toggle' } });
    // The spec's default is no limit; 50 N·m is only where the form starts when the limit is switched on.
    const limits = [0, 1].map((j) => this.descField({ ...this.from('PlantSpec', num(`tl${j}`, `τ̄${j ? '₂' : '₁'}`,
      `torque limit, joint ${j + 1}`, 'N·m'), 'torque_limit', j), def: 50 }, `/plant/torque_limit/${j}`));
    const limitBox = h('div', { class: 'fields sub' }, limits);
    limitToggle.addEventListener('change', () => this.syncToggles());
    this.torqueToggle = limitToggle;
    this.torqueBox = limitBox;

    return h('details', { class: 'group group-plant', dataset: { group: 'plant' } },
      h('summary', {}, h('span', { class: 'group-title' }, 'Plant (2-DOF arm, Table 1)')),
      h('p', { class: 'group-note' }, 'M(q)q̈ + C(q,q̇)q̇ + G(q) = τ + d (Eq. 6). SI units.'),
      h('div', { class: 'fields' },
        this.selectField('/plant/inertia_model', 'M₁₁', 'inertia model', [
          ['as_printed', 'as printed in Section 5'], ['textbook', 'textbook two-link form']], 'as_printed')),
      h('div', { class: 'table-scroll' }, table),
      h('div', { class: 'toggle-row', dataset: { pointer: '/plant/torque_limit' } }, limitToggle,
        h('label', { for: limitToggle.id }, 'Limit the actuator torque (τᵢ clipped to ±τ̄ᵢ)')),
      limitBox);
  }

  signalGroup(name, title, unit, options, paperTerms) {
    const pointer = `/${name}/type`;
    const typeField = this.selectField(pointer, 'type', `${title.split(' ')[0].toLowerCase()} shape`, options, 'paper');
    const editor = h('div', { class: 'sinusoids', dataset: { editor: name } });
    const sel = typeField.querySelector('select');
    this[`${name}Editor`] = { editor, paperTerms, unit };
    sel.addEventListener('change', () => {
      if (sel.value === 'sinusoids' && !editor.childElementCount) this.setTerms(name, paperTerms);
      this.syncToggles();
    });
    return h('details', { class: `group group-${name}`, dataset: { group: name } },
      h('summary', {}, h('span', { class: 'group-title' }, title)),
      h('p', { class: 'group-note' }, `Sinusoids: offset + amplitude·sin(ω t + phase); amplitude and offset in ${unit}, ` +
        `ω in rad/s ${this.schema.field('Sinusoid', 'omega').range}, phase in rad.`),
      h('div', { class: 'fields' }, typeField), editor);
  }

  /** Fills the sinusoid editor of `name` with `joints` (an array per joint of terms). */
  setTerms(name, joints) {
    const { editor, unit, labels } = this[`${name}Editor`];
    for (const key of [...this.fields.keys()]) if (key.startsWith(`/${name}/joints/`)) this.fields.delete(key);
    editor.replaceChildren();
    joints.forEach((terms, j) => {
      const list = h('div', { class: 'terms' });
      const addTerm = (term) => {
        const k = list.childElementCount;
        const base = `/${name}/joints/${j}/${k}`;
        const row = h('div', { class: 'term', dataset: { pointer: base } },
          ['amplitude', 'omega', 'phase', 'offset'].map((part) => {
            const u = part === 'omega' ? 'rad/s' : part === 'phase' ? 'rad' : unit;
            const sym = { amplitude: 'A', omega: 'ω', phase: 'φ', offset: 'c' }[part];
            return this.descField({ ...this.from('Sinusoid', num(part, sym, part, u)), def: term[part] ?? 0 }, `${base}/${part}`);
          }),
          h('button', { type: 'button', class: 'icon remove-term', 'aria-label': `Remove term ${k + 1} of joint ${j + 1}`,
            onclick: () => { const cur = this.readTerms(name); cur[j].splice(k, 1); this.setTerms(name, cur); } }, '×'));
        row.querySelectorAll('input').forEach((inp) => { inp.value = String(term[inp.name.split('/').pop()] ?? 0); });
        list.append(row);
      };
      terms.forEach(addTerm);
      const named = labels?.[j] ? `Joint ${j + 1} · ${labels[j]}` : `Joint ${j + 1}`;
      editor.append(h('fieldset', { class: 'joint-terms' }, h('legend', {}, named), list,
        h('button', { type: 'button', class: 'small', onclick: () => {
          const cur = this.readTerms(name); cur[j].push({ amplitude: 0, omega: 1, phase: 0, offset: 0 }); this.setTerms(name, cur);
        } }, `+ Add term to joint ${j + 1}`)));
    });
  }

  readTerms(name) {
    const { editor } = this[`${name}Editor`];
    return [...editor.querySelectorAll('.joint-terms')].map((fs) => [...fs.querySelectorAll('.term')].map((row) => {
      const t = {};
      row.querySelectorAll('input').forEach((inp) => { t[inp.name.split('/').pop()] = inp.value.trim() === '' ? 0 : Number(inp.value); });
      return t;
    }));
  }

  noiseGroup() {
    const toggle = h('input', { type: 'checkbox', id: `f${++uid}`, dataset: { role: 'noise-toggle' } });
    toggle.addEventListener('change', () => this.syncToggles());
    this.noiseToggle = toggle;
    this.noiseBox = h('div', { class: 'fields' },
      this.descField(this.from('NoiseSpec', num('ps0', 'σ_q₁', 'std of measured q₁', 'rad'), 'position_std', 0), '/noise/position_std/0'),
      this.descField(this.from('NoiseSpec', num('ps1', 'σ_q₂', 'std of measured q₂', 'rad'), 'position_std', 1), '/noise/position_std/1'),
      this.descField(this.from('NoiseSpec', num('vs0', 'σ_q̇₁', 'std of measured q̇₁', 'rad/s'), 'velocity_std', 0), '/noise/velocity_std/0'),
      this.descField(this.from('NoiseSpec', num('vs1', 'σ_q̇₂', 'std of measured q̇₂', 'rad/s'), 'velocity_std', 1), '/noise/velocity_std/1'),
      this.descField(this.from('NoiseSpec', int('seed', 'seed', 'ChaCha20 noise stream', '')), '/noise/seed'));
    return h('details', { class: 'group group-noise', open: true, dataset: { group: 'noise' } },
      h('summary', {}, h('span', { class: 'group-title' }, 'Measurement noise')),
      h('div', { class: 'toggle-row', dataset: { pointer: '/noise' } }, toggle,
        h('label', { for: toggle.id }, 'Add Gaussian noise to the measured q and q̇ (Scenario 2)')),
      h('p', { class: 'group-note' }, 'Drawn fresh at every control step; a seed reproduces a run bit for bit. Both controllers of a comparison get the same seed.'),
      this.noiseBox);
  }

  syncToggles() {
    const on = this.noiseToggle.checked;
    this.noiseBox.classList.toggle('disabled', !on);
    this.noiseBox.querySelectorAll('input').forEach((i) => { i.disabled = !on; });
    const tl = this.torqueToggle.checked;
    this.torqueBox.classList.toggle('disabled', !tl);
    this.torqueBox.querySelectorAll('input').forEach((i) => { i.disabled = !tl; });
    for (const name of ['reference', 'disturbance']) {
      const isSin = this.input(`/${name}/type`).value === 'sinusoids';
      this[`${name}Editor`].editor.hidden = !isSin;
    }
  }

  syncControllerGroups() {
    const type = this.input('/controller/type').value;
    for (const ctl of ['foftntsm', 'ftsmc']) {
      const g = this.root.querySelector(`.group-${ctl}`);
      g.classList.toggle('selected', ctl === type);
      g.querySelector('summary').dataset.note = ctl === type ? 'used by Run and Compare' : 'used by Compare';
    }
  }

  input(pointer, ctl) {
    return this.fields.get(ctl ? `${ctl}:${pointer}` : pointer)?.input;
  }

  // ---------------------------------------------------------------- values

  /** Sets every field from a (possibly partial) spec; missing fields get the paper's defaults. */
  apply(spec) {
    this.clearErrors();
    for (const [key, { input }] of this.fields) {
      if (key.includes('/joints/')) continue;
      input.value = input.dataset.default ?? '';
    }
    const set = (pointer, v, ctl) => {
      const inp = this.input(pointer, ctl);
      if (inp && v !== undefined && v !== null) inp.value = String(v);
    };
    set('/name', spec.name ?? '');
    const c = spec.controller ?? {};
    const type = c.type ?? 'foftntsm';
    set('/controller/type', type);
    for (const [k, v] of Object.entries(c)) if (k !== 'type') set(`/controller/${k}`, v, type);
    const p = spec.plant ?? {};
    for (const part of ['params', 'actual', 'actual_scale']) {
      for (const [k, v] of Object.entries(p[part] ?? {})) set(`/plant/${part}/${k}`, v);
    }
    set('/plant/inertia_model', p.inertia_model);
    this.torqueToggle.checked = Array.isArray(p.torque_limit);
    (p.torque_limit ?? []).forEach((v, j) => set(`/plant/torque_limit/${j}`, v));
    const is = spec.initial_state ?? {};
    (is.q ?? []).forEach((v, j) => set(`/initial_state/q/${j}`, v));
    (is.dq ?? []).forEach((v, j) => set(`/initial_state/dq/${j}`, v));
    for (const name of ['reference', 'disturbance']) {
      const s = spec[name] ?? { type: 'paper' };
      set(`/${name}/type`, s.type);
      this.setTerms(name, s.type === 'sinusoids' ? s.joints : []);
      if (s.type !== 'sinusoids') this[`${name}Editor`].editor.replaceChildren();
    }
    this.noiseToggle.checked = !!spec.noise;
    if (spec.noise) {
      (spec.noise.position_std ?? []).forEach((v, j) => set(`/noise/position_std/${j}`, v));
      (spec.noise.velocity_std ?? []).forEach((v, j) => set(`/noise/velocity_std/${j}`, v));
      set('/noise/seed', spec.noise.seed);
    }
    for (const [k, v] of Object.entries(spec.solver ?? {})) set(`/solver/${k}`, v);
    set('/output/every', spec.output?.every);
    for (const [k, v] of Object.entries(spec.metrics ?? {})) set(`/metrics/${k}`, v);
    this.syncToggles();
    this.syncControllerGroups();
    this.robot?.apply(spec);
    // What the form was set to: a run whose name the user left alone is named after what changed from this.
    this.base = { name: spec.name ?? '', specs: { foftntsm: this.read('foftntsm').spec, ftsmc: this.read('ftsmc').spec } };
  }

  /** Sets the gains of `controller` (a ControllerSpec) in its group, leaving the rest of the form alone. */
  applyGains(controller) {
    for (const [k, v] of Object.entries(controller ?? {})) {
      const inp = k !== 'type' && this.input(`/controller/${k}`, controller.type);
      if (inp && v !== undefined && v !== null) inp.value = String(v);
    }
    if (this.base) this.base.specs[controller.type] = this.read(controller.type).spec;
  }

  /** The paper's symbol of the field at `pointer` ("β", "k₁", "T"), for controller `ctl`; the pointer if none. */
  symbolOf(pointer, ctl) {
    const robotSym = this.robot?.symbolOf(pointer, ctl);
    if (robotSym) return robotSym;
    const f = this.fields.get(ctl ? `${ctl}:${pointer}` : pointer) ?? this.fields.get(pointer);
    const sym = f?.field.querySelector('.sym')?.textContent;
    if (sym) return sym;
    const aria = f?.input?.getAttribute('aria-label');
    return aria ? aria.replace(/ in .*$/, '') : pointer;
  }

  /** The unit shown next to the field at `pointer`, or ''. */
  unitOf(pointer, ctl) {
    const f = this.fields.get(ctl ? `${ctl}:${pointer}` : pointer) ?? this.fields.get(pointer);
    return f?.field.querySelector('.unit')?.textContent ?? '';
  }

  /** "β = 0.7" for every leaf of `spec` that differs from the spec the form was last set to. */
  changes(spec) {
    const base = this.base?.specs?.[spec.controller.type];
    if (!base) return [];
    const a = leaves(base);
    const b = leaves(spec);
    const out = [];
    if (!!base.noise !== !!spec.noise) out.push(spec.noise ? 'noise on' : 'no noise');
    // A per-joint vector of the robot section that changed is one entry: "k₁ = [20, 21, 22]".
    const vectors = new Map();
    for (const [ptr, v] of b) {
      if (ptr === '/name' || ptr.startsWith('/noise/') && !base.noise || ptr.startsWith('/robot/noise/') && !base.robot?.noise
        || ptr.startsWith('/robot/locked/')) continue;
      const vec = /^(\/robot\/(?:gains\/\w+|initial_state\/d?q|torque_limit|gravity|noise\/\w+_std))\/\d+$/.exec(ptr)?.[1];
      if (vec) {
        if (a.get(ptr) !== v && !vectors.has(vec)) vectors.set(vec, true);
        continue;
      }
      if (a.get(ptr) === v) continue;
      out.push(this.describe(ptr, v, spec.controller.type));
    }
    if (spec.robot && !!base.robot?.noise !== !!spec.robot.noise) out.push(spec.robot.noise ? 'noise on' : 'no noise');
    if (spec.robot && JSON.stringify(spec.robot.locked ?? []) !== JSON.stringify(base.robot?.locked ?? [])) {
      out.push(spec.robot.locked?.length ? `locked ${spec.robot.locked.map((l) => `${l.joint} = ${fmt(l.value)}`).join(', ')}` : 'no joint locked');
    }
    for (const vec of vectors.keys()) {
      const path = vec.split('/').slice(1);
      const value = path.reduce((o, k) => o?.[k], spec);
      out.push(`${this.symbolOf(vec, spec.controller.type)} = [${(value ?? []).map((x) => fmt(x)).join(', ')}]`);
    }
    return out;
  }

  /** "β = 0.7", "T = 2 s", "noise on". */
  describe(ptr, v, ctl) {
    const unit = this.unitOf(ptr, ctl);
    const value = typeof v === 'number' ? fmt(v) : v;
    return `${this.symbolOf(ptr, ctl)} = ${value}${unit ? ` ${unit}` : ''}`;
  }

  /**
   * Reads the form. `type` picks the controller (default: the selected one). Returns {spec} or, when a field is
   * not a number, {errors} in the API's shape so they show the same way.
   */
  read(type = this.input('/controller/type').value) {
    const errors = [];
    const val = (pointer, ctl) => this.numberAt(pointer, ctl, errors);
    const spec = {};
    const name = val('/name');
    if (name) spec.name = name;
    const controller = { type };
    for (const d of type === 'foftntsm' ? FOFTNTSM : FTSMC) controller[d.key] = val(`/controller/${d.key}`, type);
    if (this.model) {
      // A URDF model: its `robot` section replaces the paper arm's plant, initial state, signals and noise.
      spec.model = this.model.id;
      spec.robot = this.robot.read(type, errors);
    }
    spec.controller = controller;
    if (this.model) return this.readRunSections(spec, val, errors);
    const plant = { params: {}, inertia_model: val('/plant/inertia_model') };
    for (const [key] of PLANT) plant.params[key] = val(`/plant/params/${key}`);
    for (const part of ['actual', 'actual_scale']) {
      const o = {};
      for (const [key] of PLANT) {
        const v = val(`/plant/${part}/${key}`);
        if (v !== undefined) o[key] = v;
      }
      if (Object.keys(o).length) plant[part] = o;
    }
    if (this.torqueToggle.checked) plant.torque_limit = [0, 1].map((j) => val(`/plant/torque_limit/${j}`));
    spec.plant = plant;
    spec.initial_state = {
      q: [0, 1].map((j) => val(`/initial_state/q/${j}`)),
      dq: [0, 1].map((j) => val(`/initial_state/dq/${j}`)),
    };
    for (const sig of ['reference', 'disturbance']) {
      const t = val(`/${sig}/type`);
      if (t === 'sinusoids') {
        const joints = this.readTerms(sig);
        this[`${sig}Editor`].editor.querySelectorAll('input').forEach((inp) => {
          if (!Number.isFinite(Number(inp.value.trim())) || inp.value.trim() === '') errors.push({ pointer: inp.name, message: 'enter a number' });
        });
        spec[sig] = { type: t, joints };
      } else {
        spec[sig] = { type: t };
      }
    }
    if (this.noiseToggle.checked) {
      spec.noise = {
        position_std: [0, 1].map((j) => val(`/noise/position_std/${j}`)),
        velocity_std: [0, 1].map((j) => val(`/noise/velocity_std/${j}`)),
        seed: val('/noise/seed'),
      };
    }
    return this.readRunSections(spec, val, errors);
  }

  /** The sections every spec has, after the model's or the paper arm's: solver, output, metrics; then the result. */
  readRunSections(spec, val, errors) {
    spec.solver = { dt: val('/solver/dt'), duration: val('/solver/duration'), fractional_method: val('/solver/fractional_method') };
    spec.output = { every: val('/output/every') };
    spec.metrics = {
      transient_time: val('/metrics/transient_time'),
      settling_tolerance: val('/metrics/settling_tolerance'),
      hf_window: val('/metrics/hf_window'),
    };
    return errors.length ? { errors } : { spec };
  }

  /**
   * The value of the field at `pointer` (of controller `ctl`): text, a select's value, or a number; a field that is
   * not a number adds a problem to `errors` (in the API's shape) and gives undefined, as does a blank optional one.
   */
  numberAt(pointer, ctl, errors) {
    const inp = this.input(pointer, ctl);
    const raw = inp.value.trim();
    const kind = inp.dataset.kind;
    if (kind === 'text' || kind === 'select') return raw;
    if (raw === '' && kind === 'optnum') return undefined;
    const v = Number(raw);
    if (/^[-+]?\d*,\d+$/.test(raw)) {
      errors.push({ pointer, message: `use a decimal point: ${raw.replace(',', '.')}, not ${raw}`, ctl });
      return undefined;
    }
    if (raw === '' || !Number.isFinite(v)) {
      errors.push({ pointer, message: 'enter a number', ctl });
      return undefined;
    }
    if (kind === 'int' && !Number.isInteger(v)) {
      errors.push({ pointer, message: 'enter a whole number', ctl });
      return undefined;
    }
    return v;
  }

  // ---------------------------------------------------------------- errors

  /** Finds the field a JSON pointer names, walking up to the nearest enclosing field if needed. */
  resolve(pointer, ctl) {
    let p = pointer;
    while (p) {
      const f = (ctl && (p.startsWith('/controller/') || p.startsWith('/robot/gains/')) && this.fields.get(`${ctl}:${p}`)) || this.fields.get(p);
      if (f) return f;
      const toggle = this.root.querySelector(`[data-pointer="${CSS.escape(p)}"]`);
      if (toggle && !toggle.classList.contains('field') && !toggle.classList.contains('cell-field')) return { field: toggle, error: null, input: toggle.querySelector('input') };
      p = p.slice(0, p.lastIndexOf('/'));
    }
    return null;
  }

  /** Shows field errors ([{pointer, message, ctl?}]) next to their fields and in the summary; returns the count. */
  showErrors(errors, { ctl, title } = {}) {
    const summary = this.root.parentElement.querySelector('#form-summary');
    const items = [];
    let first = null;
    const seen = new Set();
    for (const e of errors) {
      const who = e.ctl ?? ctl;
      const f = this.resolve(e.pointer || '', who);
      const key = `${e.pointer}|${who}|${e.message}`;
      if (seen.has(key)) continue;
      seen.add(key);
      if (f) {
        f.field.classList.add('invalid');
        f.input?.setAttribute('aria-invalid', 'true');
        const box = f.error ?? f.field.querySelector('.error') ?? f.field.appendChild(h('p', { class: 'error', role: 'alert' }));
        const exact = f.input?.name === e.pointer;
        const line = exact ? humanize(e.message) : `${e.pointer}: ${humanize(e.message)}`;
        box.textContent = box.hidden || !box.textContent ? line : `${box.textContent}; ${line}`;
        box.hidden = false;
        f.field.closest('details')?.setAttribute('open', '');
        first ??= f.input;
      }
      const label = (f && this.labelOf(f)) || e.pointer || '/';
      items.push(h('li', {}, f?.input?.id ? h('a', { href: `#${f.input.id}`, onclick: (ev) => { ev.preventDefault(); f.input.focus(); } }, label) : label,
        who && e.pointer?.startsWith('/controller/') ? ` (${who === 'foftntsm' ? 'FoFtNTSM' : 'FTSMC'})` : '', `: ${humanize(e.message)}`));
    }
    summary.replaceChildren(h('strong', {}, title ?? 'The service rejected the spec:'), h('ul', {}, items));
    summary.hidden = false;
    first?.focus();
    return items.length;
  }

  /** The label a person reads for a field: "β fractional order", or the aria-label of a table cell's input. */
  labelOf(f) {
    const l = f.input?.labels?.[0]?.textContent ?? f.input?.getAttribute('aria-label');
    return l ? l.replace(/\s+/g, ' ').trim() : '';
  }

  showSummary(message) {
    const summary = this.root.parentElement.querySelector('#form-summary');
    summary.replaceChildren(h('strong', {}, message));
    summary.hidden = false;
  }

  clearError(field) {
    field.classList.remove('invalid');
    field.querySelector('[aria-invalid]')?.removeAttribute('aria-invalid');
    const e = field.querySelector('.error');
    if (e) { e.hidden = true; e.textContent = ''; }
  }

  clearErrors() {
    this.root.querySelectorAll('.invalid').forEach((f) => this.clearError(f));
    const summary = this.root.parentElement?.querySelector('#form-summary');
    if (summary) { summary.hidden = true; summary.replaceChildren(); }
  }
}
