// Headless Chromium (Debian's /usr/bin/chromium, driven by playwright-core) against a running
// `umsd live`. Usage: node viewer_test.mjs URL BVH_PATH OUT_DIR [--restart]
// Prints one JSON line per phase ({"phase": ...}); exits 1 on a failed check.
// With --restart it prints {"phase":"ready_for_restart"} and waits for the page to reconnect
// to a restarted server (the Python test restarts it), then checks frames flow again.
import { chromium } from 'playwright-core';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const [url, bvhPath, outDir, ...rest] = process.argv.slice(2);
const restart = rest.includes('--restart');
const emit = (o) => console.log(JSON.stringify(o));
const fail = (why, extra = {}) => { emit({ phase: 'fail', why, ...extra }); process.exitCode = 1; };

const userDir = fs.mkdtempSync(path.join(os.tmpdir(), 'umsd-chromium-'));
const ctx = await chromium.launchPersistentContext(userDir, {
  executablePath: '/usr/bin/chromium',
  headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    // software WebGL: with --disable-gpu Chromium only offers WebGL through SwiftShader when asked
    '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  viewport: { width: 1280, height: 720 },
});
const consoleErrors = [];
try {
  const page = ctx.pages()[0] || await ctx.newPage();
  page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  await page.goto(url, { waitUntil: 'load' });
  await page.waitForFunction(() => window.__umsd && window.__umsd.ui.received > 10, null, { timeout: 15000 });
  const webgl = await page.evaluate(() => window.__umsd.webgl);

  const p1 = await page.evaluate(() => window.__umsd.jointPositions());
  const shot1 = await page.screenshot({ path: path.join(outDir, 'viewer_1.png') });
  await page.waitForTimeout(600);
  const p2 = await page.evaluate(() => window.__umsd.jointPositions());
  const shot2 = await page.screenshot({ path: path.join(outDir, 'viewer_2.png') });
  let moved = 0;
  for (const side of ['input', 'styled']) {
    for (let j = 0; j < p1[side].length; j++) {
      for (let k = 0; k < 3; k++) moved = Math.max(moved, Math.abs(p1[side][j][k] - p2[side][j][k]));
    }
  }
  const centre = (ps) => ps.reduce((s, p) => s + p[0], 0) / ps.length;
  const latencyText = await page.textContent('#latency');
  const fpsText = await page.textContent('#fps');
  const status = await page.evaluate(() => ({
    stylizer: window.__umsd.ui.stylizer, styles: window.__umsd.ui.styles, avatars: window.__umsd.ui.avatars,
    testSignalShown: !document.getElementById('test-signal').hidden }));

  // a BVH written by the project, through three.js's BVHLoader, via the page's file picker
  await page.setInputFiles('#bvh-file', bvhPath);
  await page.waitForFunction(() => window.__umsd.ui.bvh !== null, null, { timeout: 10000 });
  const bvh = await page.evaluate(() => window.__umsd.ui.bvh);
  await page.waitForTimeout(300);
  const bvhJoints = await page.evaluate(() => window.__umsd.bvhJointWorld()) || [];
  const bvhHeight = bvhJoints.length ? Math.max(...bvhJoints.map((p) => p[1])) : null;
  const bvhLowest = bvhJoints.length ? Math.min(...bvhJoints.map((p) => p[1])) : null;
  await page.screenshot({ path: path.join(outDir, 'viewer_bvh.png') });
  const pageErrors = await page.evaluate(() => window.__umsd.ui.errors);

  const result = {
    phase: 'checks', webgl, moved_cm: moved, screenshots_differ: !shot1.equals(shot2),
    input_centre_x: centre(p2.input), styled_centre_x: centre(p2.styled),
    latency_text: latencyText, latency_is_number: /^\d+(\.\d+)?$/.test(latencyText.trim()),
    fps_text: fpsText, bvh, bvh_height_cm: bvhHeight, bvh_lowest_cm: bvhLowest, page_errors: pageErrors, console_errors: consoleErrors.slice(), ...status,
  };
  emit(result);
  if (!(moved > 1.0)) fail('bone positions did not change between screenshots', { moved });
  if (!result.screenshots_differ) fail('the two screenshots are identical');
  if (!result.latency_is_number) fail('latency readout is not a number', { latencyText });
  if (!(result.input_centre_x < 0 && result.styled_centre_x > 0)) fail('skeletons not side by side');
  if (!bvh || bvh.error || !(bvh.bones >= 21) || !(bvh.duration > 0)) fail('BVH did not load', { bvh });
  // it stands on the floor at human height (root position channels taken as absolute)
  if (!(bvhHeight > 120 && bvhHeight < 200 && bvhLowest > -10 && bvhLowest < 20)) fail('BVH skeleton misplaced', { bvhHeight, bvhLowest });
  if (pageErrors.length || consoleErrors.length) fail('page errors', { pageErrors, consoleErrors });

  if (restart && !process.exitCode) {
    const before = await page.evaluate(() => window.__umsd.ui.connects);
    emit({ phase: 'ready_for_restart', connects: before });
    await page.waitForFunction((n) => window.__umsd.ui.connects > n && window.__umsd.ui.connected,
      before, { timeout: 120000 }); // the restarted server loads and warms up first (~18 s idle, longer on a busy machine)
    const r0 = await page.evaluate(() => window.__umsd.ui.received);
    await page.waitForFunction((n) => window.__umsd.ui.received > n + 10, r0, { timeout: 15000 });
    emit({ phase: 'reconnected', connects: await page.evaluate(() => window.__umsd.ui.connects) });
  }
} catch (e) {
  fail(String(e && e.message || e), { console_errors: consoleErrors });
} finally {
  await ctx.close();
  fs.rmSync(userDir, { recursive: true, force: true });
}
emit({ phase: 'done', ok: !process.exitCode });
