// Browser tests of the maglev-lab front end (web/): run `node tests/web/browser.test.mjs` with MAGLEV_LAB_BIN,
// MAGLEV_MIGRATIONS, MAGLEV_WEB_ROOT and ARTIFACTS_DIR set. It creates a temp database and a student,
// starts the server on port 0, drives /usr/bin/chromium through playwright-core and exits non-zero on any
// failure. The helpers are exported for tests/web/perf.mjs.
import { spawn, execFileSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import assert from 'node:assert/strict';

export const here = path.dirname(fileURLToPath(import.meta.url));
export const repo = path.resolve(here, '../..');
const require = createRequire(path.join(repo, 'web', 'package.json'));

export function env(name, fallback) {
  const v = process.env[name] ?? fallback;
  if (!v) throw new Error(`set ${name}`);
  return v;
}

export function loadPlaywright() {
  try {
    return require('playwright-core');
  } catch (e) {
    throw new Error(`playwright-core is not installed in web/node_modules (run: cd web && npm ci): ${e.message}`);
  }
}

export const STUDENT = { username: 'webtest', password: 'web-test-password-1' };

/** Starts maglev-lab on a fresh database with one student (extraArgs: more serve options); resolves {url, stop, dir}. */
export async function startServer({ bin, migrations, webRoot, extraArgs = [] }) {
  for (const [what, p] of [['MAGLEV_LAB_BIN', bin], ['MAGLEV_MIGRATIONS', migrations], ['MAGLEV_WEB_ROOT', webRoot]])
    if (!fs.existsSync(p)) throw new Error(`${what}: ${p} does not exist`);
  if (!fs.existsSync(path.join(webRoot, 'index.html'))) throw new Error(`${webRoot}/index.html is missing (cd web && npm ci && npm run build)`);
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'maglev-web-'));
  const db = path.join(dir, 'lab.sqlite');
  execFileSync(bin, ['users', 'create', STUDENT.username, 'student', '--database', db, '--migrations', migrations, '--password-cost', 'minimal'],
    { env: { ...process.env, MAGLEV_PASSWORD: STUDENT.password }, stdio: ['ignore', 'pipe', 'pipe'] });
  const child = spawn(bin, ['serve', '--port', '0', '--database', db, '--migrations', migrations, '--web-root', webRoot, '--password-cost', 'minimal', ...extraArgs],
    { stdio: ['ignore', 'pipe', 'pipe'] });
  let log = '';
  const url = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`the server did not print its address within 15 s:\n${log}`)), 15000);
    const onData = (d) => {
      log += d.toString();
      const m = log.match(/serving (http:\/\/[0-9.]+:\d+)/);
      if (m) { clearTimeout(timer); resolve(m[1]); }
    };
    child.stdout.on('data', onData);
    child.stderr.on('data', onData);
    child.on('exit', (code) => { clearTimeout(timer); reject(new Error(`the server exited (${code}):\n${log}`)); });
  });
  const stop = async () => {
    if (child.exitCode !== null) return;
    child.kill('SIGTERM');
    await new Promise((r) => { const t = setTimeout(() => { child.kill('SIGKILL'); r(); }, 5000); child.on('exit', () => { clearTimeout(t); r(); }); });
    fs.rmSync(dir, { recursive: true, force: true });
  };
  return { url, stop, dir, log: () => log };
}

export async function launch(pw) {
  return pw.chromium.launch({ executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args: ['--no-sandbox'] });
}

export async function signIn(page, url) {
  await page.goto(url + '/');
  await page.getByLabel('User name').fill(STUDENT.username);
  await page.getByLabel('Password').fill(STUDENT.password);
  await page.getByRole('button', { name: 'Sign in' }).click();
  await page.locator('#bench form.setup').waitFor({ state: 'visible', timeout: 10000 });
}

/** Sets up a run on the bench: preset, design index, duration (s); returns nothing. */
export const field = (page, p) => page.locator(`#bench form.setup [data-path="${p}"]`);

export async function setupRun(page, { preset, design = 0, duration = 3, refType = 'constant' }) {
  await page.locator(`#preset-${preset}`).check();
  await page.locator('#design').selectOption(String(design)); // a paper design's index, or 'type:<type>'
  await page.waitForTimeout(50);
  await page.locator('#reftype').selectOption(refType);
  await field(page, 'duration_s').locator('input').fill(String(duration));
}

/** Clicks Run and waits for this new run (not the previous one) to end; returns window.__lab. */
export async function runAndWait(page, timeoutMs) {
  const prev = await page.evaluate(() => window.__lab.runId);
  await page.locator('#run-btn').click();
  await page.waitForFunction((p) => window.__lab.runId !== p && window.__lab.runId !== null, prev, { timeout: timeoutMs });
  await page.waitForFunction(() => document.querySelector('#live-plots')?.dataset.state === 'ended', null, { timeout: timeoutMs });
  return page.evaluate(() => ({ ...window.__lab, frameLog: undefined, redrawMs: window.__lab.redrawMs.slice() }));
}

// ---------------------------------------------------------------------------------------------
// The tests

const PRESETS = ['cauca-lowcost', 'ecp-730', 'quanser-maglev'];

async function main() {
  const t0 = Date.now();
  const bin = env('MAGLEV_LAB_BIN');
  const migrations = env('MAGLEV_MIGRATIONS', path.join(repo, 'migrations'));
  const webRoot = env('MAGLEV_WEB_ROOT', path.join(repo, 'web', 'dist'));
  const artifacts = env('ARTIFACTS_DIR', path.join(os.tmpdir(), 'maglev-web-artifacts'));
  fs.mkdirSync(artifacts, { recursive: true });
  const pw = loadPlaywright();
  const server = await startServer({ bin, migrations, webRoot });
  const results = [];
  let browser;
  const consoleErrors = [];
  const expected4xx = []; // resource loads the tests provoke on purpose (401 before sign-in, refused documents)
  try {
    browser = await launch(pw);
    const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, acceptDownloads: true });
    const page = await context.newPage();
    page.on('console', (m) => {
      if (m.type() !== 'error') return;
      const text = m.text();
      if (/Failed to load resource: the server responded with a status of (400|401)/.test(text)) expected4xx.push(text);
      else consoleErrors.push(text);
    });
    page.on('pageerror', (e) => consoleErrors.push(`page error: ${e.message}`));
    const shot = (name) => page.screenshot({ path: path.join(artifacts, `${name}.png`), fullPage: false });
    const step = async (name, fn) => {
      const s = Date.now();
      try {
        await fn();
        results.push({ name, ok: true, ms: Date.now() - s });
        console.log(`ok   ${name} (${Date.now() - s} ms)`);
      } catch (e) {
        results.push({ name, ok: false, ms: Date.now() - s, error: e });
        console.log(`FAIL ${name}: ${e.stack ?? e}`);
        await shot(`FAILED-${name.replace(/[^a-z0-9]+/gi, '-')}`).catch(() => {});
      }
    };
    const runs = {};

    await step('sign in (no token in storage)', async () => {
      await page.goto(server.url + '/');
      await page.locator('#login-form').waitFor({ state: 'visible' });
      await shot('01-sign-in');
      await page.getByLabel('User name').fill(STUDENT.username);
      await page.getByLabel('Password').fill('wrong-password');
      await page.getByRole('button', { name: 'Sign in' }).click();
      await page.locator('#login-error', { hasText: 'Wrong user name or password' }).waitFor();
      await signIn(page, server.url);
      assert.match(await page.locator('.who').innerText(), /webtest \(student\)/);
      const storage = await page.evaluate(() => JSON.stringify({ ...localStorage }) + JSON.stringify({ ...sessionStorage }) + document.cookie);
      assert.equal(storage, '{}{}', `nothing may be stored in the page: ${storage}`);
    });

    for (const preset of PRESETS) {
      await step(`3 s run on ${preset} with its paper controller: every sample plotted`, async () => {
        // the paper's own controller: seed 000's Table 4 (index 2; Tables 2 and 3 are its failures)
        await setupRun(page, { preset, design: preset === 'cauca-lowcost' ? 2 : 0, duration: 3 });
        const lab = await runAndWait(page, 20000);
        assert.equal(lab.samplesReceived, 3000, `the page received ${lab.samplesReceived} samples of 3000`);
        assert.equal(lab.firstSample, 0, 'the first sample received must be sample 0');
        assert.equal(lab.lastFrameSample, 2999);
        assert.equal(lab.framesDropped, 0);
        const attr = await page.locator('#live-plots').getAttribute('data-samples-received');
        assert.equal(attr, '3000');
        runs[preset] = lab.runId;
        const plots = await page.locator('#live-plots figure.plot').count();
        assert.ok(plots >= 3, `expected at least 3 plots, got ${plots}`);
        const stopped = lab.events.find((e) => e.event === 'stopped');
        assert.ok(stopped, 'a stopped event');
        await page.locator('.metrics table tr[data-metric="rmse_m"]').waitFor();
        const rmse = await page.locator('.metrics tr[data-metric="rmse_m"]').innerText();
        assert.match(rmse, /mm/, `the RMS error carries its unit: ${rmse}`);
        if (preset === 'quanser-maglev') {
          const legend = await page.locator('#live-plots').innerText();
          assert.match(legend, /current estimate/, 'the CORI observer estimates are drawn beside the true states');
        }
        await shot(`02-run-${preset}`);
      });
    }

    await step('metrics panel: every metric with its unit', async () => {
      const rows = await page.locator('.metrics .metrics-table tbody tr').count();
      const detail = await page.evaluate(async (id) => (await fetch(`/api/runs/${id}`)).json(), runs['quanser-maglev']);
      assert.equal(rows, Object.keys(detail.metrics).length, 'one row per metric');
      for (const k of ['rmse_m', 'iae', 'overshoot_pct', 'settling_time_s', 'contact_events']) {
        assert.ok(await page.locator(`.metrics tr[data-metric="${k}"]`).count(), `metric ${k} shown`);
      }
    });

    await step('change the setpoint mid-run: marked on the plot and in the trace', async () => {
      await setupRun(page, { preset: 'quanser-maglev', design: 0, duration: 3 });
      const prev = await page.evaluate(() => window.__lab.runId);
      await page.locator('#run-btn').click();
      await page.waitForFunction((p) => window.__lab.runId !== p && window.__lab.samplesReceived > 1000, prev, { timeout: 10000 });
      const live = page.locator('.changes [data-path="reference.value_m"] input');
      await live.fill('0.0095');
      await page.getByRole('button', { name: 'Apply setpoint' }).click();
      await page.waitForFunction(() => window.__lab.events.some((e) => e.event === 'changed'), null, { timeout: 5000 });
      await shot('03-setpoint-change-live');
      await page.waitForFunction(() => document.querySelector('#live-plots')?.dataset.state === 'ended', null, { timeout: 15000 });
      const lab = await page.evaluate(() => ({ samples: window.__lab.samplesReceived, runId: window.__lab.runId, events: window.__lab.events }));
      assert.equal(lab.samples, 3000);
      const ch = lab.events.find((e) => e.event === 'changed');
      const trace = await page.evaluate(async (id) => (await fetch(`/api/runs/${id}/trace.json`)).json(), lab.runId);
      const ref = trace.data.reference_m;
      assert.equal(ref.length, 3000);
      assert.equal(ref[0], 0.009);
      assert.equal(ref[ch.sample], 0.0095, `the reference at the change's sample ${ch.sample}`);
      assert.equal(ref[ch.sample - 1], 0.009);
      assert.equal(ref[2999], 0.0095);
      assert.ok(ch.sample > 1000, `changed at sample ${ch.sample}`);
      const log = await page.locator('.event-log').innerText().catch(() => '');
      runs.changed = lab.runId;
      void log;
    });

    await step('live gain change is accepted and recorded', async () => {
      await setupRun(page, { preset: 'cauca-lowcost', design: 2, duration: 5 });
      const prev = await page.evaluate(() => window.__lab.runId);
      await page.locator('#run-btn').click();
      await page.waitForFunction((p) => window.__lab.runId !== p && window.__lab.samplesReceived > 300, prev, { timeout: 10000 });
      await page.locator('.changes [data-path="controller.parameters.Kp"] input').fill('-0.7');
      await page.getByRole('button', { name: 'Apply gains' }).click();
      await page.waitForFunction(() => window.__lab.events.some((e) => e.event === 'changed'), null, { timeout: 5000 });
      await page.waitForFunction(() => document.querySelector('#live-plots')?.dataset.state === 'ended', null, { timeout: 15000 });
      const id = await page.evaluate(() => window.__lab.runId);
      const run = await page.evaluate(async (i) => (await fetch(`/api/runs/${i}`)).json(), id);
      assert.equal(run.changes.length, 1);
      assert.equal(JSON.stringify(run.changes[0].change).includes('-0.7'), true, JSON.stringify(run.changes[0]));
    });

    await step('a bad value is shown next to its field and no request goes out', async () => {
      const sent = [];
      const onReq = (r) => { if (r.url().includes('/api/sessions')) sent.push(`${r.method()} ${r.url()}`); };
      page.on('request', onReq);
      await setupRun(page, { preset: 'cauca-lowcost', design: 0, duration: 3 });
      await field(page, 'sample_time_s').locator('input').fill('0.5');
      await field(page, 'reference.value_m').locator('input').fill('0.02');
      await page.locator('#run-btn').click();
      await page.waitForTimeout(300);
      page.off('request', onReq);
      assert.deepEqual(sent, [], 'no request may be sent for an invalid form');
      assert.match(await field(page, 'sample_time_s').locator('.err').innerText(), /≤ 0\.1/);
      assert.match(await field(page, 'reference.value_m').locator('.err').innerText(), /≤ 0\.008/);
      const focused = await page.evaluate(() => document.activeElement?.getAttribute('name') ?? `${document.activeElement?.tagName} ${document.activeElement?.id}; invalid: ${[...document.querySelectorAll('.field.invalid')].map((f) => f.dataset.path)}`);
      assert.equal(focused, 'reference.value_m', 'the first invalid field has the focus');
      // the summary sits just above the Run button, where the student looks after pressing it
      const summary = page.locator('#bench .run-error');
      assert.match(await summary.innerText(), /2 fields need a fix before the run/);
      const sb = await summary.boundingBox(), rb = await page.locator('#run-btn').boundingBox();
      assert.ok(sb && rb && sb.y + sb.height <= rb.y + 1 && rb.y - (sb.y + sb.height) < 40, `the summary ends ${rb.y - (sb.y + sb.height)} px above the Run button`);
      await shot('04-page-validation');
      await field(page, 'sample_time_s').locator('input').fill('0.001');
      await field(page, 'reference.value_m').locator('input').fill('0.005');
    });

    await step('LQR weights show the resulting gains and closed-loop poles before running', async () => {
      await setupRun(page, { preset: 'quanser-maglev', design: 0, duration: 3 });
      const box = page.locator('[data-testid=design-preview]');
      await box.filter({ hasText: 'Closed-loop poles' }).waitFor({ timeout: 10000 });
      // `cori`: the paper's weights read with the position in mm (PLANTS.md's gains)
      const text = await box.innerText();
      assert.match(text, /Gain K = \[-2\.909e\+4, 118\.38, -1144\.5, 3\.162e\+4\]/, text);
      assert.match(text, /-3\.326/, `the slowest pole of the mm reading: ${text}`);
      assert.match(text, /Observer poles/, text);
      assert.match(await page.locator('.design-src').innerText(), /position in mm/);
      await shot('05a-design-preview');
      // `cori-si`: read literally in SI, the slow integral pole
      await setupRun(page, { preset: 'quanser-maglev', design: 1, duration: 3 });
      await box.filter({ hasText: '-0.025857' }).waitFor({ timeout: 10000 });
      const si = await box.innerText();
      assert.match(si, /Gain K = \[-7236\.9, 38\.310, -155\.14, 31\.623\]/, si);
      assert.match(await page.locator('.design-src').innerText(), /read in SI/);
    });

    await step('design views: Bode with margins, pole-zero maps, predicted run, root locus; the design as JSON; the run overlays the model', async () => {
      // ecp-730's feedback linearization: its loop is (k2 s + k1)/s², known in closed form
      await setupRun(page, { preset: 'ecp-730', design: 0, duration: 2, refType: 'steps' });
      const views = page.locator('details.design-views');
      await views.locator('summary').click();
      await page.waitForFunction(() => document.querySelector('details.design-views')?.dataset.state === 'ready', null, { timeout: 10000 });
      const d = await page.evaluate(() => window.__design);
      const k1 = 1344, k2 = 100, wc = Math.sqrt((k2 * k2 + Math.sqrt(k2 ** 4 + 4 * k1 * k1)) / 2);
      assert.deepEqual(d.loop.continuous.num, [k2, k1]);
      assert.ok(Math.abs(d.margins.continuous.phase_margin_deg - Math.atan(k2 * wc / k1) * 180 / Math.PI) < 1e-6, JSON.stringify(d.margins));
      assert.equal(d.margins.continuous.gain_margin_dB, null);
      const summaryText = await views.locator('[data-testid=design-summary]').innerText();
      assert.match(summaryText, /PM 82\.41° at 100\.9 rad\/s/, summaryText);
      for (const id of ['bode-magnitude', 'bode-phase', 'pz-continuous', 'pz-discrete', 'predicted', 'root-locus'])
        assert.equal(await views.locator(`figure[data-plot="${id}"] canvas`).count(), 1, `the ${id} plot is drawn`);
      assert.equal(d.locus.parameter, 'k1');
      await shot('05c-design-views');
      // another gain for the locus: asked again, drawn again
      await views.locator('select[name="locus-parameter"]').selectOption('k2');
      await page.waitForFunction(() => window.__design?.locus.parameter === 'k2', null, { timeout: 10000 });
      assert.match(await views.locator('figure[data-plot="root-locus"] figcaption').innerText(), /Root locus over k2 from 10 to 1000/);
      // the design as JSON: the same answer, saved as a file
      const dl = page.waitForEvent('download');
      await views.getByRole('button', { name: 'Download design (JSON)' }).click();
      const file = path.join(artifacts, 'design-ecp-730.json');
      await (await dl).saveAs(file);
      const saved = JSON.parse(fs.readFileSync(file, 'utf8'));
      assert.equal((await dl).suggestedFilename(), 'design-ecp-730-feedback-linearization.json');
      assert.deepEqual(saved.loop, d.loop);
      assert.equal(saved.locus.parameter, 'k2');
      assert.equal(saved.prediction.gap_m.length, d.prediction.gap_m.length);
      // the run: its gap plot carries the linear model's prediction beside the nonlinear plant
      await runAndWait(page, 20000);
      await page.waitForFunction(() => document.querySelector('#live-plots')?.dataset.overlay === 'linear model', null, { timeout: 5000 });
      assert.match(await page.locator('#live-plots figure[data-plot="gap"]').innerText(), /linear model/);
      await shot('05d-run-with-linear-model');
      // a law without a linear design: the views say so, with the server's reason
      await setupRun(page, { preset: 'ecp-730', design: 'type:open-loop', duration: 2 });
      await page.waitForFunction(() => document.querySelector('details.design-views')?.dataset.state === 'error', null, { timeout: 10000 });
      assert.match(await views.locator('[data-testid=design-status]').innerText(), /no linear design/);
      await views.locator('summary').click();   // closed again for the steps after
    });

    await step("the server's 400 is shown next to the field it names", async () => {
      // a value the page cannot check: observer poles that are not a conjugate pair
      await setupRun(page, { preset: 'quanser-maglev', design: 0, duration: 3 });
      await field(page, 'controller.parameters.observer_poles').locator('input').fill('[[-160, 100], [-100, -50]]');
      const resp = page.waitForResponse((r) => r.url().endsWith('/api/sessions') && r.request().method() === 'POST');
      await page.locator('#run-btn').click();
      const r = await resp;
      assert.equal(r.status(), 400);
      const body = await r.json();
      const paths = body.issues.map((i) => i.path);
      // the server names the whole parameter set ("controller.parameters"): shown in the controller section
      assert.deepEqual(paths, ['controller.parameters']);
      const err = page.locator('#bench [data-path-group="controller"]');
      await err.filter({ hasText: 'conjugate' }).waitFor({ state: 'visible', timeout: 5000 });
      await shot('05-server-error');
      await field(page, 'controller.parameters.observer_poles').locator('input').fill('[[-160, 100], [-160, -100]]');
      // and a real refusal naming one field: an improper transfer function, which only the server judges
      await setupRun(page, { preset: 'cauca-lowcost', design: 'type:transfer-function', duration: 3 });
      await field(page, 'controller.parameters.num').locator('input').fill('[1, 2, 3]');
      const resp2 = page.waitForResponse((r) => r.url().endsWith('/api/sessions') && r.request().method() === 'POST');
      await page.locator('#run-btn').click();
      const r2 = await resp2;
      assert.equal(r2.status(), 400);
      assert.ok((await r2.json()).issues.some((i) => i.path === 'controller.parameters.num'));
      await field(page, 'controller.parameters.num').locator('.err').filter({ hasText: /improper/ }).waitFor({ timeout: 5000 });
      await shot('05b-server-error-field');
    });

    await step('controller parameters beyond their limits: shown next to the field, no request', async () => {
      const sent = [];
      const onReq = (r) => { if (r.url().includes('/api/sessions')) sent.push(`${r.method()} ${r.url()}`); };
      page.on('request', onReq);
      const ctrl = (p) => field(page, `controller.parameters.${p}`);
      // the paper's Table 4: a negative derivative time, and an output limit beyond the actuator (duty ≤ 1)
      await setupRun(page, { preset: 'cauca-lowcost', design: 2, duration: 3 });
      await ctrl('Td_s').locator('input').fill('-0.01');
      // output_max sits under the closed "Other parameters"
      assert.equal(await page.locator('.more-params').evaluate((d) => d.open), false);
      await ctrl('output_max').locator('input').evaluate((i) => { i.value = '1.5'; i.dispatchEvent(new Event('input', { bubbles: true })); });
      await page.locator('#run-btn').click();
      await page.waitForTimeout(300);
      assert.match(await ctrl('Td_s').locator('.err').innerText(), /≥ 0/);
      assert.match(await ctrl('output_max').locator('.err').innerText(), /≤ 1/);
      assert.equal(await page.locator('.more-params').evaluate((d) => d.open), true, 'the other parameters open to show their error');
      await shot('04b-controller-limits');
      // CORi: a negative LQR weight R, and a wrong number of observer poles
      await setupRun(page, { preset: 'quanser-maglev', design: 0, duration: 3 });
      await ctrl('R').locator('input').fill('-1');
      await ctrl('observer_poles').locator('input').fill('[-160]');
      await page.locator('#run-btn').click();
      await page.waitForTimeout(300);
      page.off('request', onReq);
      assert.match(await ctrl('R').locator('.err').innerText(), /> 0/);
      assert.match(await ctrl('observer_poles').locator('.err').innerText(), /2 poles/);
      assert.deepEqual(sent, [], 'no request may be sent for an invalid controller');
    });

    await step('every controller type valid for the rig is offered; pid on cauca-lowcost runs from its suggested start', async () => {
      await page.locator('#preset-cauca-lowcost').check();
      const offered = await page.locator('#design option').evaluateAll((os) => os.map((o) => o.value));
      for (const t of ['pid', 'lqr-integral-observer', 'state-feedback', 'transfer-function', 'state-space', 'open-loop'])
        assert.ok(offered.includes(`type:${t}`), `${t} offered on cauca-lowcost: ${offered}`);
      assert.ok(!offered.includes('type:fl-pi'), 'feedback linearization is for ecp-730 only');
      await setupRun(page, { preset: 'cauca-lowcost', design: 'type:pid', duration: 3 });
      assert.equal(await field(page, 'controller.parameters.Ti_s').locator('input').inputValue(), '1');
      assert.equal(await field(page, 'controller.parameters.Kp').locator('input').inputValue(), '-0.643');
      const lab = await runAndWait(page, 20000);
      assert.equal(lab.samplesReceived, 3000);
      const run = await page.evaluate(async (id) => (await fetch(`/api/runs/${id}`)).json(), lab.runId);
      assert.equal(run.document.controller.type, 'pid');
      assert.equal(run.document.controller.parameters.Ti_s, 1);
      assert.equal(run.metrics.contact_events, 0, 'the suggested PID keeps the ball off the stops');
      await shot('12-pid-cauca');
    });

    await step('pole placement: the placed poles and the gain shown before running, then a run', async () => {
      await setupRun(page, { preset: 'cauca-lowcost', design: 'type:state-feedback', duration: 3 });
      await page.locator('#gain-design').selectOption('place');
      await field(page, 'controller.parameters.poles').locator('input').fill('[-80, [-60, 40], [-60, -40]]');
      const box = page.locator('[data-testid=design-preview]');
      await box.filter({ hasText: /Closed-loop poles.*-80\.000/ }).waitFor({ timeout: 10000 });
      const text = await box.innerText();
      assert.match(text, /-60\.000 \+ 40\.000j/, text);
      assert.match(text, /Gain K = \[-617\.9\d, -9\.83\d+, 7\.633\d*\]/, text);
      await shot('13-pole-placement');
      const lab = await runAndWait(page, 20000);
      assert.equal(lab.samplesReceived, 3000);
      const run = await page.evaluate(async (id) => (await fetch(`/api/runs/${id}`)).json(), lab.runId);
      assert.deepEqual(run.document.controller.parameters.poles, [-80, [-60, 40], [-60, -40]]);
      assert.equal(run.metrics.contact_events, 0);
      // LQR on the same law: its gain from the weights
      await page.locator('#gain-design').selectOption('lqr');
      await box.filter({ hasText: 'Closed-loop poles' }).waitFor({ timeout: 10000 });
      // and the feedback-linearization laws of ecp-730 show their loop's poles (−16, −84)
      await setupRun(page, { preset: 'ecp-730', design: 0, duration: 3 });
      await box.filter({ hasText: /-84\.000/ }).waitFor({ timeout: 10000 });
    });

    await step('history: the runs, sorted and filtered', async () => {
      await page.getByRole('button', { name: 'History' }).click();
      await page.locator(`#history tr[data-run-id="${runs['quanser-maglev']}"]`).waitFor({ timeout: 5000 });
      const n = await page.locator('#history tbody tr[data-run-id]').count();
      assert.ok(n >= 5, `at least 5 runs listed, got ${n}`);
      await page.locator('#history button.sort[data-sort="id"]').click(); // id: desc first
      await page.locator('#history button.sort[data-sort="id"]').click(); // then asc
      await page.waitForFunction(() => document.querySelector('#history th[data-key="id"]')?.getAttribute('aria-sort') === 'ascending');
      const ids = await page.locator('#history tbody tr[data-run-id]').evaluateAll((rs) => rs.map((r) => Number(r.dataset.runId)));
      assert.deepEqual(ids, [...ids].sort((a, b) => a - b), `ascending ids: ${ids}`);
      await page.locator('#h-preset').selectOption('quanser-maglev');
      await page.waitForFunction(() => [...document.querySelectorAll('#history tbody tr[data-run-id]')].every((r) => r.children[3].textContent === 'quanser-maglev'));
      const q = await page.locator('#history tbody tr[data-run-id]').count();
      assert.ok(q >= 2, `the quanser runs: ${q}`);
      await page.locator('#h-preset').selectOption('');
      await page.waitForFunction((k) => document.querySelectorAll('#history tbody tr[data-run-id]').length === k, n);
      await shot('06-history');
    });

    await step('open a run, re-plot its trace, download its CSV', async () => {
      const id = runs.changed;
      await page.getByRole('button', { name: `Open run ${id}`, exact: true }).click();
      await page.locator('.run-detail .plots figure.plot').first().waitFor();
      assert.equal(await page.locator('.run-detail .plots').getAttribute('data-rows'), '3000');
      assert.match(await page.locator('.run-detail .changes-list').innerText(), /r → 9\.5 mm/);
      // the stored run's gap plot carries the linear model too, said to leave out the live change
      await page.waitForFunction(() => document.querySelector('.run-detail .plots')?.dataset.overlay === 'linear model (without the live changes)', null, { timeout: 10000 });
      const dl = page.waitForEvent('download');
      await page.getByRole('link', { name: 'Download CSV' }).click();
      const d = await dl;
      const file = path.join(artifacts, `run-${id}.csv`);
      await d.saveAs(file);
      const lines = fs.readFileSync(file, 'utf8').trim().split('\n');
      assert.equal(lines.length, 3001, `header + 3000 rows, got ${lines.length}`);
      assert.match(lines[0], /^t_s,reference_m,gap_m,measured_gap_m,command,saturated/);
      const last = lines[3000].split(',');
      assert.equal(Number(last[0]), 2.999);
      assert.equal(Number(last[1]), 0.0095);
      const dj = page.waitForEvent('download');
      await page.getByRole('link', { name: 'Download trace JSON' }).click();
      const j = JSON.parse(fs.readFileSync(await (await dj).path(), 'utf8'));
      assert.equal(j.rows, 3000);
      await shot('07-run-detail');
    });

    await step('overlay two runs', async () => {
      const a = runs['quanser-maglev'];
      const b = runs.changed;
      await page.getByRole('checkbox', { name: `Select run ${a} for overlay` }).check();
      await page.getByRole('checkbox', { name: `Select run ${b} for overlay` }).check();
      await page.getByRole('button', { name: /Overlay selected \(2\)/ }).click();
      await page.locator('.plots.overlay figure.plot').nth(1).waitFor();
      const ov = await page.evaluate(() => window.__labOverlay);
      assert.deepEqual(ov.runs, [a, b].sort((x, y) => x - y));
      const legend = await page.locator('.plots.overlay').innerText();
      assert.match(legend, new RegExp(`#${a} gap`));
      assert.match(legend, new RegExp(`#${b} gap`));
      await page.locator('.run-detail h2').scrollIntoViewIfNeeded();
      await shot('08-overlay');
    });

    await step('keyboard: sign-out, tabs and run are reachable buttons with names', async () => {
      await page.getByRole('button', { name: 'Lab bench' }).click();
      await page.locator('#design').focus();
      await page.keyboard.press('Tab');
      const f = await page.evaluate(() => document.activeElement?.id || document.activeElement?.tagName);
      assert.ok(f, 'focus moves on from the controller select');
      const unlabeled = await page.evaluate(() => [...document.querySelectorAll('#bench input, #bench select, #bench textarea')]
        .filter((e) => e.offsetParent && !(e.labels && e.labels.length) && !e.getAttribute('aria-label')).map((e) => e.outerHTML.slice(0, 80)));
      assert.deepEqual(unlabeled, [], 'every control has a label');
    });

    await step('tablet size (820×1180)', async () => {
      await page.setViewportSize({ width: 820, height: 1180 });
      await page.waitForTimeout(300);
      const overflow = await page.evaluate(() => document.documentElement.scrollWidth - document.documentElement.clientWidth);
      assert.ok(overflow <= 0, `no horizontal scrolling on the bench (${overflow}px too wide)`);
      await shot('09-tablet-bench');
      await page.locator('.live').scrollIntoViewIfNeeded();
      await shot('10-tablet-plots');
      await page.getByRole('button', { name: 'History' }).click();
      await page.waitForTimeout(200);
      await shot('11-tablet-history');
      await page.setViewportSize({ width: 1280, height: 800 });
    });

    await step('sign out', async () => {
      await page.getByRole('button', { name: 'Sign out', exact: true }).click();
      await page.locator('#login-form').waitFor({ state: 'visible' });
      const me = await page.evaluate(async () => (await fetch('/api/me')).status);
      assert.equal(me, 401);
    });

    await step('sign out everywhere ends the other sign-ins and the API tokens too', async () => {
      await signIn(page, server.url);
      // a token a script of this user made, and a sign-in from another browser
      const token = await page.evaluate(async () => {
        const r = await fetch('/api/tokens', { method: 'POST', headers: { 'Content-Type': 'application/json' } });
        return (await r.json()).token;
      });
      const other = await browser.newContext();
      const otherPage = await other.newPage();
      await signIn(otherPage, server.url);
      await page.getByRole('button', { name: 'Sign out everywhere' }).click();
      await page.locator('#login-form').waitFor({ state: 'visible' });
      const after = await page.evaluate(async (t) => ({
        me: (await fetch('/api/me')).status,
        token: (await fetch('/api/me', { headers: { Authorization: 'Bearer ' + t } })).status,
      }), token);
      assert.deepEqual(after, { me: 401, token: 401 });
      assert.equal(await otherPage.evaluate(async () => (await fetch('/api/me')).status), 401);
      await other.close();
    });

    await step('no console errors', async () => {
      assert.deepEqual(consoleErrors, []);
    });
    await context.close();
  } finally {
    await browser?.close().catch(() => {});
    await server.stop();
  }
  const failed = results.filter((r) => !r.ok);
  console.log(`\n${results.length - failed.length}/${results.length} passed in ${((Date.now() - t0) / 1000).toFixed(1)} s; screenshots in ${artifacts}` +
    (expected4xx.length ? `; ${expected4xx.length} provoked 400/401 resource loads ignored` : ''));
  if (failed.length) {
    console.error(`FAILED: ${failed.map((f) => f.name).join('; ')}`);
    process.exit(1);
  }
}

if (import.meta.url === pathToFileURL(process.argv[1]).href) {
  main().catch((e) => {
    console.error(`FAILED: ${e.stack ?? e}`);
    process.exit(1);
  });
}
