// The robot view: the arm of a succeeded run drawn from forward kinematics (GET /experiments/{id}/poses), links as
// segments between joint frames with a dot at each joint, the reference pose q_d as a faint ghost, the world axes
// and a floor grid (the z = 0 plane); 3-D by an orthographic projection of our own on a 2-D canvas: drag to orbit,
// wheel to zoom, or the buttons (keyboard). A time slider and play/pause (at ×1 real time, or the speed chosen)
// animate it along the run; the view follows the charts' time cursor (hover or scrub a chart) and its slider moves
// the charts' cursor (main.js wires the two). No library, no request but the service's.

import { fmt, h } from './format.js';

const POSES = 300;
const COLORS = { arm: '#0072B2', joint: '#ffffff', jointEdge: '#1b1f24', ghost: 'rgba(90, 90, 90, 0.38)', grid: '#d5d9de',
  x: '#D55E00', y: '#009E73', z: '#56B4E9', text: '#3d434a' };
const VIEW = { azimuth: -0.95, elevation: 0.42, zoom: 1 };
const STEP = Math.PI / 12;

const STYLE = `
.robot-view .robot-stage { position: relative; max-width: 760px; }
.robot-view canvas { display: block; width: 100%; height: 420px; border: 1px solid #d5d9de; border-radius: 6px;
  background: #fbfcfd; touch-action: none; cursor: grab; }
.robot-view canvas.dragging { cursor: grabbing; }
.robot-view .robot-controls { display: flex; flex-wrap: wrap; gap: .5rem 1rem; align-items: center; margin: .5rem 0; }
.robot-view .robot-controls input[type=range] { flex: 1 1 16rem; min-width: 10rem; }
.robot-view .robot-controls select { width: auto; flex: 0 0 auto; }
.robot-view .robot-time { font-variant-numeric: tabular-nums; min-width: 9rem; }
.robot-view .robot-legend { display: flex; flex-wrap: wrap; gap: .25rem 1rem; font-size: .9em; color: #3d434a; margin: 0; }
.robot-view .robot-legend span::before { content: ''; display: inline-block; width: 1.6em; height: 0; margin-right: .35em;
  vertical-align: middle; border-top: 4px solid var(--c); }
.robot-view .robot-legend .ghost::before { border-top-style: dashed; }
`;

let styled = false;
function addStyle() {
  if (styled) return;
  styled = true;
  const sheet = new CSSStyleSheet();
  sheet.replaceSync(STYLE);
  document.adoptedStyleSheets = [...document.adoptedStyleSheets, sheet];
}

/** The index of the last time in `t` (ascending) not after `x`. */
export function frameAt(t, x) {
  let lo = 0;
  let hi = t.length - 1;
  if (!(x > t[0])) return 0;
  if (x >= t[hi]) return hi;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (t[mid] <= x) lo = mid; else hi = mid;
  }
  return lo;
}

/**
 * The camera of an orthographic view: azimuth a about z, elevation e. Screen right r = (−sin a, cos a, 0), screen up
 * u = (−sin e cos a, −sin e sin a, cos e), depth d = (cos e cos a, cos e sin a, sin e) towards the viewer.
 */
export function camera(azimuth, elevation) {
  const [ca, sa, ce, se] = [Math.cos(azimuth), Math.sin(azimuth), Math.cos(elevation), Math.sin(elevation)];
  return {
    right: [-sa, ca, 0],
    up: [-se * ca, -se * sa, ce],
    depth: [ce * ca, ce * sa, se],
  };
}

const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];

/** A round grid spacing (1, 2 or 5 × 10ᵏ m) giving about `n` cells across `span`. */
export function gridStep(span, n = 8) {
  const raw = span / n;
  const p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw) ?? 10 * p;
}

export class RobotView {
  /**
   * `root`: the (empty) section the view lives in; hidden until a run is shown. `opts.onTime(t)`: the view's own
   * time changed (its slider or Play), e.g. to move the charts' cursor; `setTime` (from the charts) does not call it.
   */
  constructor(root, opts = {}) {
    addStyle();
    this.root = root;
    this.opts = opts;
    this.root.classList.add('robot-view');
    this.view = { ...VIEW };
    this.exp = null;
    this.poses = null;
    this.frame = 0;
    this.time = 0;
    this.playing = false;
    this.speed = 1;
    this.build();
  }

  build() {
    const btn = (label, text, onclick) => h('button', { type: 'button', class: 'small', 'aria-label': label, title: label, onclick }, text);
    this.heading = h('h2', { id: 'robot-h' }, 'Robot');
    this.caption = h('p', { class: 'help robot-caption' });
    this.canvas = h('canvas', { role: 'img', 'aria-label': 'The arm', width: '760', height: '420' });
    this.play = h('button', { type: 'button', class: 'small robot-play', 'aria-pressed': 'false', onclick: () => this.toggle() }, 'Play');
    this.slider = h('input', { type: 'range', id: 'robot-time', min: '0', max: '0', step: '1', value: '0',
      oninput: () => { this.pause(); this.setFrame(Number(this.slider.value)); this.opts.onTime?.(this.time); } });
    this.readout = h('output', { class: 'robot-time', for: 'robot-time', 'aria-live': 'off' }, 't = 0 s');
    this.speedSel = h('select', { id: 'robot-speed', onchange: () => { this.speed = Number(this.speedSel.value); } },
      [0.25, 0.5, 1, 2, 4].map((s) => h('option', { value: String(s), selected: s === 1 }, `×${s}`)));
    this.status = h('p', { class: 'help robot-status', 'aria-live': 'polite' });
    const orbit = h('span', { class: 'zoom-group', role: 'group', 'aria-label': 'View of the arm' },
      btn('Orbit left', '⟲', () => this.orbit(-STEP, 0)),
      btn('Orbit right', '⟳', () => this.orbit(STEP, 0)),
      btn('Orbit up', '▲', () => this.orbit(0, STEP)),
      btn('Orbit down', '▼', () => this.orbit(0, -STEP)),
      btn('Magnify the arm', '+', () => this.zoomBy(1.25)),
      btn('Shrink the arm', '−', () => this.zoomBy(0.8)),
      h('button', { type: 'button', class: 'small robot-reset', onclick: () => this.resetView() }, 'Reset view'));
    this.root.replaceChildren(
      h('div', { class: 'panel-head' }, this.heading),
      this.caption,
      h('p', { class: 'robot-legend' },
        h('span', { style: `--c: ${COLORS.arm}` }, 'the run (q)'),
        h('span', { class: 'ghost', style: `--c: ${COLORS.ghost}` }, 'the reference (q_d)'),
        h('span', { style: `--c: ${COLORS.x}` }, 'x'), h('span', { style: `--c: ${COLORS.y}` }, 'y'),
        h('span', { style: `--c: ${COLORS.z}` }, 'z (up)')),
      h('div', { class: 'robot-stage' }, this.canvas),
      h('div', { class: 'robot-controls' }, this.play,
        h('label', { for: 'robot-time' }, 'Time'), this.slider, this.readout,
        h('label', { for: 'robot-speed' }, 'Speed'), this.speedSel),
      h('div', { class: 'robot-controls' }, orbit),
      h('p', { class: 'help' }, 'Drag the drawing to orbit, use the wheel to zoom; the buttons do the same from the keyboard.'),
      this.status);
    this.root.hidden = true;
    this.wire();
    new ResizeObserver(() => this.draw()).observe(this.canvas);
  }

  wire() {
    let drag = null;
    this.canvas.addEventListener('pointerdown', (ev) => {
      drag = { x: ev.clientX, y: ev.clientY };
      this.canvas.setPointerCapture(ev.pointerId);
      this.canvas.classList.add('dragging');
    });
    this.canvas.addEventListener('pointermove', (ev) => {
      if (!drag) return;
      this.orbit(-(ev.clientX - drag.x) * 0.01, (ev.clientY - drag.y) * 0.01);
      drag = { x: ev.clientX, y: ev.clientY };
    });
    const end = () => { drag = null; this.canvas.classList.remove('dragging'); };
    this.canvas.addEventListener('pointerup', end);
    this.canvas.addEventListener('pointercancel', end);
    this.canvas.addEventListener('wheel', (ev) => {
      ev.preventDefault();
      this.zoomBy(Math.exp(-ev.deltaY * 0.0015));
    }, { passive: false });
  }

  /** Shows `exp` (a succeeded experiment), or hides the view for null. Fetches its poses once per experiment. */
  async show(exp) {
    if (!exp || exp.status !== 'succeeded') {
      this.pause();
      this.exp = null;
      this.poses = null;
      this.root.hidden = true;
      return;
    }
    if (this.exp?.id === exp.id) return;
    this.exp = exp;
    this.pause();
    this.root.hidden = false;
    this.root.dataset.ready = 'false';
    this.status.textContent = 'Loading the poses…';
    try {
      const res = await fetch(`/experiments/${encodeURIComponent(exp.id)}/poses?max_points=${POSES}`, { headers: { accept: 'application/json' } });
      const body = await res.json();
      if (!res.ok) throw new Error(body?.detail ?? `HTTP ${res.status}`);
      if (this.exp?.id !== exp.id) return;
      this.setPoses(body);
      this.status.textContent = '';
    } catch (err) {
      if (this.exp?.id === exp.id) this.status.textContent = `The poses could not be read: ${err.message}`;
    }
  }

  setPoses(poses) {
    this.poses = poses;
    const all = [...poses.q, ...poses.q_d].flat();
    const lo = [0, 1, 2].map((k) => Math.min(0, ...all.map((p) => p[k])));
    const hi = [0, 1, 2].map((k) => Math.max(0, ...all.map((p) => p[k])));
    this.center = [0, 1, 2].map((k) => (lo[k] + hi[k]) / 2);
    this.radius = Math.max(1e-3, Math.hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]) / 2);
    this.step = gridStep(2 * this.radius);
    // The point the text alternative follows: the deepest one in the tree (the tool or the tip), the last of a tie.
    const depth = new Array(poses.links.length).fill(0);
    for (const [a, b] of poses.segments) depth[b] = depth[a] + 1;
    this.tip = depth.reduce((best, d, i) => (d >= depth[best] ? i : best), 0);
    this.slider.max = String(poses.t.length - 1);
    const model = this.exp.spec?.model;
    const name = this.exp.name || this.exp.spec?.name || this.exp.id.slice(0, 8);
    this.caption.textContent = `${name}: ${model ? `model ${model}` : 'the paper’s 2-DOF arm'}, ${poses.links.length} points, `
      + `${poses.t.length} poses over ${fmt(poses.t.at(-1))} s; floor grid ${fmt(this.step)} m.`;
    this.setFrame(0);
    this.root.dataset.ready = 'true';
  }

  setFrame(k) {
    if (!this.poses) return;
    this.frame = Math.max(0, Math.min(this.poses.t.length - 1, k));
    this.time = this.poses.t[this.frame];
    this.slider.value = String(this.frame);
    const t = `t = ${fmt(this.time)} s`;
    this.slider.setAttribute('aria-valuetext', `${t} of ${fmt(this.poses.t.at(-1))} s`);
    this.readout.textContent = `${t} / ${fmt(this.poses.t.at(-1))} s`;
    this.root.dataset.frame = String(this.frame);
    this.draw();
  }

  /** Shows the pose at time `t` (s), e.g. from a chart's cursor (hovering a chart while playing pauses). */
  setTime(t) {
    if (!this.poses) return;
    this.pause();
    this.setFrame(frameAt(this.poses.t, t));
  }

  toggle() {
    if (this.playing) this.pause(); else this.start();
  }

  start() {
    if (!this.poses || this.poses.t.length < 2) return;
    if (this.frame >= this.poses.t.length - 1) this.setFrame(0);
    this.playing = true;
    this.play.textContent = 'Pause';
    this.play.setAttribute('aria-pressed', 'true');
    let last = performance.now();
    let clock = this.time;
    const tick = (now) => {
      if (!this.playing) return;
      clock += ((now - last) / 1000) * this.speed;
      last = now;
      const end = this.poses.t.at(-1);
      const before = this.frame;
      this.setFrame(frameAt(this.poses.t, Math.min(clock, end)));
      if (this.frame !== before) this.opts.onTime?.(this.time);
      if (clock >= end) { this.pause(); return; }
      this.raf = requestAnimationFrame(tick);
    };
    this.raf = requestAnimationFrame(tick);
  }

  pause() {
    this.playing = false;
    cancelAnimationFrame(this.raf);
    this.play.textContent = 'Play';
    this.play.setAttribute('aria-pressed', 'false');
  }

  orbit(da, de) {
    this.view.azimuth += da;
    this.view.elevation = Math.max(-Math.PI / 2 + 0.01, Math.min(Math.PI / 2 - 0.01, this.view.elevation + de));
    this.draw();
  }

  zoomBy(f) {
    this.view.zoom = Math.max(0.1, Math.min(20, this.view.zoom * f));
    this.draw();
  }

  resetView() {
    this.view = { ...VIEW };
    this.draw();
  }

  draw() {
    const c = this.canvas;
    if (!this.poses || this.root.hidden) return;
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(c.clientWidth * dpr));
    const hgt = Math.max(1, Math.round(c.clientHeight * dpr));
    if (c.width !== w || c.height !== hgt) { c.width = w; c.height = hgt; }
    const g = c.getContext('2d');
    g.setTransform(1, 0, 0, 1, 0, 0);
    g.clearRect(0, 0, w, hgt);
    const cam = camera(this.view.azimuth, this.view.elevation);
    const scale = (Math.min(w, hgt) / (2.3 * this.radius)) * this.view.zoom;
    const ctr = this.center;
    const project = (p) => {
      const v = [p[0] - ctr[0], p[1] - ctr[1], p[2] - ctr[2]];
      return [w / 2 + scale * dot(v, cam.right), hgt / 2 - scale * dot(v, cam.up), dot(v, cam.depth)];
    };
    const line = (a, b, color, width, dash = []) => {
      g.strokeStyle = color;
      g.lineWidth = width * dpr;
      g.setLineDash(dash.map((d) => d * dpr));
      g.beginPath();
      g.moveTo(a[0], a[1]);
      g.lineTo(b[0], b[1]);
      g.stroke();
    };
    // Floor grid on z = 0 around the arm.
    const s = this.step;
    const n = Math.ceil((1.2 * this.radius) / s);
    const gx = Math.round(ctr[0] / s) * s;
    const gy = Math.round(ctr[1] / s) * s;
    for (let i = -n; i <= n; i++) {
      line(project([gx + i * s, gy - n * s, 0]), project([gx + i * s, gy + n * s, 0]), COLORS.grid, 1);
      line(project([gx - n * s, gy + i * s, 0]), project([gx + n * s, gy + i * s, 0]), COLORS.grid, 1);
    }
    // World axes at the origin.
    const o = project([0, 0, 0]);
    const len = Math.max(s, 0.25 * this.radius);
    g.font = `${12 * dpr}px system-ui, sans-serif`;
    for (const [k, name] of [[0, 'x'], [1, 'y'], [2, 'z']]) {
      const e = [0, 0, 0];
      e[k] = len;
      const p = project(e);
      line(o, p, COLORS[name], 2);
      g.fillStyle = COLORS[name];
      g.fillText(name, p[0] + 4 * dpr, p[1] - 4 * dpr);
    }
    const { segments } = this.poses;
    const ghost = this.poses.q_d[this.frame].map(project);
    for (const [a, b] of segments) line(ghost[a], ghost[b], COLORS.ghost, 5, [7, 5]);
    const arm = this.poses.q[this.frame].map(project);
    // Far segments first, so the near ones are drawn over them.
    const order = segments.map((sg, i) => [i, arm[sg[0]][2] + arm[sg[1]][2]]).sort((x, y) => x[1] - y[1]);
    for (const [i] of order) line(arm[segments[i][0]], arm[segments[i][1]], COLORS.arm, 6);
    g.setLineDash([]);
    for (const p of arm) {
      g.beginPath();
      g.arc(p[0], p[1], 4.5 * dpr, 0, 2 * Math.PI);
      g.fillStyle = COLORS.joint;
      g.fill();
      g.lineWidth = 2 * dpr;
      g.strokeStyle = COLORS.jointEdge;
      g.stroke();
    }
    // The text alternative: where the tool (or tip) is at this time, and where the reference puts it.
    const last = this.tip;
    const tip = this.poses.q[this.frame][last].map((v) => fmt(v)).join(', ');
    const ref = this.poses.q_d[this.frame][last].map((v) => fmt(v)).join(', ');
    c.setAttribute('aria-label', `The arm at t = ${fmt(this.time)} s: ${this.poses.links[last]} at (${tip}) m, `
      + `reference at (${ref}) m.`);
  }
}
