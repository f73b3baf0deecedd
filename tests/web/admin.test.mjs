// Browser tests of the LTI pages (issue 17): the admin page and the LMS parts of the instructor's
// course page, in headless chromium (Debian's, through playwright-core from web/) against the real
// server and the test LMS of tests/lti/ (platform.mjs on 127.0.0.2). Run from tests/lti with
// MAGLEV_LAB_BIN, MAGLEV_MIGRATIONS, MAGLEV_WEB_ROOT and ARTIFACTS_DIR (CTest web_admin_tests).
// Each step builds on the ones before (after a failure the rest are reported as not run):
//   - an admin signs in with the password form and, on the admin page, is refused a platform with
//     an http:// endpoint on a non-loopback host and one with an empty client id (the field named,
//     what was typed kept, nothing registered), registers the test LMS, is refused it a second
//     time (409), removes another platform, sees the values to paste into the LMS, and rotates the
//     signing key: the new kid is in the page's key list and at GET /lti/jwks;
//   - an instructor launched from the LMS sees the LMS course on the Instructor tab, syncs the
//     roster (enrolled and staff counts, the learners' LMS names in the students list), syncs it
//     again after a learner left the LMS course (dropped, with the name), and sees the LMS's
//     refusal when it is down;
//   - a teaching assistant who is a learner in another LMS course sees only the course they
//     assist in, without the instructors' controls;
//   - a learner's graded submission shows as "sent" in "Grades in the LMS"; "Send all scores
//     again" with the LMS down shows the score waiting with the LMS's error, then sent.
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

import { ADMIN, adminToken, LAB1_SPEC as spec, registrationOf, startLab, until } from '../lti/lab_server.mjs';
import { startPlatform, ROLES } from '../lti/platform.mjs';

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const { chromium } = createRequire(path.join(repo, 'web', 'package.json'))('playwright-core');
const need = (n) => { const v = process.env[n]; if (!v) throw new Error(`set ${n}`); return v; };
const bin = need('MAGLEV_LAB_BIN'), migrations = need('MAGLEV_MIGRATIONS'), webRoot = need('MAGLEV_WEB_ROOT');
const artifacts = process.env.ARTIFACTS_DIR || fs.mkdtempSync(path.join(os.tmpdir(), 'admin-artifacts-'));
fs.mkdirSync(artifacts, { recursive: true });
const controller = JSON.parse(fs.readFileSync(path.join(repo, 'examples/cauca_pd_table4.json'), 'utf8')).controller;
const CONTEXT = { id: 'c-lms', label: 'MAG101', title: 'Maglev 101' };
const OTHER = { id: 'c-other', label: 'CTL200', title: 'Control 200' };
const PROF = { sub: 'prof-1', name: 'Grace Hopper' };
const TA = { sub: 'ta-1', name: 'Tom Assistant' };
const ADA = { sub: 'ada-1', name: 'Ada Lovelace' };
const BOB = { sub: 'bob-1', name: 'Bob Babbage' };
const member = (u, roles) => ({ user_id: u.sub, name: u.name, roles });

const lab = await startLab({ bin, migrations, webRoot });
const url = lab.url;
const platform = await startPlatform({ toolBase: url });
const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args: ['--no-sandbox'] });
const pageErrors = [];
const results = [];
let failed = false;
async function step(name, f) {
  if (failed) { results.push(`skip ${name}`); console.log(`skip ${name} (an earlier step failed)`); return; }
  const t = Date.now();
  try {
    await f();
    console.log(`ok   ${name} (${Date.now() - t} ms)`);
    results.push(`ok   ${name}`);
  } catch (e) {
    failed = true;
    console.log(`FAIL ${name}\n${e.stack}`);
    results.push(`FAIL ${name}`);
  }
}
async function newPage(who) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 900 } });
  const page = await context.newPage();
  page.setDefaultTimeout(15000);
  page.on('pageerror', (e) => pageErrors.push(`${who}: ${e.message}`));
  page.on('dialog', (d) => void d.accept());   // the confirms of remove and rotate
  return { context, page };
}
/** The lab's API as the signed-in user of a browser context (its session cookie). */
const apiAs = (context) => async (method, p, body) => {
  const r = await context.request.fetch(url + p, { method, headers: { 'Content-Type': 'application/json', Origin: url },
    data: body === undefined ? undefined : JSON.stringify(body) });
  return { status: r.status(), json: await r.json().catch(() => null) };
};
/** A launch from the LMS in a browser context; resolves the lab course's id it lands on. */
async function launchInto(page, user, roles, context) {
  const { loginUrl } = platform.prepareLaunch({ user, roles, context });
  await page.goto(loginUrl);
  await page.waitForURL(/127\.0\.0\.1:\d+\/#\/courses\/\d+$/, { timeout: 20000 });
  return Number(/(\d+)$/.exec(page.url())[1]);
}
async function openInstructorTab(page) {
  const tab = page.locator('.tab[data-tab="instructor"]');
  await tab.waitFor({ state: 'visible' });
  await tab.click();
  await page.locator('#instructor .course-list').waitFor();
}

const token = await adminToken(url);
const adminApi = async (method, p, body) => {
  const r = await fetch(url + p, { method, headers: { 'Content-Type': 'application/json', Authorization: `Bearer ${token}` },
    body: body === undefined ? undefined : JSON.stringify(body) });
  return { status: r.status, json: await r.json().catch(() => null) };
};
const registered = async () => (await adminApi('GET', '/api/admin/lti/platforms')).json.platforms;
const state = {};
try {
  const A = await newPage('admin');
  const ap = A.page;
  const form = ap.locator('#admin form.lti-form');
  const fill = async (reg) => {
    for (const k of ['name', 'issuer', 'client_id', 'auth_endpoint', 'token_endpoint', 'jwks_url']) await form.locator(`[name="${k}"]`).fill(reg[k]);
    await form.locator('[name="deployment_ids"]').fill(reg.deployment_ids.join('\n'));
  };
  const good = registrationOf(platform);

  await step('an admin signs in with the password form and opens the admin page', async () => {
    await ap.goto(url + '/');
    await ap.getByLabel('User name').fill(ADMIN.username);
    await ap.getByLabel('Password').fill(ADMIN.password);
    await ap.getByRole('button', { name: 'Sign in' }).click();
    await ap.locator('#bench form.setup').waitFor({ state: 'visible' });
    await ap.getByRole('button', { name: 'Admin', exact: true }).click();
    await ap.locator('#admin .plist td.empty', { hasText: 'No platform registered yet' }).waitFor();
    // every field of the form has its label
    for (const label of ['Name', 'Issuer (platform ID)', 'Client ID', 'Deployment IDs', 'Authorization endpoint', 'Token endpoint', 'Key set URL'])
      assert.equal(await form.getByLabel(new RegExp(`^${label.replace(/[()]/g, '\\$&')}`)).count(), 1, `one field labelled ${label}`);
  });

  await step('an http:// endpoint on a non-loopback host is refused with the field named; what was typed stays', async () => {
    await fill({ ...good, auth_endpoint: 'http://lms.example.edu/auth' });
    await ap.getByRole('button', { name: 'Register the platform' }).click();
    const err = ap.locator('#admin .adm-form-error[role="alert"]');
    await err.filter({ hasText: 'Not registered' }).waitFor();
    const text = await err.innerText();
    assert.match(text, /^Not registered: Authorization endpoint \(OIDC authentication request URL\): http:\/\/lms\.example\.edu\/auth is not usable/, text);
    assert.match(await form.locator('.field.invalid').getAttribute('data-field'), /^auth_endpoint$/);
    assert.equal(await form.locator('.field.invalid').count(), 1);
    assert.equal(await form.locator('[name="client_id"]').inputValue(), good.client_id, 'the typed values stay');
    assert.equal(await form.locator('[name="auth_endpoint"]').inputValue(), 'http://lms.example.edu/auth');
    assert.equal((await registered()).length, 0, 'nothing registered');
  });

  await step('an empty client id is refused with the field named', async () => {
    await fill({ ...good, client_id: '' });
    await ap.getByRole('button', { name: 'Register the platform' }).click();
    const err = ap.locator('#admin .adm-form-error');
    await err.filter({ hasText: 'Client ID' }).waitFor();
    assert.match(await err.innerText(), /^Not registered: Client ID: must be 1 to \d+ characters$/);
    assert.equal(await form.locator('.field.invalid').getAttribute('data-field'), 'client_id');
    assert.equal(await form.locator('[name="auth_endpoint"]').inputValue(), good.auth_endpoint, 'the corrected field stays');
    assert.equal((await registered()).length, 0, 'nothing registered');
  });

  await step('the admin registers the test LMS through the form and sees it listed', async () => {
    await fill(good);
    await ap.getByRole('button', { name: 'Register the platform' }).click();
    await ap.locator('#admin .adm-form-note', { hasText: `Registered Test LMS (${platform.issuer}, client id ${platform.clientId})` }).waitFor();
    assert.equal(await ap.locator('#admin .adm-form-error').innerText(), '');
    assert.equal(await form.locator('[name="issuer"]').inputValue(), '', 'the form is emptied');
    const list = await registered();
    assert.equal(list.length, 1);
    assert.deepEqual({ ...list[0], id: undefined, created_at_ms: undefined }, { ...good, id: undefined, created_at_ms: undefined });
    const row = ap.locator(`#admin .plist tr[data-platform-id="${list[0].id}"]`);
    await row.waitFor();
    const cells = await row.locator('td').allInnerTexts();
    assert.equal(cells[0], 'Test LMS');
    assert.equal(cells[1], platform.issuer);
    assert.equal(cells[2], platform.clientId);
    assert.equal(cells[3], platform.deploymentId);
    for (const u of [platform.authUrl, platform.tokenUrl, platform.jwksUrl]) assert.ok(cells[4].includes(u), `${u} in ${cells[4]}`);
    assert.equal(await ap.locator('#admin .plist tbody tr').count(), 1);
  });

  await step('the same issuer and client id again is refused (409)', async () => {
    await fill(good);
    await ap.getByRole('button', { name: 'Register the platform' }).click();
    await ap.locator('#admin .adm-form-error', { hasText: 'registered already' }).waitFor();
    assert.equal((await registered()).length, 1);
  });

  await step('the admin removes a platform after the confirm', async () => {
    const other = await adminApi('POST', '/api/admin/lti/platforms', { ...good, name: 'Old Moodle', client_id: 'old-client' });
    assert.equal(other.status, 201, JSON.stringify(other.json));
    await ap.locator('#admin .adm-platforms').getByRole('button', { name: 'Refresh' }).click();
    await ap.getByRole('button', { name: 'Remove the platform Old Moodle' }).click();
    await ap.locator('#admin .adm-list-note', { hasText: 'Removed Old Moodle.' }).waitFor();
    assert.deepEqual((await registered()).map((p) => p.name), ['Test LMS']);
    assert.equal(await ap.locator('#admin .plist tbody tr').count(), 1);
  });

  await step('the values to paste into the LMS are shown, with copy buttons', async () => {
    const conf = (await adminApi('GET', '/api/admin/lti/configuration')).json;
    assert.equal(await ap.getByLabel('Initiate login URL (OIDC login)', { exact: true }).inputValue(), url + '/lti/login');
    assert.equal(await ap.getByLabel('Initiate login URL (OIDC login)', { exact: true }).inputValue(), conf.initiate_login_url);
    assert.equal(await ap.getByLabel('Public keyset URL (JWKS)', { exact: true }).inputValue(), url + '/lti/jwks');
    assert.equal(await ap.getByLabel('Redirection URI', { exact: true }).inputValue(), conf.redirect_uris[0]);
    assert.equal(await ap.getByLabel('Tool URL (target link URI)', { exact: true }).inputValue(), conf.tool_url);
    await ap.getByRole('button', { name: 'Copy: Initiate login URL (OIDC login)' }).click();
    const msg = ap.locator('#admin .config-row[data-key="initiate_login_url"] .copy-msg');
    await msg.filter({ hasText: /Copied|Selected/ }).waitFor();
    if (/Selected/.test(await msg.innerText()))
      assert.equal(await ap.evaluate(() => { const e = document.activeElement; return e.value.slice(e.selectionStart, e.selectionEnd); }), conf.initiate_login_url);
  });

  await step('the admin rotates the signing key and sees the new kid, also at GET /lti/jwks', async () => {
    const before = (await (await fetch(url + '/lti/jwks')).json()).keys.map((k) => k.kid);
    assert.ok(before.length >= 1);
    assert.deepEqual(await ap.locator('#admin .kids li code').allInnerTexts(), before);
    await ap.getByRole('button', { name: 'Rotate the signing key' }).click();
    const note = ap.locator('#admin .key-note[role="status"]');
    await note.filter({ hasText: 'New key' }).waitFor();
    const kid = await note.getAttribute('data-kid');
    assert.ok(kid && !before.includes(kid), `a new kid (${kid})`);
    assert.match(await note.innerText(), new RegExp(`^New key ${kid}: published now, signs from .+\\.$`));
    const after = (await (await fetch(url + '/lti/jwks')).json()).keys.map((k) => k.kid);
    assert.ok(after.includes(kid), 'the new kid is published');
    assert.ok(before.every((k) => after.includes(k)), 'the old key stays published');
    await ap.locator(`#admin .kids li[data-kid="${kid}"]`, { hasText: 'new' }).waitFor();
    assert.deepEqual(await ap.locator('#admin .kids li code').allInnerTexts(), after);
    await ap.screenshot({ path: path.join(artifacts, 'admin-page.png'), fullPage: true });
  });

  await step('the admin registers a rig station, sees its token once, and revokes it', async () => {
    const box = ap.locator('#admin .adm-stations');
    await box.getByLabel(/New station/).fill('Room 101');
    await box.getByRole('button', { name: 'Register the station' }).click();
    await box.locator('#st-form-error', { hasText: /body\.name = 'Room 101': may hold only a-z, 0-9 and '-'/ }).waitFor();
    assert.equal(await box.locator('.stlist tbody tr[data-station-id]').count(), 0, 'nothing registered');
    await box.getByLabel(/New station/).fill('etse-room-101');
    await box.getByRole('button', { name: 'Register the station' }).click();
    const token = await box.getByLabel('The token of etse-room-101').inputValue();
    assert.match(token, /^mls_[A-Za-z0-9_-]{43}$/);
    const row = box.locator('.stlist tbody tr[data-station-id]', { hasText: 'etse-room-101' });
    await row.locator('td.st', { hasText: 'never connected' }).waitFor();
    await box.screenshot({ path: path.join(artifacts, 'admin-stations.png') });
    const listed = await (await fetch(url + '/api/admin/stations', { headers: { Authorization: `Bearer ${await adminToken(url)}` } })).text();
    assert.ok(!listed.includes(token), 'the token is not listed again');
    // the station's process connects with it: online, with its versions; gone: offline, with why
    const tokenFile = path.join(fs.mkdtempSync(path.join(os.tmpdir(), 'station-')), 'token');
    fs.writeFileSync(tokenFile, token + '\n');
    const station = spawn(bin, ['rig-station', '--server', url.replace('http://', 'ws://'), '--token-file', tokenFile,
      '--spool', path.join(path.dirname(tokenFile), 'spool.sqlite')], { stdio: 'ignore' });
    try {
      await until('the station online', async () => {
        await box.getByRole('button', { name: 'Refresh' }).click();
        return (await row.locator('td.st').innerText()) === 'online';
      }, 20000);
      assert.match(await row.locator('td.st-link').innerText(), /^maglev-lab \S+, protocol 2 · no rigs · round trip /);
      await box.screenshot({ path: path.join(artifacts, 'admin-stations-online.png') });
    } finally {
      station.kill('SIGKILL');
    }
    await until('the station offline', async () => {
      await box.getByRole('button', { name: 'Refresh' }).click();
      return (await row.locator('td.st').innerText()) === 'offline';
    }, 20000);
    assert.match(await row.locator('td.st-link').innerText(), /the link was lost|closed/);
    await ap.reload();
    await ap.locator('#admin .adm-stations .stlist tbody tr[data-station-id]').first().waitFor();
    assert.equal(await ap.locator('#admin .adm-stations .token-value').count(), 0, 'nor shown again');
    await ap.getByRole('button', { name: 'Revoke the station etse-room-101' }).click();
    await ap.locator('#admin .adm-stations .stlist td.st', { hasText: 'revoked' }).waitFor();
    assert.equal(await ap.getByRole('button', { name: 'Revoke the station etse-room-101' }).count(), 0);
  });
  await A.context.close();

  const T = await newPage('instructor');
  const tp = T.page;
  const detail = tp.locator('#instructor .course-detail');
  const students = () => detail.locator('.stud tbody tr[data-student]');
  platform.setMembers(CONTEXT.id, [member(PROF, [ROLES.INSTRUCTOR]), member(TA, [ROLES.TEACHING_ASSISTANT]),
    member(ADA, [ROLES.LEARNER]), member(BOB, [ROLES.LEARNER])]);

  await step('an instructor launched from the LMS sees the LMS course on the Instructor tab', async () => {
    state.courseId = await launchInto(tp, PROF, [ROLES.INSTRUCTOR], CONTEXT);
    await openInstructorTab(tp);
    await tp.locator(`.course-btn[data-course-id="${state.courseId}"]`).click();
    await detail.locator('[data-testid="lms-link"]', { hasText: 'Linked to LMS course Maglev 101' }).waitFor();
    assert.equal(await detail.getAttribute('data-my-role'), 'instructor');
    assert.equal(await students().count(), 0);
  });

  await step('"Sync roster" enrols the LMS course\'s learners, shown by their LMS names', async () => {
    await detail.getByRole('button', { name: 'Sync roster from the LMS' }).click();
    const msg = detail.locator('.sync-msg[role="status"]');
    await msg.filter({ hasText: 'Roster synced' }).waitFor();
    assert.equal(await msg.innerText(), 'Roster synced from the LMS (4 members): enrolled 2 · already enrolled 0 · staff 2 · dropped 0.');
    assert.equal(await students().count(), 2);
    const names = await detail.locator('.stud .display-name').allInnerTexts();
    assert.deepEqual(names.sort(), ['Ada Lovelace', 'Bob Babbage']);
    for (const u of await students().evaluateAll((rows) => rows.map((r) => r.dataset.student))) assert.match(u, /^lti-[0-9a-f]{16}$/);
    assert.match(await detail.locator('.students h3').innerText(), /Students \(2\)/);
  });

  await step('a learner who left the LMS course is dropped at the next sync, by name', async () => {
    platform.setMembers(CONTEXT.id, [member(PROF, [ROLES.INSTRUCTOR]), member(TA, [ROLES.TEACHING_ASSISTANT]), member(ADA, [ROLES.LEARNER])]);
    const bob = await detail.locator('.stud tr[data-student]', { hasText: 'Bob Babbage' }).getAttribute('data-student');
    await detail.getByRole('button', { name: 'Sync roster from the LMS' }).click();
    const msg = detail.locator('.sync-msg');
    await msg.filter({ hasText: 'dropped 1' }).waitFor();
    assert.equal(await msg.innerText(), `Roster synced from the LMS (3 members): enrolled 0 · already enrolled 1 · staff 2 · dropped 1: Bob Babbage (${bob}).`);
    assert.deepEqual(await detail.locator('.stud .display-name').allInnerTexts(), ['Ada Lovelace']);
    await tp.screenshot({ path: path.join(artifacts, 'course-page-lms.png'), fullPage: true });
  });

  await step('with the LMS down the sync shows the LMS\'s refusal and changes nothing', async () => {
    platform.setDown('503');
    try {
      await detail.getByRole('button', { name: 'Sync roster from the LMS' }).click();
      const err = detail.locator('.sync-error[role="alert"]');
      await err.filter({ hasText: 'The LMS did not give the roster' }).waitFor();
      assert.match(await err.innerText(), /503/);
      assert.equal(await detail.locator('.sync-msg').innerText(), '');
      assert.equal(await students().count(), 1);
      await tp.screenshot({ path: path.join(artifacts, 'course-page-lms-down.png'), fullPage: true });
    } finally {
      platform.setDown(null);
    }
  });

  await step('a teaching assistant (a learner elsewhere) sees only the course they assist in, without the instructors\' controls', async () => {
    const X = await newPage('other-instructor');
    await launchInto(X.page, { sub: 'prof-2', name: 'Other Prof' }, [ROLES.INSTRUCTOR], OTHER);
    await X.context.close();
    const S = await newPage('assistant');
    const sp = S.page;
    await launchInto(sp, TA, [ROLES.LEARNER], OTHER);
    await launchInto(sp, TA, [ROLES.TEACHING_ASSISTANT], CONTEXT);
    await openInstructorTab(sp);
    const buttons = sp.locator('#instructor .course-btn');
    await buttons.first().waitFor();
    assert.deepEqual(await buttons.evaluateAll((bs) => bs.map((b) => b.querySelector('b').textContent)), ['Maglev 101']);
    const courses = (await apiAs(S.context)('GET', '/api/courses')).json.courses;
    assert.deepEqual(courses.map((c) => `${c.name}:${c.my_role}`).sort(), ['Control 200:student', 'Maglev 101:assistant']);
    await buttons.first().click();
    const d = sp.locator('#instructor .course-detail');
    await d.locator('[data-testid="assistant-hint"]').waitFor();
    assert.equal(await d.getAttribute('data-my-role'), 'assistant');
    assert.equal(await d.getByRole('button', { name: 'Sync roster from the LMS' }).isDisabled(), true);
    assert.equal(await d.getByRole('button', { name: 'New code' }).count(), 0);
    assert.equal(await d.getByRole('button', { name: 'New assignment' }).count(), 0);
    assert.equal(await d.locator('form.enrol').isVisible(), false);
    assert.equal(await d.getByRole('button', { name: /^Remove / }).count(), 0);
    assert.equal(await d.locator('.stud .display-name').innerText(), 'Ada Lovelace');
    assert.equal(await sp.locator('#instructor form.new-course').isVisible(), false, 'a student account creates no course');
    await sp.screenshot({ path: path.join(artifacts, 'course-page-assistant.png'), fullPage: true });
    await S.context.close();
  });

  await step('a learner\'s graded submission shows as sent in "Grades in the LMS"', async () => {
    const teacher = apiAs(T.context);
    const created = await teacher('POST', `/api/courses/${state.courseId}/assignments`, { title: 'Lab 1: PD', spec });
    assert.equal(created.status, 201, JSON.stringify(created.json));
    state.assignmentId = created.json.id;
    const L = await newPage('learner');
    await launchInto(L.page, ADA, [ROLES.LEARNER], CONTEXT);
    const sub = await apiAs(L.context)('POST', `/api/assignments/${state.assignmentId}/submissions`, { controller });
    assert.equal(sub.status, 202, JSON.stringify(sub.json));
    await L.context.close();
    const [score] = await until('the score at the LMS', () => { const s = platform.scores.filter((x) => x.userId === ADA.sub); return s.length && s; }, 90000);
    state.points = score.scoreGiven;
    await until('the outbox row sent', async () => (await teacher('GET', `/api/assignments/${state.assignmentId}/scores`)).json.scores[0]?.state === 'sent');
    await tp.locator(`.course-btn[data-course-id="${state.courseId}"]`).click();
    await tp.getByRole('button', { name: 'Grades in the LMS of Lab 1: PD' }).click();
    const rows = tp.locator('#instructor .panel table.scores tbody tr.score');
    await rows.first().waitFor();
    assert.equal(await rows.count(), 1);
    const cells = await rows.first().locator('td').allInnerTexts();
    assert.match(cells[0], /^Ada Lovelace\s+lti-[0-9a-f]{16}$/);
    assert.equal(cells[1], `${Number(state.points.toPrecision(4))} / 100`);
    assert.equal(cells[2], 'sent');
    assert.equal(cells[3], '1');
    assert.equal(cells[6], '');
  });

  await step('"Send all scores again" with the LMS down: the score waits with the LMS\'s error, then is sent', async () => {
    const before = platform.scores.filter((x) => x.userId === ADA.sub).length;
    platform.setDown('503');
    const rows = tp.locator('#instructor .panel table.scores tbody tr.score');
    try {
      await tp.getByRole('button', { name: 'Send all scores again' }).click();
      await tp.locator('#instructor .scores-note', { hasText: '1 score on the way to the LMS.' }).waitFor();
      const waiting = rows.first().and(tp.locator('[data-state="pending"]'));
      await waiting.filter({ hasText: '503' }).waitFor({ timeout: 30000 });
      const cells = await waiting.locator('td').allInnerTexts();
      assert.equal(cells[2], 'waiting');
      assert.match(cells[5], /^next attempt /);
      assert.match(cells[6], /503/);
      await tp.screenshot({ path: path.join(artifacts, 'lms-scores-waiting.png'), fullPage: true });
    } finally {
      platform.setDown(null);
    }
    await rows.first().and(tp.locator('[data-state="sent"]')).waitFor({ timeout: 60000 });   // the page polls while one waits
    assert.equal(await rows.count(), 2);
    assert.deepEqual(await rows.evaluateAll((rs) => rs.map((r) => r.dataset.state)), ['sent', 'sent']);
    assert.equal(platform.scores.filter((x) => x.userId === ADA.sub).length, before + 1);
    await tp.screenshot({ path: path.join(artifacts, 'lms-scores.png'), fullPage: true });
  });
  await T.context.close();

  await step('no page error', async () => { assert.deepEqual(pageErrors, []); });
} finally {
  await browser.close();
  await platform.close();
  await lab.stop();
}
console.log(results.join('\n'));
if (failed) { console.log('failed'); process.exit(1); }
console.log('all passed');
