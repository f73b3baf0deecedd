// Grades to the LMS (LTI Assignment and Grade Services 2.0) through the lab's persistent score
// outbox, against the independent test LMS (tests/lti/platform.mjs). Run with MAGLEV_LAB_BIN,
// MAGLEV_MIGRATIONS and MAGLEV_SOURCE_DIR (CTest lti_grade_tests). Checks that:
//   - a learner's graded submission reaches the LMS as a score on the assignment's line item
//     (made by the lab with its tag), with the points the gradebook counts;
//   - while the LMS answers 503, overrides wait in the outbox (pending, the error shown to the
//     staff) and, once it is back, every score arrives, in order;
//   - a score still in the outbox when the server is SIGKILLed arrives after the restart;
//   - the staff can send every score again.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';

import { adminToken, Jar, LAB1_SPEC as spec, registrationOf, startLab, unescapeHtml, until } from './lab_server.mjs';
import { startPlatform, ROLES } from './platform.mjs';

const need = (n) => { const v = process.env[n]; if (!v) throw new Error(`set ${n}`); return v; };
const bin = need('MAGLEV_LAB_BIN'), migrations = need('MAGLEV_MIGRATIONS'), source = need('MAGLEV_SOURCE_DIR');
const controller = JSON.parse(fs.readFileSync(path.join(source, 'examples/cauca_pd_table4.json'), 'utf8')).controller;

async function launch(loginUrl) {
  const jar = new Jar();
  const r1 = await fetch(loginUrl, { redirect: 'manual' });
  jar.take(r1);
  const html = await (await fetch(r1.headers.get('location'), { redirect: 'manual' })).text();
  const action = unescapeHtml(/<form[^>]*\baction="([^"]*)"/.exec(html)[1]);
  const fields = {};
  for (const m of html.matchAll(/<input[^>]*\bname="([^"]*)"[^>]*\bvalue="([^"]*)"/g)) fields[m[1]] = unescapeHtml(m[2]);
  const r3 = await fetch(action, { method: 'POST', redirect: 'manual', body: new URLSearchParams(fields),
    headers: { 'Content-Type': 'application/x-www-form-urlencoded', Cookie: jar.header() } });
  assert.equal(r3.status, 303, await r3.text());
  jar.take(r3);
  return { jar, location: r3.headers.get('location') };
}

let failures = 0;
async function check(name, f) {
  try { await f(); console.log(`ok   ${name}`); } catch (e) { failures++; console.log(`FAIL ${name}\n${e.stack}`); }
}

let lab = await startLab({ bin, migrations });
const platform = await startPlatform({ toolBase: lab.url });
try {
  const reg = await fetch(lab.url + '/api/admin/lti/platforms', { method: 'POST',
    headers: { 'Content-Type': 'application/json', Authorization: `Bearer ${await adminToken(lab.url)}` },
    body: JSON.stringify(registrationOf(platform)) });
  assert.equal(reg.status, 201, await reg.text());
  const context = { id: 'course-g', title: 'Maglev grading' };
  const teacher = await launch(platform.prepareLaunch({ user: { sub: 'prof-g' }, roles: [ROLES.INSTRUCTOR], context }).loginUrl);
  const courseId = Number(/(\d+)$/.exec(teacher.location)[1]);
  const ada = await launch(platform.prepareLaunch({ user: { sub: 'ada-g', name: 'Ada' }, roles: [ROLES.LEARNER], context }).loginUrl);
  const api = (jar, method, p, body) => fetch(lab.url + p, { method,
    headers: { Cookie: jar.header(), Origin: lab.url, 'Content-Type': 'application/json' },
    body: body === undefined ? undefined : JSON.stringify(body) }).then(async (r) => ({ status: r.status, json: await r.json() }));
  const created = await api(teacher.jar, 'POST', `/api/courses/${courseId}/assignments`, { title: 'Lab 1: PD', spec });
  assert.equal(created.status, 201, JSON.stringify(created.json));
  const assignmentId = created.json.id;
  const scoresOf = (sub) => platform.scores.filter((s) => s.userId === sub);
  const outbox = async () => (await api(teacher.jar, 'GET', `/api/assignments/${assignmentId}/scores`)).json.scores;
  let submissionId;

  await check('a graded submission reaches the LMS as a score on the line item the lab made', async () => {
    const sub = await api(ada.jar, 'POST', `/api/assignments/${assignmentId}/submissions`, { controller });
    assert.equal(sub.status, 202, JSON.stringify(sub.json));
    submissionId = sub.json.submission.id;
    const [score] = await until('the score at the LMS', () => scoresOf('ada-g').length > 0 && scoresOf('ada-g'));
    const graded = await api(teacher.jar, 'GET', `/api/submissions/${submissionId}`);
    assert.equal(score.scoreGiven, graded.json.final_points);
    assert.equal(score.scoreMaximum, 100);
    assert.equal(score.gradingProgress, 'FullyGraded');
    assert.equal(score.activityProgress, 'Completed');
    assert.match(score.timestamp, /^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z$/);
    assert.match(score.comment, /points, attempt 1/);
    const item = [...platform.lineItems.values()].find((li) => li.tag === `maglev-assignment-${assignmentId}`);
    assert.ok(item, 'the line item, made by the lab with its tag');
    assert.equal(item.label, 'Lab 1: PD');
    assert.equal(score.lineItemId, item.id);
    const rows = await until('the outbox row marked sent', async () => { const o = await outbox(); return o[0]?.state === 'sent' && o; });
    assert.match(rows[0].student, /^lti-[0-9a-f]{16}$/, 'the student, by their lab user name');
    assert.ok(rows[0].sent_at_ms > 0);
  });

  await check('while the LMS is down the overrides wait, then every one arrives in order', async () => {
    const before = scoresOf('ada-g').length;
    platform.setDown('503');
    for (const points of [40, 55]) {
      const o = await api(teacher.jar, 'POST', `/api/submissions/${submissionId}/override`, { points, comment: `regraded to ${points}` });
      assert.equal(o.status, 200, JSON.stringify(o.json));
    }
    const waiting = await until('a failed attempt shown', async () => {
      const o = await outbox();
      const pending = o.filter((r) => r.state === 'pending');
      return pending.length === 2 && pending.some((r) => r.attempts >= 1 && /503/.test(r.last_error ?? '')) && pending;
    });
    assert.equal(waiting.length, 2);
    assert.equal(scoresOf('ada-g').length, before, 'nothing got through');
    platform.setDown(null);
    const got = await until('both scores', () => scoresOf('ada-g').length >= before + 2 && scoresOf('ada-g'));
    assert.deepEqual(got.slice(before).map((s) => s.scoreGiven), [40, 55], 'in order');
    const o = await outbox();
    assert.ok(o.every((r) => r.state === 'sent'), JSON.stringify(o));
  });

  await check('a score in the outbox when the server is killed arrives after the restart', async () => {
    const before = scoresOf('ada-g').length;
    platform.setDown('503');
    const o = await api(teacher.jar, 'POST', `/api/submissions/${submissionId}/override`, { points: 70, comment: 'final' });
    assert.equal(o.status, 200);
    await until('an attempt made', async () => (await outbox()).some((r) => r.state === 'pending' && r.attempts >= 1));
    await lab.kill();
    platform.setDown(null);
    lab = await startLab({ bin, migrations, dir: lab.dir, port: lab.port });
    const got = await until('the score after the restart', () => scoresOf('ada-g').length > before && scoresOf('ada-g'));
    assert.equal(got.at(-1).scoreGiven, 70);
  });

  await check('the staff send every score again', async () => {
    const before = scoresOf('ada-g').length;
    const teacher2 = await launch(platform.prepareLaunch({ user: { sub: 'prof-g' }, roles: [ROLES.INSTRUCTOR], context }).loginUrl);
    const r = await api(teacher2.jar, 'POST', `/api/assignments/${assignmentId}/scores/resend`, {});
    assert.equal(r.status, 202, JSON.stringify(r.json));
    assert.equal(r.json.queued, 1);
    const got = await until('the resent score', () => scoresOf('ada-g').length > before && scoresOf('ada-g'));
    assert.equal(got.at(-1).scoreGiven, 70);
  });
} finally {
  await platform.close();
  await lab.stop();
}
if (failures) { console.log(`${failures} failed`); process.exit(1); }
console.log('all passed');
