// The LTI 1.3 launch in headless chromium (Debian's, through playwright-core from web/): the test
// LMS (tests/lti/platform.mjs) on 127.0.0.2, the lab on 127.0.0.1, two different sites, so the
// launch is a real cross-site form post and the state cookie (SameSite=None; Secure) has to
// survive it. Checks that an instructor's launch ends signed in on the lab's page, and that a
// launch with a forged signature ends on the refusal page with no session cookie. Run with
// MAGLEV_LAB_BIN, MAGLEV_MIGRATIONS, MAGLEV_WEB_ROOT and ARTIFACTS_DIR (CTest lti_browser_tests).
import assert from 'node:assert/strict';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

import { adminToken, registrationOf, startLab } from './lab_server.mjs';
import { startPlatform, ROLES } from './platform.mjs';

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const { chromium } = createRequire(path.join(repo, 'web', 'package.json'))('playwright-core');
const need = (n) => { const v = process.env[n]; if (!v) throw new Error(`set ${n}`); return v; };
const bin = need('MAGLEV_LAB_BIN'), migrations = need('MAGLEV_MIGRATIONS'), webRoot = need('MAGLEV_WEB_ROOT');
const artifacts = process.env.ARTIFACTS_DIR || fs.mkdtempSync(path.join(os.tmpdir(), 'lti-artifacts-'));
fs.mkdirSync(artifacts, { recursive: true });

const lab = await startLab({ bin, migrations, webRoot });
const url = lab.url;
const platform = await startPlatform({ toolBase: url });
const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args: ['--no-sandbox'] });
let failures = 0;
async function check(name, f) {
  try { await f(); console.log(`ok   ${name}`); } catch (e) { failures++; console.log(`FAIL ${name}\n${e.stack}`); }
}
try {
  const token = await adminToken(url);
  const reg = await fetch(url + '/api/admin/lti/platforms', { method: 'POST',
    headers: { 'Content-Type': 'application/json', Authorization: `Bearer ${token}` }, body: JSON.stringify(registrationOf(platform)) });
  assert.equal(reg.status, 201, await reg.text());

  await check('an instructor launched from the LMS lands on the lab signed in', async () => {
    const context = await browser.newContext();
    const page = await context.newPage();
    const { loginUrl } = platform.prepareLaunch({ user: { sub: 'teacher-1', name: 'Grace Hopper' }, roles: [ROLES.INSTRUCTOR],
      context: { id: 'c-1', title: 'Maglev 101' } });
    await page.goto(loginUrl);
    await page.waitForURL(/127\.0\.0\.1:\d+\/#\/courses\/\d+$/, { timeout: 20000 });
    const cookies = await context.cookies(url);
    assert.ok(cookies.some((c) => c.name === 'maglev_session' && c.httpOnly), 'the session cookie');
    assert.ok(!cookies.some((c) => c.name.startsWith('mlab_lti_')), 'the launch state cookie is gone');
    // the header's signed-in user: the LMS's name, staff of the course (a student account otherwise)
    await page.getByText('Grace Hopper (course staff)', { exact: true }).waitFor({ timeout: 10000 });
    assert.match(await page.locator('.who').getAttribute('title'), /^user name lti-[0-9a-f]{16}$/);
    assert.ok(await page.locator('.tab[data-tab="instructor"]').isVisible(), 'the Instructor tab');
    await page.screenshot({ path: path.join(artifacts, 'lti-launch.png') });
    await context.close();
  });

  await check('a launch with a forged signature shows why and signs nobody in', async () => {
    const context = await browser.newContext();
    const page = await context.newPage();
    const { loginUrl } = platform.prepareLaunch({ user: { sub: 'mallory' }, roles: [ROLES.INSTRUCTOR], context: { id: 'c-1' }, tamper: 'bad-signature' });
    await page.goto(loginUrl);
    await page.getByRole('heading', { name: 'The lab could not start from your LMS' }).waitFor({ timeout: 20000 });
    assert.match(await page.textContent('body'), /signature does not verify/);
    assert.ok(!(await context.cookies(url)).some((c) => c.name === 'maglev_session'));
    await page.screenshot({ path: path.join(artifacts, 'lti-refused.png') });
    await context.close();
  });
} finally {
  await browser.close();
  await platform.close();
  await lab.stop();
}
if (failures) { console.log(`${failures} failed`); process.exit(1); }
console.log('all passed');
