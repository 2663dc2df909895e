// The form for n joints (issue 8): with a URDF model picked, the paper arm's plant sections give way to the `robot`
// section of the spec — gravity, locked joints (the model's default locks from GET /models), reference, initial
// state, disturbance, noise, torque limit and a payload the controller does not know of (model mismatch), each
// per joint and labelled with the model's joint names — and every gain of the controller groups that the service
// accepts per joint (the `JointGains` schema) gets a “per joint” toggle. Ranges and defaults come from the service's
// OpenAPI document (schema.js), as for the rest of the form; 422 errors land next to the per-joint field their JSON
// pointer names (`/robot/gains/k1/3`). The paper arm's form is untouched while no model is picked.

import { fmt, h } from './format.js';
import { rangeText } from './schema.js';

const unitOf = (joint, revolute, prismatic) => (joint?.type === 'prismatic' ? prismatic : revolute);

let uid = 0;

/** The joints a run on `model` locks unless its spec says otherwise (the summary's `locked` of GET /models): name →
 * the text of its value. */
const defaultLocks = (model) => new Map((model?.summary?.locked ?? []).map((l) => [l.joint, String(l.value)]));

/** A schema description as plain text: its `code` spans without the backticks. */
const plain = (text) => String(text ?? '').replace(/`([^`]*)`/g, '$1');

/** The per-joint part of the form. `form` is the SpecForm, `group` the (empty) details element of the robot section. */
export class RobotSection {
  constructor(form, group) {
    this.form = form;
    this.group = group;
    /** The picked model (the API's Model) or null for the paper arm. */
    this.model = null;
    /** Joints the user locked: name → the text of its value input. */
    this.locks = new Map();
    /** Per-joint gain toggles: "ctl:key" → {ctl, key, sym, button, box}. */
    this.gainRows = new Map();
    this.attachGains();
  }

  get schema() { return this.form.schema; }

  /** The actuated joints of the model that are not locked, in q order: the joints of the run. */
  joints() {
    return this.model ? this.model.summary.joints.filter((j) => !this.locks.has(j.name)) : [];
  }

  /** A per-joint toggle next to every gain the service takes per joint (JointGains' properties). */
  attachGains() {
    const perJoint = Object.keys(this.schema.schemas.JointGains?.properties ?? {});
    for (const ctl of ['foftntsm', 'ftsmc']) {
      for (const key of perJoint) {
        const f = this.form.fields.get(`${ctl}:/controller/${key}`);
        if (!f) continue;
        const sym = f.field.querySelector('.sym')?.textContent ?? key;
        const box = h('div', { class: 'per-joint', hidden: true, dataset: { pointer: `/robot/gains/${key}`, ctl } });
        const button = h('button', {
          type: 'button', class: 'tiny per-joint-toggle', hidden: true, 'aria-pressed': 'false',
          'aria-label': `${sym} per joint${ctl === 'ftsmc' ? ' (FTSMC)' : ''}`, title: `One ${sym} per joint instead of one for all joints`,
          dataset: { perJoint: `${ctl}:${key}` }, onclick: () => this.setGainMode(ctl, key, !this.gainOn(ctl, key)),
        }, 'per joint');
        f.field.querySelector('.input-row').append(button);
        f.field.after(box);
        this.gainRows.set(`${ctl}:${key}`, { ctl, key, sym, button, box, scalar: f.input });
      }
    }
  }

  gainOn(ctl, key) {
    return this.gainRows.get(`${ctl}:${key}`)?.button.getAttribute('aria-pressed') === 'true';
  }

  /** Expands gain `key` of `ctl` into one field per joint (each starting at the one value) or folds it back. */
  setGainMode(ctl, key, on, values) {
    const row = this.gainRows.get(`${ctl}:${key}`);
    if (!row) return;
    row.button.setAttribute('aria-pressed', String(on));
    row.box.hidden = !on;
    if (on) {
      const inputs = [...row.box.querySelectorAll('input')];
      inputs.forEach((inp, j) => {
        const v = values?.[j];
        if (v !== undefined && v !== null) inp.value = String(v);
        else if (inp.value.trim() === '' || !values) inp.value = row.scalar.value;
      });
    }
  }

  /** Shows the robot section for `model` (null: back to the paper arm's form). */
  setModel(model) {
    this.model = model;
    this.locks = defaultLocks(model);
    for (const row of this.gainRows.values()) {
      row.button.hidden = !model;
      if (!model) this.setGainMode(row.ctl, row.key, false);
    }
    this.group.hidden = !model;
    this.render();
  }

  // ---------------------------------------------------------------- building

  /** Every value typed into a per-joint field, by field and joint name, so that a re-render keeps them. */
  snapshot() {
    const out = new Map();
    for (const inp of this.form.root.querySelectorAll('input[data-joint-name]')) out.set(this.keyOf(inp), inp.value);
    // The section's other fields (gravity, seed, one limit for all joints…) by their pointer.
    for (const inp of this.group.querySelectorAll('input[name]:not([data-joint-name]):not([data-lock-value])')) out.set(this.keyOf(inp), inp.value);
    return out;
  }

  keyOf(inp) {
    return inp.dataset.jointName ? `j|${inp.dataset.ctl ?? ''}|${inp.dataset.vector}|${inp.dataset.jointName}` : `n|${inp.name}`;
  }

  restore(snap) {
    for (const inp of [...this.form.root.querySelectorAll('input[data-joint-name]'), ...this.group.querySelectorAll('input[name]:not([data-joint-name]):not([data-lock-value])')]) {
      const v = snap.get(this.keyOf(inp));
      if (v !== undefined) inp.value = v;
    }
  }

  /**
   * What a re-render for other joints (a joint locked or freed) would lose besides the per-joint numbers (which
   * `snapshot` keeps): the signals' types and their terms by joint name, the noise switch and modes, the torque mode.
   */
  capture() {
    const names = this.joints().map((j) => j.name);
    const signal = (name) => {
      const type = this.form.input(`/robot/${name}/type`)?.value;
      const terms = type === 'sinusoids' ? this.form.readTerms(`robot/${name}`) : [];
      return { type, terms: new Map(terms.map((t, j) => [names[j], t])) };
    };
    return { reference: signal('reference'), disturbance: signal('disturbance'), noise: this.noiseToggle?.checked,
      noiseModes: this.noiseParts?.map((p) => p.on()), torque: this.torqueMode?.value,
      payload: this.payloadToggle?.checked, payloadLink: this.payloadLink?.value };
  }

  /** Puts back what `capture` kept, for the joints there are now (a joint freed again gets one default term). */
  release(keep) {
    for (const name of ['reference', 'disturbance']) {
      const sig = keep[name];
      const sel = this.form.input(`/robot/${name}/type`);
      if (!sel || !sig.type) continue;
      sel.value = sig.type;
      if (sig.type === 'sinusoids') this.form.setTerms(`robot/${name}`, this.joints().map((j) => sig.terms.get(j.name) ?? [this.defaultTerm()]));
    }
    const snap = this.snapshot();
    if (keep.noise !== undefined) this.noiseToggle.checked = keep.noise;
    keep.noiseModes?.forEach((on, i) => this.noiseParts[i].setMode(on));
    this.restore(snap);
    if (keep.torque) this.torqueMode.value = keep.torque;
    if (keep.payload !== undefined) this.payloadToggle.checked = keep.payload;
    if (keep.payloadLink && [...this.payloadLink.options].some((o) => o.value === keep.payloadLink)) this.payloadLink.value = keep.payloadLink;
    this.sync();
  }

  /** Forgets the form's fields under `prefix` (they are about to be rebuilt). */
  forget(prefix) {
    for (const key of [...this.form.fields.keys()]) if (key.startsWith(prefix)) this.form.fields.delete(key);
  }

  /**
   * One small field per joint for vector `vector` (a pointer such as /robot/initial_state/q): the input's pointer is
   * `${vector}/${j}`, its label the joint's name. `def(joint, j)` gives the field's default text.
   */
  jointFields(vector, { ctl, sym, unit, range, def = () => '', placeholder = '', kind = 'num' } = {}) {
    this.forget(`${ctl ? `${ctl}:` : ''}${vector}/`);
    return this.joints().map((joint, j) => {
      const pointer = `${vector}/${j}`;
      const id = `n${++uid}`;
      const u = typeof unit === 'function' ? unit(joint) : unit;
      const d = def(joint, j);
      const input = h('input', {
        id, name: pointer, type: 'text', inputmode: 'decimal', autocomplete: 'off', spellcheck: 'false', placeholder,
        'aria-describedby': `${id}-hint ${id}-err`,
        dataset: { kind, pointer, default: d === null || d === undefined ? '' : String(d), jointName: joint.name, vector, ctl },
      });
      input.value = input.dataset.default;
      const label = h('label', { for: id }, h('span', { class: 'sym' }, sym), ' ', h('span', { class: 'desc joint-name' }, joint.name));
      return this.form.wrap(pointer, ctl, id, input, label, u ? h('span', { class: 'unit' }, u) : null,
        range ? `${range}${u ? ` ${u}` : ''}` : '', 'joint-field');
    });
  }

  render() {
    const model = this.model;
    const g = this.group;
    const snap = this.snapshot();
    this.forget('/robot/');
    for (const key of [...this.form.fields.keys()]) if (/^(foftntsm|ftsmc):\/robot\//.test(key)) this.form.fields.delete(key);
    if (!model) { g.replaceChildren(); this.rendered(); return; }
    const joints = this.joints();
    const s = this.schema;
    const rs = (key) => s.prop('RobotSpec', key);

    // Gains: one field per joint under each toggle.
    for (const row of this.gainRows.values()) {
      const { range } = s.field(row.ctl === 'foftntsm' ? 'ControllerSpecFoftntsm' : 'ControllerSpecFtsmc', row.key);
      const on = this.gainOn(row.ctl, row.key);
      const error = h('p', { class: 'error', hidden: true, role: 'alert' });
      row.box.replaceChildren(error, h('p', { class: 'per-joint-note' }, `${row.sym} per joint (overrides the one value above)`),
        h('div', { class: 'joint-fields' }, this.jointFields(`/robot/gains/${row.key}`, {
          ctl: row.ctl, sym: row.sym, range, def: () => row.scalar.value,
        })));
      this.form.fields.set(`${row.ctl}:/robot/gains/${row.key}`, { field: row.box, input: row.box.querySelector('input'), error });
      if (!on) row.box.hidden = true;
    }

    const title = h('summary', {}, h('span', { class: 'group-title' }, `Robot: ${model.name} (${joints.length} joints)`));
    const note = h('p', { class: 'group-note' },
      `Per-joint settings of the model (the spec's robot section), joints in the order of q: ${joints.map((j) => j.name).join(', ')}. ` +
      'Gains: the controller groups above, one value for all joints or “per joint”.');

    const gravity = h('div', { class: 'fields' }, ['x', 'y', 'z'].map((axis, i) => this.form.descField(
      this.form.from('RobotSpec', { kind: 'num', sym: `g_${axis}`, desc: `gravity, world ${axis}`, unit: 'm/s²' }, 'gravity', i), `/robot/gravity/${i}`)));

    // Locked joints: removed from q at a value (the spec's `locked`, always sent as the list shown here).
    const lockedSchema = s.schemas.LockedJoint?.properties?.value;
    const lockRows = model.summary.joints.map((joint) => {
      const id = `n${++uid}`;
      const on = this.locks.has(joint.name);
      const box = h('input', { type: 'checkbox', id, checked: on, dataset: { lockJoint: joint.name }, onchange: () => {
        const keep = this.capture();
        // A joint the model locks by default starts at its default value.
        if (box.checked) this.locks.set(joint.name, value.value || (defaultLocks(this.model).get(joint.name) ?? ''));
        else this.locks.delete(joint.name);
        this.render();
        this.release(keep);
        this.group.querySelector(`input[data-lock-joint="${CSS.escape(joint.name)}"]`)?.focus();
      } });
      const vid = `n${++uid}`;
      const value = h('input', { id: vid, type: 'text', inputmode: 'decimal', autocomplete: 'off', spellcheck: 'false', disabled: !on,
        'aria-label': `${joint.name} locked at, ${unitOf(joint, 'rad', 'm')}`, 'aria-describedby': `${vid}-err`,
        dataset: { kind: 'num', lockValue: joint.name } });
      value.value = this.locks.get(joint.name) ?? '';
      value.addEventListener('input', () => { if (this.locks.has(joint.name)) this.locks.set(joint.name, value.value); });
      const limits = joint.lower === null || joint.lower === undefined ? 'no limits' : `limits [${fmt(joint.lower)}, ${fmt(joint.upper)}] ${unitOf(joint, 'rad', 'm')}`;
      const error = h('p', { class: 'error', id: `${vid}-err`, hidden: true, role: 'alert' });
      const cell = h('div', { class: 'lock-row', dataset: { joint: joint.name } },
        box, h('label', { for: id }, `Lock ${joint.name}`), value, h('span', { class: 'unit' }, unitOf(joint, 'rad', 'm')),
        h('small', { class: 'hint' }, limits), error);
      value.addEventListener('input', () => this.form.clearError(cell));
      return { joint, cell, value, error };
    });
    lockRows.filter((r) => this.locks.has(r.joint.name)).forEach((r, k) => {
      r.value.name = `/robot/locked/${k}/value`;
      this.form.fields.set(`/robot/locked/${k}/value`, { field: r.cell, input: r.value, error: r.error });
    });
    const lockBox = h('fieldset', { class: 'locks', dataset: { pointer: '/robot/locked' } },
      h('legend', {}, 'Locked joints'),
      h('p', { class: 'group-note' }, `${plain(rs('locked').description)} Here the list is what you tick` +
        `${lockedSchema ? `; each value ${this.schemaRange(lockedSchema)}` : ''}.`),
      lockRows.map((r) => r.cell));

    // Reference and disturbance: the schema's variants, the sinusoid editor per joint.
    const signal = (name, component, title_, unit, note_) => {
      const variants = Object.keys(s.schemas[component]?.discriminator?.mapping ?? {});
      const def = rs(name).default?.type ?? variants[0];
      const labels = { default: 'Default (per joint around the middle of its range)', none: 'None', sinusoids: 'Sum of sinusoids per joint' };
      const pointer = `/robot/${name}/type`;
      const field = this.form.selectField(pointer, 'type', `${name} shape`, variants.map((v) => [v, labels[v] ?? v]), def);
      const editorName = `robot/${name}`;
      const editor = h('div', { class: 'sinusoids', dataset: { editor: editorName }, hidden: true });
      this.form[`${editorName}Editor`] = { editor, unit, labels: joints.map((j) => j.name), paperTerms: [] };
      const sel = field.querySelector('select');
      sel.addEventListener('change', () => {
        if (sel.value === 'sinusoids' && !editor.childElementCount) this.form.setTerms(editorName, joints.map(() => [this.defaultTerm()]));
        editor.hidden = sel.value !== 'sinusoids';
      });
      return h('fieldset', { class: `robot-${name}`, dataset: { pointer: `/robot/${name}` } }, h('legend', {}, title_),
        h('p', { class: 'group-note' }, note_), h('div', { class: 'fields' }, field), editor);
    };
    const reference = signal('reference', 'RobotReference', 'Reference q_d(t)', 'rad or m',
      plain(s.schemas.RobotReferenceDefault?.description ?? ''));
    const disturbance = signal('disturbance', 'RobotDisturbance', 'Disturbance d(t)', 'N·m or N',
      plain(s.schemas.RobotDisturbance?.description ?? ''));

    // Initial state: per joint, blank = the service's default.
    const init = s.schemas.RobotInitialState.properties;
    const initial = h('fieldset', { class: 'robot-initial', dataset: { pointer: '/robot/initial_state' } }, h('legend', {}, 'Initial state'),
      h('p', { class: 'group-note' }, `q(0): ${plain(init.q.description)} Leave every q(0) blank for that default, or give all of them. ` +
        `q̇(0): ${plain(init.dq.description)} A blank q̇(0) is 0.`),
      h('div', { class: 'joint-fields' }, this.jointFields('/robot/initial_state/q', {
        sym: 'q', unit: (j) => unitOf(j, 'rad', 'm'), range: this.schemaRange(init.q.items), placeholder: 'default', kind: 'optnum' })),
      h('div', { class: 'joint-fields' }, this.jointFields('/robot/initial_state/dq', {
        sym: 'q̇', unit: (j) => unitOf(j, 'rad/s', 'm/s'), range: this.schemaRange(init.dq.items), placeholder: '0', kind: 'optnum' })));

    // Noise: off (null, the default) or on, each standard deviation one value or per joint.
    const noiseProps = s.schemas.RobotNoise.properties;
    this.noiseToggle = h('input', { type: 'checkbox', id: `n${++uid}`, dataset: { role: 'robot-noise-toggle' }, onchange: () => this.sync() });
    const std = (key, sym, unit) => this.vector(`/robot/noise/${key}`, {
      sym, unit, schema: noiseProps[key], desc: plain(noiseProps[key].description), optional: true,
    });
    this.noiseParts = [std('position_std', 'σ_q', 'rad or m'), std('velocity_std', 'σ_q̇', 'rad/s or m/s')];
    const seed = this.form.descField(this.form.from('RobotNoise', { kind: 'int', sym: 'seed', desc: 'noise stream', unit: '' }, 'seed'), '/robot/noise/seed');
    this.noiseBox = h('div', { class: 'noise-box' }, this.noiseParts.map((p) => p.el), h('div', { class: 'fields' }, seed));
    const noise = h('fieldset', { class: 'robot-noise', dataset: { pointer: '/robot/noise' } }, h('legend', {}, 'Measurement noise'),
      h('div', { class: 'toggle-row' }, this.noiseToggle, h('label', { for: this.noiseToggle.id }, 'Add Gaussian noise to the measured q and q̇')),
      h('p', { class: 'group-note' }, `${plain(s.schemas.RobotNoise.description)} A blank standard deviation takes the service's default.`),
      this.noiseBox);

    // Torque limit: none, the URDF's effort, one number, or one per joint (prefilled with the URDF's effort).
    const tl = rs('torque_limit');
    const tlNumber = tl.oneOf?.find((o) => o.type === 'number');
    const tid = `n${++uid}`;
    this.torqueMode = h('select', { id: tid, 'aria-describedby': `${tid}-hint`, dataset: { role: 'robot-torque-mode' }, onchange: () => this.sync() },
      [['none', 'No limit (default)'], ['urdf', 'The URDF’s effort limits'], ['all', 'One limit for all joints'], ['each', 'One limit per joint']]
        .map(([v, label]) => h('option', { value: v }, label)));
    const tlAll = this.form.descField({ kind: 'num', sym: 'τ̄', desc: 'limit, all joints', unit: 'N·m or N', range: this.schemaRange(tlNumber), def: null }, '/robot/torque_limit');
    this.torqueAll = tlAll;
    this.torqueEach = h('div', { class: 'joint-fields' }, this.jointFields('/robot/torque_limit', {
      sym: 'τ̄', unit: (j) => unitOf(j, 'N·m', 'N'), range: this.schemaRange(tlNumber), def: (j) => (j.effort > 0 ? j.effort : '') }));
    const torque = h('fieldset', { class: 'robot-torque', dataset: { pointer: '/robot/torque_limit' } }, h('legend', {}, 'Torque limit'),
      h('p', { class: 'group-note', id: `${tid}-hint` }, plain(tl.description)),
      h('div', { class: 'field wide' }, h('label', { for: tid }, 'Actuator limit'), this.torqueMode), tlAll, this.torqueEach);

    // Model mismatch: a point payload at a link, unknown to the controller (the spec's robot.mismatch.payload).
    const payloadSchema = s.schemas.MismatchPayload;
    this.payloadToggle = h('input', { type: 'checkbox', id: `n${++uid}`, dataset: { role: 'robot-payload-toggle' }, onchange: () => this.sync() });
    const pid = `n${++uid}`;
    // The links that move: each joint's child (a link fixed to one of them, such as a tool, is valid too).
    const links = [...new Set(model.summary.joints.map((j) => j.child).filter(Boolean))];
    this.payloadLink = h('select', { id: pid, dataset: { role: 'robot-payload-link' } },
      links.map((l, i) => h('option', { value: l, selected: i === links.length - 1 }, l)));
    const payloadMass = this.form.descField(this.form.from('MismatchPayload', { kind: 'num', sym: 'm_p', desc: 'payload mass', unit: 'kg' }, 'mass'),
      '/robot/mismatch/payload/mass');
    this.payloadBox = h('div', { class: 'fields payload-box' },
      h('div', { class: 'field' }, h('label', { for: pid }, 'link'), h('div', { class: 'input-row' }, this.payloadLink)), payloadMass);
    const mismatch = payloadSchema ? h('fieldset', { class: 'robot-mismatch', dataset: { pointer: '/robot/mismatch' } }, h('legend', {}, 'Model mismatch'),
      h('div', { class: 'toggle-row' }, this.payloadToggle, h('label', { for: this.payloadToggle.id }, 'Add a payload the controller does not know of')),
      h('p', { class: 'group-note' }, `${plain(payloadSchema.description)} A point mass at the link's origin.`),
      this.payloadBox) : null;

    g.replaceChildren(title, note,
      h('fieldset', { class: 'robot-gravity', dataset: { pointer: '/robot/gravity' } }, h('legend', {}, 'Gravity'),
        h('p', { class: 'group-note' }, plain(rs('gravity').description)), gravity),
      lockBox, reference, initial, disturbance, noise, torque, mismatch);
    for (const inp of g.querySelectorAll('input[name]:not([data-joint-name]):not([data-lock-value])')) inp.value = inp.dataset.default ?? '';
    this.restore(snap);
    this.sync();
    this.rendered();
  }

  /** Tells the form's listeners (the study composer's "vary" controls) that the robot section's fields changed. */
  rendered() {
    this.form.root.dispatchEvent(new CustomEvent('robot-fields', { detail: { model: this.model } }));
  }

  /** The symbol of a pointer of the robot section ("k₁", "q(0)", "τ̄ shoulder_pan_joint"); undefined for others. */
  symbolOf(pointer, ctl) {
    if (pointer === '/model') return 'model';
    const m = /^\/robot\/(.+?)(?:\/(\d+))?$/.exec(pointer);
    if (!m) return undefined;
    const [, path, j] = m;
    const names = { 'initial_state/q': 'q(0)', 'initial_state/dq': 'q̇(0)', torque_limit: 'τ̄', gravity: 'g', 'noise/position_std': 'σ_q',
      'noise/velocity_std': 'σ_q̇', 'noise/seed': 'noise seed', locked: 'locked joints', 'reference/type': 'q_d', 'disturbance/type': 'd' };
    let sym = names[path];
    if (!sym && path.startsWith('gains/')) sym = this.gainRows.get(`${ctl ?? 'foftntsm'}:${path.slice(6)}`)?.sym ?? this.gainRows.get(`ftsmc:${path.slice(6)}`)?.sym;
    if (!sym) return undefined;
    if (j === undefined) return sym;
    if (path === 'gravity') return `g_${'xyz'[Number(j)] ?? j}`;
    const joint = this.joints()[Number(j)];
    return joint ? `${sym} ${joint.name}` : `${sym}[${j}]`;
  }

  /** The allowed range of a number schema, in words ("(0, 1e6]"). */
  schemaRange(schema) {
    return schema ? rangeText(schema) : '';
  }

  /** A Sinusoid term with the schema's defaults. */
  defaultTerm() {
    const p = this.schema.schemas.Sinusoid?.properties ?? {};
    return Object.fromEntries(['amplitude', 'omega', 'phase', 'offset'].map((k) => [k, p[k]?.default ?? 0]));
  }

  /**
   * A value that is one number for all joints or one per joint (a `oneOf` number | array schema), with its toggle:
   * {el, on(), set(value), read(errors)}.
   */
  vector(pointer, { sym, unit, schema, desc, optional }) {
    const numberSchema = schema.oneOf?.find((o) => o.type === 'number');
    const range = this.schemaRange(numberSchema);
    const def = schema.default;
    const all = this.form.descField({ kind: optional ? 'optnum' : 'num', sym, desc: 'all joints', unit, range,
      def: typeof def === 'number' ? def : null }, pointer);
    all.querySelector('input').placeholder = optional ? 'default' : '';
    const each = h('div', { class: 'joint-fields', hidden: true }, this.jointFields(pointer, { sym, unit, range,
      def: (j, i) => (Array.isArray(def) ? def[i] : typeof def === 'number' ? def : ''), placeholder: optional ? 'default' : '', kind: optional ? 'optnum' : 'num' }));
    const button = h('button', { type: 'button', class: 'tiny per-joint-toggle', 'aria-pressed': 'false', 'aria-label': `${sym} per joint`,
      onclick: () => part.setMode(button.getAttribute('aria-pressed') !== 'true') }, 'per joint');
    all.querySelector('.input-row').append(button);
    const part = {
      el: h('div', { class: 'vector', dataset: { pointer } }, h('p', { class: 'group-note' }, desc), h('div', { class: 'fields' }, all), each),
      on: () => button.getAttribute('aria-pressed') === 'true',
      setMode: (on) => {
        button.setAttribute('aria-pressed', String(on));
        each.hidden = !on;
        const scalar = all.querySelector('input').value;
        if (on) each.querySelectorAll('input').forEach((inp) => { if (inp.value.trim() === '') inp.value = scalar; });
      },
      set: (v) => {
        if (Array.isArray(v)) {
          part.setMode(true);
          each.querySelectorAll('input').forEach((inp, j) => { inp.value = v[j] === undefined || v[j] === null ? '' : String(v[j]); });
        } else {
          part.setMode(false);
          all.querySelector('input').value = v === undefined || v === null ? '' : String(v);
        }
      },
      read: (errors) => {
        if (part.on()) {
          const vals = this.joints().map((_, j) => this.form.numberAt(`${pointer}/${j}`, undefined, errors));
          if (optional && vals.every((v) => v === undefined)) return undefined;
          vals.forEach((v, j) => { if (v === undefined) errors.push({ pointer: `${pointer}/${j}`, message: 'enter a number, or leave every joint blank' }); });
          return vals;
        }
        return this.form.numberAt(pointer, undefined, errors);
      },
    };
    return part;
  }

  sync() {
    if (!this.model) return;
    const noise = this.noiseToggle.checked;
    this.noiseBox.hidden = !noise;
    this.noiseBox.querySelectorAll('input, button').forEach((i) => { i.disabled = !noise; });
    const payload = this.payloadToggle.checked;
    this.payloadBox.hidden = !payload;
    this.payloadBox.querySelectorAll('input, select, button').forEach((i) => { i.disabled = !payload; });
    const mode = this.torqueMode.value;
    this.torqueAll.hidden = mode !== 'all';
    this.torqueEach.hidden = mode !== 'each';
    for (const name of ['reference', 'disturbance']) {
      const ed = this.form[`robot/${name}Editor`];
      if (ed) ed.editor.hidden = this.form.input(`/robot/${name}/type`)?.value !== 'sinusoids';
    }
  }

  // ---------------------------------------------------------------- values

  /** Sets the section from a spec's `robot` (missing fields: the defaults) and the per-joint gains' toggles. */
  apply(spec) {
    if (!this.model) return;
    const r = spec.robot ?? {};
    // Locks first: they decide the joints of every other vector. `locked` absent or null: the model's default.
    this.locks = r.locked ? new Map(r.locked.map((l) => [l.joint, String(l.value)])) : defaultLocks(this.model);
    for (const row of this.gainRows.values()) this.setGainMode(row.ctl, row.key, false);
    this.render();
    // The lock values are the locks' own (set by render from `this.locks`).
    for (const inp of this.group.querySelectorAll('input[data-kind]:not([data-lock-value])')) inp.value = inp.dataset.default ?? '';
    const set = (pointer, v, ctl) => {
      const inp = this.form.input(pointer, ctl);
      if (inp && v !== undefined && v !== null) inp.value = String(v);
    };
    (r.gravity ?? []).forEach((v, i) => set(`/robot/gravity/${i}`, v));
    const ctl = spec.controller?.type ?? 'foftntsm';
    for (const [key, v] of Object.entries(r.gains ?? {})) {
      if (Array.isArray(v)) this.setGainMode(ctl, key, true, v);
      else if (typeof v === 'number') set(`/controller/${key}`, v, ctl);
    }
    for (const name of ['reference', 'disturbance']) {
      const sig = r[name] ?? this.schema.prop('RobotSpec', name).default ?? {};
      set(`/robot/${name}/type`, sig.type);
      const ed = this.form[`robot/${name}Editor`];
      if (sig.type === 'sinusoids') this.form.setTerms(`robot/${name}`, sig.joints ?? []);
      else ed?.editor.replaceChildren();
    }
    (r.initial_state?.q ?? []).forEach((v, j) => set(`/robot/initial_state/q/${j}`, v));
    (r.initial_state?.dq ?? []).forEach((v, j) => set(`/robot/initial_state/dq/${j}`, v));
    this.noiseToggle.checked = !!r.noise;
    this.noiseParts[0].set(r.noise?.position_std);
    this.noiseParts[1].set(r.noise?.velocity_std);
    if (r.noise) set('/robot/noise/seed', r.noise.seed);
    const tl = r.torque_limit;
    this.torqueMode.value = tl === null || tl === undefined ? 'none' : tl === 'urdf' ? 'urdf' : Array.isArray(tl) ? 'each' : 'all';
    if (Array.isArray(tl)) tl.forEach((v, j) => set(`/robot/torque_limit/${j}`, v));
    else if (typeof tl === 'number') set('/robot/torque_limit', tl);
    const payload = r.mismatch?.payload;
    this.payloadToggle.checked = !!payload;
    if (payload) {
      if (![...this.payloadLink.options].some((o) => o.value === payload.link)) this.payloadLink.append(h('option', { value: payload.link }, payload.link));
      this.payloadLink.value = payload.link;
      set('/robot/mismatch/payload/mass', payload.mass);
    }
    this.sync();
  }

  /** The per-joint gains of controller `ctl` that are expanded: {k1: [n numbers], …}. */
  readGains(ctl, errors) {
    const gains = {};
    for (const row of this.gainRows.values()) {
      if (row.ctl !== ctl || !this.gainOn(ctl, row.key)) continue;
      gains[row.key] = this.joints().map((_, j) => this.form.numberAt(`/robot/gains/${row.key}/${j}`, ctl, errors));
    }
    return gains;
  }

  /** The spec's `robot` section for controller `ctl`; problems go to `errors` in the API's shape. */
  read(ctl, errors) {
    const joints = this.joints();
    const num = (p) => this.form.numberAt(p, undefined, errors);
    const robot = { gravity: [0, 1, 2].map((i) => num(`/robot/gravity/${i}`)) };
    robot.locked = this.model.summary.joints.filter((j) => this.locks.has(j.name)).map((j, k) => {
      const text = String(this.locks.get(j.name) ?? '').trim();
      const v = Number(text);
      if (text === '' || !Number.isFinite(v)) errors.push({ pointer: `/robot/locked/${k}/value`, message: 'enter a number' });
      return { joint: j.name, value: v };
    });
    robot.gains = this.readGains(ctl, errors);
    for (const name of ['reference', 'disturbance']) {
      const type = this.form.input(`/robot/${name}/type`).value;
      if (type === 'sinusoids') {
        const ed = this.form[`robot/${name}Editor`];
        ed.editor.querySelectorAll('input').forEach((inp) => {
          if (inp.value.trim() === '' || !Number.isFinite(Number(inp.value.trim()))) errors.push({ pointer: inp.name, message: 'enter a number' });
        });
        robot[name] = { type, joints: this.form.readTerms(`robot/${name}`) };
      } else {
        robot[name] = { type };
      }
    }
    const q = joints.map((_, j) => num(`/robot/initial_state/q/${j}`));
    const dq = joints.map((_, j) => num(`/robot/initial_state/dq/${j}`));
    if (q.some((v) => v !== undefined) && q.some((v) => v === undefined)) {
      q.forEach((v, j) => { if (v === undefined) errors.push({ pointer: `/robot/initial_state/q/${j}`, message: 'give q(0) of every joint, or leave all of them blank (the default)' }); });
    }
    robot.initial_state = {
      q: q.every((v) => v !== undefined) ? q : null,
      dq: dq.some((v) => v !== undefined) ? dq.map((v) => v ?? 0) : null,
    };
    if (this.noiseToggle.checked) {
      const noise = {};
      const [ps, vs] = this.noiseParts.map((p) => p.read(errors));
      if (ps !== undefined) noise.position_std = ps;
      if (vs !== undefined) noise.velocity_std = vs;
      noise.seed = this.form.numberAt('/robot/noise/seed', undefined, errors);
      robot.noise = noise;
    } else {
      robot.noise = null;
    }
    const mode = this.torqueMode.value;
    robot.torque_limit = mode === 'none' ? null : mode === 'urdf' ? 'urdf' : mode === 'all' ? num('/robot/torque_limit')
      : joints.map((_, j) => num(`/robot/torque_limit/${j}`));
    if (this.payloadToggle.checked) {
      robot.mismatch = { payload: { link: this.payloadLink.value, mass: num('/robot/mismatch/payload/mass') } };
    }
    return robot;
  }
}
