// Shared by the browser tests: headless Chromium (Debian's package) driven by playwright-core, with every console
// error and every request that leaves the service's origin recorded, and the axe-core check.

import { mkdir, mkdtemp, readFile, rm } from 'node:fs/promises';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const AXE = createRequire(import.meta.url).resolve('axe-core/axe.min.js');
export const ROOT = fileURLToPath(new URL('../../', import.meta.url));
/** Where screenshots go: FOFTSIM_ARTIFACTS (scripts/test-browser.sh's PostgreSQL pass: artifacts/postgres), else artifacts/. */
export const ARTIFACTS = process.env.FOFTSIM_ARTIFACTS || join(ROOT, 'artifacts');
const EXECUTABLE = process.env.CHROMIUM ?? '/usr/bin/chromium';

/** The service's URL (FOFTSIM_URL, set by scripts/test-browser.sh), without a trailing slash. */
export function serviceUrl() {
  const base = process.env.FOFTSIM_URL;
  if (!base) throw new Error('FOFTSIM_URL is not set: run scripts/test-browser.sh');
  return base.replace(/\/$/, '');
}

/**
 * Starts Chromium with a fresh profile and opens a page. `ignore(msg)` returns true for a console error the test
 * causes on purpose. Returns {context, page, consoleErrors, foreignRequests, close}.
 */
export async function launch(base, { ignore = () => false } = {}) {
  await mkdir(ARTIFACTS, { recursive: true });
  const userDataDir = await mkdtemp(join(tmpdir(), 'foftsim-chromium-'));
  const context = await chromium.launchPersistentContext(userDataDir, {
    executablePath: EXECUTABLE,
    headless: true,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--disable-component-update',
      '--disable-sync', '--no-first-run', '--disable-quic',
      // Containers often have a tiny /dev/shm; Chromium then crashes without this.
      '--disable-dev-shm-usage'],
    viewport: { width: 1440, height: 960 },
    deviceScaleFactor: 1,
    acceptDownloads: true,
  });
  const page = context.pages()[0] ?? await context.newPage();
  const origin = new URL(base).origin;
  const consoleErrors = [];
  const foreignRequests = [];
  page.on('console', (msg) => {
    if (msg.type() !== 'error' || ignore(msg)) return;
    consoleErrors.push(`${msg.text()} (${msg.location()?.url ?? ''})`);
  });
  page.on('pageerror', (err) => consoleErrors.push(`uncaught: ${err.message}`));
  page.on('request', (req) => {
    const u = req.url();
    if (!u.startsWith('data:') && !u.startsWith('blob:') && new URL(u).origin !== origin) foreignRequests.push(u);
  });
  const close = async () => {
    await context.close();
    await rm(userDataDir, { recursive: true, force: true });
  };
  return { context, page, consoleErrors, foreignRequests, close };
}

/** Opens the dashboard and waits until its form is up and the model list (GET /models) has filled the model picker. */
export async function openWithModels(page, base) {
  await page.goto(`${base}/`);
  await page.getByRole('heading', { name: 'Compose an experiment' }).waitFor();
  await page.locator('#model-select option[value="ur5"]').waitFor({ state: 'attached' });
}

/** Runs axe-core (WCAG 2.x A/AA rules) on the page; returns the serious and critical violations, summarised. */
export async function axeViolations(page) {
  // Evaluated through the DevTools protocol, which the page's Content-Security-Policy (no inline scripts) does not
  // govern; a script tag would be refused, as it should be.
  if (!(await page.evaluate(() => typeof window.axe !== 'undefined'))) await page.evaluate(await readFile(AXE, 'utf8'));
  const result = await page.evaluate(async () => window.axe.run(document, {
    runOnly: { type: 'tag', values: ['wcag2a', 'wcag2aa', 'wcag21a', 'wcag21aa'] },
  }));
  return result.violations.filter((v) => v.impact === 'serious' || v.impact === 'critical')
    .map((v) => `${v.id} (${v.impact}): ${v.nodes.slice(0, 3).map((n) => n.target.join(' ')).join(' | ')}`);
}
