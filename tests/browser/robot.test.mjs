// The robot view (issue 8) in a real browser, against the real service (scripts/test-browser.sh sets FOFTSIM_URL):
// the UR5's URDF uploaded through the file input as a person would, FoFtNTSM run on it (POST /experiments) and opened by its permalink, its charts
// drawn, and the robot view: the canvas drawn (the arm's colour on it), the time slider moving the pose (the image
// changes and the readout follows), Play advancing time, the orbit buttons turning the view, the view following the
// charts' time cursor (hover a chart) and its slider moving every chart's cursor; axe-core clean; no
// console error and no request off the origin. UPDATE_SCREENSHOTS=1 writes docs/screenshot-robot.png.

import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { join } from 'node:path';
import { fmt } from '../../web/js/format.js';
import { frameAt } from '../../web/js/robot.js';
import { ARTIFACTS, axeViolations, launch, openWithModels, ROOT, serviceUrl } from './harness.mjs';

let base;
let browser;
let page;

before(async () => {
  base = serviceUrl();
  browser = await launch(base);
  page = browser.page;
  await openWithModels(page, base);
});

after(async () => {
  await browser?.close();
});

/** The canvas as an image (data URL) and how many of its pixels have the arm's colour (#0072B2) or any colour. */
async function canvasState() {
  return page.evaluate(() => {
    const c = document.querySelector('#robot-view canvas');
    const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
    let arm = 0;
    let drawn = 0;
    for (let i = 0; i < d.length; i += 4) {
      if (d[i + 3] > 0) drawn += 1;
      if (Math.abs(d[i] - 0x00) < 24 && Math.abs(d[i + 1] - 0x72) < 24 && Math.abs(d[i + 2] - 0xb2) < 24 && d[i + 3] > 200) arm += 1;
    }
    return { url: c.toDataURL(), arm, drawn, frame: Number(document.querySelector('#robot-view').dataset.frame) };
  });
}

test('a URDF uploaded, FoFtNTSM run on it, its charts and the robot view drawn and animated', { timeout: 60_000 }, async () => {
  await page.setInputFiles('#model-file', join(ROOT, 'models', 'ur5.urdf'));
  await page.waitForFunction(() => document.querySelector('#model-status')?.textContent.startsWith('ur5:'));
  const id = await page.inputValue('#model-select');
  assert.match(id, /^[0-9a-f-]{36}$/, 'the uploaded model is selected');
  // FoFtNTSM on it, submitted as the API's client would (the form's n-joint fields are their own test), then opened
  // by its permalink, as a person following a link would.
  const created = await (await fetch(`${base}/experiments`, { method: 'POST', headers: { 'content-type': 'application/json' },
    body: JSON.stringify({ name: 'UR5 robot view', model: id, solver: { duration: 2 } }) })).json();
  let exp = created;
  for (let i = 0; i < 300 && !['succeeded', 'failed', 'cancelled'].includes(exp.status); i++) {
    await new Promise((r) => setTimeout(r, 100));
    exp = await (await fetch(`${base}/experiments/${created.id}`)).json();
  }
  assert.equal(exp.status, 'succeeded', JSON.stringify(exp.error));
  assert.equal(exp.spec.model, id, 'the run is on the uploaded model');
  assert.equal(exp.spec.controller.type, 'foftntsm');
  const run = { id: exp.id };
  await page.evaluate((h) => { location.hash = h; }, `#/experiments/${exp.id}`);

  // Its charts are drawn.
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '1', null, { timeout: 15_000 });
  assert.ok(await page.locator('#charts canvas').count() > 0, 'the charts draw');

  // The robot view: heading, caption with the model, the canvas drawn with the arm.
  await page.waitForFunction(() => document.querySelector('#robot-view')?.dataset.ready === 'true', null, { timeout: 15_000 });
  assert.equal(await page.locator('#robot-view').isVisible(), true);
  await page.getByRole('heading', { name: 'Robot' }).waitFor();
  const poses = await (await fetch(`${base}/experiments/${run.id}/poses?max_points=300`)).json();
  assert.match(await page.textContent('#robot-view .robot-caption'), new RegExp(`model ${id}, ${poses.links.length} points, ${poses.t.length} poses over 2 s`));
  const first = await canvasState();
  assert.equal(first.frame, 0);
  assert.ok(first.arm > 300, `the arm is drawn in its colour (${first.arm} pixels)`);
  assert.ok(first.drawn > 3000, `the grid, axes and arm are drawn (${first.drawn} pixels)`);
  assert.match(await page.getAttribute('#robot-view canvas', 'aria-label'), /^The arm at t = 0 s: tool0 at \(/);

  // The slider moves the pose: the last frame draws another image, and the readout shows its time.
  const slider = page.getByLabel('Time', { exact: true });
  await slider.fill(String(poses.t.length - 1));
  const end = await canvasState();
  assert.equal(end.frame, poses.t.length - 1);
  assert.notEqual(end.url, first.url, 'the drawing changes with the time');
  assert.match(await page.textContent('#robot-view .robot-time'), /^t = 2 s \/ 2 s$/);
  assert.equal(await slider.getAttribute('aria-valuetext'), 't = 2 s of 2 s');

  // Play advances time (×1: about 0.5 s of the run in 0.5 s), Pause stops it.
  await slider.fill('0');
  await page.getByRole('button', { name: 'Play' }).click();
  await page.waitForTimeout(600);
  await page.getByRole('button', { name: 'Pause' }).click();
  const played = await canvasState();
  const t = poses.t[played.frame];
  assert.ok(t > 0.2 && t < 1.5, `play advanced to t = ${t} s`);
  await page.waitForTimeout(200);
  assert.equal((await canvasState()).frame, played.frame, 'paused');

  // Orbit turns the view; Reset view brings the first one back.
  await slider.fill('0');
  await page.getByRole('button', { name: 'Orbit right' }).click();
  assert.notEqual((await canvasState()).url, first.url, 'the view turns');
  await page.getByRole('button', { name: 'Reset view' }).click();
  assert.equal((await canvasState()).url, first.url, 'reset view');

  // The robot view follows the charts' time cursor: hovering a chart at 3/4 of its width shows the pose at that time.
  const over = page.locator('#charts .chart-card .u-over').first();
  await over.scrollIntoViewIfNeeded();
  const box = await over.boundingBox();
  const card = await page.$eval('#charts .chart-card', (c) => ({ min: Number(c.dataset.xMin), max: Number(c.dataset.xMax) }));
  const expectedT = card.min + 0.75 * (card.max - card.min);
  await page.mouse.move(box.x + 0.75 * box.width, box.y + box.height / 2);
  await page.waitForFunction(([want, tol]) => Math.abs(Number(document.querySelector('#charts').dataset.cursorT) - want) < tol,
    [expectedT, 0.02 * (card.max - card.min)]);
  const hovered = Number(await page.getAttribute('#charts', 'data-cursor-t'));
  const followed = await canvasState();
  assert.equal(followed.frame, frameAt(poses.t, hovered), 'the robot view shows the pose at the cursor\'s time');
  assert.equal(await page.textContent('#robot-view .robot-time'), `t = ${fmt(poses.t[followed.frame])} s / 2 s`);
  // Moving along the chart moves the arm.
  await page.mouse.move(box.x + 0.25 * box.width, box.y + box.height / 2);
  await page.waitForFunction((t) => Number(document.querySelector('#charts').dataset.cursorT) !== t, hovered);
  const earlier = await canvasState();
  assert.ok(earlier.frame < followed.frame, `hovering earlier goes back in time (${earlier.frame} < ${followed.frame})`);
  assert.notEqual(earlier.url, followed.url);
  // And the robot view's slider moves every chart's cursor to its time.
  await page.mouse.move(0, 0);
  const k = Math.round(poses.t.length * 0.4);
  await slider.fill(String(k));
  assert.equal(Number(await page.getAttribute('#charts', 'data-cursor-t')), poses.t[k]);
  const lines = await page.$$eval('#charts .chart-card', (cs) => cs.map((c) => {
    const over = c.querySelector('.u-over').getBoundingClientRect();
    const line = c.querySelector('.u-cursor-x').getBoundingClientRect();
    return { at: (line.left - over.left) / over.width, min: Number(c.dataset.xMin), max: Number(c.dataset.xMax) };
  }));
  assert.ok(lines.length >= 4, `${lines.length} charts`);
  for (const l of lines) {
    const want = (poses.t[k] - l.min) / (l.max - l.min);
    assert.ok(Math.abs(l.at - want) < 0.01, `a chart's cursor line at ${l.at} of its width, expected ${want}`);
  }

  await page.evaluate(() => { document.querySelector('#toast').hidden = true; document.querySelector('.topbar').style.position = 'static'; });
  await slider.fill(String(Math.round(poses.t.length * 0.6)));
  const view = page.locator('#robot-view');
  await view.screenshot({ path: join(ARTIFACTS, 'robot-view.png') });
  if (process.env.UPDATE_SCREENSHOTS === '1') await view.screenshot({ path: join(ROOT, 'docs', 'screenshot-robot.png') });
  await page.evaluate(() => { document.querySelector('.topbar').style.position = ''; });
});

test('the robot view is accessible and nothing left the origin', async () => {
  assert.deepEqual(await axeViolations(page), []);
  assert.deepEqual(browser.consoleErrors, []);
  assert.deepEqual(browser.foreignRequests, []);
});
