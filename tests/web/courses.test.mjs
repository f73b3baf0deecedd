// Browser tests of the course pages (issue 7): `node tests/web/courses.test.mjs` with MAGLEV_LAB_BIN,
// MAGLEV_MIGRATIONS, MAGLEV_WEB_ROOT and ARTIFACTS_DIR set (as browser.test.mjs, whose helpers it uses).
// An instructor and a student, each in their own browser context, against the real server: the
// instructor creates a course and an assignment (rubric, one hidden plant) in the editor and enrols
// by list; the student joins with the code, runs the rig, submits that run; the grade appears on both
// sides (the student's with only "k of n hidden plants passed" and nothing of the hidden plant in
// any response); override with a comment; CSV export; rubric edit and regrade with its progress;
// overlay of the student's runs; a second submission from the bench's controller.
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import assert from 'node:assert/strict';
import { env, loadPlaywright, startServer, launch, STUDENT, repo, setupRun, runAndWait } from './browser.test.mjs';

const TEACHER = { username: 'teacher', password: 'teacher-test-password-1' };
const CLASSMATE = { username: 'classmate', password: 'classmate-test-password-1' };
// Names only the hidden plant carries: none may reach the student's page.
const HIDDEN_NAME = 'heavy-ball-7731';
const HIDDEN_SEED = 4242;
const TITLE = 'Lab 3: levitate from the floor';
const OVERRIDE = { points: '87.5', comment: 'Oral check passed: the settling criterion was met on the bench' };

function createUser(bin, dir, migrations, { username, password }, role) {
  execFileSync(bin, ['users', 'create', username, role, '--database', path.join(dir, 'lab.sqlite'), '--migrations', migrations, '--password-cost', 'minimal'],
    { env: { ...process.env, MAGLEV_PASSWORD: password }, stdio: ['ignore', 'pipe', 'pipe'] });
}

async function signInAs(page, url, { username, password }) {
  await page.goto(url + '/');
  await page.getByLabel('User name').fill(username);
  await page.getByLabel('Password').fill(password);
  await page.getByRole('button', { name: 'Sign in' }).click();
  await page.locator('#bench form.setup').waitFor({ state: 'visible', timeout: 10000 });
}

async function main() {
  const t0 = Date.now();
  const bin = env('MAGLEV_LAB_BIN');
  const migrations = env('MAGLEV_MIGRATIONS', path.join(repo, 'migrations'));
  const webRoot = env('MAGLEV_WEB_ROOT', path.join(repo, 'web', 'dist'));
  const artifacts = env('ARTIFACTS_DIR', path.join(os.tmpdir(), 'maglev-web-artifacts'));
  fs.mkdirSync(artifacts, { recursive: true });
  const pw = loadPlaywright();
  const server = await startServer({ bin, migrations, webRoot });
  createUser(bin, server.dir, migrations, TEACHER, 'instructor');
  createUser(bin, server.dir, migrations, CLASSMATE, 'student');
  const results = [];
  let browser;
  const consoleErrors = [];
  const studentBodies = [];   // every API response the student's page received
  try {
    browser = await launch(pw);
    const mk = async (who) => {
      const context = await browser.newContext({ viewport: { width: 1280, height: 800 }, acceptDownloads: true });
      const page = await context.newPage();
      page.on('console', (m) => {
        if (m.type() !== 'error') return;
        const text = m.text();
        // provoked on purpose: the sign-in probe (401), a wrong join code (404), a refused spec (400)
        const url = m.location()?.url ?? '';
        if (/status of 401/.test(text) && url.endsWith('/api/me')) return;
        if (/status of 404/.test(text) && url.endsWith('/api/courses/join')) return;
        if (/status of 400/.test(text) && /\/api\/courses\/\d+\/assignments$/.test(url)) return;
        consoleErrors.push(`${who}: ${text} (${url})`);
      });
      page.on('pageerror', (e) => consoleErrors.push(`${who}: page error: ${e.message}`));
      return { context, page };
    };
    const T = await mk('instructor');
    const S = await mk('student');
    for (const x of [T, S]) x.page.setDefaultTimeout(15000);
    S.page.on('response', async (r) => {
      if (!r.url().includes('/api/') || r.url().includes('/trace.')) return;
      try { studentBodies.push({ url: r.url(), body: await r.text() }); } catch { /* a redirect or a closed page */ }
    });
    const shot = (page, name) => page.screenshot({ path: path.join(artifacts, `${name}.png`), fullPage: false });
    // each step builds on the ones before: after a failure the rest are reported as not run
    const step = async (name, fn) => {
      const s = Date.now();
      const broken = results.find((r) => !r.ok);
      if (broken && name !== 'no console errors') {
        results.push({ name, ok: false, error: `not run: "${broken.name}" failed` });
        console.log(`SKIP ${name} (after "${broken.name}" failed)`);
        return;
      }
      try {
        await fn();
        results.push({ name, ok: true });
        console.log(`ok   ${name} (${Date.now() - s} ms)`);
      } catch (e) {
        results.push({ name, ok: false, error: e });
        console.log(`FAIL ${name}: ${e.stack ?? e}`);
        await shot(T.page, `FAILED-instructor-${name.replace(/[^a-z0-9]+/gi, '-')}`).catch(() => {});
        await shot(S.page, `FAILED-student-${name.replace(/[^a-z0-9]+/gi, '-')}`).catch(() => {});
      }
    };
    const tp = T.page;
    const sp = S.page;
    const state = {};

    await step('the instructor signs in and creates a course', async () => {
      await signInAs(tp, server.url, TEACHER);
      assert.equal(await tp.locator('.tab[data-tab="courses"]').isVisible(), false, 'instructors have no student Courses tab');
      await tp.getByRole('button', { name: 'Instructor', exact: true }).click();
      await tp.locator('#instructor .course-list').waitFor();
      await tp.getByLabel('New course').fill('Control Lab 2027-1');
      await tp.getByRole('button', { name: 'Create course' }).click();
      const code = tp.locator('[data-testid="join-code"]');
      await code.waitFor();
      state.code = (await code.innerText()).trim();
      assert.match(state.code, /^[A-Za-z0-9]{8}$/, `an 8-character join code: ${state.code}`);
      state.courseId = Number(await tp.locator('#instructor .course-detail').getAttribute('data-course-id'));
      assert.ok(state.courseId > 0);
      await tp.locator(`.course-btn[data-course-id="${state.courseId}"]`, { hasText: 'Control Lab 2027-1' }).waitFor();
    });

    await step('enrol by list: the known user enrolled, the unknown one named and kept', async () => {
      await tp.getByLabel('Enrol by user name').fill(`${CLASSMATE.username}\nnosuchuser`);
      await tp.getByRole('button', { name: 'Enrol', exact: true }).click();
      await tp.locator('.enrol-msg', { hasText: 'No such user: nosuchuser' }).waitFor({ timeout: 5000 });
      assert.match(await tp.locator('.enrol-msg').innerText(), /Enrolled: classmate/);
      assert.equal((await tp.getByLabel('Enrol by user name').inputValue()).trim(), 'nosuchuser');
      await tp.locator(`#instructor .stud tr[data-student="${CLASSMATE.username}"]`).waitFor();
    });

    await step('assignment editor: a bad bound is shown next to its field and nothing is sent', async () => {
      await tp.getByRole('button', { name: 'New assignment' }).click();
      await tp.locator('form.editor').waitFor();
      const sent = [];
      const onReq = (r) => { if (r.url().includes('/assignments') && r.method() === 'POST') sent.push(r.url()); };
      tp.on('request', onReq);
      await tp.locator('form.editor [data-path="title"] input').fill(TITLE);
      await tp.locator('form.editor [data-path="rubric[0].bound"] input').fill('soon');
      await tp.getByRole('button', { name: 'Create assignment' }).click();
      await tp.waitForTimeout(300);
      tp.off('request', onReq);
      assert.deepEqual(sent, [], 'no request for an invalid form');
      assert.match(await tp.locator('form.editor [data-path="rubric[0].bound"] .err').innerText(), /finite number/);
      assert.match(await tp.locator('form.editor .ed-error').innerText(), /rubric\[0\]\.bound/);
    });

    await step('the instructor creates the assignment: rubric and one hidden plant', async () => {
      const f = (p) => tp.locator(`form.editor [data-path="${p}"]`);
      await tp.locator('#ed-preset').selectOption('cauca-lowcost');
      await tp.locator('#ed-reftype').selectOption('constant');
      await f('reference.value_m').locator('input').fill('0.005');
      await f('duration_s').locator('input').fill('2');
      await f('plant.initial_state.gap_m').locator('input').fill('0.008');
      await f('attempt_limit').locator('input').fill('3');
      // the rubric of issue 7: settling ≤ 1 s (30), overshoot ≤ 10 % (20), |steady-state error| ≤ 0.1 mm (50)
      const rubric = [['settling_time_s', 'at_most', '1', '30'], ['overshoot_pct', 'at_most', '10', '20'], ['steady_state_error_m', 'abs_at_most', '0.0001', '50']];
      for (let i = 0; i < rubric.length; i++) {
        const [m, c, b, p] = rubric[i];
        await f(`rubric[${i}].metric`).locator('select').selectOption(m);
        await f(`rubric[${i}].comparison`).locator('select').selectOption(c);
        await f(`rubric[${i}].bound`).locator('input').fill(b);
        await f(`rubric[${i}].points`).locator('input').fill(p);
      }
      assert.equal(await tp.locator('.rubric-row').count(), 3);
      // what only the server judges: step metrics need a piecewise-constant reference; on a sine it
      // refuses the spec, and the refusal is shown next to the criterion its path names
      await tp.locator('#ed-reftype').selectOption('sine');
      const refused = tp.waitForResponse((r) => r.url().endsWith(`/api/courses/${state.courseId}/assignments`) && r.request().method() === 'POST');
      await tp.getByRole('button', { name: 'Create assignment' }).click();
      const rr = await refused;
      assert.equal(rr.status(), 400, await rr.text());
      const paths = (await rr.json()).issues.map((i) => i.path.replace(/^spec\./, ''));
      assert.ok(paths.includes('rubric[0].metric'), `the settling-time criterion is named: ${paths}`);
      await f('rubric[0].metric').locator('.err').filter({ hasText: /piecewise|step/i }).waitFor({ timeout: 3000 });
      await tp.locator('#ed-reftype').selectOption('constant');
      await f('reference.value_m').locator('input').fill('0.005');
      await tp.getByRole('button', { name: 'Add hidden plant' }).click();
      await f('hidden_plants[0].name').locator('input').fill(HIDDEN_NAME);
      await f('hidden_plants[0].seed').locator('input').fill(String(HIDDEN_SEED));
      await f('hidden_plants[0].variations').locator('input').fill('{"mass_kg": 0.2}');
      // a parameter that is not a number is refused in the page
      await f('hidden_plants[0].parameters').locator('input').fill('{"mass_kg": "heavy"}');
      await tp.getByRole('button', { name: 'Create assignment' }).click();
      await f('hidden_plants[0].parameters').locator('.err').filter({ hasText: 'finite number' }).waitFor({ timeout: 3000 });
      await f('hidden_plants[0].parameters').locator('input').fill('');
      const spec = JSON.parse(await tp.locator('form.editor .doc-preview pre').textContent());
      assert.deepEqual(spec.rubric, [
        { metric: 'settling_time_s', comparison: 'at_most', bound: 1, points: 30 },
        { metric: 'overshoot_pct', comparison: 'at_most', bound: 10, points: 20 },
        { metric: 'steady_state_error_m', comparison: 'abs_at_most', bound: 0.0001, points: 50 }]);
      assert.deepEqual(spec.hidden_plants, [{ name: HIDDEN_NAME, seed: HIDDEN_SEED, variations: { mass_kg: 0.2 } }]);
      assert.deepEqual(spec.reference, { type: 'constant', value_m: 0.005 });
      await tp.locator('form.editor .ed-rubric').scrollIntoViewIfNeeded();
      await shot(tp, '19-assignment-editor');
      const resp = tp.waitForResponse((r) => r.url().endsWith(`/api/courses/${state.courseId}/assignments`) && r.request().method() === 'POST');
      await tp.getByRole('button', { name: 'Create assignment' }).click();
      const r = await resp;
      assert.equal(r.status(), 201, await r.text());
      const a = await r.json();
      state.assignmentId = a.id;
      assert.equal(a.max_points, 100);
      assert.equal(a.spec.hidden_plants.length, 1);
      await tp.locator(`.alist tr[data-assignment-id="${a.id}"]`, { hasText: TITLE }).waitFor();
      await tp.locator('.subs-view h3', { hasText: TITLE }).waitFor();
    });

    await step('the student runs the rig twice and joins the course with its code', async () => {
      await signInAs(sp, server.url, STUDENT);
      assert.equal(await sp.locator('.tab[data-tab="instructor"]').isVisible(), false, 'students have no Instructor tab');
      state.runs = [];
      for (const d of [2, 2]) {
        await setupRun(sp, { preset: 'cauca-lowcost', design: 2, duration: d });   // the paper's Table 4 PD
        const lab = await runAndWait(sp, 20000);
        assert.equal(lab.samplesReceived, d * 1000);
        state.runs.push(lab.runId);
      }
      await sp.getByRole('button', { name: 'Courses', exact: true }).click();
      await sp.getByLabel('Join a course with its code').fill('WRONG123');
      await sp.getByRole('button', { name: 'Join', exact: true }).click();
      await sp.locator('.join-msg.bad').waitFor({ timeout: 5000 });
      await sp.getByLabel('Join a course with its code').fill(state.code);
      await sp.getByRole('button', { name: 'Join', exact: true }).click();
      await sp.locator('.join-msg.ok', { hasText: 'Control Lab 2027-1' }).waitFor({ timeout: 5000 });
      const card = sp.locator(`#courses article.assignment[data-assignment-id="${state.assignmentId}"]`);
      await card.locator('.attempts', { hasText: '3 of 3 attempts left' }).waitFor({ timeout: 5000 });
      const text = await card.innerText();
      assert.match(text, /1 hidden plant/, text);
      assert.match(text, /100 points/, text);
    });

    await step('the student submits a run and sees the grade: nominal breakdown, hidden count only', async () => {
      const card = sp.locator(`#courses article.assignment[data-assignment-id="${state.assignmentId}"]`);
      await card.locator('select[name="run_id"]').selectOption(String(state.runs[1]));
      const resp = sp.waitForResponse((r) => r.url().endsWith(`/api/assignments/${state.assignmentId}/submissions`) && r.request().method() === 'POST');
      await card.getByRole('button', { name: 'Submit', exact: true }).click();
      const r = await resp;
      assert.equal(r.status(), 202, await r.text());
      state.sub1 = (await r.json()).submission.id;
      const grade = card.locator(`.grade[data-submission-id="${state.sub1}"]`);
      await grade.locator('[data-testid="final-points"]').waitFor({ timeout: 30000 });
      await card.locator('.job', { hasText: 'graded' }).waitFor({ timeout: 10000 });
      const api = await sp.evaluate(async (id) => (await fetch(`/api/submissions/${id}`)).json(), state.sub1);
      assert.equal(api.status, 'graded');
      assert.equal(api.grade.plants, undefined, 'the student view has no per-plant list');
      assert.equal(api.grade.hidden_plants.count, 1);
      const shown = await grade.locator('[data-testid="final-points"]').innerText();
      assert.equal(shown, `${Number(api.final_points.toPrecision(4))} / 100`);
      assert.equal(await grade.locator('table.breakdown tbody tr').count(), 3, 'three criteria on the nominal plant');
      const hidden = await grade.locator('[data-testid="hidden-summary"]').innerText();
      assert.match(hidden, new RegExp(`Hidden plants: ${api.grade.hidden_plants.passed} of 1 passed`), hidden);
      state.measured = api.grade.points_earned;
      state.hiddenPassed = api.grade.hidden_plants.passed;
      await card.scrollIntoViewIfNeeded();
      await grade.scrollIntoViewIfNeeded();
      await shot(sp, '21-student-grade');
    });

    await step('nothing of the hidden plant reaches the student', async () => {
      const html = await sp.locator('#courses').innerHTML();
      for (const secret of [HIDDEN_NAME, 'mass_kg', 'hidden_plants[', '"seed"'])
        assert.ok(!html.includes(secret), `the course page shows "${secret}"`);
      assert.doesNotMatch(html, new RegExp(`\\b${HIDDEN_SEED}\\b`), 'the hidden seed in the course page');
      // every course, assignment, submission and job response the student's page received
      const course = studentBodies.filter((b) => /\/api\/(courses|assignments|submissions|jobs)/.test(b.url));
      assert.ok(course.length >= 4, `course responses seen: ${course.map((b) => b.url)}`);
      for (const { url, body } of course) {
        assert.ok(!body.includes(HIDDEN_NAME), `${url} sent the hidden plant's name to the student`);
        assert.ok(!body.includes('mass_kg'), `${url} sent the hidden plant's varied parameter to the student`);
        assert.doesNotMatch(body, new RegExp(`"seed"\\s*:\\s*${HIDDEN_SEED}\\b`), `${url} sent the hidden seed to the student`);
      }
      assert.ok(studentBodies.some((b) => b.url.includes(`/api/assignments/${state.assignmentId}/submissions`)), 'the student page fetched its submissions');
      const a = await sp.evaluate(async (id) => (await fetch(`/api/assignments/${id}`)).json(), state.assignmentId);
      assert.equal(a.spec, undefined, 'no spec for students');
      assert.equal(a.student_spec.hidden_plants, undefined);
      assert.equal(a.student_spec.hidden_plant_count, 1);
    });

    await step("the grade appears on the instructor's side with the breakdown per plant", async () => {
      await tp.getByRole('button', { name: `Submissions of ${TITLE}` }).click();
      const row = tp.locator(`tr.sub[data-submission-id="${state.sub1}"]`);
      await row.and(tp.locator('[data-status="graded"]')).waitFor({ timeout: 15000 });
      const text = await row.innerText();
      assert.match(text, new RegExp(STUDENT.username));
      assert.match(text, new RegExp(`${Number(state.measured.toPrecision(4))} / 100`), text);
      const full = await tp.evaluate(async (id) => (await fetch(`/api/submissions/${id}`)).json(), state.sub1);
      assert.equal(full.grade.plant_count, 2);
      assert.equal(full.grade.plants_passed, state.hiddenPassed + (full.grade.plants[0].passed ? 1 : 0));
      assert.match(text, new RegExp(`${full.grade.plants_passed} / 2`), text);
      assert.match(text, new RegExp(`run #${state.runs[1]}`));
      await tp.getByRole('button', { name: `Breakdown of ${STUDENT.username}'s attempt 1` }).click();
      const plants = tp.locator('tr.sub-extra:not([hidden]) section.plant');
      await plants.nth(1).waitFor();
      assert.equal(await plants.count(), 2, 'nominal and the hidden plant');
      const hidden = await tp.locator(`section.plant[data-plant="${HIDDEN_NAME}"]`).innerText();
      assert.match(hidden, /Hidden:/);
      assert.match(hidden, new RegExp(`seed ${HIDDEN_SEED}`));
      assert.match(hidden, /mass_kg = /, 'the instructor sees the drawn parameter');
      // the heavier hidden ball misses the steady-state bound: its "why" is in the measured
      // column's unit (mm), not the stored reason's SI metres
      const rows = await tp.locator(`section.plant[data-plant="${HIDDEN_NAME}"] table.breakdown tbody tr`).evaluateAll((trs) =>
        trs.map((tr) => [...tr.querySelectorAll('th, td')].map((td) => td.textContent.trim())));
      const failed = rows.filter((r) => r[4] !== '');
      assert.ok(failed.length >= 1, `a failed criterion on the hidden plant: ${JSON.stringify(rows)}`);
      for (const [criterion, measured, , , why] of failed) {
        const unit = measured.split(' ').pop();
        assert.ok(why.startsWith(measured.replace(/^-/, '')) || why.includes(measured), `${criterion}: the why "${why}" does not restate the measured ${measured}`);
        if (unit === 'mm') assert.match(why, / mm\|? > [0-9.]+ mm: (\|value\| )?must be at most [0-9.]+ mm$/, `${criterion}: ${why}`);
      }
      assert.equal(await tp.locator('section.plant[data-plant="nominal"] table.breakdown tbody tr').count(), 3);
      await tp.locator('.subs-view').scrollIntoViewIfNeeded();
      await shot(tp, '20-instructor-submissions');
    });

    await step('override with a comment; the student sees the new total and why', async () => {
      await tp.getByRole('button', { name: `Override ${STUDENT.username}'s grade (attempt 1)` }).click();
      const form = tp.locator('form.override');
      await form.getByRole('button', { name: 'Save override' }).click();
      await form.locator('.ov-error', { hasText: 'Points' }).waitFor();
      await form.getByLabel(/Points/).fill(OVERRIDE.points);
      await form.getByRole('button', { name: 'Save override' }).click();
      await form.locator('.ov-error', { hasText: 'Comment' }).waitFor();
      await form.getByLabel(/Comment/).fill(OVERRIDE.comment);
      await form.getByRole('button', { name: 'Save override' }).click();
      const row = tp.locator(`tr.sub[data-submission-id="${state.sub1}"]`);
      await row.locator('.pts', { hasText: `${OVERRIDE.points} / 100` }).waitFor({ timeout: 5000 });
      assert.match(await row.innerText(), /override/);
      await tp.locator('.subs-view .note', { hasText: 'override recorded' }).waitFor();
      await shot(tp, '22-instructor-override');
      await sp.getByRole('button', { name: 'Courses', exact: true }).click();
      const grade = sp.locator(`#courses .grade[data-submission-id="${state.sub1}"]`);
      await grade.locator('[data-testid="final-points"]', { hasText: `${OVERRIDE.points} / 100` }).waitFor({ timeout: 5000 });
      const note = await grade.locator('.override-note').innerText();
      assert.ok(note.includes(OVERRIDE.comment), note);
      assert.match(note, new RegExp(`by ${TEACHER.username}`));
      await grade.scrollIntoViewIfNeeded();
      await shot(sp, '23-student-override');
    });

    await step("CSV export: the student's row with the final grade, Moodle and Canvas", async () => {
      const [d] = await Promise.all([tp.waitForEvent('download'), tp.getByRole('link', { name: 'Export CSV (Moodle)' }).click()]);
      const file = path.join(artifacts, `grades-${state.assignmentId}-moodle.csv`);
      await d.saveAs(file);
      const lines = fs.readFileSync(file, 'utf8').trim().split(/\r?\n/);
      assert.ok(lines.length >= 2, lines.join('\n'));
      assert.match(lines[0], /username/i, lines[0]);
      assert.ok(lines[0].includes(TITLE), `the assignment's column: ${lines[0]}`);
      const row = lines.find((l) => l.replace(/"/g, '').split(',')[0] === STUDENT.username);
      assert.ok(row, `a row for ${STUDENT.username}:\n${lines.join('\n')}`);
      assert.ok(row.replace(/"/g, '').split(',').includes(OVERRIDE.points), `the overridden grade in ${row}`);
      const [dc] = await Promise.all([tp.waitForEvent('download'), tp.getByRole('link', { name: 'Export CSV (Canvas)' }).click()]);
      const canvas = fs.readFileSync(await dc.path(), 'utf8');
      assert.match(canvas.split(/\r?\n/)[0], /^"?Student"?,"?ID"?/, canvas);
      assert.match(canvas, /Points Possible/);
      assert.ok(canvas.includes(STUDENT.username), canvas);
    });

    await step('edit the rubric, then regrade with the job progress shown', async () => {
      await tp.getByRole('button', { name: `Edit ${TITLE}` }).click();
      const f = (p) => tp.locator(`form.editor [data-path="${p}"]`);
      assert.equal(await f('rubric[0].bound').locator('input').inputValue(), '1', 'the editor loads the spec');
      assert.equal(await f('hidden_plants[0].name').locator('input').inputValue(), HIDDEN_NAME);
      await f('rubric[0].bound').locator('input').fill('1.5');
      const resp = tp.waitForResponse((r) => r.url().endsWith(`/api/assignments/${state.assignmentId}`) && r.request().method() === 'PUT');
      await tp.getByRole('button', { name: 'Save changes' }).click();
      const r = await resp;
      assert.equal(r.status(), 200, await r.text());
      assert.equal((await r.json()).rubric_version, 2);
      const row = tp.locator(`tr.sub[data-submission-id="${state.sub1}"]`);
      await row.locator('.tag.warn', { hasText: 'old' }).waitFor({ timeout: 5000 });
      await tp.getByRole('button', { name: 'Regrade all' }).click();
      const job = tp.locator('.job-row');
      await job.and(tp.locator('[data-status="done"]')).waitFor({ timeout: 30000 });
      assert.equal(await job.getAttribute('data-percent'), '100');
      assert.match(await job.innerText(), /Regraded/);
      await tp.locator(`tr.sub[data-submission-id="${state.sub1}"] td`, { hasText: 'v2' }).first().waitFor({ timeout: 5000 });
      assert.equal(await tp.locator(`tr.sub[data-submission-id="${state.sub1}"] .tag.warn`).count(), 0, 'graded on the current rubric');
    });

    await step("overlay of the student's runs", async () => {
      await tp.locator(`tr.sub[data-submission-id="${state.sub1}"]`).getByRole('button', { name: `Runs of ${STUDENT.username}` }).click();
      await tp.locator(`.student-runs tr[data-run-id="${state.runs[0]}"]`).waitFor({ timeout: 5000 });
      for (const id of state.runs) await tp.getByRole('checkbox', { name: `Select run ${id} for overlay` }).check();
      await tp.getByRole('button', { name: /Overlay selected \(2\)/ }).click();
      await tp.locator('.student-runs .plots.overlay figure.plot').nth(1).waitFor({ timeout: 10000 });
      const ov = await tp.evaluate(() => window.__labOverlay);
      assert.deepEqual(ov.runs, [...state.runs].sort((a, b) => a - b));
      assert.match(await tp.locator('.student-runs').innerText(), new RegExp(TITLE.replace(/[:]/g, '.')), 'their submissions listed');
      await tp.locator('.student-runs .run-detail h2').scrollIntoViewIfNeeded();
      await shot(tp, '24-instructor-student-overlay');
    });

    await step("the student submits the bench's current controller as a second attempt", async () => {
      await sp.getByRole('button', { name: 'Lab bench' }).click();
      await setupRun(sp, { preset: 'cauca-lowcost', design: 2, duration: 2 });
      await sp.locator('#bench form.setup [data-path="controller.parameters.Kp"] input').fill('-0.7');
      await sp.getByRole('button', { name: 'Courses', exact: true }).click();
      const card = sp.locator(`#courses article.assignment[data-assignment-id="${state.assignmentId}"]`);
      await card.locator('.attempts', { hasText: '2 of 3 attempts left' }).waitFor({ timeout: 5000 });
      await card.getByLabel("the lab bench's current controller").check();
      assert.match(await card.locator('.bench-ctrl').innerText(), /pd \(table-4\) on cauca-lowcost.*-0\.7/);
      const resp = sp.waitForResponse((r) => r.url().endsWith(`/api/assignments/${state.assignmentId}/submissions`) && r.request().method() === 'POST');
      await card.getByRole('button', { name: 'Submit', exact: true }).click();
      const r = await resp;
      assert.equal(r.status(), 202, await r.text());
      const sub = (await r.json()).submission;
      assert.equal(sub.attempt, 2);
      assert.equal(sub.controller.parameters.Kp, -0.7);
      await card.locator(`.grade[data-submission-id="${sub.id}"] [data-testid="final-points"]`).waitFor({ timeout: 30000 });
      await card.locator('.attempts', { hasText: '1 of 3 attempts left' }).waitFor({ timeout: 5000 });
      assert.equal(await card.locator('table.subs tbody tr').count(), 2);
    });

    await step('tablet size (820×1180): no horizontal scrolling on either side', async () => {
      for (const [page, name] of [[tp, 'instructor'], [sp, 'student']]) {
        await page.setViewportSize({ width: 820, height: 1180 });
        await page.waitForTimeout(300);
        const overflow = await page.evaluate(() => document.documentElement.scrollWidth - document.documentElement.clientWidth);
        assert.ok(overflow <= 0, `the ${name}'s page is ${overflow}px too wide`);
        await shot(page, `25-tablet-${name}`);
        await page.setViewportSize({ width: 1280, height: 800 });
      }
    });

    await step('no console errors', async () => {
      assert.deepEqual(consoleErrors, []);
    });
    await T.context.close();
    await S.context.close();
  } finally {
    await browser?.close().catch(() => {});
    await server.stop();
  }
  const failed = results.filter((r) => !r.ok);
  console.log(`\n${results.length - failed.length}/${results.length} passed in ${((Date.now() - t0) / 1000).toFixed(1)} s; screenshots in ${artifacts}`);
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
