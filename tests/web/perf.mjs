// Performance of the live plots (not part of the test run): a 60 s, 1 kHz run on quanser-maglev
// (gap with reference and measurement: three 1 kHz series in a 10 s window, plus command, current and
// velocity plots), in the same headless chromium. Prints the frame backlog (arrival time vs sample time)
// over the run and the redraw times. Env as for browser.test.mjs; PERF_SECONDS (60) to change the length.
import { startServer, launch, loadPlaywright, signIn, setupRun, env, repo } from './browser.test.mjs';
import path from 'node:path';

const seconds = Number(process.env.PERF_SECONDS ?? 60);
const bin = env('MAGLEV_LAB_BIN');
const server = await startServer({ bin, migrations: env('MAGLEV_MIGRATIONS', path.join(repo, 'migrations')), webRoot: env('MAGLEV_WEB_ROOT', path.join(repo, 'web', 'dist')) });
let browser;
try {
  browser = await launch(loadPlaywright());
  const page = await browser.newPage({ viewport: { width: 1280, height: 800 } });
  await signIn(page, server.url);
  await setupRun(page, { preset: 'quanser-maglev', design: 0, duration: seconds, refType: 'sine' });
  await page.locator('#run-btn').click();
  await page.waitForFunction(() => document.querySelector('#live-plots')?.dataset.state === 'ended', null, { timeout: (seconds + 30) * 1000 });
  const r = await page.evaluate(() => {
    const lab = window.__lab;
    const log = lab.frameLog;
    // backlog of frame k: (arrival − first arrival) − (sample time − first sample time), in ms
    const lag = log.map(([a, t]) => (a - log[0][0]) - (t - log[0][1]) * 1000);
    const q = (arr, p) => { const s = [...arr].sort((x, y) => x - y); return s[Math.min(s.length - 1, Math.floor(p * s.length))]; };
    const tenth = Math.max(1, Math.floor(lag.length / 10));
    const mean = (a) => a.reduce((x, y) => x + y, 0) / a.length;
    return {
      samples: lab.samplesReceived, frames: lab.framesReceived, dropped: lab.framesDropped,
      lagFirst10pctMs: mean(lag.slice(0, tenth)), lagLast10pctMs: mean(lag.slice(-tenth)), lagMaxMs: Math.max(...lag),
      redraws: lab.redrawMs.length, redrawMedianMs: q(lab.redrawMs, 0.5), redrawP95Ms: q(lab.redrawMs, 0.95), redrawP99Ms: q(lab.redrawMs, 0.99), redrawMaxMs: Math.max(...lab.redrawMs),
      rowsShown: Number(document.querySelector('#live-plots').dataset.rowsShown),
    };
  });
  console.log(`perf: ${seconds} s at 1 kHz, 10 s window (${r.rowsShown} rows per series drawn at the end)`);
  console.log(`  samples received ${r.samples} in ${r.frames} frames, ${r.dropped} frames dropped`);
  console.log(`  backlog (arrival vs sample time): first 10 % ${r.lagFirst10pctMs.toFixed(1)} ms, last 10 % ${r.lagLast10pctMs.toFixed(1)} ms, max ${r.lagMaxMs.toFixed(1)} ms`);
  console.log(`  redraw of all plots: ${r.redraws} redraws, median ${r.redrawMedianMs.toFixed(2)} ms, p95 ${r.redrawP95Ms.toFixed(2)} ms, p99 ${r.redrawP99Ms.toFixed(2)} ms, max ${r.redrawMaxMs.toFixed(2)} ms`);
  const ok = r.samples === seconds * 1000 && r.lagLast10pctMs - r.lagFirst10pctMs < 100 && r.redrawP99Ms < 16;   // the target: the 99th percentile
  console.log(ok ? 'perf: OK (keeps up, p99 redraw < 16 ms)' : 'perf: NOT OK');
  process.exitCode = ok ? 0 : 1;
} finally {
  await browser?.close();
  await server.stop();
}
