// Headless Chromium (Debian's /usr/bin/chromium, playwright-core) against a running `umsd live`:
// "add avatar" from a BVH file on this computer (the page's file input, sent over the WebSocket
// in chunks). Usage: node upload_test.mjs URL GOOD.bvh BAD.bvh
// Prints one JSON line per phase; tests/test_live_upload.py checks them.
import { chromium } from 'playwright-core';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const [url, good, bad] = process.argv.slice(2);
const emit = (o) => console.log(JSON.stringify(o));
const userDir = fs.mkdtempSync(path.join(os.tmpdir(), 'umsd-chromium-'));
const ctx = await chromium.launchPersistentContext(userDir, {
  executablePath: '/usr/bin/chromium', headless: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  viewport: { width: 1280, height: 720 },
});
const consoleErrors = [];
let step = 'start';
try {
  const page = ctx.pages()[0] || await ctx.newPage();
  page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  let binaryFrames = 0;
  page.on('websocket', (ws) => ws.on('framesent', (f) => { if (typeof f.payload !== 'string') binaryFrames++; }));
  await page.goto(url, { waitUntil: 'load' });
  await page.waitForFunction(() => window.__umsd && window.__umsd.ui.received > 5, null, { timeout: 30000 });
  step = 'good';
  const before = await page.evaluate(() => window.__umsd.ui.avatars.map((a) => a.avatar));
  await page.selectOption('#add-kind', 'file');
  const hidden = await page.evaluate(() => ({ arg: document.getElementById('add-arg').hidden,
    file: document.getElementById('add-file').hidden }));
  await page.setInputFiles('#add-file', good);
  await page.click('#add');
  await page.waitForFunction(() => window.__umsd.ui.uploads.length > 0, null, { timeout: 60000 });
  const ack = await page.evaluate(() => window.__umsd.ui.uploads[0]);
  if (ack.type === 'ack') {
    await page.waitForFunction((n) => window.__umsd.ui.avatars.some((a) => a.avatar === n), ack.avatar, { timeout: 20000 });
    await page.waitForFunction((n) => { const u = window.__umsd.ui; return u.avatar === n && u.latest[n] && u.received > 0; },
      ack.avatar, { timeout: 20000 });
    const r0 = await page.evaluate((n) => window.__umsd.ui.latest[n].seq, ack.avatar);
    await page.waitForTimeout(1500);
    const r1 = await page.evaluate((n) => window.__umsd.ui.latest[n].seq, ack.avatar);
    emit({ phase: 'good', before, hidden, ack, binary_frames: binaryFrames, seq0: r0, seq1: r1,
      selected: await page.evaluate(() => window.__umsd.ui.avatar),
      avatars: await page.evaluate(() => window.__umsd.ui.avatars),
      msg: await page.textContent('#msg') });
  } else {
    emit({ phase: 'good', before, hidden, ack });
  }
  step = 'bad';
  await page.setInputFiles('#add-file', bad);
  await page.click('#add');
  await page.waitForFunction(() => window.__umsd.ui.uploads.length > 1, null, { timeout: 60000 });
  const a0 = await page.evaluate(() => window.__umsd.ui.latest.a0 && window.__umsd.ui.latest.a0.seq);
  await page.waitForTimeout(1500);
  emit({ phase: 'bad', reply: await page.evaluate(() => window.__umsd.ui.uploads[1]), msg: await page.textContent('#msg'),
    a0_seq0: a0, a0_seq1: await page.evaluate(() => window.__umsd.ui.latest.a0.seq),
    avatars: await page.evaluate(() => window.__umsd.ui.avatars.map((a) => a.avatar)) });
  emit({ phase: 'errors', page_errors: await page.evaluate(() => window.__umsd.ui.errors), console_errors: consoleErrors.slice() });
} catch (e) {
  emit({ phase: 'fail', why: String(e && e.message || e), step, console_errors: consoleErrors });
  process.exitCode = 1;
} finally {
  await ctx.close();
  fs.rmSync(userDir, { recursive: true, force: true });
}
emit({ phase: 'done', ok: !process.exitCode });
