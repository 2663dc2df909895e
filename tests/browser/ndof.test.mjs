// The dashboard for n joints (issue 8) in a real browser, against the real service (scripts/test-browser.sh sets
// FOFTSIM_URL): the repository's UR5 URDF uploaded through the file input (POST /models) and picked; the form's robot
// section with a field per joint named after the model's joints, ranges and defaults as /openapi.json publishes them;
// one k₁ per joint; a short FoFtNTSM run; the charts per joint (4 quantities × 6 joints, named), a joint switched off
// and on again; the metrics per joint with the joint-limit row; the CSV and SVG exports with the per-joint columns
// and panels; a 422 on a per-joint field shown next to that field; the Panda's default locks taken from GET /models
// (shown, sent, run); axe-core clean; no console error and no request
// off the origin. With UPDATE_SCREENSHOTS=1 it writes docs/screenshot-ndof.png (the UR5 charts).

import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { copyFile, readFile } from 'node:fs/promises';
import { join } from 'node:path';
import { violationText } from '../../web/js/metrics.js';
import { rangeText } from '../../web/js/schema.js';
import { ARTIFACTS, axeViolations, launch, openWithModels, ROOT, serviceUrl } from './harness.mjs';

const QUANTITIES = ['q', 'q_err', 'tau', 's'];
const K1 = [31, 29, 27, 25, 23, 21];

let base;
let browser;
let page;
let expected422 = 0;
let schemas;
let model;
let joints;
let exp;

before(async () => {
  base = serviceUrl();
  schemas = (await (await fetch(`${base}/openapi.json`)).json()).components.schemas;
  browser = await launch(base, { ignore: (msg) => expected422 > 0 && /status of 422/.test(msg.text()) && expected422-- > 0 });
  page = browser.page;
  await openWithModels(page, base);
});

after(async () => {
  await browser?.close();
});

const cards = () => page.$$eval('#charts .chart-card', (cs) => cs.map((c) => ({ q: c.dataset.quantity, name: c.dataset.jointName,
  title: c.querySelector('.fig-title').textContent, series: c.querySelectorAll('.u-legend .u-series').length })));

async function downloadText(click) {
  const [download] = await Promise.all([page.waitForEvent('download'), click()]);
  const path = join(ARTIFACTS, download.suggestedFilename());
  await download.saveAs(path);
  return (await readFile(path)).toString('utf8');
}

test('an uploaded UR5 replaces the plant sections by a robot section with a field per joint', async () => {
  await page.setInputFiles('#model-file', join(ROOT, 'models', 'ur5.urdf'));
  await page.waitForFunction(() => document.querySelector('#model-status')?.textContent.startsWith('ur5:'));
  const id = await page.inputValue('#model-select');
  assert.match(id, /^[0-9a-f-]{36}$/, 'the uploaded model, not the built-in one, is picked');
  model = await (await fetch(`${base}/models/${id}`)).json();
  joints = model.summary.joints.map((j) => j.name);
  assert.equal(joints.length, 6);

  for (const g of ['plant', 'initial', 'reference', 'disturbance', 'noise']) assert.equal(await page.locator(`.group-${g}`).isHidden(), true, g);
  assert.equal(await page.locator('.group-robot').isVisible(), true);
  assert.match(await page.textContent('.group-robot > summary'), /ur5 \(6 joints\)/);
  // One q(0) per joint, named after the model's joints in q order.
  const names = await page.$$eval('.robot-initial [data-vector="/robot/initial_state/q"]', (is) => is.map((i) => i.dataset.jointName));
  assert.deepEqual(names, joints);
  const labels = await page.$$eval('.robot-initial .joint-field label .joint-name', (ls) => ls.map((l) => l.textContent));
  assert.deepEqual(labels.slice(0, 6), joints);
  // Defaults and ranges are those of the published schema.
  const gravity = schemas.RobotSpec.properties.gravity;
  assert.equal(await page.inputValue('#spec-form input[name="/robot/gravity/2"]'), String(gravity.default[2]));
  const hint = await page.locator('#spec-form [data-pointer="/robot/gravity/2"] .hint').textContent();
  assert.ok(hint.includes(rangeText(gravity.items)), hint);
  const qHint = await page.locator('#spec-form [data-pointer="/robot/initial_state/q/0"] .hint').textContent();
  assert.ok(qHint.includes(rangeText(schemas.RobotInitialState.properties.q.items)), qHint);
  // Torque limit per joint starts from the URDF's effort of each joint.
  await page.selectOption('[data-role="robot-torque-mode"]', 'each');
  const efforts = await page.$$eval('[data-vector="/robot/torque_limit"]', (is) => is.map((i) => Number(i.value)));
  assert.deepEqual(efforts, model.summary.joints.map((j) => j.effort));
  await page.selectOption('[data-role="robot-torque-mode"]', 'none');
  // A gain stays one value until it is expanded; expanded, each joint starts at that value.
  const k1 = page.locator('.per-joint[data-pointer="/robot/gains/k1"]').first();
  assert.equal(await k1.isHidden(), true);
  await page.getByRole('button', { name: 'k₁ per joint', exact: true }).click();
  assert.equal(await k1.isVisible(), true);
  const scalar = await page.inputValue('#spec-form .group-foftntsm input[name="/controller/k1"]');
  assert.deepEqual(await k1.locator('input').evaluateAll((is) => is.map((i) => i.value)), Array(6).fill(scalar));

  // Locking a joint takes it out of every per-joint field; what was typed for the other joints stays.
  await k1.locator('input').nth(0).fill('40');
  await page.selectOption('#spec-form select[name="/robot/reference/type"]', 'sinusoids');
  await page.fill('#spec-form input[name="/robot/reference/joints/0/0/amplitude"]', '0.2');
  await page.check('input[data-lock-joint="wrist_3_joint"]');
  assert.match(await page.textContent('.group-robot > summary'), /ur5 \(5 joints\)/);
  assert.deepEqual(await page.$$eval('.robot-initial [data-vector="/robot/initial_state/q"]', (is) => is.map((i) => i.dataset.jointName)), joints.slice(0, 5));
  assert.equal(await k1.locator('input').count(), 5);
  assert.equal(await k1.locator('input').first().inputValue(), '40');
  assert.equal(await page.locator('.robot-reference .joint-terms').count(), 5);
  assert.equal(await page.inputValue('#spec-form input[name="/robot/reference/joints/0/0/amplitude"]'), '0.2');
  await page.uncheck('input[data-lock-joint="wrist_3_joint"]');
  assert.equal(await k1.locator('input').count(), 6);
  assert.equal(await page.locator('.robot-reference .joint-terms').count(), 6);
  await page.selectOption('#spec-form select[name="/robot/reference/type"]', 'default');
});

test('FoFtNTSM with one k₁ per joint runs on the model and its charts show one panel per joint and quantity', { timeout: 30_000 }, async () => {
  const k1 = page.locator('.per-joint[data-pointer="/robot/gains/k1"]').first().locator('input');
  for (let j = 0; j < 6; j++) await k1.nth(j).fill(String(K1[j]));
  await page.fill('#spec-form input[name="/solver/duration"]', '1.5');
  await page.locator('.group-output > summary').click();
  await page.fill('#spec-form input[name="/metrics/transient_time"]', '1');
  await page.click('#run-btn');
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '1' && document.querySelectorAll('#charts .chart-card').length > 0,
    null, { timeout: 20_000 });
  const id = await page.$eval('#overlay-list .overlay-item', (li) => li.dataset.id);
  exp = await (await fetch(`${base}/experiments/${id}`)).json();
  assert.equal(exp.status, 'succeeded');
  assert.equal(exp.spec.model, model.id);
  assert.deepEqual(exp.spec.robot.gains.k1, K1);
  assert.equal(exp.spec.controller.type, 'foftntsm');
  assert.deepEqual(exp.metrics.joints, joints);

  const shown = await cards();
  assert.equal(shown.length, QUANTITIES.length * joints.length);
  for (const q of QUANTITIES) assert.deepEqual(shown.filter((c) => c.q === q).map((c) => c.name), joints, q);
  assert.match(shown[2].title, /^Position q₃ and q_d₃ · joint 3 elbow_joint$/);
  // One run per chart (plus the reference on the position charts, and t).
  assert.deepEqual([...new Set(shown.filter((c) => c.q === 'q').map((c) => c.series))], [3]);
  assert.deepEqual([...new Set(shown.filter((c) => c.q !== 'q').map((c) => c.series))], [2]);
  const chips = await page.$$eval('.joint-chips input[type=checkbox]', (is) => is.map((i) => [i.dataset.joint, i.checked]));
  assert.deepEqual(chips, joints.map((n) => [n, true]));
  // Small multiples: three to a row.
  const cols = await page.$eval('#charts .chart-grid', (g) => getComputedStyle(g).gridTemplateColumns.split(' ').length);
  assert.equal(cols, 3);
  // One run: its name is above the charts, each legend gives the symbol only.
  assert.deepEqual(await page.$$eval('#charts .chart-card[data-quantity="tau"] .u-legend .u-series:nth-child(2) .u-label', (ls) => ls.map((l) => l.textContent)),
    ['τ₁', 'τ₂', 'τ₃', 'τ₄', 'τ₅', 'τ₆']);
  await page.evaluate(() => { document.querySelector('#toast').hidden = true; document.querySelector('.topbar').style.position = 'static'; });
  await page.locator('.charts-panel').screenshot({ path: join(ARTIFACTS, 'ndof-charts.png') });
  await page.evaluate(() => { document.querySelector('.topbar').style.position = ''; });
  if (process.env.UPDATE_SCREENSHOTS === '1') await copyFile(join(ARTIFACTS, 'ndof-charts.png'), join(ROOT, 'docs', 'screenshot-ndof.png'));
});

test('a joint switched off in the selector loses its panels, and comes back', async () => {
  await page.uncheck('.joint-chips input[data-joint="elbow_joint"]');
  let shown = await cards();
  assert.equal(shown.length, QUANTITIES.length * 5);
  assert.ok(!shown.some((c) => c.name === 'elbow_joint'));
  assert.ok(!shown.some((c) => /elbow_joint/.test(c.title)));
  // The figure export is the grid on screen: 20 panels, titled with the joint names.
  await page.locator('#figure-menu summary').click();
  const svg = await downloadText(() => page.getByRole('button', { name: 'All charts (SVG, vector)' }).click());
  assert.equal((svg.match(/<g transform="translate\([^)]*\)" data-chart=/g) ?? []).length, 20);
  assert.ok(svg.includes('Tracking error q̄₆ · joint 6 wrist_3_joint'));
  assert.ok(!svg.includes('elbow_joint'));
  await page.check('.joint-chips input[data-joint="elbow_joint"]');
  shown = await cards();
  assert.equal(shown.length, QUANTITIES.length * 6);
  assert.deepEqual(shown.filter((c) => c.q === 'tau').map((c) => c.name), joints);
});

test('the metrics table has a row per joint with its name, the joint-limit row, and the CSVs have the per-joint columns', async () => {
  const iae = await page.$$eval('#metrics tr[data-metric="iae"]', (rs) => rs.map((r) => [r.dataset.jointName, Number(r.querySelector('td[data-value]').dataset.value)]));
  assert.deepEqual(iae, joints.map((n, j) => [n, exp.metrics.iae[j]]));
  const bounds = await page.$$eval('#metrics tr[data-metric="bound_total_joint"] td[data-value]', (ts) => ts.map((t) => Number(t.dataset.value)));
  assert.deepEqual(bounds, exp.metrics.fixed_time_bounds_per_joint.map((b) => b.total));
  const violation = await page.textContent('#metrics td[data-metric="joint_limit_violation"]');
  const v = exp.metrics.joint_limit_violation;
  if (v) assert.equal(violation, violationText(v)); else assert.equal(violation, 'none');
  assert.ok('joint_limit_violation' in exp.metrics);

  await page.locator('#figure-menu summary').click();
  const cmp = await downloadText(() => page.getByRole('button', { name: 'Comparison trajectories (CSV, long format)' }).click());
  const lines = cmp.split('\n');
  const run = await page.textContent('#overlay-list .ov-name');
  const want = `# joints of ${run} (${model.id}): ${joints.map((n, j) => `${j + 1} = ${n}`).join(', ')}`;
  assert.ok(lines.includes(want), lines.slice(0, 3).join('\n'));
  const header = lines.find((l) => l.startsWith('run,'));
  for (const k of ['q', 'q_err', 'tau', 's']) for (let j = 1; j <= 6; j++) assert.ok(header.includes(`,${k}${j} [`), `${k}${j}`);
  assert.ok(!header.includes(',q7 ['));

  const item = page.locator('#overlay-list .overlay-item').first();
  await item.locator('summary', { hasText: 'Export' }).click();
  const one = await downloadText(() => item.getByRole('button', { name: 'Metrics (CSV)' }).click());
  assert.equal(one.split('\n')[0], `metric,unit,${joints.map((n, j) => `joint_${j + 1} ${n}`).join(',')}`);
  assert.ok(one.includes(`\niae,rad·s,${exp.metrics.iae.join(',')}\n`));
  assert.ok(one.includes(`\nfixed_time_bounds_per_joint.t1,s,${exp.metrics.fixed_time_bounds_per_joint.map((b) => b.t1).join(',')}\n`));

  await page.locator('#figure-menu summary').click();
  const metrics = await downloadText(() => page.getByRole('button', { name: 'Comparison metrics (CSV)' }).click());
  for (const [j, n] of joints.entries()) assert.ok(metrics.includes(`\njoint_name,,${j + 1},${n}\n`), n);
  assert.ok(metrics.includes(`\nfixed_time_bounds_per_joint.total,s,3,${exp.metrics.fixed_time_bounds_per_joint[2].total}\n`));
  assert.match(metrics, /\njoint_limit_violation\.time,s,,/);
});

test('a 422 on a per-joint field is shown next to that field', async () => {
  const k1 = page.locator('.per-joint[data-pointer="/robot/gains/k1"]').first();
  await k1.locator('input').nth(3).fill('-1');
  expected422 = 1;
  await page.click('#run-btn');
  const field = page.locator('#spec-form .group-foftntsm div.field[data-pointer="/robot/gains/k1/3"]');
  await field.locator('.error:not([hidden])').waitFor();
  assert.match(await field.getAttribute('class'), /invalid/);
  assert.equal(await field.locator('.error').textContent(), 'must be in (0, 1000000], got -1');
  assert.equal(await field.locator('input').getAttribute('aria-invalid'), 'true');
  assert.equal(await page.locator('#spec-form .field.invalid').count(), 1, 'only that field is marked');
  assert.match(await page.textContent('#form-summary'), /k₁ wrist_1_joint: must be in \(0, 1000000\], got -1/);
  assert.equal(expected422, 0, 'the service answered 422');
  // A locked joint's value out of range: the service's message next to that joint's lock.
  await k1.locator('input').nth(3).fill('25');
  await page.check('input[data-lock-joint="wrist_3_joint"]');
  await page.fill('input[data-lock-value="wrist_3_joint"]', '500');
  expected422 = 1;
  await page.click('#run-btn');
  const lock = page.locator('.lock-row[data-joint="wrist_3_joint"]');
  await lock.locator('.error:not([hidden])').waitFor();
  assert.equal(await lock.locator('.error').textContent(), 'must be in [-100, 100], got 500');
  assert.equal(await page.locator('#spec-form .field.invalid, #spec-form .lock-row.invalid').count(), 1);
  await page.uncheck('input[data-lock-joint="wrist_3_joint"]');

  // q(0) is all or nothing: one given, the others are asked for before anything is sent.
  await k1.locator('input').nth(3).fill('25');
  await page.fill('#spec-form input[name="/robot/initial_state/q/0"]', '0.2');
  await page.click('#run-btn');
  const asked = await page.$$eval('#spec-form .robot-initial .field.invalid', (fs) => fs.map((f) => [f.dataset.pointer, f.querySelector('.error').textContent]));
  assert.deepEqual(asked, [1, 2, 3, 4, 5].map((j) => [`/robot/initial_state/q/${j}`, 'give q(0) of every joint, or leave all of them blank (the default)']));
  await page.fill('#spec-form input[name="/robot/initial_state/q/0"]', '');
});

/** Starts a short run through the API and waits for it to finish. */
async function runViaApi(spec) {
  const res = await fetch(`${base}/experiments`, { method: 'POST', headers: { 'content-type': 'application/json' },
    body: JSON.stringify({ solver: { duration: 0.3 }, ...spec }) });
  assert.equal(res.status, 202, await res.clone().text());
  const { id } = await res.json();
  for (let i = 0; i < 200; i++) {
    const e = await (await fetch(`${base}/experiments/${id}`)).json();
    if (e.status === 'succeeded') return e;
    assert.ok(!['failed', 'cancelled'].includes(e.status), JSON.stringify(e.error));
    await new Promise((r) => setTimeout(r, 50));
  }
  throw new Error(`run ${id} did not finish`);
}

test('runs on different models share the charts of the joints they have in common by name, or say they share none', { timeout: 30_000 }, async () => {
  // The Panda with its fingers free (9 joints) and with the service's default (fingers locked: 7 joints).
  const nine = await runViaApi({ name: 'panda 9', model: 'panda', robot: { locked: [] } });
  const seven = await runViaApi({ name: 'panda 7', model: 'panda' });
  assert.equal(nine.metrics.joints.length, 9);
  assert.equal(seven.metrics.joints.length, 7);
  await page.goto(`${base}/#/compare/${nine.id},${seven.id}`);
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '2' && document.querySelectorAll('#charts .chart-card').length > 0,
    null, { timeout: 20_000 });
  const shown = await cards();
  assert.equal(shown.length, 4 * 7);
  assert.deepEqual(shown.filter((c) => c.q === 's').map((c) => c.name), seven.metrics.joints);
  assert.deepEqual([...new Set(shown.filter((c) => c.q === 'tau').map((c) => c.series))], [3], 'both runs on every chart');
  assert.equal(await page.textContent('.joint-left'),
    'Showing the 7 joints all runs share by name; not on the charts: panda_finger_joint1, panda_finger_joint2.');
  // The metrics table lines the joints up by name: the fingers have values for the 9-joint run only.
  const finger = await page.$$eval('#metrics tr[data-metric="iae"][data-joint-name="panda_finger_joint1"] td.num', (ts) => ts.map((t) => t.dataset.value));
  assert.deepEqual(finger, [String(nine.metrics.iae[7]), '']);
  // The permalink loads the first run's spec into the form: its model and its (empty) list of locked joints.
  assert.equal(await page.inputValue('#model-select'), 'panda');
  assert.equal(await page.$$eval('.robot-initial [data-vector="/robot/initial_state/q"]', (is) => is.length), 9);

  // The paper arm and the UR5 have no joint in common.
  const paper = await runViaApi({ name: 'paper arm' });
  await page.goto(`${base}/#/compare/${paper.id},${exp.id}`);
  await page.waitForSelector('#charts .joint-mismatch');
  assert.match(await page.textContent('#charts .joint-mismatch'), /These runs share no joint by name/);
  assert.match(await page.textContent('#charts .joint-mismatch'), /paper arm: the paper arm \(joint 1, joint 2\)/);
  assert.equal(await page.locator('#charts .chart-card').count(), 0);
  await page.goto(`${base}/#/experiments/${exp.id}`);
  await page.waitForFunction(() => document.querySelectorAll('#charts .chart-card').length === 24, null, { timeout: 20_000 });
  // Its permalink loads its spec back: the uploaded model, k₁ expanded with the six values.
  await page.waitForFunction((id) => document.querySelector('#model-select')?.value === id, model.id);
  const k1 = page.locator('.per-joint[data-pointer="/robot/gains/k1"]').first();
  assert.equal(await k1.isVisible(), true);
  assert.deepEqual(await k1.locator('input').evaluateAll((is) => is.map((i) => Number(i.value))), K1);
});

test('the Panda\'s locked fingers come from GET /models: the form shows and sends the summary\'s locks', { timeout: 30_000 }, async () => {
  const { summary } = await (await fetch(`${base}/models/panda`)).json();
  assert.deepEqual(summary.locked, [{ joint: 'panda_finger_joint1', value: 0.02 }, { joint: 'panda_finger_joint2', value: 0.02 }]);
  const locks = () => page.$$eval('.lock-row', (rows) => rows.filter((r) => r.querySelector('input[type=checkbox]').checked)
    .map((r) => [r.dataset.joint, r.querySelector('input[data-lock-value]').value]));
  const qFields = () => page.$$eval('.robot-initial [data-vector="/robot/initial_state/q"]', (is) => is.length);
  // Whatever GET /models says is what the form shows: here one finger at 0.015 m (the response changed in flight).
  const patch = async (route) => {
    const res = await route.fetch();
    const body = await res.json();
    for (const m of body.items ?? [body]) if (m.id === 'panda') m.summary.locked = [{ joint: 'panda_finger_joint2', value: 0.015 }];
    await route.fulfill({ response: res, json: body });
  };
  const models = (url) => url.pathname === '/models' || url.pathname === '/models/panda';
  await page.route(models, patch);
  await page.goto(`${base}/`);
  await page.locator('#model-select option[value="panda"]').waitFor({ state: 'attached' });
  await page.selectOption('#model-select', 'panda');
  await page.locator('.group-robot:not([hidden])').waitFor();
  assert.deepEqual(await locks(), [['panda_finger_joint2', '0.015']]);
  assert.equal(await qFields(), 8);
  await page.unroute(models, patch);
  // The service's own summary: both fingers at 0.02 m, 7 joints; freeing one gives 8, ticking it again starts it at
  // its default value.
  await page.goto(`${base}/`);
  await page.locator('#model-select option[value="panda"]').waitFor({ state: 'attached' });
  await page.selectOption('#model-select', 'panda');
  await page.locator('.group-robot:not([hidden])').waitFor();
  assert.deepEqual(await locks(), summary.locked.map((l) => [l.joint, String(l.value)]));
  assert.equal(await qFields(), 7);
  assert.match(await page.textContent('.group-robot > summary'), /\(7 joints\)/);
  await page.uncheck('input[data-lock-joint="panda_finger_joint1"]');
  assert.equal(await qFields(), 8);
  await page.check('input[data-lock-joint="panda_finger_joint1"]');
  assert.equal(await page.inputValue('input[data-lock-value="panda_finger_joint1"]'), '0.02');
  // Run sends those locks, and the run has the 7 joints of the service's default.
  await page.fill('#spec-form input[name="/solver/duration"]', '0.2');
  const [req] = await Promise.all([
    page.waitForRequest((r) => r.method() === 'POST' && new URL(r.url()).pathname === '/experiments'),
    page.getByRole('button', { name: 'Run', exact: true }).click(),
  ]);
  const sent = req.postDataJSON();
  assert.equal(sent.model, 'panda');
  assert.deepEqual(sent.robot.locked, summary.locked);
  const res = await req.response();
  const created = await res.json();
  let e = created;
  for (let i = 0; i < 100 && !['succeeded', 'failed', 'cancelled'].includes(e.status); i++) {
    await new Promise((r) => setTimeout(r, 100));
    e = await (await fetch(`${base}/experiments/${created.id}`)).json();
  }
  assert.equal(e.status, 'succeeded', JSON.stringify(e.error));
  assert.equal(e.metrics.joints.length, 7);
});

test('the n-joint form and charts are accessible, nothing left the origin, and the paper arm comes back unchanged', async () => {
  assert.deepEqual(await axeViolations(page), []);
  await page.selectOption('#model-select', '');
  for (const g of ['plant', 'initial', 'reference', 'disturbance', 'noise']) assert.equal(await page.locator(`.group-${g}`).isHidden(), false, g);
  assert.equal(await page.locator('.group-robot').isHidden(), true);
  assert.equal(await page.locator('.per-joint-toggle:visible').count(), 0, 'no per-joint toggle on the paper arm');
  // A paper preset picks the paper arm.
  await page.selectOption('#model-select', 'ur5');
  assert.equal(await page.locator('.group-plant').isHidden(), true);
  await page.click('[data-preset="scenario2"]');
  assert.equal(await page.inputValue('#model-select'), '');
  assert.equal(await page.locator('.group-plant').isHidden(), false);
  assert.equal(await page.locator('.group-noise [data-role="noise-toggle"]').isChecked(), true);
  assert.deepEqual(browser.consoleErrors, []);
  assert.deepEqual(browser.foreignRequests, []);
});
