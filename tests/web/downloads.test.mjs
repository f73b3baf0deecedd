// Browser tests of a stored run's downloads (issue 20, "Data out"): `node tests/web/downloads.test.mjs`
// with MAGLEV_LAB_BIN, MAGLEV_MAT_CSV_COMPARE (tests/support/mat_csv_compare), MAGLEV_MIGRATIONS,
// MAGLEV_WEB_ROOT and ARTIFACTS_DIR set (helpers from browser.test.mjs). A 2 s run under a sine on the bench, then
// in its history view: the CSV and .mat downloads saved and compared bit for bit by mat_csv_compare
// (and a changed CSV shown to differ); "Copy as Python" through the clipboard — the snippet names
// the run's CSV URL, reads MAGLEV_TOKEN and carries no secret — run with python3 against the server
// with a real API token, printing the CSV's row count; and the snippet shown in the page when the
// clipboard is refused. PYTHON overrides the python3 that runs the snippet.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import assert from 'node:assert/strict';
import { env, loadPlaywright, startServer, launch, signIn, STUDENT, repo, setupRun, runAndWait } from './browser.test.mjs';

async function main() {
  const t0 = Date.now();
  const bin = env('MAGLEV_LAB_BIN');
  const compareBin = env('MAGLEV_MAT_CSV_COMPARE');
  const migrations = env('MAGLEV_MIGRATIONS', path.join(repo, 'migrations'));
  const webRoot = env('MAGLEV_WEB_ROOT', path.join(repo, 'web', 'dist'));
  const artifacts = env('ARTIFACTS_DIR', path.join(os.tmpdir(), 'maglev-web-artifacts'));
  const python = process.env.PYTHON ?? 'python3';
  if (!fs.existsSync(compareBin)) throw new Error(`MAGLEV_MAT_CSV_COMPARE: ${compareBin} does not exist (ninja mat_csv_compare)`);
  fs.mkdirSync(artifacts, { recursive: true });
  const pw = loadPlaywright();
  const server = await startServer({ bin, migrations, webRoot });
  const results = [];
  const consoleErrors = [];
  let browser;
  try {
    browser = await launch(pw);
    const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, acceptDownloads: true });
    await context.grantPermissions(['clipboard-read', 'clipboard-write'], { origin: server.url });
    const page = await context.newPage();
    page.on('console', (m) => {
      if (m.type() !== 'error') return;
      const text = m.text();
      if (!/Failed to load resource: the server responded with a status of 401/.test(text)) consoleErrors.push(text); // the sign-in probe
    });
    page.on('pageerror', (e) => consoleErrors.push(`page error: ${e.message}`));
    const shot = (name) => page.screenshot({ path: path.join(artifacts, `${name}.png`), fullPage: false });
    const step = async (name, fn) => {
      const s = Date.now();
      try {
        await fn();
        results.push({ name, ok: true });
        console.log(`ok   ${name} (${Date.now() - s} ms)`);
      } catch (e) {
        results.push({ name, ok: false, error: e });
        console.log(`FAIL ${name}: ${e.stack ?? e}`);
        await shot(`FAILED-${name.replace(/[^a-z0-9]+/gi, '-')}`).catch(() => {});
      }
    };
    let runId = null;
    let csvFile = null;
    let snippet = null;

    await step('a 2 s run of CORi on quanser-maglev under a sine, stored', async () => {
      await signIn(page, server.url);
      await setupRun(page, { preset: 'quanser-maglev', design: 0, duration: 2, refType: 'sine' });
      const lab = await runAndWait(page, 20000);
      assert.equal(lab.samplesReceived, 2000);
      runId = lab.runId;
      await page.waitForFunction(async (id) => (await (await fetch(`/api/runs/${id}`)).json()).outcome !== 'running', runId, { timeout: 10000 });
    });

    await step('the run view offers the CSV, the .mat and "Copy as Python"', async () => {
      await page.getByRole('button', { name: 'History' }).click();
      await page.getByRole('button', { name: `Open run ${runId}`, exact: true }).click();
      await page.locator('.run-detail .plots figure.plot').first().waitFor();
      for (const name of ['Download CSV', 'Download .mat']) assert.ok(await page.getByRole('link', { name }).isVisible(), name);
      assert.ok(await page.getByRole('button', { name: 'Copy as Python' }).isVisible());
      await shot('26-run-downloads');
    });

    await step('the CSV and the .mat downloads are equal bit for bit (mat_csv_compare)', async () => {
      const dc = page.waitForEvent('download');
      await page.getByRole('link', { name: 'Download CSV' }).click();
      csvFile = path.join(artifacts, `run-${runId}.csv`);
      await (await dc).saveAs(csvFile);
      const dm = page.waitForEvent('download');
      await page.getByRole('link', { name: 'Download .mat' }).click();
      const matDownload = await dm;
      assert.equal(matDownload.suggestedFilename(), `run-${runId}.mat`);
      const matFile = path.join(artifacts, `run-${runId}.mat`);
      await matDownload.saveAs(matFile);
      const lines = fs.readFileSync(csvFile, 'utf8').trim().split('\n');
      assert.equal(lines.length, 2001, `header + 2000 rows, got ${lines.length}`);
      const gaps = new Set(lines.slice(1).map((l) => l.split(',')[2]));
      assert.ok(gaps.size > 1000, `the gap moves under the sine (${gaps.size} distinct values)`);
      const head = fs.readFileSync(matFile).subarray(0, 128);
      assert.equal(head.subarray(0, 19).toString('latin1'), 'MATLAB 5.0 MAT-file');
      assert.deepEqual([...head.subarray(124, 128)], [0x00, 0x01, 0x49, 0x4d], 'MAT version 5, little-endian');
      const same = spawnSync(compareBin, [matFile, csvFile], { encoding: 'utf8' });
      assert.equal(same.status, 0, `mat_csv_compare: ${same.stdout}${same.stderr}`);
      assert.match(same.stdout, /the 11 columns of .*, 2000 rows each, are equal bit for bit/);
      // and it does see a difference: one value of the CSV one ulp off
      const cells = lines[1000].split(',');
      const gap = Number(cells[2]);
      const buf = new DataView(new ArrayBuffer(8));
      buf.setFloat64(0, gap);
      buf.setBigUint64(0, buf.getBigUint64(0) + 1n);
      cells[2] = buf.getFloat64(0).toPrecision(17);
      const changed = [...lines];
      changed[1000] = cells.join(',');
      const changedFile = path.join(artifacts, `run-${runId}-changed.csv`);
      fs.writeFileSync(changedFile, changed.join('\n') + '\n');
      const differ = spawnSync(compareBin, [matFile, changedFile], { encoding: 'utf8' });
      assert.equal(differ.status, 1, `mat_csv_compare on a changed CSV: ${differ.stdout}${differ.stderr}`);
      assert.match(differ.stdout, /column 'gap_m' \(variable gap_m\), row 999/);
    });

    await step('"Copy as Python" copies a snippet that loads this CSV with MAGLEV_TOKEN and no secret', async () => {
      await page.getByRole('button', { name: 'Copy as Python' }).click();
      await page.locator('.python-copy .copy-msg', { hasText: 'Copied' }).waitFor({ timeout: 5000 });
      snippet = await page.evaluate(() => navigator.clipboard.readText());
      assert.ok(snippet.includes(`url = "${server.url}/api/runs/${runId}/trace.csv"`), snippet);
      assert.ok(snippet.includes('os.environ["MAGLEV_TOKEN"]'), snippet);
      assert.match(snippet, /"Authorization": "Bearer " \+ os\.environ\["MAGLEV_TOKEN"\]/);
      assert.ok(snippet.includes(`${server.url}/api/tokens`), 'the comment says where a token comes from');
      assert.ok(await page.locator('.python-snippet').isHidden(), 'no fallback when the copy worked');
      // nothing secret: not the session cookie (HttpOnly, the page cannot read it anyway), no password
      for (const c of await context.cookies()) assert.ok(!snippet.includes(c.value), `the cookie ${c.name} is in the snippet`);
      assert.ok(!snippet.includes(STUDENT.password));
    });

    await step('the snippet runs: python3 with a real API token prints the CSV\'s row count', async () => {
      const r = await fetch(`${server.url}/api/tokens`, {
        method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(STUDENT),
      });
      assert.equal(r.status, 201);
      const { token } = await r.json();
      const file = path.join(artifacts, `run-${runId}.py`);
      fs.writeFileSync(file, snippet);
      const out = spawnSync(python, [file], { encoding: 'utf8', env: { ...process.env, MAGLEV_TOKEN: token }, timeout: 60000 });
      assert.equal(out.status, 0, `${python} ${file}: ${out.stdout}${out.stderr}`);
      const header = fs.readFileSync(csvFile, 'utf8').split('\n')[0];
      assert.equal(out.stdout.trim(), `2000 samples: ${header.split(',').join(', ')}`);
      const refused = spawnSync(python, [file], { encoding: 'utf8', env: { ...process.env, MAGLEV_TOKEN: 'not-a-token' }, timeout: 60000 });
      assert.notEqual(refused.status, 0);
      assert.match(refused.stderr, /HTTP Error 401/);
    });

    await step('a refused clipboard: the snippet is shown in the page, selected', async () => {
      await page.evaluate(() => {
        navigator.clipboard.writeText = () => Promise.reject(new DOMException('denied', 'NotAllowedError'));
      });
      await page.getByRole('button', { name: 'Copy as Python' }).click();
      const pre = page.locator('.python-snippet pre');
      await pre.waitFor({ state: 'visible', timeout: 5000 });
      assert.equal(await pre.textContent(), snippet);
      assert.equal((await page.evaluate(() => window.getSelection()?.toString()))?.trimEnd(), snippet.trimEnd(), 'the snippet is selected');
      await shot('27-python-snippet-fallback');
      // at tablet size the snippet's long lines scroll inside its box (the runs table above is
      // wider than a tablet already: that is the history's, not the snippet's)
      await page.setViewportSize({ width: 820, height: 1180 });
      await page.waitForTimeout(300);
      const box = await pre.boundingBox();
      assert.ok(box && box.x + box.width <= 820, `the snippet's box ends at ${box && box.x + box.width}px of 820`);
      await page.setViewportSize({ width: 1280, height: 800 });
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
  console.log(`\n${results.length - failed.length}/${results.length} passed in ${((Date.now() - t0) / 1000).toFixed(1)} s; files in ${artifacts}`);
  if (failed.length) {
    console.error(`the server's log (last 3000 characters):\n${server.log().slice(-3000)}`);
    console.error(`FAILED: ${failed.map((f) => f.name).join('; ')}`);
    process.exit(1);
  }
}

main().catch((e) => {
  console.error(`FAILED: ${e.stack ?? e}`);
  process.exit(1);
});
