// The whole LMS path in headless chromium (Debian's, through playwright-core from web/), against
// the independent test LMS (tests/lti/platform.mjs) on 127.0.0.2 while the lab is on 127.0.0.1:
//   1. an instructor adds a lab activity from the LMS (Deep Linking 2.0): the picker lists the
//      course's assignments, the choice goes back to the LMS as a signed LtiResourceLink with a
//      line item, and the LMS (jose) verifies it against the lab's key set;
//   2. a student launches that link, lands on the assignment, submits the lab bench's controller;
//   3. the grade arrives at the LMS on the line item the LMS made for the link.
// And the refusals: the picker's request is single-use, and a learner cannot add activities.
// Run with MAGLEV_LAB_BIN, MAGLEV_MIGRATIONS, MAGLEV_WEB_ROOT, MAGLEV_SOURCE_DIR and ARTIFACTS_DIR
// (CTest lti_deep_link_tests).
import assert from 'node:assert/strict';
import fs from 'node:fs';
import { createRequire } from 'node:module';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

import { adminToken, LAB1_SPEC as spec, registrationOf, startLab, until } from './lab_server.mjs';
import { startPlatform, ROLES } from './platform.mjs';

const repo = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const { chromium } = createRequire(path.join(repo, 'web', 'package.json'))('playwright-core');
const need = (n) => { const v = process.env[n]; if (!v) throw new Error(`set ${n}`); return v; };
const bin = need('MAGLEV_LAB_BIN'), migrations = need('MAGLEV_MIGRATIONS'), webRoot = need('MAGLEV_WEB_ROOT');
const artifacts = process.env.ARTIFACTS_DIR || fs.mkdtempSync(path.join(os.tmpdir(), 'lti-artifacts-'));
fs.mkdirSync(artifacts, { recursive: true });

const context = { id: 'ctx-dl', label: 'MAG-DL', title: 'Maglev with deep links' };
const PROF = { sub: 'prof-dl', name: 'Grace Hopper' };
const ADA = { sub: 'ada-dl', name: 'Ada Lovelace' };


let failures = 0, skipRest = false;
async function check(name, f) {
  if (skipRest) { failures++; console.log(`SKIP ${name} (an earlier step failed)`); return; }
  try { await f(); console.log(`ok   ${name}`); } catch (e) { failures++; skipRest = true; console.log(`FAIL ${name}\n${e.stack}`); }
}

const lab = await startLab({ bin, migrations, webRoot });
const platform = await startPlatform({ toolBase: lab.url });
const browser = await chromium.launch({ executablePath: '/usr/bin/chromium', args: ['--no-sandbox'] });
const state = {};
try {
  const reg = await fetch(lab.url + '/api/admin/lti/platforms', { method: 'POST',
    headers: { 'Content-Type': 'application/json', Authorization: `Bearer ${await adminToken(lab.url)}` },
    body: JSON.stringify(registrationOf(platform)) });
  assert.equal(reg.status, 201, await reg.text());
  const teacher = await browser.newContext();
  const tp = await teacher.newPage();
  const student = await browser.newContext();
  const sp = await student.newPage();

  await check("the instructor's first launch opens the course on the instructor's page", async () => {
    await tp.goto(platform.prepareLaunch({ user: PROF, roles: [ROLES.INSTRUCTOR], context }).loginUrl);
    await tp.waitForURL(/127\.0\.0\.1:\d+\/#\/courses\/\d+$/, { timeout: 20000 });
    state.courseId = Number(/(\d+)$/.exec(tp.url())[1]);
    await tp.getByText('Grace Hopper (course staff)').waitFor({ timeout: 10000 });
    await tp.locator(`#instructor .course-detail[data-course-id="${state.courseId}"]`).waitFor({ timeout: 10000 });
    assert.ok(await tp.locator('.tab[data-tab="instructor"]').isVisible(), 'the Instructor tab');
    // an assignment, made through the page's own session (same origin, JSON)
    const made = await tp.evaluate(async ([id, s]) => {
      const r = await fetch(`/api/courses/${id}/assignments`, { method: 'POST', headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ title: 'Lab 1: PD', spec: s }) });
      return { status: r.status, body: await r.json() };
    }, [state.courseId, spec]);
    assert.equal(made.status, 201, JSON.stringify(made.body));
    state.assignmentId = made.body.id;
  });

  await check('the instructor adds it from the LMS with deep linking; the LMS verifies the signed answer', async () => {
    const { loginUrl } = platform.prepareLaunch({ user: PROF, roles: [ROLES.INSTRUCTOR], context, messageType: 'LtiDeepLinkingRequest',
      deepLinking: { data: 'opaque-dl-1', accept_multiple: false, accept_lineitem: true } });
    await tp.goto(loginUrl);
    await tp.waitForURL(/\/#\/deep-link\/[^/]+$/, { timeout: 20000 });
    state.pickerUrl = tp.url();
    const picker = tp.locator('#deeplink');
    await picker.getByRole('heading', { name: 'Add a lab activity to Test LMS' }).waitFor({ timeout: 10000 });
    await picker.getByLabel(/Lab 1: PD/).check();
    await tp.screenshot({ path: path.join(artifacts, 'lti-deep-link-picker.png') });
    await picker.getByRole('button', { name: 'Add to the LMS' }).click();
    // the lab's answer page posts the JWT to the LMS's return URL by itself
    await tp.getByRole('heading', { name: 'Deep link received' }).waitFor({ timeout: 20000 });
    assert.match(tp.url(), /^http:\/\/127\.0\.0\.2:\d+\/deeplink\/return$/);
    assert.equal(platform.deepLinks.length, 1);
    const dl = platform.deepLinks[0];
    assert.equal(dl.data, 'opaque-dl-1', 'the request data came back unchanged');
    assert.equal(dl.contentItems.length, 1);
    const [item] = dl.contentItems;
    assert.equal(item.type, 'ltiResourceLink');
    assert.equal(item.title, 'Lab 1: PD');
    assert.deepEqual(item.custom, { maglev_assignment_id: String(state.assignmentId) });
    assert.deepEqual(item.lineItem, { scoreMaximum: 100, label: 'Lab 1: PD', resourceId: `maglev-assignment-${state.assignmentId}`,
      tag: `maglev-assignment-${state.assignmentId}` });
    assert.equal(dl.payload['https://purl.imsglobal.org/spec/lti/claim/deployment_id'], platform.deploymentId);
    state.link = dl.resourceLinks[0];
    assert.ok(state.link.lineItemId, 'the LMS made a line item for the link');
  });

  await check('the deep linking request answers once: the same address again says so', async () => {
    await tp.goto(state.pickerUrl);
    await tp.locator('#deeplink [role=alert]', { hasText: /answered already, or it expired/ }).waitFor({ timeout: 10000 });
    assert.equal(platform.deepLinks.length, 1, 'nothing more reached the LMS');
  });

  await check("a pending request is its launcher's only, refuses a foreign origin, and a cancel adds nothing", async () => {
    const { loginUrl } = platform.prepareLaunch({ user: PROF, roles: [ROLES.INSTRUCTOR], context, messageType: 'LtiDeepLinkingRequest',
      deepLinking: { data: 'opaque-dl-2' } });
    await tp.goto(loginUrl);
    await tp.waitForURL(/\/#\/deep-link\/[^/]+$/, { timeout: 20000 });
    const token = decodeURIComponent(/deep-link\/([^/]+)$/.exec(tp.url())[1]);
    await tp.locator('#deeplink').getByRole('button', { name: 'Add to the LMS' }).waitFor();
    // another lab user with the token: as if there were none
    const stranger = await fetch(`${lab.url}/api/lti/deep-links/${token}`, { headers: { Authorization: `Bearer ${await adminToken(lab.url)}` } });
    assert.equal(stranger.status, 404, await stranger.text());
    // the instructor's own cookie, but posted from another site's page: refused, the request kept
    const cookie = (await teacher.cookies(lab.url)).filter((c) => c.name === 'maglev_session').map((c) => `${c.name}=${c.value}`).join('; ');
    const forged = await fetch(`${lab.url}/lti/deep-links/${token}`, { method: 'POST', redirect: 'manual',
      headers: { Cookie: cookie, Origin: 'http://evil.example', 'Content-Type': 'application/x-www-form-urlencoded' },
      body: new URLSearchParams({ assignment_id: String(state.assignmentId) }) });
    assert.equal(forged.status, 403, await forged.text());
    assert.equal((await fetch(`${lab.url}/api/lti/deep-links/${token}`, { headers: { Cookie: cookie } })).status, 200, 'still waiting');
    await tp.locator('#deeplink').getByRole('button', { name: 'Cancel: add nothing' }).click();
    await tp.getByRole('heading', { name: 'Deep link received' }).waitFor({ timeout: 20000 });
    assert.equal(platform.deepLinks.length, 2);
    assert.equal(platform.deepLinks[1].data, 'opaque-dl-2');
    assert.deepEqual(platform.deepLinks[1].contentItems, [], 'nothing added');
    assert.equal(platform.deepLinks[1].msg, 'No lab assignment was added.');
  });

  await check('a learner cannot add lab activities: a clear page, and nothing kept', async () => {
    const ctx = await browser.newContext();
    const p = await ctx.newPage();
    await p.goto(platform.prepareLaunch({ user: { sub: 'mallory-dl' }, roles: [ROLES.LEARNER], context, messageType: 'LtiDeepLinkingRequest' }).loginUrl);
    await p.getByRole('heading', { name: 'The lab could not start from your LMS' }).waitFor({ timeout: 20000 });
    assert.match(await p.textContent('body'), /only an instructor of the course adds lab activities/);
    assert.ok(!(await ctx.cookies(lab.url)).some((c) => c.name === 'maglev_session'), 'nobody signed in');
    await ctx.close();
  });

  await check("the student's launch of the link lands on the assignment", async () => {
    await sp.goto(platform.prepareLaunch({ user: ADA, roles: [ROLES.LEARNER], context,
      resourceLink: { id: state.link.id, title: state.link.title }, custom: state.link.custom, lineItem: state.link.lineItemId }).loginUrl);
    await sp.waitForURL(new RegExp(`/#/assignments/${state.assignmentId}$`), { timeout: 20000 });
    await sp.getByText('Ada Lovelace (student)').waitFor({ timeout: 10000 });
    const card = sp.locator(`#courses article.assignment.focused[data-assignment-id="${state.assignmentId}"]`);
    await card.getByRole('heading', { name: 'Lab 1: PD' }).waitFor({ timeout: 10000 });
    assert.ok(await sp.locator('#courses').isVisible(), 'the Courses view is open');
    await sp.screenshot({ path: path.join(artifacts, 'lti-student-assignment.png') });
  });

  await check("the student submits the bench's controller and the grade arrives at the LMS on the link's line item", async () => {
    await sp.getByRole('button', { name: 'Lab bench' }).click();
    await sp.locator('#preset-cauca-lowcost').check();
    await sp.locator('#design').selectOption('2');   // the paper's PD design (Table 4)
    await sp.waitForTimeout(100);
    await sp.getByRole('button', { name: 'Courses', exact: true }).click();
    const card = sp.locator(`#courses article.assignment[data-assignment-id="${state.assignmentId}"]`);
    await card.getByLabel("the lab bench's current controller").check();
    const resp = sp.waitForResponse((r) => r.url().endsWith(`/api/assignments/${state.assignmentId}/submissions`) && r.request().method() === 'POST');
    await card.getByRole('button', { name: 'Submit', exact: true }).click();
    const r = await resp;
    assert.equal(r.status(), 202, await r.text());
    const points = card.locator('[data-testid="final-points"]').first();
    await points.waitFor({ timeout: 60000 });
    const shown = Number(/([\d.]+)/.exec(await points.innerText())[1]);
    const score = await until('the score at the LMS', () => platform.scores.find((s) => s.userId === ADA.sub));
    assert.equal(score.lineItemId, state.link.lineItemId, "on the line item the LMS made for the deep link, not a new one");
    assert.equal(score.scoreGiven, shown, 'the points the page shows');
    assert.equal(score.scoreMaximum, 100);
    assert.equal(score.gradingProgress, 'FullyGraded');
    const items = [...platform.lineItems.values()].filter((li) => li.tag === `maglev-assignment-${state.assignmentId}`);
    assert.equal(items.length, 1, 'one line item for the assignment');
    await card.scrollIntoViewIfNeeded();
    await sp.screenshot({ path: path.join(artifacts, 'lti-student-graded.png') });
  });

  await check("inside the LMS's iframe, with third-party cookies blocked, the student's launch signs in there", async () => {
    // a browser that blocks third-party cookies: only a partitioned cookie can keep the framed
    // page signed in
    const strict = await chromium.launch({ executablePath: '/usr/bin/chromium', args: ['--no-sandbox', '--test-third-party-cookie-phaseout'] });
    try {
      const ctx = await strict.newContext({ viewport: { width: 1280, height: 900 } });
      const p = await ctx.newPage();
      const { loginUrl } = platform.prepareLaunch({ user: ADA, roles: [ROLES.LEARNER], context,
        resourceLink: { id: state.link.id, title: state.link.title }, custom: state.link.custom, lineItem: state.link.lineItemId });
      await p.goto(platform.framePage(loginUrl));
      const frame = p.frameLocator('#tool');
      await frame.getByText('Ada Lovelace (student)').waitFor({ timeout: 20000 });
      const card = frame.locator(`#courses article.assignment.focused[data-assignment-id="${state.assignmentId}"]`);
      await card.locator('table.subs tbody tr').first().waitFor({ timeout: 10000 });   // her graded attempt, read with the cookie
      const inner = p.frames().find((f) => f.url().startsWith(lab.url));
      assert.ok(inner, 'the lab page is the frame');
      assert.match(inner.url(), new RegExp(`/#/assignments/${state.assignmentId}$`));
      // a state change from the framed page goes through (its cookie and its own origin)
      const r = await inner.evaluate(async () => (await fetch('/api/logout', { method: 'POST', headers: { 'Content-Type': 'application/json' } })).status);
      assert.equal(r, 200);
      const after = await inner.evaluate(async () => (await fetch('/api/me')).status);
      assert.equal(after, 401, 'signed out: the partitioned cookie was cleared too');
      await p.screenshot({ path: path.join(artifacts, 'lti-in-iframe.png') });
      await ctx.close();
    } finally {
      await strict.close();
    }
  });
} finally {
  await browser.close();
  await platform.close();
  await lab.stop();
}
if (failures) { console.log(`${failures} failed`); process.exit(1); }
console.log('all passed');
