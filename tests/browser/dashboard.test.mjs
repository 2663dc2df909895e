// The dashboard in a real browser: headless Chromium from Debian's package, driven by playwright-core.
//
// Run through scripts/test-browser.sh, which builds and starts the real service on a temporary database and sets
// FOFTSIM_URL. There is no stand-in of the API: the page is tested against the service that serves it.
//
// It does what a person would do (apply a preset, shorten the run, compare both controllers, wait, look) and checks
// what they would see: the progress bars at 100 %, drawn charts, the metrics the API reports, a field error next to
// its field, and a console free of errors. Screenshots go to artifacts/ (and, with UPDATE_SCREENSHOTS=1,
// to docs/screenshot-comparison.png).

import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { copyFile, mkdir, readFile } from 'node:fs/promises';
import { join } from 'node:path';
import { fmt } from '../../web/js/format.js';
import { ARTIFACTS, axeViolations as axe, launch, ROOT, serviceUrl } from './harness.mjs';

const DOCS_SHOT = join(ROOT, 'docs', 'screenshot-comparison.png');
const DURATION = '2';
const TRANSIENT = '1';

let base;
let browser;
let page;
let consoleErrors = [];
let foreignRequests = [];
let expected422 = 0;
let withdrawing = false;

before(async () => {
  base = serviceUrl();
  browser = await launch(base, {
    ignore: (msg) => {
      const text = msg.text();
      // The one error a person causes on purpose below: the service answers 422 to β = 1.5, and Chromium logs every
      // non-2xx response as "Failed to load resource". Anything else fails the test.
      if (expected422 > 0 && /status of 422/.test(text)) { expected422 -= 1; return true; }
      // Withdrawing the accepted half of a rejected comparison may race its (millisecond) run: cancel then answers 409.
      return withdrawing && /status of 409/.test(text) && /\/cancel$/.test(msg.location()?.url ?? '');
    },
  });
  ({ page, consoleErrors, foreignRequests } = browser);
});

after(async () => {
  await browser?.close();
});

/** Hides the transient toast so that it does not cover what a screenshot is for. */
async function shot(locator, name) {
  await page.evaluate(() => { document.querySelector('#toast').hidden = true; });
  if (locator === page) { await page.screenshot({ path: join(ARTIFACTS, name) }); return; }
  // The sticky top bar would cover the top of an element scrolled into view for its picture.
  await page.evaluate(() => { document.querySelector('.topbar').style.position = 'static'; });
  await locator.screenshot({ path: join(ARTIFACTS, name) });
  await page.evaluate(() => { document.querySelector('.topbar').style.position = ''; });
}

/** Opens a collapsed group of the form by clicking its heading, as a person would. */
async function openGroup(name) {
  const group = page.locator(`details.group-${name}`);
  if (!(await group.evaluate((d) => d.open))) await group.locator('summary').click();
}

async function api(path) {
  const res = await fetch(`${base}${path}`, { headers: { accept: 'application/json' } });
  assert.equal(res.status, 200, `GET ${path}`);
  return res.json();
}

/** Counts, per colour, the pixels of a chart's canvas that are drawn in that colour (series lines). */
async function chartPixels() {
  return page.$$eval('#charts .chart-card', (cards) => cards.map((card) => {
    const canvas = card.querySelector('canvas');
    const ctx = canvas.getContext('2d');
    const { data } = ctx.getImageData(0, 0, canvas.width, canvas.height);
    const colors = [...JSON.parse(card.dataset.colors), '#343a40'].map((hex) => [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16)));
    const counts = colors.map(() => 0);
    let drawn = 0;
    for (let p = 0; p < data.length; p += 4) {
      if (data[p + 3] < 200) continue;
      drawn += 1;
      colors.forEach(([r, g, b], k) => {
        if (Math.abs(data[p] - r) + Math.abs(data[p + 1] - g) + Math.abs(data[p + 2] - b) < 40) counts[k] += 1;
      });
    }
    return { quantity: card.dataset.quantity, joint: card.dataset.joint, drawn, counts, width: canvas.width, height: canvas.height };
  }));
}

test('the page loads with the paper defaults and labelled fields', async () => {
  await page.goto(`${base}/`);
  await page.getByRole('heading', { name: 'Compose an experiment' }).waitFor();
  assert.equal(await page.getByLabel('k₁ sliding-surface gain').inputValue(), '28');
  assert.equal(await page.getByLabel('β fractional order').inputValue(), '0.9');
  assert.equal(await page.getByLabel('T simulated time').inputValue(), '20');
  assert.ok(await page.getByRole('button', { name: 'Paper Scenario 1', exact: true }).isVisible());
  await page.getByRole('button', { name: 'Paper Scenario 2 (noise)', exact: true }).click();
  assert.equal(await page.getByLabel('Add Gaussian noise').isChecked(), true);
  assert.equal(await page.getByLabel('σ_q₁ std of measured q₁').inputValue(), '0.001');
  assert.equal(await page.getByLabel('σ_q̇₂ std of measured q̇₂').inputValue(), '0.01');
  await page.getByRole('button', { name: 'Paper Scenario 1', exact: true }).click();
  assert.equal(await page.getByLabel('Add Gaussian noise').isChecked(), false);
  assert.equal(await page.getByLabel('σ_q₁ std of measured q₁').isDisabled(), true);
});

test('every control has an accessible name and the form is reachable from the keyboard', async () => {
  const unnamed = await page.$$eval('input, select, button, a[href], summary', (els) => els.filter((el) => {
    if (el.closest('[hidden]') || el.type === 'hidden') return false;
    const name = (el.getAttribute('aria-label') || (el.labels && [...el.labels].map((l) => l.textContent).join(' ')) || el.textContent || '').trim();
    return name.length === 0;
  }).map((el) => el.outerHTML.slice(0, 120)));
  assert.deepEqual(unnamed, []);
  // Tab from the top reaches the presets before anything else in the form.
  await page.goto(`${base}/`);
  await page.getByRole('heading', { name: 'Compose an experiment' }).waitFor();
  let reached = false;
  for (let i = 0; i < 15 && !reached; i++) {
    await page.keyboard.press('Tab');
    reached = await page.evaluate(() => document.activeElement?.dataset?.preset === 'scenario1');
  }
  assert.ok(reached, 'the first preset is reachable with Tab');
});

let ids = [];

test('comparison preset: both runs reach 100 %, charts draw, metrics match the API', { timeout: 150_000 }, async () => {
  await page.getByRole('button', { name: 'Paper Scenario 1', exact: true }).click();
  await page.getByLabel('T simulated time').fill(DURATION);
  // The steady-state window must start inside the run, or the "after transient" metrics are null.
  await openGroup('output');
  await page.getByLabel('t_tr start of the steady-state window').fill(TRANSIENT);
  await page.getByRole('button', { name: 'Compare FoFtNTSM vs FTSMC' }).click();

  // Wait through the page: two runs, each ending in a terminal status shown by its row.
  await page.locator('#runs-list .run').nth(1).waitFor({ timeout: 15_000 });
  // Focus moved to the runs and their progress, which are in view below the sticky top bar.
  assert.equal(await page.evaluate(() => document.activeElement?.id), 'runs-h', 'focus goes to the runs after Compare');
  const [runsTop, barBottom] = await page.evaluate(() => [document.querySelector('#runs-list').getBoundingClientRect().top, document.querySelector('.topbar').getBoundingClientRect().bottom]);
  assert.ok(runsTop >= barBottom && runsTop < 960, `the progress is in view (${runsTop} vs bar ${barBottom})`);
  await page.waitForFunction(() => {
    const runs = [...document.querySelectorAll('#runs-list .run')];
    return runs.length >= 2 && runs.every((r) => ['succeeded', 'failed', 'cancelled'].includes(r.dataset.status));
  }, null, { timeout: 120_000, polling: 200 });
  const runs = await page.$$eval('#runs-list .run', (els) => els.map((el) => ({
    id: el.dataset.id, status: el.dataset.status, controller: el.dataset.controller,
    value: el.querySelector('progress').value, max: el.querySelector('progress').max, text: el.querySelector('.pct').textContent,
  })));
  assert.deepEqual(runs.map((r) => r.status), ['succeeded', 'succeeded'], JSON.stringify(runs));
  assert.deepEqual(runs.map((r) => r.controller).sort(), ['foftntsm', 'ftsmc']);
  for (const r of runs) {
    assert.equal(r.value, r.max, `progress bar of ${r.controller} full`);
    assert.equal(r.text.trim(), '100 %');
  }
  ids = runs.map((r) => r.id);

  // The permalink names both experiments.
  await page.waitForFunction((n) => document.location.hash.startsWith('#/compare/') && document.location.hash.split(',').length === n, 2);

  // Charts: 4 quantities × 2 joints, each with series drawn in the experiments' colours.
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '2', null, { timeout: 30_000 });
  await page.locator('#charts .chart-card').nth(7).waitFor();
  const pixels = await chartPixels();
  assert.equal(pixels.length, 8);
  const perColour = [0, 0];
  for (const c of pixels) {
    const series = c.counts.reduce((a, b) => a + b, 0);
    assert.ok(series > 100, `chart ${c.quantity} joint ${c.joint} has drawn series (${JSON.stringify(c)})`);
    perColour[0] += c.counts[0];
    perColour[1] += c.counts[1];
  }
  assert.ok(perColour[0] > 500 && perColour[1] > 500, `both experiments' colours appear: ${perColour}`);

  // The metrics table shows the API's numbers.
  const metricKeys = ['iae', 'itae', 'rms_error_after_transient', 'settling_time', 'control_tv_rate', 'control_hf_rms', 'max_abs_torque'];
  for (const id of ids) {
    const exp = await api(`/experiments/${id}`);
    assert.equal(exp.status, 'succeeded');
    for (const key of metricKeys) {
      // A metric may be null as a whole (e.g. "after transient" ones for a run shorter than the transient time).
      const values = exp.metrics[key] ?? [null, null];
      for (let j = 0; j < values.length; j++) {
        const cell = page.locator(`#metrics td[data-metric="${key}"][data-joint="${j}"][data-exp-id="${id}"]`);
        const shown = (await cell.textContent()).trim();
        const want = values[j];
        assert.equal(shown, want === null && key === 'settling_time' ? 'never' : fmt(want), `${key}[${j}] of ${id}`);
        if (typeof want === 'number' && want !== 0) assert.ok(Math.abs(Number(shown) - want) <= Math.abs(want) * 1e-3, `${key}[${j}] ≈ API`);
      }
    }
    const b = exp.metrics.fixed_time_bounds;
    for (const key of ['t1', 't2', 't3', 'total']) {
      const shown = (await page.locator(`#metrics td[data-metric="bound_${key}"][data-exp-id="${id}"]`).textContent()).trim();
      assert.equal(shown, b ? fmt(b[key]) : '—', `bound ${key} of ${id}`);
    }
  }

  // The history lists both, newest first.
  await page.waitForFunction((want) => want.every((id) => document.querySelector(`#history-body tr[data-id="${id}"]`)), ids, { timeout: 10_000 });

  await page.evaluate(() => { document.querySelector('#toast').hidden = true; });
  await page.screenshot({ path: join(ARTIFACTS, 'comparison-full.png'), fullPage: true });
  await shot(page.locator('.charts-panel'), 'comparison-charts.png');
  await shot(page.locator('.metrics-panel'), 'comparison-metrics.png');
  // The README's picture: a tall laptop-width window scrolled to the results, so all eight charts fit.
  await page.setViewportSize({ width: 1440, height: 1860 });
  await page.evaluate(() => window.scrollTo(0, document.querySelector('.runs').getBoundingClientRect().top + window.scrollY - 64));
  await page.waitForTimeout(300);
  await shot(page, 'comparison-view.png');
  await page.setViewportSize({ width: 1440, height: 960 });
  // The picture in the repository changes only when asked for (UPDATE_SCREENSHOTS=1), not on every run.
  if (process.env.UPDATE_SCREENSHOTS === '1') {
    await mkdir(join(ROOT, 'docs'), { recursive: true });
    await copyFile(join(ARTIFACTS, 'comparison-view.png'), DOCS_SHOT);
  }
});

/** Reads a value at a JSON pointer. */
function at(obj, pointer) {
  return pointer.split('/').slice(1).reduce((o, k) => (o === undefined || o === null ? undefined : o[k.replace(/~1/g, '/').replace(/~0/g, '~')]), obj);
}

test('the form\'s defaults are the service\'s defaults', { timeout: 20_000 }, async () => {
  const specs = {};
  for (const id of ids) {
    const exp = await api(`/experiments/${id}`);
    specs[exp.spec.controller.type] = exp.spec;
  }
  await page.getByRole('button', { name: 'Reset to defaults' }).click();
  const fields = await page.$$eval('#form-fields [data-pointer] input, #form-fields [data-pointer] select', (els) => els.map((el) => ({
    pointer: el.name, kind: el.dataset.kind, def: el.dataset.default, value: el.value,
    ctl: el.closest('.group-ftsmc') ? 'ftsmc' : 'foftntsm',
  })).filter((f) => f.pointer && f.pointer.startsWith('/')));
  let checked = 0;
  const skip = new Set(['/name', '/solver/duration', '/metrics/transient_time', '/controller/type']);
  for (const f of fields) {
    if (skip.has(f.pointer) || f.kind === 'optnum' || f.pointer.startsWith('/noise/') || f.pointer.startsWith('/plant/torque_limit')) continue;
    const want = at(specs[f.ctl], f.pointer);
    assert.notEqual(want, undefined, `the normalised spec has ${f.pointer}`);
    if (f.kind === 'num' || f.kind === 'int') assert.equal(Number(f.value), want, `default of ${f.pointer} (${f.ctl})`);
    else assert.equal(f.value, want, `default of ${f.pointer} (${f.ctl})`);
    checked += 1;
  }
  assert.ok(checked >= 40, `checked ${checked} defaults`);

  // And the other way round: every field of the normalised spec has a control in the form.
  const leaves = (v, prefix = '') => (v !== null && typeof v === 'object'
    ? Object.entries(v).flatMap(([k, x]) => leaves(x, `${prefix}/${k}`)) : [prefix]);
  for (const [ctl, spec] of Object.entries(specs)) {
    const names = new Set(fields.filter((f) => !f.pointer.startsWith('/controller/') || f.ctl === ctl || f.pointer === '/controller/type').map((f) => f.pointer));
    for (const ptr of leaves(spec)) {
      const covered = names.has(ptr) || [...names].some((n) => n.startsWith(`${ptr}/`));
      assert.ok(covered, `the form has a control for ${ptr} (${ctl})`);
    }
  }
  assert.equal(specs.foftntsm.solver.duration, Number(DURATION));
  assert.equal(specs.foftntsm.noise, null);
  assert.deepEqual(specs.foftntsm.initial_state, specs.ftsmc.initial_state);
  assert.deepEqual(specs.foftntsm.disturbance, specs.ftsmc.disturbance);
});

test('the legend shows values at the cursor; a mouse drag zooms every chart together', { timeout: 30_000 }, async () => {
  const over = page.locator('#charts .chart-card').first().locator('.u-over');
  let box = await over.boundingBox();
  await over.hover({ position: { x: box.width * 0.5, y: box.height * 0.5 } });
  const legend = (await page.locator('#charts .chart-card').first().locator('.u-legend').textContent());
  assert.match(legend, /^\s*t:?\s*[0-9.]+ s/, `legend shows the time at the cursor: ${legend}`);
  assert.match(legend, /FoFtNTSM: q₁:?\s*-?[0-9.]+/, `legend shows FoFtNTSM's q₁ at the cursor: ${legend}`);
  assert.match(legend, /FTSMC: q₁:?\s*-?[0-9.]+/, `legend shows FTSMC's q₁ at the cursor: ${legend}`);
  await page.mouse.move(box.x + box.width * 0.2, box.y + box.height * 0.5);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width * 0.4, box.y + box.height * 0.5, { steps: 5 });
  await page.mouse.up();
  const ranges = await page.$$eval('#charts .chart-card', (cards) => cards.map((c) => [Number(c.dataset.xMin), Number(c.dataset.xMax)]));
  const [a, b] = ranges[0];
  assert.ok(a > 0.2 && b < 1.2 && b > a, `zoomed range ${a}..${b}`);
  for (const r of ranges) assert.deepEqual(r, ranges[0], 'x axes are synced');
  await shot(page.locator('.charts-panel'), 'mouse-zoom.png');
  await page.getByRole('button', { name: 'Reset zoom' }).click();

  // A box drag zooms y on that chart as well as x on all; double-click resets both.
  const card0 = page.locator('#charts .chart-card').first();
  await over.scrollIntoViewIfNeeded();
  box = await over.boundingBox();
  const yBefore = [Number(await card0.getAttribute('data-y-min')), Number(await card0.getAttribute('data-y-max'))];
  await page.mouse.move(box.x + box.width * 0.5, box.y + box.height * 0.3);
  await page.mouse.down();
  await page.mouse.move(box.x + box.width * 0.8, box.y + box.height * 0.6, { steps: 5 });
  await page.mouse.up();
  const yAfter = [Number(await card0.getAttribute('data-y-min')), Number(await card0.getAttribute('data-y-max'))];
  assert.ok(yAfter[1] - yAfter[0] < 0.5 * (yBefore[1] - yBefore[0]), `y zoomed: ${yBefore} → ${yAfter}`);
  assert.ok(yAfter[0] > yBefore[0] && yAfter[1] < yBefore[1], `y zoomed inside the old range: ${yBefore} → ${yAfter}`);
  const xb = [Number(await card0.getAttribute('data-x-min')), Number(await card0.getAttribute('data-x-max'))];
  assert.ok(xb[0] > 0.9 && xb[1] < 1.7, `and x zoomed: ${xb}`);
  await over.dblclick({ position: { x: box.width * 0.5, y: box.height * 0.5 } });
  await page.waitForFunction(() => Number(document.querySelector('#charts .chart-card').dataset.xMin) === 0);
  const yReset = [Number(await card0.getAttribute('data-y-min')), Number(await card0.getAttribute('data-y-max'))];
  assert.deepEqual(yReset, yBefore, 'double-click resets y');

  // A typed time range sets every chart's time axis.
  await page.getByLabel('Time range').locator('input').fill('0.5 – 0.8');
  await page.getByLabel('Time range').locator('input').press('Enter');
  const typed = await page.$$eval('#charts .chart-card', (cards) => cards.map((c) => [Number(c.dataset.xMin), Number(c.dataset.xMax)]));
  for (const r of typed) assert.ok(Math.abs(r[0] - 0.5) < 1e-9 && Math.abs(r[1] - 0.8) < 1e-9, `typed range on every chart: ${r}`);
  await page.getByRole('button', { name: 'Reset zoom' }).click();
  assert.match(await page.getByLabel('Time range').locator('input').inputValue(), /^0 – 2$/);
});

test('error charts show the settling band ±ε, each run\'s settling time and t_tr', { timeout: 20_000 }, async () => {
  const exps = await Promise.all(ids.map((id) => api(`/experiments/${id}`)));
  const errCards = page.locator('#charts .chart-card[data-quantity="q_err"]');
  assert.equal(await errCards.count(), 2);
  for (let j = 0; j < 2; j++) {
    const marks = JSON.parse(await errCards.nth(j).getAttribute('data-marks'));
    assert.deepEqual(marks.band.map((b) => b.eps), [exps[0].spec.metrics.settling_tolerance], `one ±ε band on joint ${j + 1}`);
    const [yTop, yBottom] = marks.band[0].px;
    assert.ok(yBottom > yTop, `the band spans +ε to −ε: ${marks.band[0].px}`);
    const want = exps.filter((e) => typeof e.metrics.settling_time[j] === 'number').map((e) => [e.id, e.metrics.settling_time[j]]).sort();
    assert.ok(want.length >= 1, 'a run settles in the test run');
    assert.deepEqual(marks.settling.map((m) => [m.id, m.t]).sort(), want, `settling markers of joint ${j + 1}`);
    assert.deepEqual(marks.transient.map((m) => m.t), [Number(TRANSIENT)], 't_tr marked');
  }
  // The band is drawn: its edge row on the canvas is mostly the band's colour.
  const edge = await errCards.first().evaluate((card) => {
    const marks = JSON.parse(card.dataset.marks);
    const canvas = card.querySelector('canvas');
    const ratio = canvas.width / canvas.getBoundingClientRect().width;
    const y = Math.round(marks.band[0].px[0] * ratio);
    const row = canvas.getContext('2d').getImageData(0, y, canvas.width, 1).data;
    let hits = 0;
    for (let p = 0; p < row.length; p += 4) if (Math.abs(row[p] - 0) + Math.abs(row[p + 1] - 122) + Math.abs(row[p + 2] - 89) < 60 && row[p + 3] > 150) hits += 1;
    return hits / canvas.width;
  });
  assert.ok(edge > 0.25, `the +ε line is drawn across the chart (${edge})`);
});

test('a legend click hides a run in every chart', { timeout: 20_000 }, async () => {
  // Legends list the runs in overlay order (FoFtNTSM first) although FTSMC is drawn underneath.
  const order = await page.$$eval('#charts .chart-card', (cards) => cards.map((c) => [...c.querySelectorAll('.u-legend .u-series')]
    .map((r) => r.textContent).filter((t) => /FoFtNTSM|FTSMC/.test(t)).map((t) => (t.includes('FoFtNTSM') ? 'FoFtNTSM' : 'FTSMC'))));
  for (const o of order) assert.deepEqual(o, ['FoFtNTSM', 'FTSMC']);
  const first = page.locator('#charts .chart-card').first();
  await first.locator('.u-legend .u-series', { hasText: 'FTSMC' }).first().click();
  const off = await page.$$eval('#charts .chart-card', (cards) => cards.map((c) => [...c.querySelectorAll('.u-legend .u-series')]
    .filter((r) => r.textContent.includes('FTSMC')).map((r) => r.classList.contains('u-off'))));
  for (const o of off) assert.deepEqual(o, [true], `FTSMC hidden in every chart: ${JSON.stringify(off)}`);
  const pixels = await chartPixels();
  for (const c of pixels) assert.ok(c.counts[1] < 20, `no FTSMC line left on ${c.quantity}/${c.joint}: ${c.counts}`);
  await first.locator('.u-legend .u-series', { hasText: 'FTSMC' }).first().click();
  const back = await chartPixels();
  assert.ok(back.reduce((a, c) => a + c.counts[1], 0) > 500, 'shown again in every chart');
});

test('log |q̄| and asinh options redraw the charts', { timeout: 30_000 }, async () => {
  await page.getByLabel('log |q̄|').check();
  await page.getByLabel('asinh scale for τ and s').check();
  await page.waitForFunction(() => document.querySelector('#charts .chart-card[data-quantity="q_err"] figcaption').textContent.includes('|q̄'));
  const pixels = await chartPixels();
  for (const c of pixels) assert.ok(c.counts.reduce((a, b) => a + b, 0) > 100, `chart ${c.quantity}/${c.joint} drawn on its log/asinh axis`);
  // asinh axes carry readable ticks: 0 and several labelled values, not a lone "0".
  const ticks = await page.$$eval('#charts .chart-card', (cards) => cards.filter((c) => ['tau', 's'].includes(c.dataset.quantity))
    .map((c) => ({ q: c.dataset.quantity, j: c.dataset.joint, ticks: JSON.parse(c.dataset.yTicks) })));
  assert.equal(ticks.length, 4);
  for (const t of ticks) {
    assert.ok(new Set(t.ticks).size >= 4, `asinh ${t.q}${Number(t.j) + 1} has ≥ 4 tick labels: ${t.ticks}`);
    assert.ok(t.ticks.includes('0'), `and 0: ${t.ticks}`);
  }
  await shot(page.locator('.charts-panel'), 'log-asinh-charts.png');
  await page.getByLabel('log |q̄|').uncheck();
  await page.getByLabel('asinh scale for τ and s').uncheck();
});

/** The point counts of the status line ("name: N of M points …"), in its order. */
async function statusCounts() {
  const text = await page.locator('#resolution').textContent();
  return [...text.matchAll(/([0-9,]+) of ([0-9,]+) points/g)].map((m) => Number(m[1].replace(/,/g, '')));
}

/**
 * On every chart: the points it last drew (recorded by its draw hook) are the status line's counts, and the legend's
 * time under the cursor is the time at the cursor's x position (a chart drawing stale data shows another time).
 */
async function checkChartsShowLoaded(step) {
  const want = (await statusCounts()).slice().sort((a, b) => a - b);
  const cards = page.locator('#charts .chart-card');
  const n = await cards.count();
  assert.equal(n, 8);
  for (let i = 0; i < n; i++) {
    const card = cards.nth(i);
    const drawn = JSON.parse(await card.getAttribute('data-drawn-points')).slice().sort((a, b) => a - b);
    assert.deepEqual(drawn, want, `${step}: chart ${i} drew the points the status line names`);
    const over = card.locator('.u-over');
    await over.scrollIntoViewIfNeeded();
    const box = await over.boundingBox();
    const [xMin, xMax] = [Number(await card.getAttribute('data-x-min')), Number(await card.getAttribute('data-x-max'))];
    for (const f of [i % 2 ? 0.7 : 0.3]) {
      await page.mouse.move(box.x + box.width * f, box.y + box.height * 0.5);
      const shown = await card.locator('.u-legend .u-series').first().locator('.u-value').textContent();
      const t = Number(shown.replace(/[^0-9.eE+-]/g, ''));
      const expect = xMin + f * (xMax - xMin);
      const tol = Math.max(3e-3, 3 * (xMax - xMin) / box.width);
      assert.ok(Math.abs(t - expect) <= tol, `${step}: chart ${i} at ${f} of its width shows t = ${shown}, expected ≈ ${expect.toFixed(4)} s`);
    }
  }
}

test('zooming in refetches finer data; every chart draws what the status line says at every step', { timeout: 40_000 }, async () => {
  // The trajectory requests the page makes, with their max_points (null: full resolution).
  const fetched = [];
  const onRequest = (req) => {
    const u = new URL(req.url());
    const m = u.pathname.match(/^\/experiments\/([^/]+)\/trajectory$/);
    if (m && u.searchParams.get('format') === 'json') fetched.push({ id: m[1], maxPoints: u.searchParams.get('max_points') });
  };
  // A fresh page shows the comparison at the coarse, full-view resolution.
  await page.goto(`${base}/?zoom-test#/compare/${ids.join(",")}`);
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '2' && !/Loading/.test(document.querySelector('#resolution').textContent), null, { timeout: 15_000 });
  const coarse = await statusCounts();
  assert.ok(coarse.every((c) => c < 2001), `the full view is decimated: ${coarse}`);
  await checkChartsShowLoaded('full view');
  page.on('request', onRequest);
  try {
    // One drag from the full view to ≈ 1.5–1.7 s (a tenth of the run): finer data is fetched for both runs.
    const over = page.locator('#charts .chart-card').first().locator('.u-over');
    await over.scrollIntoViewIfNeeded();
    let box = await over.boundingBox();
    await page.mouse.move(box.x + box.width * 0.75, box.y + box.height * 0.5);
    await page.mouse.down();
    await page.mouse.move(box.x + box.width * 0.85, box.y + box.height * 0.5, { steps: 5 });
    await page.mouse.up();
    await page.waitForFunction(() => /full resolution.*full resolution/.test(document.querySelector('#resolution').textContent) &&
      !/Loading/.test(document.querySelector('#resolution').textContent), null, { timeout: 20_000 });
    assert.deepEqual(fetched.map((r) => r.id).sort(), [...ids].sort(), `one finer fetch per run: ${JSON.stringify(fetched)}`);
    assert.ok(fetched.every((r) => r.maxPoints === null), `the zoomed view asks for full resolution: ${JSON.stringify(fetched)}`);
    assert.deepEqual(await statusCounts(), [2001, 2001]);
    await checkChartsShowLoaded('after one drag-zoom');
    // Ctrl+wheel zooms further about the cursor: no new fetch is needed, the charts still agree.
    await over.scrollIntoViewIfNeeded();
    box = await over.boundingBox();
    await page.mouse.move(box.x + box.width * 0.5, box.y + box.height * 0.5);
    await page.keyboard.down('Control');
    await page.mouse.wheel(0, -100);
    await page.keyboard.up('Control');
    await page.waitForFunction(() => Number(document.querySelector('#charts .chart-card').dataset.xMax) - Number(document.querySelector('#charts .chart-card').dataset.xMin) < 0.19);
    await checkChartsShowLoaded('after Ctrl+wheel');
    await page.getByRole('button', { name: 'Zoom in' }).click();
    await page.waitForFunction(() => Number(document.querySelector('#charts .chart-card').dataset.xMax) - Number(document.querySelector('#charts .chart-card').dataset.xMin) < 0.1);
    await checkChartsShowLoaded('after the Zoom in button');
    assert.equal(fetched.length, 2, 'finer data once fetched is kept');
    const pixels = await chartPixels();
    for (const c of pixels) assert.ok(c.counts.reduce((a, b) => a + b, 0) > 50, `zoomed chart ${c.quantity}/${c.joint} drawn`);
    await shot(page.locator('.charts-panel'), 'zoomed-charts.png');
  } finally {
    page.off('request', onRequest);
  }
  await page.getByRole('button', { name: 'Reset zoom' }).click();
});

async function downloadText(click) {
  const [download] = await Promise.all([page.waitForEvent('download'), click()]);
  const path = join(ARTIFACTS, download.suggestedFilename());
  await download.saveAs(path);
  return { name: download.suggestedFilename(), path, buf: await readFile(path) };
}

test('exports: per-run metrics CSV with units; figure SVG and 2× PNG; comparison CSVs', { timeout: 30_000 }, async () => {
  await page.getByRole('button', { name: 'Reset zoom' }).click();
  const item = page.locator('#overlay-list .overlay-item').first();
  await item.locator('summary', { hasText: 'Export' }).click();
  const m = await downloadText(() => item.getByRole('button', { name: 'Metrics (CSV)' }).click());
  const text = m.buf.toString('utf8');
  assert.match(text, /^metric,unit,joint_1,joint_2\n/);
  assert.match(text, /\niae,rad·s,[-0-9.e]+,[-0-9.e]+\n/);
  assert.match(text, /\nsettling_time,s,/);

  // The whole grid as SVG: a vector figure with title, axis labels with units, ticks and the legend.
  const names = await page.$$eval('#overlay-list .ov-name', (els) => els.map((e) => e.textContent));
  await page.locator('#figure-menu summary').click();
  const svg = (await downloadText(() => page.getByRole('button', { name: 'All charts (SVG, vector)' }).click())).buf.toString('utf8');
  assert.match(svg, /^<svg xmlns="http:\/\/www.w3.org\/2000\/svg" width="(\d+)" height="(\d+)"/);
  const [, sw, sh] = svg.match(/width="(\d+)" height="(\d+)"/).map(Number);
  assert.equal((svg.match(/<g transform="translate\([0-9 ]+\)" data-chart=/g) ?? []).length, 8, 'eight charts');
  assert.ok(svg.includes(`>${names.join(' vs ')}</text>`), 'the figure is titled with the runs');
  for (const label of ['t [s]', 'q₁ [rad]', 'q̄₂ [rad]', 'τ₁ [N·m]', 's₂', 'Control torque τ₂ · joint 2']) assert.ok(svg.includes(`>${label}`), `SVG has the label ${label}`);
  for (const run of ['FoFtNTSM: q₁', 'FTSMC: τ₂', 'reference q_d₁']) assert.ok(svg.includes(`>${run}</text>`), `legend entry ${run}`);
  const lines = [...svg.matchAll(/<polyline fill="none" stroke="(#[0-9A-Fa-f]{6})"([^>]*) points="([^"]+)"/g)]
    .map((l) => [l[0], l[1], /stroke-dasharray=/.test(l[2]), l[3]]);
  assert.ok(lines.length >= 18, `series drawn as polylines: ${lines.length}`);
  // Okabe–Ito colours, and the second run is dashed so that the pair survives greyscale print.
  const colours = new Set(lines.map((l) => l[1].toUpperCase()));
  assert.ok(colours.has('#0072B2') && colours.has('#D55E00'), `Okabe–Ito blue and vermilion: ${[...colours]}`);
  assert.ok(lines.some((l) => l[1].toUpperCase() === '#D55E00' && l[2]), 'FTSMC dashed');
  assert.ok(lines.some((l) => l[1].toUpperCase() === '#0072B2' && !l[2]), 'FoFtNTSM solid');
  assert.ok(lines.every((l) => l[3].split(' ').length > 20), 'every polyline has its points');
  // PNG at twice the SVG's size.
  await page.locator('#figure-menu summary').click();
  const png = (await downloadText(() => page.getByRole('button', { name: 'All charts (PNG, 2×)' }).click())).buf;
  assert.equal(png.subarray(1, 4).toString('latin1'), 'PNG');
  assert.deepEqual([png.readUInt32BE(16), png.readUInt32BE(20)], [2 * sw, 2 * sh], 'PNG at 2×');
  // One chart alone, from its own button.
  const one = (await downloadText(() => page.getByRole('button', { name: 'Export “Tracking error q̄₁ · joint 1” as SVG' }).click())).buf.toString('utf8');
  assert.equal((one.match(/data-chart=/g) ?? []).length, 1);

  // The comparison's trajectories in long format with units, and its metrics side by side.
  await page.locator('#figure-menu summary').click();
  const cmp = (await downloadText(() => page.getByRole('button', { name: 'Comparison trajectories (CSV, long format)' }).click())).buf.toString('utf8');
  const rows = cmp.trim().split('\n');
  assert.match(rows[0], /^# foftsim comparison/);
  assert.match(rows[1], /^run,experiment_id,t \[s\],q1 \[rad\],q2 \[rad\],dq1 \[rad\/s\],dq2 \[rad\/s\],.*tau1 \[N·m\]/);
  assert.equal(rows.length, 2 + 2 * 2001, 'both runs at full resolution');
  const cell = (n) => (/[",]/.test(n) ? `"${n.replace(/"/g, '""')}"` : n);
  for (const n of names) assert.equal(rows.filter((r) => r.startsWith(`${cell(n)},`)).length, 2001, `rows of ${n}`);
  await page.locator('#figure-menu summary').click();
  const mcsv = (await downloadText(() => page.getByRole('button', { name: 'Comparison metrics (CSV)' }).click())).buf.toString('utf8');
  const mrows = mcsv.trim().split('\n');
  assert.equal(mrows[1], `metric,unit,joint,${names.map(cell).join(',')}`);
  const iae1 = mrows.find((r) => r.startsWith('iae,rad·s,1,'));
  assert.ok(iae1, 'IAE of joint 1 with its unit');
  const exps = await Promise.all(ids.map((id) => api(`/experiments/${id}`)));
  const byName = Object.fromEntries(exps.map((e) => [e.name, e]));
  const iaeCells = iae1.split(',').slice(-names.length).map(Number);
  names.forEach((n, k) => assert.equal(iaeCells[k], byName[n].metrics.iae[0], `IAE₁ of ${n}`));
});

test('an invalid field shows the service error next to it', { timeout: 30_000 }, async () => {
  const beta = page.getByLabel('β fractional order');
  await beta.fill('1.5');
  expected422 = 1;
  await page.getByRole('button', { name: 'Run', exact: true }).click();
  const field = page.locator('.field', { has: beta });
  const error = field.locator('.error');
  await error.waitFor({ state: 'visible', timeout: 10_000 });
  const text = (await error.textContent()).trim();
  assert.ok(text.length > 3, `error text next to β: "${text}"`);
  assert.equal(await beta.getAttribute('aria-invalid'), 'true');
  const described = await beta.getAttribute('aria-describedby');
  assert.ok(described.includes(await error.getAttribute('id')), 'the error describes the input');
  await shot(page.locator('.group-foftntsm'), 'invalid-beta.png');
  await beta.fill('0.9');
  assert.equal(await error.isVisible(), false, 'typing clears the error');

  // Compare is all or nothing: β = 1.5 makes the FoFtNTSM half invalid, so no run is left on the service, no run is
  // added to the page, and the error stays next to β (the summary names the field by its label).
  const before = (await api('/experiments?limit=100')).items.length;
  const runsBefore = await page.locator('#runs-list .run').count();
  await beta.fill('1.5');
  expected422 += 1;
  withdrawing = true;
  await page.getByRole('button', { name: 'Compare FoFtNTSM vs FTSMC' }).click();
  await error.waitFor({ state: 'visible', timeout: 10_000 });
  await page.waitForFunction(() => /Nothing was started/.test(document.querySelector('#form-summary').textContent), null, { timeout: 10_000 });
  await page.waitForTimeout(300);
  withdrawing = false;
  assert.equal((await api('/experiments?limit=100')).items.length, before, 'no experiment left on the service');
  assert.equal(await page.locator('#runs-list .run').count(), runsBefore, 'no run added to the page');
  assert.equal(await error.isVisible(), true, 'the error stays on screen');
  assert.match(await page.locator('#form-summary').textContent(), /β fractional order \(FoFtNTSM\): must be in \(0, 1\), got 1\.5/);

  // Messages speak the paper's symbols with rounded numbers.
  await beta.fill('0.995');
  await page.locator('.group-foftntsm').getByLabel('ω₂ reaching-law exponent').fill('1.2');
  expected422 += 1;
  await page.getByRole('button', { name: 'Run', exact: true }).click();
  const w2 = page.locator('.group-foftntsm .field', { has: page.getByLabel('ω₂ reaching-law exponent') }).locator('.error');
  await w2.waitFor({ state: 'visible', timeout: 10_000 });
  const w2text = await w2.textContent();
  assert.match(w2text, /ω₂·β must be < 1/, w2text);
  assert.match(w2text, /ω₂ must be < 1\.005\b/, w2text);
  assert.doesNotMatch(w2text, /omega|beta|1\.00502/, w2text);
  await page.getByRole('button', { name: 'Reset to defaults' }).click();

  // A decimal comma gets a message that says so, before anything is sent.
  await beta.fill('0,7');
  await page.getByRole('button', { name: 'Run', exact: true }).click();
  await error.waitFor({ state: 'visible', timeout: 5_000 });
  assert.match(await error.textContent(), /decimal point: 0\.7, not 0,7/);
  await page.getByRole('button', { name: 'Reset to defaults' }).click();

  // In a comparison each controller's errors land in its own group.
  await beta.fill('1.5');
  await openGroup('ftsmc');
  const gamma2 = page.locator('.group-ftsmc').getByLabel('γ₂ surface exponent');
  await gamma2.fill('0.5');
  expected422 += 2;
  await page.getByRole('button', { name: 'Compare FoFtNTSM vs FTSMC' }).click();
  await field.locator('.error').waitFor({ state: 'visible', timeout: 10_000 });
  const gField = page.locator('.group-ftsmc .field', { has: page.getByLabel('γ₂ surface exponent') });
  await gField.locator('.error').waitFor({ state: 'visible', timeout: 10_000 });
  assert.equal(await page.locator('.group-foftntsm .field.invalid').count(), 1, 'one FoFtNTSM field marked');
  assert.equal(await page.locator('.group-ftsmc .field.invalid').count(), 1, 'one FTSMC field marked');
  await shot(page.locator('.group-ftsmc'), 'invalid-gamma2.png');
  await page.getByRole('button', { name: 'Reset to defaults' }).click();
  assert.equal(await page.locator('.field.invalid').count(), 0);
});

test('a long run can be cancelled from its progress bar', { timeout: 60_000 }, async () => {
  await page.getByRole('button', { name: 'Reset to defaults' }).click();
  // Full-memory Grünwald–Letnikov over 200 000 steps takes long enough (O(n²)) to be caught running.
  await page.getByLabel('T simulated time').fill('200');
  await page.getByLabel('D^α method fractional operators').selectOption('exact');
  await page.getByLabel('Name label shown in lists and charts').fill('to be cancelled');
  await page.getByRole('button', { name: 'Run', exact: true }).click();
  const run = page.locator('#runs-list .run', { hasText: 'to be cancelled' });
  await run.waitFor();
  const id = await run.getAttribute('data-id');
  // Cancel a run the service reports as running (not one still queued), and one the page shows as running.
  let seen = {};
  for (let i = 0; i < 150 && !(seen.status === 'running' && seen.progress > 0); i++) {
    seen = await api(`/experiments/${id}`);
    if (!(seen.status === 'running' && seen.progress > 0)) await page.waitForTimeout(100);
  }
  assert.equal(seen.status, 'running', 'the long run is running before it is cancelled');
  assert.ok(seen.progress > 0, 'and has made progress');
  await page.waitForFunction((want) => document.querySelector(`#runs-list .run[data-id="${want}"]`)?.dataset.status === 'running', id, { timeout: 10_000 });
  await run.getByRole('button', { name: /^Cancel/ }).click();
  await page.waitForFunction(() => [...document.querySelectorAll('#runs-list .run')].some((r) => r.textContent.includes('to be cancelled') && r.dataset.status === 'cancelled'), null, { timeout: 30_000 });
  const exp = await api(`/experiments/${id}`);
  assert.equal(exp.status, 'cancelled');
  await shot(page.locator('.runs'), 'cancelled.png');
  await page.getByRole('button', { name: 'Reset to defaults' }).click();
});

test('runs you can tell apart: a permalink fills the form, names say what changed, differing parameters in symbols, history sort/search/multi-select', { timeout: 40_000 }, async () => {
  const first = await api(`/experiments/${ids[0]}`);
  await page.goto(`${base}/?names#/experiments/${ids[0]}`);
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '1', null, { timeout: 15_000 });
  // The permalink's spec is in the form.
  assert.equal(await page.getByLabel('T simulated time').inputValue(), String(first.spec.solver.duration));
  assert.equal(await page.getByLabel('Name label shown in lists and charts').inputValue(), first.name);
  assert.equal(await page.getByLabel('Controller used by “Run”').inputValue(), first.spec.controller.type);

  // "Edit a copy", change β, Run: the new run's name says what changed.
  await page.getByRole('button', { name: `Edit a copy of ${first.name}` }).click();
  await page.getByLabel('β fractional order').fill('0.7');
  await page.getByRole('button', { name: 'Run', exact: true }).click();
  const run = page.locator('#runs-list .run', { hasText: 'β = 0.7' });
  await run.waitFor({ timeout: 10_000 });
  const newId = await run.getAttribute('data-id');
  const made = await api(`/experiments/${newId}`);
  assert.equal(made.name, `${first.name} · β = 0.7`);
  assert.equal(made.spec.controller.beta, 0.7);
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '2', null, { timeout: 30_000 });

  // The overlay list and the metrics table name the differing parameter by its symbol.
  const diffs = await page.$$eval('#overlay-list .overlay-item [data-role="differs"]', (els) => els.map((e) => e.textContent));
  assert.deepEqual(diffs, ['β = 0.9', 'β = 0.7']);
  const paramRow = page.locator('#metrics tr.param');
  assert.equal(await paramRow.count(), 1);
  assert.deepEqual(await paramRow.first().locator('th, td').allTextContents(), ['β', '', '0.9', '0.7']);

  // History: search by name, sort by a column, show the differing parameters, overlay a multi-selection.
  await page.waitForFunction((id) => document.querySelector(`#history-body tr[data-id="${id}"]`), newId, { timeout: 10_000 });
  await page.getByLabel('Search').fill('β = 0.7');
  assert.deepEqual(await page.$$eval('#history-body tr', (rs) => rs.map((r) => r.dataset.id)), [newId]);
  await page.getByLabel('Search').fill('');
  await page.getByRole('button', { name: 'Name, controller' }).click();
  const names = await page.$$eval('#history-body tr .name a', (as) => as.map((a) => a.textContent.toLowerCase()));
  assert.deepEqual(names, [...names].sort(), 'sorted by name, ascending');
  assert.equal(await page.locator('th[data-sort="name"]').getAttribute('aria-sort'), 'ascending');
  await page.getByRole('button', { name: 'Name, controller' }).click();
  const desc = await page.$$eval('#history-body tr .name a', (as) => as.map((a) => a.textContent.toLowerCase()));
  assert.deepEqual(desc, [...names].reverse(), 'and descending');
  const params = await page.locator(`#history-body tr[data-id="${newId}"] td.params`).textContent();
  assert.match(params, /β = 0\.7/);
  await page.getByRole('button', { name: 'Created' }).click();
  for (const id of ids) await page.locator(`#history-body tr[data-id="${id}"] input.pick`).check();
  await page.getByRole('button', { name: 'Overlay selected (2)' }).click();
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '2', null, { timeout: 15_000 });
  const overlaid = await page.$$eval('#overlay-list .overlay-item', (els) => els.map((e) => e.dataset.id));
  assert.deepEqual(overlaid.sort(), [...ids].sort());
});

test('history: filters by status and controller, deletes an experiment', { timeout: 30_000 }, async () => {
  await page.locator('#filter-controller').selectOption('ftsmc');
  await page.waitForFunction(() => {
    const rows = [...document.querySelectorAll('#history-body tr')];
    return rows.length > 0 && rows.every((r) => r.querySelector('.ctl').textContent === 'FTSMC');
  }, null, { timeout: 10_000 });
  // The list for the first change (no filter) is held back 600 ms, so it answers after the second's: only the
  // newest refresh may be shown (an older answer arriving last used to replace it with every status).
  const unfiltered = (url) => url.pathname === '/experiments' && !url.searchParams.has('status');
  await page.route(unfiltered, async (route) => { await new Promise((r) => setTimeout(r, 600)); await route.continue(); });
  await page.locator('#filter-controller').selectOption('');
  await page.locator('#filter-status').selectOption('cancelled');
  const onlyCancelled = () => {
    const rows = [...document.querySelectorAll('#history-body tr')];
    return rows.length > 0 && rows.every((r) => r.dataset.status === 'cancelled');
  };
  await page.waitForFunction(onlyCancelled, null, { timeout: 10_000 });
  await page.waitForTimeout(900);
  await page.unroute(unfiltered);
  assert.ok(await page.evaluate(onlyCancelled), 'the held-back answer of the older filter did not replace the newer one');
  const row = page.locator('#history-body tr').first();
  const id = await row.getAttribute('data-id');
  page.once('dialog', (d) => d.accept());
  await row.getByRole('button', { name: /^Delete/ }).click();
  await page.waitForFunction((gone) => !document.querySelector(`#history-body tr[data-id="${gone}"]`), id, { timeout: 10_000 });
  const res = await fetch(`${base}/experiments/${id}`);
  assert.equal(res.status, 404, 'deleted on the service too');
  await page.locator('#filter-status').selectOption('');
});

test('a permalink opens the experiment; the page reads well on a phone', { timeout: 30_000 }, async () => {
  await page.goto(`${base}/#/experiments/${ids[0]}`);
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '1', null, { timeout: 15_000 });
  assert.equal(await page.locator('#overlay-list .overlay-item').count(), 1);
  await page.setViewportSize({ width: 390, height: 844 });
  await page.waitForTimeout(300);
  const overflow = await page.evaluate(() => document.documentElement.scrollWidth - document.documentElement.clientWidth);
  assert.ok(overflow <= 1, `no horizontal scrolling on a phone (overflow ${overflow}px)`);
  await shot(page, 'phone-top.png');
  // Wide tables scroll inside their panels; the action bar fits; a toast covers the top bar, not the charts.
  const fit = await page.evaluate(() => {
    const wrap = document.querySelector('#metrics .table-scroll');
    const actions = document.querySelector('#spec-form .actions').getBoundingClientRect();
    return { scrolls: getComputedStyle(wrap).overflowX, inner: wrap.scrollWidth, outer: wrap.clientWidth, actionsRight: actions.right,
      historyScrolls: getComputedStyle(document.querySelector('.history-panel .table-scroll')).overflowX };
  });
  assert.ok(['auto', 'scroll'].includes(fit.scrolls) && ['auto', 'scroll'].includes(fit.historyScrolls), `tables scroll in their panels: ${JSON.stringify(fit)}`);
  assert.ok(fit.actionsRight <= 390, `the Run/Compare/Reset bar is not cut off: ${fit.actionsRight}`);
  await page.evaluate(() => document.querySelector('.charts-panel').scrollIntoView());
  await page.getByRole('button', { name: 'Reset zoom' }).click();
  await page.evaluate(() => { document.querySelector('#toast').hidden = false; document.querySelector('#toast').textContent = 'A message'; });
  const [toastBottom, topbarBottom] = await page.evaluate(() => [document.querySelector('#toast').getBoundingClientRect().bottom, document.querySelector('.topbar').getBoundingClientRect().bottom]);
  assert.ok(toastBottom <= topbarBottom + 1, `the toast stays over the top bar (${toastBottom} ≤ ${topbarBottom})`);
  await shot(page, 'phone-charts.png');
  await page.setViewportSize({ width: 1440, height: 960 });
});

test('Scenario 2 (noise) comparison runs and draws', { timeout: 90_000 }, async () => {
  await page.goto(`${base}/`);
  await page.getByRole('button', { name: 'Paper Scenario 2 (noise)', exact: true }).click();
  await page.getByLabel('T simulated time').fill(DURATION);
  await openGroup('output');
  await page.getByLabel('t_tr start of the steady-state window').fill(TRANSIENT);
  // On a phone: after Compare the page shows the runs' progress (the form is above it in one column).
  await page.setViewportSize({ width: 390, height: 844 });
  await page.getByRole('button', { name: 'Compare FoFtNTSM vs FTSMC' }).click();
  await page.locator('#runs-list .run').nth(1).waitFor({ timeout: 15_000 });
  assert.equal(await page.evaluate(() => document.activeElement?.id), 'runs-h');
  const [runsTop, barBottom] = await page.evaluate(() => [document.querySelector('#runs-list').getBoundingClientRect().top, document.querySelector('.topbar').getBoundingClientRect().bottom]);
  assert.ok(runsTop >= barBottom - 1 && runsTop < 844 - 40, `the progress is in view on a phone (${runsTop}, bar ${barBottom})`);
  await shot(page, 'phone-progress.png');
  await page.setViewportSize({ width: 1440, height: 960 });
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '2', null, { timeout: 60_000 });
  const specs = await Promise.all((await page.$$eval('#overlay-list .overlay-item', (els) => els.map((e) => e.dataset.id)))
    .map(async (id) => (await api(`/experiments/${id}`)).spec));
  for (const spec of specs) assert.deepEqual(spec.noise, { position_std: [1e-3, 1e-3], velocity_std: [1e-2, 1e-2], seed: 1 });
  const pixels = await chartPixels();
  for (const c of pixels) assert.ok(c.counts.reduce((a, b) => a + b, 0) > 100, `noisy chart ${c.quantity}/${c.joint} drawn`);
  await page.evaluate(() => document.querySelector('.charts-panel').scrollIntoView());
  await shot(page.locator('.charts-panel'), 'scenario2-charts.png');
});

const axeViolations = () => axe(page);

test('accessibility: axe-core finds no serious or critical violation at desktop and phone sizes', { timeout: 40_000 }, async () => {
  await page.setViewportSize({ width: 1440, height: 960 });
  await page.goto(`${base}/?axe#/compare/${ids.join(',')}`);
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '2', null, { timeout: 15_000 });
  await page.waitForFunction(() => document.querySelectorAll('#history-body tr').length > 0, null, { timeout: 10_000 });
  assert.deepEqual(await axeViolations(), [], 'desktop');

  // Legends carry values without hovering; each chart has a text alternative with its key figures.
  await page.mouse.move(5, 5);
  const legends = await page.$$eval('#charts .chart-card', (cards) => cards.map((c) => [...c.querySelectorAll('.u-legend .u-series .u-value')].map((v) => v.textContent)));
  for (const l of legends) assert.ok(l.every((v) => /[0-9]/.test(v)), `legend values shown at rest: ${l}`);
  const exps = await Promise.all(ids.map((id) => api(`/experiments/${id}`)));
  const alt = await page.$$eval('#charts .chart-card', (cards) => cards.map((c) => {
    const d = document.getElementById(c.getAttribute('aria-describedby'));
    return { q: c.dataset.quantity, j: Number(c.dataset.joint), text: d?.querySelector('p')?.textContent ?? '',
      rows: [...(d?.querySelectorAll('tbody tr') ?? [])].map((r) => [...r.children].map((x) => x.textContent)) };
  }));
  for (const a of alt) {
    assert.match(a.text, /from t = 0 s to 2 s/, `text alternative of ${a.q}${a.j + 1}: ${a.text}`);
    assert.ok(a.rows.length >= 2, `a row per series on ${a.q}${a.j + 1}`);
    if (a.q === 'q_err') {
      for (const e of exps) {
        const row = a.rows.find((r) => r[0].startsWith(e.name.endsWith('FTSMC') ? 'FTSMC' : 'FoFtNTSM'));
        const ts = e.metrics.settling_time[a.j];
        assert.equal(row?.[4], ts === null ? 'never' : `${fmt(ts)} s`, `settling time of ${e.name} in the text alternative`);
      }
    }
  }
  // Repeated buttons say which run they act on.
  const names = await page.$$eval('#overlay-list button, #overlay-list summary', (els) => els.map((e) => e.getAttribute('aria-label') ?? e.textContent));
  assert.equal(new Set(names).size, names.length, `unique button names: ${names}`);
  for (const n of names) assert.match(n, /FoFtNTSM|FTSMC/, `names its run: ${n}`);

  // A field focused in the compose panel is not hidden by the sticky Run/Compare/Reset bar (scroll margins).
  await page.evaluate(() => { document.querySelector('.compose').scrollTop = 0; window.scrollTo(0, 0); });
  await openGroup('solver');
  await page.evaluate(() => { document.querySelector('.compose').scrollTop = 0; });
  await page.getByLabel('h control period and RK4 step').focus();
  const [fieldBottom, barTop] = await page.evaluate(() => [document.activeElement.closest('.field').getBoundingClientRect().bottom,
    document.querySelector('#spec-form .actions').getBoundingClientRect().top]);
  assert.ok(fieldBottom <= barTop, `the focused field (bottom ${fieldBottom}) is above the action bar (top ${barTop})`);
  await page.setViewportSize({ width: 390, height: 844 });
  await page.waitForTimeout(300);
  assert.deepEqual(await axeViolations(), [], 'phone');
  await page.setViewportSize({ width: 1440, height: 960 });
});

test('no console errors and no request left the origin', () => {
  assert.deepEqual(consoleErrors, []);
  assert.deepEqual(foreignRequests, []);
  assert.equal(expected422, 0, 'the 422 for β = 1.5 was seen');
});
