// The model picker (issue 8): the paper's arm (closed form, the default), the built-in URDF models and the uploaded
// ones (GET /models), a URDF file upload (POST /models), and the joint table of the chosen model (names, types,
// limits, effort, velocity, the mass each joint moves).

import { ApiError, models } from './api.js';
import { fmt, h } from './format.js';

/** The value of the paper arm: no `model` in the spec. */
export const PAPER_ARM = '';

const unit = (type) => (type === 'prismatic' ? 'm' : 'rad');
const num = (v) => (v === null || v === undefined ? '—' : fmt(v));

/** The joint table of a model as rows of text, as the page shows them (shared with the browser test). */
export function jointRows(model) {
  return model.summary.joints.map((j, i) => [
    String(i + 1), j.name, j.type,
    j.lower === null ? '—' : `${fmt(j.lower)} ${unit(j.type)}`,
    j.upper === null ? '—' : `${fmt(j.upper)} ${unit(j.type)}`,
    num(j.effort), num(j.velocity), fmt(j.mass),
  ]);
}

export class ModelPicker {
  /** `root`: the element to render into; `onChange(model|null)` after a choice. */
  constructor(root, { onChange = () => {} } = {}) {
    this.root = root;
    this.onChange = onChange;
    this.items = [];
    this.select = h('select', { id: 'model-select', onchange: () => this.choose(this.select.value) });
    this.file = h('input', { type: 'file', id: 'model-file', accept: '.urdf,.xml,application/xml,text/xml',
      onchange: () => this.upload() });
    this.status = h('p', { id: 'model-status', class: 'help', role: 'status', 'aria-live': 'polite' });
    this.table = h('div', { id: 'model-joints', class: 'table-scroll', hidden: true, tabindex: '0', role: 'region',
      'aria-label': 'Joints of the chosen model' });
    root.replaceChildren(
      h('div', { class: 'field' }, h('label', { for: 'model-select' }, 'Robot model'), this.select),
      h('div', { class: 'field' }, h('label', { for: 'model-file' }, 'Upload a URDF file'), this.file),
      this.status,
      this.table,
    );
  }

  /** The chosen model's id ('' for the paper arm). */
  get value() { return this.select.value; }

  /** Loads the list (built-ins first, then uploads, every page). */
  async load() {
    const items = [];
    let cursor;
    do {
      const page = await models.list({ limit: 100, cursor });
      items.push(...page.items);
      cursor = page.next_cursor;
    } while (cursor);
    this.items = items;
    this.render();
  }

  render() {
    const keep = this.select.value;
    const opt = (m) => h('option', { value: m.id }, m.builtin
      ? `${m.name} (built in, ${m.summary.joints.length} joints)`
      : `${m.name} (uploaded, ${m.summary.joints.length} joints)`);
    this.select.replaceChildren(
      h('option', { value: PAPER_ARM }, 'Paper arm (Table 1, closed form; default)'),
      h('optgroup', { label: 'Built in' }, this.items.filter((m) => m.builtin).map(opt)),
      h('optgroup', { label: 'Uploaded' }, this.items.filter((m) => !m.builtin).map(opt)),
    );
    this.select.value = this.items.some((m) => m.id === keep) ? keep : PAPER_ARM;
  }

  choose(id) {
    this.select.value = id;
    const model = this.items.find((m) => m.id === id) ?? null;
    this.showJoints(model);
    this.onChange(model);
  }

  showJoints(model) {
    if (!model) {
      this.table.hidden = true;
      this.table.replaceChildren();
      this.status.textContent = 'The paper’s 2-joint arm with its closed-form dynamics.';
      return;
    }
    const s = model.summary;
    this.status.textContent = `${model.name}: ${s.joints.length} actuated joints, ${s.fixed_joints} fixed, ` +
      `${s.link_count} links, total mass ${fmt(s.total_mass)} kg.`;
    const head = ['#', 'Joint', 'Type', 'Lower', 'Upper', 'Effort (N·m or N)', 'Velocity (rad/s or m/s)', 'Mass moved (kg)'];
    this.table.replaceChildren(h('table', { class: 'joints' },
      h('caption', {}, `Joints of ${model.name}, in the order of q`),
      h('thead', {}, h('tr', {}, head.map((c) => h('th', { scope: 'col' }, c)))),
      h('tbody', {}, jointRows(model).map((r) => h('tr', {}, r.map((c) => h('td', {}, c))))),
    ));
    this.table.hidden = false;
  }

  /** Uploads the chosen file (POST /models, JSON with the file name as the model's name) and selects the model. */
  async upload() {
    const f = this.file.files?.[0];
    if (!f) return;
    this.status.textContent = `Uploading ${f.name}…`;
    try {
      const text = await f.text();
      const name = f.name.replace(/\.(urdf|xml)$/i, '').slice(0, 200) || undefined;
      const model = await models.upload({ name, urdf: text });
      this.items = this.items.filter((m) => m.id !== model.id).concat([model]);
      this.render();
      this.choose(model.id);
    } catch (err) {
      const detail = err instanceof ApiError && err.errors.length ? err.errors[0].message : err.message;
      this.status.textContent = `The URDF was refused: ${detail}`;
    } finally {
      this.file.value = '';
    }
  }
}
