// Headless Chromium (Debian's /usr/bin/chromium, playwright-core) against a running `umsd live`:
// the VRM preview and the show controls. Usage: node vrm_test.mjs URL VRM_COPY OUT_DIR SHOT_DIR
// Prints one JSON line per phase ({"phase": ...}); the Python test (tests/test_live_vrm.py)
// checks the numbers. The pose frames are taken off the real WebSocket by playwright (not by the
// page), so the bone rotations the page shows are compared with what the server sent.
import { chromium } from 'playwright-core';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const [url, vrmCopy, outDir, shotDir] = process.argv.slice(2);
const emit = (o) => console.log(JSON.stringify(o));
const fail = (why, extra = {}) => { emit({ phase: 'fail', why, ...extra }); process.exitCode = 1; };

const userDir = fs.mkdtempSync(path.join(os.tmpdir(), 'umsd-chromium-'));
const ctx = await chromium.launchPersistentContext(userDir, {
  executablePath: '/usr/bin/chromium', headless: true, acceptDownloads: true,
  args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
  viewport: { width: 1280, height: 720 },
});
const consoleErrors = [];
const frames = new Map(); // seq -> pose message as the server sent it
let step = 'start';
try {
  const page = ctx.pages()[0] || await ctx.newPage();
  page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
  page.on('pageerror', (e) => consoleErrors.push(String(e)));
  page.on('websocket', (ws) => ws.on('framereceived', (f) => {
    if (typeof f.payload !== 'string' || !f.payload.startsWith('{"type":"pose"')) return;
    const m = JSON.parse(f.payload);
    frames.set(m.seq, { seq: m.seq, avatar: m.avatar, style: m.style, rot: m.rot, root: m.root, in_rot: m.in_rot, in_root: m.in_root });
    if (frames.size > 2000) frames.delete(frames.keys().next().value);
  }));
  await page.goto(url, { waitUntil: 'load' });
  await page.waitForFunction(() => window.__umsd && window.__umsd.ui.received > 10 && window.__umsd.ui.vrm, null, { timeout: 30000 });
  await page.uncheck('#in-place'); // the hips' ground travel is compared too

  // one read-back: the page's bones for the frame it last drew, and that frame as sent
  const readback = async (label) => {
    await page.waitForTimeout(400);
    const r = await page.evaluate(() => {
      const u = window.__umsd;
      return { bones: u.vrmBones(), sticks: u.jointPositions(), drawn: u.ui.drawnSeq, mode: u.ui.mode,
        inPlace: document.getElementById('in-place').checked };
    });
    const seq = r.bones.styled.seq;
    emit({ phase: 'readback', label, mode: r.mode, in_place: r.inPlace, seq, frame: frames.get(seq) || null, styled: r.bones.styled,
      input: r.mode === 'avatars' ? r.bones.input : null, sticks: r.sticks });
  };
  // 1. the built-in mannequin, VRM 1.0 (loaded by default), then VRM 0.x
  step = '1.';
  await readback('mannequin 1.0');
  await readback('mannequin 1.0 again');
  await page.selectOption('#vrm-builtin', 'avatars/mannequin_vrm0.vrm');
  await page.waitForFunction(() => window.__umsd.ui.vrm && window.__umsd.ui.vrm.version === '0', null, { timeout: 20000 });
  await readback('mannequin 0.x');
  // 2. a .vrm through the file input, two avatars (the input on the second)
  step = '2.';
  await page.setInputFiles('#vrm-file', vrmCopy);
  await page.waitForFunction((n) => window.__umsd.ui.vrm && window.__umsd.ui.vrm.name === n, path.basename(vrmCopy), { timeout: 20000 });
  await page.selectOption('#mode', 'avatars');
  await readback('file input, two avatars');
  emit({ phase: 'vrm_file', vrm: await page.evaluate(() => window.__umsd.ui.vrm) });
  // drag and drop a .vrm (a real drop event carrying the file) onto the page
  await page.evaluate(async () => {
    const buf = await (await fetch('avatars/mannequin_vrm0.vrm')).arrayBuffer();
    const dt = new DataTransfer();
    dt.items.add(new File([buf], 'dropped.vrm'));
    document.getElementById('view').dispatchEvent(new DragEvent('drop', { dataTransfer: dt, bubbles: true, cancelable: true }));
  });
  await page.waitForFunction(() => window.__umsd.ui.vrm && window.__umsd.ui.vrm.name === 'dropped.vrm', null, { timeout: 20000 });
  await readback('dropped, two avatars');
  // every view: which of the four figures each one shows
  const views = {};
  for (const m of ['sticks', 'avatar', 'avatars']) {
    await page.selectOption('#mode', m);
    views[m] = await page.evaluate(() => window.__umsd.views());
  }
  emit({ phase: 'views', views });
  // foot contacts: the dots lie under the styled avatar's planted feet
  await page.selectOption('#mode', 'avatar');
  await page.waitForFunction(() => window.__umsd.contactDots().length > 0, null, { timeout: 20000 });
  emit({ phase: 'contacts', ...await page.evaluate(() => ({
    dots: window.__umsd.contactDots(), world: window.__umsd.vrmBones().styled.world })) });

  // 3. renders no faster than frames arrive (no BVH is playing yet)
  step = '3.';
  const c0 = await page.evaluate(() => ({ r: window.__umsd.ui.renders, f: window.__umsd.ui.received }));
  await page.waitForTimeout(3000);
  const c1 = await page.evaluate(() => ({ r: window.__umsd.ui.renders, f: window.__umsd.ui.received }));
  emit({ phase: 'render_cap', renders: c1.r - c0.r, frames: c1.f - c0.f });

  // 4. two styles side by side for the docs: input avatar (left), styled avatar (right)
  step = '4.';
  await page.check('#in-place');
  for (const style of ['old', 'proud']) {
    await page.selectOption('#style', style);
    await page.waitForFunction((s) => { const u = window.__umsd.ui; const m = u.latest[u.avatar]; return m && m.style === s; }, style, { timeout: 20000 });
    await page.waitForTimeout(1500); // past the 0.5 s crossfade
    await page.screenshot({ path: path.join(shotDir, `viewer_vrm_${style}.png`) });
  }
  await readback('style proud');

  // 5. blend two styles with a weight
  step = '5.';
  await page.selectOption('#blend-a', 'old');
  await page.selectOption('#blend-b', 'proud');
  await page.evaluate(() => { const e = document.getElementById('blend-w'); e.value = '0.3'; e.dispatchEvent(new Event('input')); });
  await page.waitForFunction(() => { const u = window.__umsd.ui; const m = u.latest[u.avatar]; return m && m.style.includes('+'); }, null, { timeout: 20000 });
  emit({ phase: 'blend', style: await page.evaluate(() => { const u = window.__umsd.ui; return u.latest[u.avatar].style; }),
    ack: await page.evaluate(() => window.__umsd.ui.acks.filter((a) => a.op === 'blend').pop()) });

  // 6. record from the page, download it, play it through three.js's BVHLoader
  step = '6.';
  await page.click('#rec');
  await page.waitForFunction(() => window.__umsd.ui.recording, null, { timeout: 20000 });
  const recName = await page.evaluate(() => window.__umsd.ui.recording);
  const recShown = await page.textContent('#rec-state');
  await page.waitForTimeout(2000);
  await page.click('#rec');
  await page.waitForFunction(() => window.__umsd.ui.recordings.length > 0, null, { timeout: 20000 });
  const rec = await page.evaluate(() => window.__umsd.ui.recordings[0]);
  const [download] = await Promise.all([page.waitForEvent('download', { timeout: 20000 }), page.click('#rec-link')]);
  const saved = path.join(outDir, download.suggestedFilename());
  await download.saveAs(saved);
  const bvh = await page.evaluate(async (u) => {
    const text = await (await fetch(u)).text();
    window.__umsd.loadBvhText(text, u.split('/').pop());
    return window.__umsd.ui.bvh;
  }, rec.url);
  emit({ phase: 'recording', name: recName, shown: recShown, rec, saved, suggested: download.suggestedFilename(),
    link_text: await page.textContent('#rec-link'), bvh });

  // 7. add and remove an avatar (the demo walk), outputs shown
  step = '7.';
  const n0 = await page.evaluate(() => window.__umsd.ui.avatars.length);
  await page.selectOption('#add-kind', 'demo');
  await page.click('#add');
  await page.waitForFunction((n) => window.__umsd.ui.avatars.length === n + 1, n0, { timeout: 20000 });
  const added = await page.evaluate(() => window.__umsd.ui.avatar);
  await page.click('#remove');
  await page.waitForFunction((n) => window.__umsd.ui.avatars.length === n, n0, { timeout: 20000 });
  emit({ phase: 'avatars', before: n0, added, after: await page.evaluate(() => window.__umsd.ui.avatars.map((a) => a.avatar)),
    outputs_text: await page.textContent('#outputs') });

  // 8. bad control messages get one-line errors, the stream goes on
  step = '8.';
  const e0 = await page.evaluate(() => window.__umsd.ui.serverErrors.length);
  await page.evaluate(() => {
    const s = window.__umsd.send;
    s({ op: 'record', avatar: '../../etc', on: true });
    s({ op: 'record', avatar: 'a0', on: 'yes' });
    s({ op: 'record', avatar: 'nobody', on: true });
    s({ op: 'record', avatar: 'a0', on: false }); // not recording
    s({ op: 'record', avatar: 'a0', on: true, path: '/tmp/x.bvh' });
  });
  await page.waitForFunction((n) => window.__umsd.ui.serverErrors.length >= n + 5, e0, { timeout: 20000 });
  const r0 = await page.evaluate(() => window.__umsd.ui.received);
  await page.waitForFunction((n) => window.__umsd.ui.received > n + 10, r0, { timeout: 20000 });
  emit({ phase: 'bad_controls', errors: await page.evaluate((n) => window.__umsd.ui.serverErrors.slice(n), e0) });
  emit({ phase: 'errors', page_errors: await page.evaluate(() => window.__umsd.ui.errors), console_errors: consoleErrors.slice() });
} catch (e) {
  fail(String(e && e.message || e), { step, console_errors: consoleErrors });
} finally {
  await ctx.close();
  fs.rmSync(userDir, { recursive: true, force: true });
}
emit({ phase: 'done', ok: !process.exitCode });
