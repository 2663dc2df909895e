// The dashboard's model picker (issue 8) in a real browser, against the real service (scripts/test-browser.sh sets
// FOFTSIM_URL): the built-in models listed after the paper arm, a built-in model's joint table, a URDF file uploaded
// as a person would (the file input) and its joint table read against GET /models/{id}, a bad URDF refused with the
// element and line shown; axe-core clean; no console error and no request off the origin.

import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { mkdtemp, rm, writeFile } from 'node:fs/promises';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { jointRows } from '../../web/js/models.js';
import { axeViolations, launch, openWithModels, serviceUrl } from './harness.mjs';

let base;
let browser;
let page;
let dir;
let expected422 = 0;

const TWO_LINK = `<?xml version="1.0"?>
<robot name="browser_arm">
  <link name="base"/>
  <link name="l1"><inertial><mass value="1.5"/><inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/></inertial></link>
  <link name="l2"><inertial><mass value="0.5"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.001"/></inertial></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="40" velocity="3"/></joint>
  <joint name="slide" type="prismatic"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.25" effort="100" velocity="0.5"/></joint>
</robot>
`;

before(async () => {
  base = serviceUrl();
  dir = await mkdtemp(join(tmpdir(), 'foftsim-urdf-'));
  browser = await launch(base, { ignore: (msg) => expected422 > 0 && /status of 422/.test(msg.text()) && expected422-- > 0 });
  page = browser.page;
  await openWithModels(page, base);
});

after(async () => {
  await browser?.close();
  if (dir) await rm(dir, { recursive: true, force: true });
});

async function tableText() {
  return page.$$eval('#model-joints tbody tr', (rows) => rows.map((r) => [...r.cells].map((c) => c.textContent)));
}

test('the paper arm is the default, the built-ins follow, and a built-in shows its joints', async () => {
  const options = await page.$$eval('#model-select option', (os) => os.map((o) => o.value));
  assert.deepEqual(options.slice(0, 5), ['', 'double_pendulum', 'ur5', 'panda', 'paper_arm']);
  assert.equal(await page.inputValue('#model-select'), '');
  assert.equal(await page.locator('#model-joints').isHidden(), true);
  await page.selectOption('#model-select', 'ur5');
  await page.locator('#model-joints table').waitFor();
  const res = await fetch(`${base}/models/ur5`);
  const ur5 = await res.json();
  const rows = await tableText();
  assert.deepEqual(rows, jointRows(ur5));
  assert.equal(rows.length, 6);
  assert.equal(rows[0][1], 'shoulder_pan_joint');
  assert.match(await page.textContent('#model-status'), /ur5: 6 actuated joints/);
  await page.selectOption('#model-select', '');
  assert.equal(await page.locator('#model-joints').isHidden(), true);
});

test('uploading a URDF file adds the model, selects it and shows its joints with limits and masses', async () => {
  const file = join(dir, 'my_arm.urdf');
  await writeFile(file, TWO_LINK);
  await page.setInputFiles('#model-file', file);
  await page.waitForFunction(() => document.querySelector('#model-status')?.textContent.startsWith('my_arm:'));
  const id = await page.inputValue('#model-select');
  assert.match(id, /^[0-9a-f-]{36}$/);
  const model = await (await fetch(`${base}/models/${id}`)).json();
  assert.equal(model.name, 'my_arm');
  const rows = await tableText();
  assert.deepEqual(rows, jointRows(model));
  assert.deepEqual(rows.map((r) => r.slice(0, 3)), [['1', 'shoulder', 'revolute'], ['2', 'slide', 'prismatic']]);
  assert.equal(rows[0][3], '-1.5 rad');
  assert.equal(rows[1][4], '0.25 m');
  assert.equal(rows[0][5], '40');
  assert.equal(rows[0][7], '1.5');
  assert.match(await page.textContent('#model-status'), /2 actuated joints, 0 fixed, 3 links, total mass 2 kg/);
  const label = await page.textContent(`#model-select option[value="${id}"]`);
  assert.match(label, /my_arm \(uploaded, 2 joints\)/);
});

test('a bad URDF is refused with the element and its line', async () => {
  const file = join(dir, 'bad.urdf');
  await writeFile(file, TWO_LINK.replace('type="prismatic"', 'type="ball"'));
  const before = await page.inputValue('#model-select');
  expected422 = 1;
  await page.setInputFiles('#model-file', file);
  await page.waitForFunction(() => document.querySelector('#model-status')?.textContent.startsWith('The URDF was refused'));
  const status = await page.textContent('#model-status');
  assert.match(status, /<joint name="slide"> \(line 8\).*unknown joint type "ball"/);
  assert.equal(await page.inputValue('#model-select'), before, 'the choice is kept');
});

test('the picker is accessible and nothing left the origin', async () => {
  assert.deepEqual(await axeViolations(page), []);
  assert.deepEqual(browser.consoleErrors, []);
  assert.deepEqual(browser.foreignRequests, []);
});
