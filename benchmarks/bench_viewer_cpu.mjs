// Driver for bench_viewer_cpu.py: open the viewer in headless Chromium, let it settle, then
// measure the page's CPU over SECONDS of stream. Usage: node bench_viewer_cpu.mjs URL SECONDS MODE HIDDEN
// MODE: sticks | avatar | - (a page without the view picker); HIDDEN: 1 makes document.hidden true
// (a dispatched visibilitychange: headless Chromium never hides a page by itself). Prints one JSON line.
import { chromium } from 'playwright-core';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const [url, seconds, mode, hidden] = process.argv.slice(2);
const S = Number(seconds);
const userDir = fs.mkdtempSync(path.join(os.tmpdir(), 'umsd-bench-'));
const ctx = await chromium.launchPersistentContext(userDir, { executablePath: '/usr/bin/chromium', headless: true,
  viewport: { width: 1280, height: 720 },
  args: ['--no-sandbox', '--disable-gpu', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
    '--disable-background-networking', '--disable-component-update'] });
const page = ctx.pages()[0] || await ctx.newPage();

// CPU seconds of the browser and every process under it (renderer, GPU, utility): /proc
const ticks = 100; // USER_HZ (sysconf CLK_TCK) on Linux
function treeCpu(root) {
  const kids = new Map();
  for (const d of fs.readdirSync('/proc')) {
    if (!/^\d+$/.test(d)) continue;
    try {
      const st = fs.readFileSync(`/proc/${d}/stat`, 'utf8');
      const f = st.slice(st.lastIndexOf(')') + 2).split(' ');
      kids.set(Number(d), { ppid: Number(f[1]), cpu: (Number(f[11]) + Number(f[12])) / ticks });
    } catch { /* gone */ }
  }
  let total = 0;
  const todo = [root];
  while (todo.length) {
    const p = todo.pop();
    const k = kids.get(p);
    if (k) total += k.cpu;
    for (const [pid, v] of kids) if (v.ppid === p) todo.push(pid);
  }
  return total;
}
await page.goto(url, { waitUntil: 'load' });
await page.waitForFunction(() => window.__umsd && window.__umsd.ui.received > 10, null, { timeout: 30000 });
if (mode !== '-') {
  await page.selectOption('#mode', mode);
  if (mode !== 'sticks') await page.waitForFunction(() => window.__umsd.ui.vrm && !window.__umsd.ui.vrm.error, null, { timeout: 30000 });
}
if (hidden === '1') {
  await page.evaluate(() => {
    Object.defineProperty(document, 'hidden', { configurable: true, get: () => true });
    Object.defineProperty(document, 'visibilityState', { configurable: true, get: () => 'hidden' });
    document.dispatchEvent(new Event('visibilitychange'));
  });
}
await page.waitForTimeout(2000);
const cdp = await page.context().newCDPSession(page);
await cdp.send('Performance.enable');
const metrics = async () => Object.fromEntries((await cdp.send('Performance.getMetrics')).metrics.map((m) => [m.name, m.value]));
// the browser process: the one whose command line names this run's profile folder
const pid = fs.readdirSync('/proc').filter((d) => /^\d+$/.test(d)).map(Number).find((p) => {
  try {
    const cmd = fs.readFileSync(`/proc/${p}/cmdline`, 'utf8').split('\0');
    const parent = Number(fs.readFileSync(`/proc/${p}/stat`, 'utf8').split(') ')[1].split(' ')[1]);
    return cmd.some((a) => a === `--user-data-dir=${userDir}`) && !cmd.some((a) => a.startsWith('--type='))
      && parent === process.pid;
  } catch { return false; }
}) ?? null;
const count = () => page.evaluate(() => ({ f: window.__umsd.ui.received, r: window.__umsd.ui.renders ?? null }));
const m0 = await metrics(), c0 = pid ? treeCpu(pid) : null, n0 = await count(), t0 = Date.now();
await page.waitForTimeout(S * 1000);
const m1 = await metrics(), c1 = pid ? treeCpu(pid) : null, n1 = await count(), dt = (Date.now() - t0) / 1000;
console.log(JSON.stringify({
  seconds: dt, frames_per_s: (n1.f - n0.f) / dt, renders_per_s: n1.r == null ? null : (n1.r - n0.r) / dt,
  page_task_ms_per_s: 1000 * (m1.TaskDuration - m0.TaskDuration) / dt,
  page_script_ms_per_s: 1000 * (m1.ScriptDuration - m0.ScriptDuration) / dt,
  browser_cpu_ms_per_s: pid ? 1000 * (c1 - c0) / dt : null,
}));
await ctx.close();
fs.rmSync(userDir, { recursive: true, force: true });
if (pid === null) process.exitCode = 1;
