// Browser test of a physical rig on the lab bench (issue 6): `node tests/web/rig.test.mjs` with
// MAGLEV_LAB_BIN, MAGLEV_RIG_EMULATOR_BIN, MAGLEV_MIGRATIONS, MAGLEV_WEB_ROOT and ARTIFACTS_DIR set.
// maglev-rig-emulator plays the rig on a pseudo-terminal; the server declares it in a rig file.
// The student sees the rig's state next to the twin, asks for it, runs the same experiment on it
// as on the twin, and the run is stored as a rig run; an instructor sees the queue and takes the
// rig out of service, which the student's page shows.
import { spawn, execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import assert from 'node:assert/strict';
import { env, loadPlaywright, startServer, launch, signIn, repo, setupRun, runAndWait } from './browser.test.mjs';

const TEACHER = { username: 'rigteacher', password: 'rig-teacher-password-1' };

function startEmulator(bin) {
  // A 1 s watchdog and (below) a 200-period sample timeout: with chromium busy on two cores the
  // kernel's pty work is delayed now and then by 10–20 ms; the timing is what tests/server/rig and
  // tests/hardware/rig check, this test checks the page.
  const child = spawn(bin, ['--preset', 'cauca-lowcost', '--rig-id', 'cauca-1', '--watchdog-ms', '1000'], { stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  return new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`the emulator printed no pty within 10 s:\n${out}`)), 10000);
    child.stdout.on('data', (d) => {
      out += d.toString();
      const m = out.match(/pty: (\S+)/);
      if (m) { clearTimeout(timer); resolve({ pty: m[1], stop: () => child.kill('SIGTERM'), log: () => out }); }
    });
    child.stderr.on('data', (d) => { out += d.toString(); });
    child.on('exit', (code) => { clearTimeout(timer); reject(new Error(`the emulator exited (${code}):\n${out}`)); });
  });
}

async function main() {
  const t0 = Date.now();
  const bin = env('MAGLEV_LAB_BIN');
  const emuBin = env('MAGLEV_RIG_EMULATOR_BIN');
  const migrations = env('MAGLEV_MIGRATIONS', path.join(repo, 'migrations'));
  const webRoot = env('MAGLEV_WEB_ROOT', path.join(repo, 'web', 'dist'));
  const artifacts = env('ARTIFACTS_DIR', path.join(os.tmpdir(), 'maglev-web-artifacts'));
  fs.mkdirSync(artifacts, { recursive: true });
  const pw = loadPlaywright();
  const emu = await startEmulator(emuBin);
  const rigDir = fs.mkdtempSync(path.join(os.tmpdir(), 'maglev-web-rig-'));
  const rigFile = path.join(rigDir, 'rigs.json');
  fs.writeFileSync(rigFile, JSON.stringify({ rigs: [{ id: 'cauca-1', device: emu.pty, baud: 115200, preset: 'cauca-lowcost', description: 'bench 3' }] }));
  const server = await startServer({ bin, migrations, webRoot, extraArgs: ['--rigs', rigFile, '--rig-sample-timeout-periods', '200'] });
  execFileSync(bin, ['users', 'create', TEACHER.username, 'instructor', '--database', path.join(server.dir, 'lab.sqlite'), '--migrations', migrations, '--password-cost', 'minimal'],
    { env: { ...process.env, MAGLEV_PASSWORD: TEACHER.password }, stdio: ['ignore', 'pipe', 'pipe'] });
  const results = [];
  let browser;
  const consoleErrors = [];
  try {
    browser = await launch(pw);
    const mk = async (who) => {
      const context = await browser.newContext({ viewport: { width: 1280, height: 800 } });
      const page = await context.newPage();
      page.setDefaultTimeout(15000);
      page.on('console', (m) => {
        if (m.type() !== 'error') return;
        if (/status of 401/.test(m.text()) && (m.location()?.url ?? '').endsWith('/api/me')) return;
        consoleErrors.push(`${who}: ${m.text()}`);
      });
      page.on('pageerror', (e) => consoleErrors.push(`${who}: page error: ${e.message}`));
      return { context, page };
    };
    const S = await mk('student');
    const T = await mk('instructor');
    const shot = (page, name) => page.screenshot({ path: path.join(artifacts, `${name}.png`), fullPage: false });
    const step = async (name, fn) => {
      const s = Date.now();
      if (results.some((r) => !r.ok)) { results.push({ name, ok: false, skipped: true }); console.log(`not run: ${name}`); return; }
      try {
        await fn();
        results.push({ name, ok: true });
        console.log(`ok ${name} (${Date.now() - s} ms)`);
      } catch (e) {
        results.push({ name, ok: false });
        console.log(`FAILED ${name}: ${e.stack ?? e}`);
        console.log(server.log());
      }
    };
    const rigState = (page) => page.locator('.rig-where .rig-state[data-rig="cauca-1"]');

    await step('the bench shows the physical rig beside the twin, with its state', async () => {
      await signIn(S.page, server.url);
      await setupRun(S.page, { preset: 'cauca-lowcost', design: 0, duration: 2 });
      await S.page.locator('#where-twin').waitFor({ state: 'visible' });
      await S.page.waitForFunction(() => /online, free/.test(document.querySelector('.rig-where .rig-state[data-rig="cauca-1"]')?.textContent ?? ''), null, { timeout: 15000 });
      assert.match(await S.page.locator('.rig-where').innerText(), /Physical rig cauca-1 — bench 3/);
      assert.ok(await S.page.locator('#where-twin').isChecked(), 'the twin is chosen by default');
    });

    await step('choosing the rig without its slot refuses the run and says why', async () => {
      await S.page.locator('#where-cauca-1').check();
      await S.page.locator('[data-testid="rig-status"]').waitFor({ state: 'visible' });
      await S.page.locator('#run-btn').click();
      await S.page.waitForFunction(() => [...document.querySelectorAll('form.setup .form-error')].some((e) => /Ask for the rig/.test(e.textContent ?? '')));
      assert.equal(await S.page.locator('#live-plots').getAttribute('data-state'), null, 'no session was created');
    });

    await step('asking for the rig grants the free rig at once', async () => {
      await S.page.locator('#rig-join').click();
      await S.page.waitForFunction(() => document.querySelector('[data-testid="rig-status"]')?.dataset.position === '0');
      assert.match(await rigState(S.page).innerText(), /your slot: \d+:\d\d left/);
      await shot(S.page, '30-rig-slot');
    });

    let runId;
    await step('the same experiment runs on the rig, live, and is stored as a rig run', async () => {
      const lab = await runAndWait(S.page, 30000);
      runId = lab.runId;
      const run = await S.page.evaluate(async (id) => (await fetch(`/api/runs/${id}`)).json(), runId);
      assert.equal(run.rig, 'cauca-1', JSON.stringify(run));
      assert.equal(run.outcome, 'completed', JSON.stringify(run));
      assert.equal(run.samples_done, 2000);
      assert.equal(lab.samplesReceived, 2000, 'every sample reached the page');
      await shot(S.page, '31-rig-run');
    });

    await step('an instructor sees who holds the rig and takes it out of service', async () => {
      await T.page.goto(server.url + '/');
      await T.page.getByLabel('User name').fill(TEACHER.username);
      await T.page.getByLabel('Password').fill(TEACHER.password);
      await T.page.getByRole('button', { name: 'Sign in' }).click();
      await T.page.locator('#bench form.setup').waitFor({ state: 'visible' });
      await setupRun(T.page, { preset: 'cauca-lowcost', design: 0, duration: 2 });
      await T.page.locator('#where-cauca-1').check();
      await T.page.waitForFunction(() => /webtest/.test(document.querySelector('#rig-end-slot')?.textContent ?? ''));
      await T.page.locator('#rig-service').click();
      await T.page.waitForFunction(() => /out of service/.test(document.querySelector('.rig-where .rig-state[data-rig="cauca-1"]')?.textContent ?? ''));
      await shot(T.page, '32-rig-instructor');
    });

    await step("the student's page shows the rig out of service, and the slot gone", async () => {
      await S.page.waitForFunction(() => /out of service/.test(document.querySelector('.rig-where .rig-state[data-rig="cauca-1"]')?.textContent ?? ''), null, { timeout: 10000 });
      assert.equal(await S.page.locator('#rig-join').count(), 0, 'no queue to join while out of service');
      await shot(S.page, '33-rig-out-of-service');
    });

    await step('no console errors', async () => {
      assert.deepEqual(consoleErrors, []);
    });
  } finally {
    await browser?.close().catch(() => {});
    await server.stop();
    emu.stop();
    if (results.some((r) => !r.ok)) {
      await new Promise((r) => setTimeout(r, 500));
      console.log(`emulator: ${emu.log()}`);
    }
    fs.rmSync(rigDir, { recursive: true, force: true });
  }
  const failed = results.filter((r) => !r.ok);
  console.log(`\n${results.length - failed.length}/${results.length} passed in ${((Date.now() - t0) / 1000).toFixed(1)} s; screenshots in ${artifacts}`);
  if (failed.length) {
    console.error(`FAILED: ${failed.map((f) => f.name).join('; ')}`);
    process.exit(1);
  }
}

main().catch((e) => {
  console.error(`FAILED: ${e.stack ?? e}`);
  process.exit(1);
});
