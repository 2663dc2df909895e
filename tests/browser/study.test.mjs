// The dashboard's study mode in a real browser (issue 9), against the real service (scripts/test-browser.sh sets
// FOFTSIM_URL): the renderers first, on known inputs (band plot, box plot, heatmap, the comparison in words, the
// composer's body), then a small Monte Carlo composed as a person would (the Scenario 2 study preset, 10 seeds × 2
// controllers, T = 2 s), watched to the end, its bands, comparison, runs table and CSV read against the API; axe-core
// clean; no console error and no request off the origin. On a URDF model, "vary" offers the robot section's fields
// (a per-joint gain varied over the robot's noise seeds, end to end).

import { after, before, test } from 'node:test';
import assert from 'node:assert/strict';
import { readFile } from 'node:fs/promises';
import { join } from 'node:path';
import { fmt } from '../../web/js/format.js';
import { ARTIFACTS, axeViolations, launch, openWithModels, serviceUrl } from './harness.mjs';

let base;
let browser;
let page;
let expected422 = 0;

before(async () => {
  base = serviceUrl();
  // The one error caused on purpose: a study the service refuses (422), which Chromium logs as a failed load.
  browser = await launch(base, { ignore: (msg) => expected422 > 0 && /status of 422/.test(msg.text()) && expected422-- > 0 });
  page = browser.page;
  await page.goto(`${base}/`);
  await page.getByRole('heading', { name: 'Compose an experiment' }).waitFor();
});

after(async () => {
  await browser?.close();
});

async function api(path) {
  const res = await fetch(`${base}${path}`, { headers: { accept: 'application/json' } });
  assert.equal(res.status, 200, `GET ${path}`);
  return res.json();
}

test('the comparison in words and numbers, rounded to its interval', async () => {
  const out = await page.evaluate(async () => {
    const { comparisonSentence, roundTo } = await import('/js/study.js');
    const c = { cell: 0, a: 'foftntsm', b: 'ftsmc', metric: 'settling_time', joint: 1, n_pairs: 1000, mean_difference: -0.2612,
      ci95: [-0.27, -0.25], a_better: 0.973, b_better: 0.02, ties: 0.007, wilcoxon_p: 3.2e-150 };
    return {
      a: comparisonSentence(c, 's'),
      // The other way round: FTSMC better in more pairs, so it is the subject and the difference is FTSMC − FoFtNTSM.
      b: comparisonSentence({ ...c, metric: 'control_hf_rms', mean_difference: 0.41, ci95: [0.3, 0.52], a_better: 0.1, b_better: 0.9, wilcoxon_p: 0.0123 }, 'N·m'),
      none: comparisonSentence({ ...c, n_pairs: 0 }),
      r: [roundTo(-0.26123, 0.0089), roundTo(12.3456, 0.5), roundTo(0.5, 0)],
    };
  });
  assert.equal(out.a, 'FoFtNTSM settles faster than FTSMC in 97.3 % of 1,000 paired runs; mean difference −0.26 s [−0.27, −0.25]; Wilcoxon p = 3.2e-150');
  assert.equal(out.b, 'FTSMC chatters less (HF rms of τ) than FoFtNTSM in 90.0 % of 1,000 paired runs; mean difference −0.4 N·m [−0.5, −0.3]; Wilcoxon p = 0.0123');
  assert.match(out.none, /no pair has both values/);
  assert.deepEqual(out.r, ['−0.261', '12.3', '0.5']);
});

test('band plot: median line, p25–p75 and p5–p95 fills per variant; the SVG figure carries the bands', async () => {
  const res = await page.evaluate(async () => {
    const { BandGrid } = await import('/js/study-charts.js');
    const { figureSvg } = await import('/js/figure.js');
    const root = document.createElement('div');
    root.style.width = '1000px';
    root.id = 'band-test';
    document.body.append(root);
    const B = 40;
    const t = Array.from({ length: B }, (_, i) => (i + 0.5) * 0.05);
    // Constant bands, so the pixels between them are known: p5 = 1, p25 = 2, p50 = 3, p75 = 4, p95 = 5 (τ, linear).
    const flat = (v) => t.map(() => v);
    const joint = { p5: flat(1), p25: flat(2), p50: flat(3), p75: flat(4), p95: flat(5) };
    const data = { t, n: 10, joints: [joint, joint] };
    const grid = new BandGrid(root);
    grid.set({ abs_q_err: [{ variant: 'foftntsm', index: 0, n: 10, data }], tau: [{ variant: 'foftntsm', index: 0, n: 10, data }] });
    await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
    const u = grid.charts[2]; // τ₁
    const px = (v) => Math.round(u.valToPos(v, 'y', true));
    const x = Math.round(u.valToPos(t[B >> 1], 'x', true));
    const ctx = u.ctx;
    const at = (y) => [...ctx.getImageData(x, y, 1, 1).data];
    const fig = figureSvg(grid, [2], { title: 'test' });
    const legend = [...u.root.querySelectorAll('.u-legend .u-series')].filter((r) => !r.hidden).map((r) => r.textContent);
    const out = {
      charts: grid.charts.length, bands: u.bands.length, series: u.series.length,
      inner: at(px(3.5)), outer: at(px(4.5)), outside: at(px(5.6)), median: at(px(3)),
      polygons: (fig.svg.match(/<polygon /g) ?? []).length, legendSvg: (fig.svg.match(/median \(n = 10\)/g) ?? []).length,
      legend, alt: grid.cards[2].summary.textContent,
    };
    grid.destroy();
    root.remove();
    return out;
  });
  assert.equal(res.charts, 4, '|q̄| and τ for two joints');
  assert.equal(res.bands, 2, 'p25–p75 and p5–p95');
  assert.equal(res.series, 6, 't and five percentiles');
  // RGBA of the (transparent) canvas: #0072B2 at alpha 0.12 over p5–p95, 1 − 0.72·0.88 ≈ 0.37 over p25–p75 (both
  // fills), nothing outside, opaque on the median.
  const blue = ([r, g, b]) => r < 20 && g > 90 && g < 130 && b > 160;
  assert.ok(blue(res.inner) && Math.abs(res.inner[3] - 0.366 * 255) < 8, `inner fill ${res.inner}`);
  assert.ok(blue(res.outer) && Math.abs(res.outer[3] - 0.12 * 255) < 6, `outer fill ${res.outer}`);
  assert.equal(res.outside[3], 0, `nothing outside the bands: ${res.outside}`);
  assert.ok(blue(res.median) && res.median[3] > 200, `median line in the variant's colour: ${res.median}`);
  assert.equal(res.polygons, 2, 'the SVG figure fills both bands');
  assert.equal(res.legendSvg, 1, 'the SVG legend lists the median only');
  assert.equal(res.legend.length, 2, `legend: t and the median (${res.legend})`);
  assert.match(res.alt, /FoFtNTSM \(n = 10\).*3 N·m \[1, 5\]/, res.alt);
});

test('box plot and heatmap put the percentiles where they belong', async () => {
  const res = await page.evaluate(async () => {
    const { boxPlotSvg, heatmapTable } = await import('/js/study-charts.js');
    const s = { n: 10, n_valid: 10, mean: 3.2, p5: 1, p25: 2, median: 3, p75: 4, p95: 9, min: 0.5, max: 10 };
    const svg = boxPlotSvg([{ label: 'FoFtNTSM', variant: 'foftntsm', index: 0, s }, { label: 'FTSMC', variant: 'ftsmc', index: 1, s: { ...s, n_valid: 0 } }], { title: 'x', unit: 's' });
    const doc = new DOMParser().parseFromString(svg, 'image/svg+xml');
    const rect = doc.querySelector('rect');
    const lines = [...doc.querySelectorAll('line[stroke="#0072B2"]')].map((l) => Number(l.getAttribute('x1')));
    const table = heatmapTable({ rowLabel: 'm₁', colLabel: 'm₂', rows: [0.8, 1.2], cols: [0.8, 1, 1.2], value: (r, c) => (r === 1 && c === 2 ? null : r * 3 + c), caption: 'c' });
    document.body.append(table);
    const cells = [...table.querySelectorAll('tbody td')].map((td) => ({ text: td.textContent, bg: getComputedStyle(td).backgroundColor, ink: getComputedStyle(td).color }));
    table.remove();
    return { x: Number(rect.getAttribute('x')), w: Number(rect.getAttribute('width')), lines, text: doc.documentElement.textContent, cells };
  });
  // lines: the whisker (p5 → p95), its two caps, the median.
  const [whisker, cap5, cap95, median] = res.lines;
  assert.ok(cap5 === whisker && cap95 > median && median > res.x && res.x + res.w < cap95, JSON.stringify(res));
  const scale = (cap95 - cap5) / (9 - 1);
  assert.ok(Math.abs(res.x - (cap5 + scale)) < 0.2 && Math.abs(res.w - 2 * scale) < 0.2 && Math.abs(median - (cap5 + 2 * scale)) < 0.2, 'linear positions');
  assert.match(res.text, /no value \(10 runs\)/);
  assert.deepEqual(res.cells.map((c) => c.text), ['0', '1', '2', '3', '4', '—']);
  const lum = (rgb) => rgb.match(/\d+/g).slice(0, 3).reduce((a, b) => a + Number(b), 0);
  assert.ok(lum(res.cells[0].bg) > lum(res.cells[2].bg) && lum(res.cells[2].bg) > lum(res.cells[4].bg), 'darker is higher');
  assert.equal(res.cells[0].ink, 'rgb(0, 0, 0)');
  assert.equal(res.cells[4].ink, 'rgb(255, 255, 255)');
});

test('study mode: vary controls next to the fields, presets, run count, local errors next to the axis', async () => {
  assert.equal(await page.locator('button.vary').first().isVisible(), false, 'no vary control in experiment mode');
  await page.getByLabel('Study (sweep, Monte Carlo)').check();
  await page.getByRole('heading', { name: 'Compose a study' }).waitFor();
  await page.getByRole('button', { name: 'mass mismatch ±20 % × 100 seeds', exact: true }).click();
  assert.equal((await page.locator('#study-count').textContent()).split(' (')[0], '1,800 runs = 9 cells × 2 controllers × 100 replicates');
  assert.deepEqual(await page.$$eval('button.vary[aria-pressed=true]', (b) => b.map((x) => x.dataset.varyKey)), ['/plant/actual_scale/m1', '/plant/actual_scale/m2']);
  await page.getByRole('button', { name: 'Paper Scenario 2, 1000 noise seeds, FoFtNTSM vs FTSMC', exact: true }).click();
  assert.equal((await page.locator('#study-count').textContent()).split(' (')[0], '2,000 runs = 1 cell × 2 controllers × 1000 replicates');
  assert.equal(await page.getByLabel('Add Gaussian noise').isChecked(), true, 'Scenario 2: noise on');
  // β from the form itself: its vary control adds an axis with values around the form's value.
  await page.getByRole('button', { name: 'Vary β (FoFtNTSM)' }).click();
  assert.equal(await page.getByLabel('values of β (FoFtNTSM)').inputValue(), '0.72, 0.9, 1.08');
  await page.getByLabel('values of β (FoFtNTSM)').fill('0.8, 0.9');
  assert.equal((await page.locator('#study-count').textContent()).split(' (')[0], '4,000 runs = 2 cells × 2 controllers × 1000 replicates');
  // A distribution needs a random or Latin hypercube design: the count is then samples × controllers × replicates.
  await page.getByLabel('Distribution of β (FoFtNTSM)').selectOption('log_uniform');
  assert.match(await page.locator('#study-count').textContent(), /^A grid needs a list/);
  await page.getByLabel('design', { exact: true }).selectOption('latin_hypercube');
  await page.getByLabel('samples', { exact: true }).fill('7');
  assert.equal((await page.locator('#study-count').textContent()).split(' (')[0], '14,000 runs = 7 cells × 2 controllers × 1000 replicates');
  assert.equal(await page.getByLabel('a of β (FoFtNTSM)').inputValue(), '0.72');
  await page.getByLabel('design', { exact: true }).selectOption('grid');
  await page.getByLabel('Distribution of β (FoFtNTSM)').selectOption('values');
  // β is a FoFtNTSM gain: with FTSMC compared too the composer says so next to the axis, and nothing is sent.
  let posted = 0;
  const count = (req) => { if (req.method() === 'POST') posted += 1; };
  page.on('request', count);
  await page.getByRole('button', { name: 'Run study' }).click();
  await page.locator('fieldset.axis.invalid .error').waitFor();
  assert.match(await page.locator('fieldset.axis .error').textContent(), /β is a gain of FoFtNTSM only/);
  // The composer's body is the documented StudySpec: read it from a second composer on the same form values.
  const body = await page.evaluate(async () => {
    const { loadSpecSchema } = await import('/js/schema.js');
    const { SpecForm } = await import('/js/spec-form.js');
    const { StudyComposer, STUDY_PRESETS } = await import('/js/study-form.js');
    const holder = document.createElement('div');
    const f = document.createElement('div');
    const st = document.createElement('div');
    holder.append(f, st);
    const form = new SpecForm(f, await loadSpecSchema());
    const c = new StudyComposer(form, st);
    c.applyPreset(STUDY_PRESETS.mass_mismatch);
    return c.read().spec;
  });
  page.off('request', count);
  assert.equal(posted, 0, 'no request for a study the composer refuses');
  assert.deepEqual(body.axes, [{ pointer: '/plant/actual_scale/m1', values: [0.8, 1, 1.2] }, { pointer: '/plant/actual_scale/m2', values: [0.8, 1, 1.2] }]);
  assert.deepEqual(body.design, { kind: 'grid' });
  assert.deepEqual(body.replicates, { count: 100, pointer: '/noise/seed', base_seed: 1 });
  assert.deepEqual(body.variants.map((v) => [v.name, v.set['/controller'].type]), [['foftntsm', 'foftntsm'], ['ftsmc', 'ftsmc']]);
  assert.equal(body.variants[1].set['/controller'].gamma1, 2, 'each variant carries its own gains from the form');
  assert.ok(body.base.noise && body.base.noise.position_std[0] === 0.001, 'Scenario 2 noise in the base');
  await page.getByRole('button', { name: 'Stop varying β (FoFtNTSM)' }).click();
});

test('a study the service refuses: the child\'s problem next to the axis and the field, nothing stored', { timeout: 20_000 }, async () => {
  const before_ = (await api('/studies?limit=100')).items.length;
  await page.getByRole('button', { name: 'mass mismatch ±20 % × 100 seeds', exact: true }).click();
  await page.getByLabel('values of m₂ simulated factor').fill('0.8, -1');
  expected422 += 1;
  await page.getByRole('button', { name: 'Run study' }).click();
  await page.locator('#form-summary:not([hidden])').waitFor({ timeout: 10_000 });
  const summary = await page.locator('#form-summary').textContent();
  assert.match(summary, /The service rejected the study/);
  assert.match(summary, /cell \d+, variant (foftntsm|ftsmc): \/plant\/actual_scale\/m2/, summary);
  assert.match(await page.locator('fieldset.axis[data-axis="/plant/actual_scale/m2"] .error').textContent(), /actual_scale\/m2/);
  assert.match(await page.locator('td.cell-field[data-pointer="/plant/actual_scale/m2"] .error').textContent(), /actual_scale\/m2/);
  assert.equal((await api('/studies?limit=100')).items.length, before_, 'nothing stored');
  assert.equal(expected422, 0, 'the 422 was seen');
});

let study;

test('a small Monte Carlo: 10 seeds × 2 controllers, watched to the end; bands, comparison and runs match the API', { timeout: 60_000 }, async () => {
  await page.getByRole('button', { name: 'Paper Scenario 2, 1000 noise seeds, FoFtNTSM vs FTSMC', exact: true }).click();
  await page.getByLabel('count', { exact: true }).fill('10');
  await page.getByLabel('T simulated time').fill('2');
  const output = page.locator('details.group-output');
  if (!(await output.evaluate((d) => d.open))) await output.locator('summary').click();
  await page.getByLabel('t_tr start of the steady-state window').fill('1');
  const shown = await page.locator('#study-count').textContent();
  assert.match(shown, /^20 runs = 1 cell × 2 controllers × 10 replicates/);
  await page.getByRole('button', { name: 'Run study' }).click();
  await page.locator('#study-panel[data-id]').waitFor({ timeout: 10_000 });
  const id = await page.locator('#study-panel').getAttribute('data-id');
  assert.equal(await page.evaluate(() => location.hash), `#/studies/${id}`);
  await page.waitForFunction(() => document.querySelector('#study-panel')?.dataset.ready === 'true', null, { timeout: 40_000 });
  study = await api(`/studies/${id}`);
  assert.equal(study.total, 20, 'the count shown before submitting is the service\'s');
  assert.equal(study.status, 'succeeded');
  // Progress: the bar full, the counts per status those of the API.
  const counts = await page.$$eval('#study-counts li', (els) => Object.fromEntries(els.map((e) => [e.dataset.status, Number(e.dataset.count)])));
  assert.deepEqual(counts, { queued: 0, running: 0, succeeded: 20, failed: 0, cancelled: 0, ...study.counts });
  assert.equal(await page.locator('#study-bar').evaluate((b) => b.value === b.max), true);
  assert.match(await page.locator('#study-progress-text').textContent(), /^20 of 20 runs finished \(100\.0 %\)/);

  // Bands: four charts, both variants in their colours, the text alternative's numbers those of GET /bands.
  await page.waitForFunction(() => document.querySelector('#study-bands')?.dataset.ready === '4', null, { timeout: 10_000 });
  const cards = await page.$$eval('#study-bands .band-card', (els) => els.map((c) => ({ signal: c.dataset.signal, joint: Number(c.dataset.joint),
    variants: JSON.parse(c.dataset.variants), rows: [...document.getElementById(c.getAttribute('aria-describedby')).querySelectorAll('tbody tr')].map((r) => [...r.children].map((x) => x.textContent)) })));
  assert.deepEqual(cards.map((c) => `${c.signal}${c.joint}`), ['abs_q_err0', 'abs_q_err1', 'tau0', 'tau1']);
  for (const c of cards) {
    assert.deepEqual(c.variants, ['foftntsm', 'ftsmc']);
    for (const [k, v] of c.variants.entries()) {
      const b = await api(`/studies/${id}/bands?cell=0&variant=${v}&signal=${c.signal}`);
      assert.equal(b.n, 10);
      const j = b.joints[c.joint];
      const last = b.t.length - 1;
      const unit = c.signal === 'tau' ? ' N·m' : ' rad';
      assert.equal(c.rows[k][0], `${v === 'ftsmc' ? 'FTSMC' : 'FoFtNTSM'} (n = 10)`);
      assert.equal(c.rows[k][3], `${fmt(j.p50[last])}${unit} [${fmt(j.p5[last])}, ${fmt(j.p95[last])}]`, `${c.signal}${c.joint + 1} ${v} at the end`);
    }
  }
  const pixels = await page.$$eval('#study-bands .band-card', (els) => els.map((card) => {
    const canvas = card.querySelector('canvas');
    const { data } = canvas.getContext('2d').getImageData(0, 0, canvas.width, canvas.height);
    const colors = JSON.parse(card.dataset.colors).map((hex) => [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16)));
    const n = colors.map(() => 0);
    for (let p = 0; p < data.length; p += 4) colors.forEach(([r, g, b], k) => { if (Math.abs(data[p] - r) + Math.abs(data[p + 1] - g) + Math.abs(data[p + 2] - b) < 40) n[k] += 1; });
    return n;
  }));
  for (const n of pixels) assert.ok(n.every((x) => x > 50), `both medians drawn: ${n}`);

  // The paired comparison: the sentence's numbers are those of the summary.
  const summary = await api(`/studies/${id}/summary`);
  const lines = await page.$$eval('.comparison-lines li', (els) => els.map((e) => ({ metric: e.dataset.metric, joint: Number(e.dataset.joint), text: e.textContent })));
  const settle = lines.filter((l) => l.metric === 'settling_time');
  assert.equal(settle.length, 2, 'settling time of both joints compared');
  for (const l of lines) {
    const c = summary.comparisons.find((x) => x.cell === 0 && x.metric === l.metric && x.joint === l.joint);
    const winner = c.a_better >= c.b_better ? 'FoFtNTSM' : 'FTSMC';
    assert.ok(l.text.startsWith(`joint ${l.joint}: ${winner} `), l.text);
    assert.ok(l.text.includes(`in ${(Math.max(c.a_better, c.b_better) * 100).toFixed(1)} % of ${c.n_pairs} paired runs`), `${l.text} vs ${JSON.stringify(c)}`);
    assert.match(l.text, /mean difference [−0-9.]+/);
  }
  await page.locator('#study-results').screenshot({ path: join(ARTIFACTS, 'study-view.png') });

  // Runs table: 20 rows; sorting by settling time of joint 1 gives the API's order.
  assert.equal(await page.locator('#study-runs-body tr').count(), 20);
  await page.getByRole('button', { name: 'settling 1 [s]' }).click();
  await page.waitForFunction(() => document.querySelector('.study-runs th[aria-sort]')?.textContent.startsWith('settling 1'));
  const sorted = await api(`/studies/${id}/runs?sort=settling_time1&limit=100`);
  await page.waitForFunction((first) => document.querySelector('#study-runs-body tr')?.dataset.id === first, sorted.items[0].experiment_id);
  assert.deepEqual(await page.$$eval('#study-runs-body tr', (r) => r.map((x) => x.dataset.id)), sorted.items.map((r) => r.experiment_id));

  // CSV export: the API's CSV of the same order.
  const [download] = await Promise.all([page.waitForEvent('download'), (async () => {
    await page.locator('#study-results summary', { hasText: 'Figure and data' }).click();
    await page.getByRole('button', { name: 'Runs (CSV, with units)' }).click();
  })()]);
  const csv = await readFile(await download.path(), 'utf8');
  const lines2 = csv.trim().split('\n');
  assert.match(lines2[0], /^experiment_id,cell,variant,replicate,seed,status/);
  assert.equal(lines2.length, 21);
  assert.equal(lines2[1].split(',')[0], sorted.items[0].experiment_id);

  // The band plot as SVG, like the other charts.
  const [svgDl] = await Promise.all([page.waitForEvent('download'), (async () => {
    await page.locator('#study-results summary', { hasText: 'Figure and data' }).click();
    await page.getByRole('button', { name: 'Band plots (SVG, vector)' }).click();
  })()]);
  const svg = await readFile(await svgDl.path(), 'utf8');
  assert.ok((svg.match(/<polygon /g) ?? []).length >= 16, 'two bands × two variants × four charts');
  assert.match(svg, /FoFtNTSM median \(n = 10\)/);
});

test('a run of the study opens as an experiment', { timeout: 20_000 }, async () => {
  const runs = await api(`/studies/${study.id}/runs?limit=100`);
  const kept = runs.items.find((r) => r.has_trajectory);
  assert.ok(kept, 'representatives keep their trajectory');
  await page.locator(`#study-runs-body tr[data-id="${kept.experiment_id}"] a`).click();
  await page.waitForFunction(() => document.querySelector('#charts')?.dataset.ready === '1', null, { timeout: 15_000 });
  assert.equal(await page.evaluate(() => location.hash), `#/experiments/${kept.experiment_id}`);
  // The study's link still opens the study, and it is in the list of studies.
  await page.goto(`${base}/#/studies/${study.id}`);
  await page.waitForFunction(() => document.querySelector('#study-panel')?.dataset.ready === 'true', null, { timeout: 15_000 });
  await page.locator(`#studies-list li[data-id="${study.id}"]`).waitFor({ timeout: 5_000 });
});

test('a large study shows its progress while it runs, can be cancelled, then deleted', { timeout: 30_000 }, async () => {
  await page.goto(`${base}/`);
  await page.getByRole('heading', { name: 'Compose an experiment' }).waitFor();
  await page.getByLabel('Study (sweep, Monte Carlo)').check();
  await page.getByRole('button', { name: 'Paper Scenario 2, 1000 noise seeds, FoFtNTSM vs FTSMC', exact: true }).click();
  await page.getByRole('button', { name: 'Run study' }).click();
  await page.locator('#study-panel[data-id]').waitFor({ timeout: 10_000 });
  const id = await page.locator('#study-panel').getAttribute('data-id');
  // Mid-run: some runs finished, the bar neither empty nor full, the text saying how many of the 2 000.
  await page.waitForFunction(() => Number(document.querySelector('#study-counts li[data-status=succeeded]')?.dataset.count) > 0, null, { timeout: 15_000, polling: 50 });
  const mid = await page.evaluate(() => ({ value: document.querySelector('#study-bar').value, max: document.querySelector('#study-bar').max, text: document.querySelector('#study-progress-text').textContent }));
  assert.ok(mid.value > 0 && mid.value < mid.max, JSON.stringify(mid));
  assert.match(mid.text, /^[0-9,]+ of 2,000 runs finished/);
  await page.getByRole('button', { name: 'Cancel study' }).click();
  await page.waitForFunction(() => document.querySelector('#study-panel')?.dataset.status === 'cancelled', null, { timeout: 10_000 });
  const st = await api(`/studies/${id}`);
  assert.equal(st.status, 'cancelled');
  await page.waitForFunction((n) => Number(document.querySelector('#study-counts li[data-status=cancelled]')?.dataset.count) === n, st.counts.cancelled, { timeout: 5_000 });
  assert.ok(st.counts.cancelled > 0, 'queued runs were cancelled');
  page.once('dialog', (d) => d.accept());
  await page.getByRole('button', { name: 'Delete study' }).click();
  await page.locator('#study-panel').waitFor({ state: 'hidden', timeout: 10_000 });
  const gone = await fetch(`${base}/studies/${id}`);
  assert.equal(gone.status, 404);
});

test('accessibility: axe-core finds no serious or critical violation in study mode, desktop and phone', { timeout: 30_000 }, async () => {
  // The finished study's results and the composer with a two-axis preset, on one page.
  await page.goto(`${base}/#/studies/${study.id}`);
  await page.waitForFunction(() => document.querySelector('#study-panel')?.dataset.ready === 'true', null, { timeout: 15_000 });
  await page.getByLabel('Study (sweep, Monte Carlo)').check();
  await page.getByRole('button', { name: 'mass mismatch ±20 % × 100 seeds', exact: true }).click();
  assert.deepEqual(await axeViolations(page), [], 'desktop');
  await page.setViewportSize({ width: 390, height: 844 });
  await page.waitForTimeout(300);
  assert.deepEqual(await axeViolations(page), [], 'phone');
  await page.setViewportSize({ width: 1440, height: 960 });
});

test('study mode on a URDF model: "vary" offers the robot fields; a per-joint gain varied over noise seeds, end to end', { timeout: 60_000 }, async () => {
  await openWithModels(page, base);
  await page.getByLabel('Study (sweep, Monte Carlo)').check();
  await page.selectOption('#model-select', 'ur5');
  await page.locator('.group-robot:not([hidden])').waitFor();
  const visibleKeys = () => page.$$eval('button.vary', (bs) => bs.filter((b) => b.checkVisibility()).map((b) => b.dataset.varyKey));
  const keys = await visibleKeys();
  for (const k of ['/robot/gravity/2', '/robot/initial_state/q/0', '/robot/initial_state/dq/5']) assert.ok(keys.includes(k), `${k} in ${keys}`);
  assert.ok(!keys.some((k) => k.startsWith('/plant/') || k.startsWith('/initial_state/')), `no paper-arm field is offered: ${keys}`);
  // A per-joint gain: "k₁ per joint" gives one k₁ per joint, each with its vary control.
  await page.getByRole('button', { name: 'k₁ per joint', exact: true }).click();
  assert.ok((await visibleKeys()).includes('foftntsm:/robot/gains/k1/2'));
  await page.getByRole('button', { name: 'Vary k₁ elbow_joint (FoFtNTSM)' }).click();
  await page.getByLabel('values of k₁ elbow_joint (FoFtNTSM)').fill('20, 40');
  // Noise on: its seed is what the replicates vary, and its fields have vary controls too.
  await page.locator('[data-role="robot-noise-toggle"]').check();
  assert.deepEqual(await page.$$eval('#study-fields select option[value$="/noise/seed"]', (os) => os.map((o) => o.value)), ['/robot/noise/seed']);
  const noiseKeys = await visibleKeys();
  for (const k of ['/robot/noise/seed', '/robot/noise/position_std']) assert.ok(noiseKeys.includes(k), `${k} in ${noiseKeys}`);
  // Torque limit per joint: each joint's limit can be varied.
  await page.locator('[data-role="robot-torque-mode"]').selectOption('each');
  assert.ok((await visibleKeys()).includes('/robot/torque_limit/5'));
  await page.locator('[data-role="robot-torque-mode"]').selectOption('none');
  // Model mismatch: a payload at the last link, its mass varied.
  assert.ok(!(await visibleKeys()).includes('/robot/mismatch/payload/mass'), 'no payload, nothing to vary');
  await page.locator('[data-role="robot-payload-toggle"]').check();
  assert.equal(await page.locator('[data-role="robot-payload-link"]').inputValue(), 'wrist_3_link');
  await page.fill('#spec-form input[name="/robot/mismatch/payload/mass"]', '1');
  await page.getByRole('button', { name: 'Vary m_p', exact: true }).click();
  assert.equal(await page.getByLabel('values of m_p', { exact: true }).inputValue(), '0.8, 1, 1.2', 'around the form\'s value');
  await page.getByLabel('values of m_p', { exact: true }).fill('0.5, 2');
  // FoFtNTSM alone (k₁ is its gain), 2 seeds, a short run.
  await page.locator('.study-variants label', { hasText: 'FTSMC' }).locator('input').uncheck();
  await page.getByLabel('count', { exact: true }).fill('2');
  await page.getByLabel('T simulated time').fill('0.5');
  assert.match(await page.locator('#study-count').textContent(), /^8 runs = 4 cells × 1 controller × 2 replicates/);
  const [req] = await Promise.all([
    page.waitForRequest((r) => r.method() === 'POST' && new URL(r.url()).pathname === '/studies', { timeout: 10_000 }),
    page.getByRole('button', { name: 'Run study' }).click(),
  ]);
  const body = req.postDataJSON();
  assert.equal(body.base.model, 'ur5');
  assert.deepEqual(body.axes, [{ pointer: '/robot/gains/k1/2', values: [20, 40] }, { pointer: '/robot/mismatch/payload/mass', values: [0.5, 2] }]);
  assert.equal(body.base.robot.mismatch.payload.link, 'wrist_3_link');
  assert.equal(body.replicates.pointer, '/robot/noise/seed');
  assert.equal(body.base.robot.gains.k1.length, 6);
  await page.locator('#study-panel[data-id]').waitFor({ timeout: 10_000 });
  const id = await page.locator('#study-panel').getAttribute('data-id');
  await page.waitForFunction(() => document.querySelector('#study-panel')?.dataset.ready === 'true', null, { timeout: 40_000 });
  const st = await api(`/studies/${id}`);
  assert.equal(st.status, 'succeeded');
  assert.equal(st.total, 8);
  // Every child ran with its cell's k₁ at the elbow and payload mass, the other joints' k₁ as the form had them.
  const runs = (await api(`/studies/${id}/runs?limit=100`)).items;
  assert.equal(runs.length, 8);
  for (const r of runs) {
    const e = await api(`/experiments/${r.experiment_id}`);
    assert.equal(e.spec.model, 'ur5');
    assert.equal(e.spec.robot.gains.k1[2], r.axes['/robot/gains/k1/2']);
    assert.equal(e.spec.robot.mismatch.payload.mass, r.axes['/robot/mismatch/payload/mass']);
    assert.deepEqual(e.spec.robot.gains.k1.filter((_, j) => j !== 2), body.base.robot.gains.k1.filter((_, j) => j !== 2));
    assert.equal(e.spec.robot.noise.seed, r.seed);
  }
  assert.deepEqual([...new Set(runs.map((r) => r.axes['/robot/gains/k1/2']))].sort((a, b) => a - b), [20, 40]);
});

test('no console errors and no request left the origin', () => {
  assert.deepEqual(browser.consoleErrors, []);
  assert.deepEqual(browser.foreignRequests, []);
});
