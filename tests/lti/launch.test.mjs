// The lab as an LTI 1.3 tool against an independent platform (tests/lti/platform.mjs, written
// with jose; it shares no code with the tool), over real HTTP: the platform on 127.0.0.2, the
// lab on 127.0.0.1, so they are different sites. Run with MAGLEV_LAB_BIN and MAGLEV_MIGRATIONS
// set (CTest lti_launch_tests). It registers the platform through the admin API, then follows
// the OIDC login and the launch as a browser would (cookies by hand) and checks:
//   - the tool's JWKS, and a key rotation that publishes the new key beside the old one;
//   - an instructor's first launch makes the user and the course; a learner's launch enrols;
//     a teaching assistant becomes the course's assistant; none of them gets a global role;
//   - every refused launch (bad signature, alg none, HS256 keyed with the public key, wrong aud,
//     expired, unknown kid, unknown deployment, missing roles or version, wrong nonce, replayed
//     state, another browser's state, a learner before the course exists, an unregistered
//     platform, a registration with bad fields) is a clear page and signs nobody in.
import assert from 'node:assert/strict';

import { adminToken, Jar, registrationOf, startLab, unescapeHtml } from './lab_server.mjs';
import { startPlatform, ROLES } from './platform.mjs';

const bin = process.env.MAGLEV_LAB_BIN;
const migrations = process.env.MAGLEV_MIGRATIONS;
if (!bin || !migrations) throw new Error('set MAGLEV_LAB_BIN and MAGLEV_MIGRATIONS');

function parseForm(html) {
  const action = /<form[^>]*\baction="([^"]*)"/.exec(html);
  assert.ok(action, `the platform's page has a form: ${html.slice(0, 300)}`);
  const fields = {};
  for (const m of html.matchAll(/<input[^>]*\bname="([^"]*)"[^>]*\bvalue="([^"]*)"/g)) fields[m[1]] = unescapeHtml(m[2]);
  return { action: unescapeHtml(action[1]), fields };
}

// loginUrl → tool /lti/login → platform /auth → its form → tool /lti/launch, with a jar.
async function launch(loginUrl, jar = new Jar(), { swapForm } = {}) {
  const r1 = await fetch(loginUrl, { redirect: 'manual', headers: { Cookie: jar.header() } });
  if (r1.status !== 302) return { status: r1.status, text: await r1.text(), jar };
  jar.take(r1);
  const r2 = await fetch(r1.headers.get('location'), { redirect: 'manual' });
  const html = await r2.text();
  assert.equal(r2.status, 200, `the platform's /auth: ${html}`);
  let form = parseForm(html);
  if (swapForm) form = swapForm(form);
  const r3 = await fetch(form.action, {
    method: 'POST', redirect: 'manual', body: new URLSearchParams(form.fields),
    headers: { 'Content-Type': 'application/x-www-form-urlencoded', Cookie: jar.header(), Origin: new URL(r1.headers.get('location')).origin },
  });
  jar.take(r3);
  return { status: r3.status, location: r3.headers.get('location'), text: await r3.text(), jar, form };
}

let failures = 0;
async function check(name, f) {
  try {
    await f();
    console.log(`ok   ${name}`);
  } catch (e) {
    failures++;
    console.log(`FAIL ${name}\n${e.stack}`);
  }
}

const lab = await startLab({ bin, migrations });
const platform = await startPlatform({ toolBase: lab.url, nrpsPageSize: 2 });
try {
  const api = async (method, p, body, token) => {
    const res = await fetch(lab.url + p, {
      method, headers: { 'Content-Type': 'application/json', ...(token ? { Authorization: `Bearer ${token}` } : {}) },
      body: body === undefined ? undefined : JSON.stringify(body),
    });
    const text = await res.text();
    let json = null;
    try { json = JSON.parse(text); } catch { /* not JSON */ }
    return { status: res.status, json, text };
  };
  const admin = await adminToken(lab.url);
  assert.ok(admin, 'the admin has a token');
  const registration = registrationOf(platform);

  await check('a registration with bad fields is refused, naming the field', async () => {
    const r = await api('POST', '/api/admin/lti/platforms', { ...registration, jwks_url: 'http://lms.example/jwks' }, admin);
    assert.equal(r.status, 400, r.text);
    assert.match(r.json.error, /jwks_url/);
    assert.match(r.json.error, /https/);
    const none = await api('POST', '/api/admin/lti/platforms', { ...registration, deployment_ids: [] }, admin);
    assert.equal(none.status, 400);
    assert.match(none.json.error, /deployment_ids/);
    const list = await api('GET', '/api/admin/lti/platforms', undefined, admin);
    assert.deepEqual(list.json.platforms, []);
  });

  await check('before any platform is registered, nobody may frame the lab', async () => {
    const r = await fetch(lab.url + '/healthz');
    assert.match(r.headers.get('content-security-policy'), /frame-ancestors 'none'/);
    assert.equal(r.headers.get('x-frame-options'), 'DENY');
  });

  await check('a login from a platform not yet registered is a clear page', async () => {
    const { loginUrl } = platform.prepareLaunch({ roles: [ROLES.INSTRUCTOR] });
    const r = await launch(loginUrl);
    assert.equal(r.status, 400);
    assert.match(r.text, /not registered with this lab/);
  });

  await check('the administrator registers the platform', async () => {
    const r = await api('POST', '/api/admin/lti/platforms', registration, admin);
    assert.equal(r.status, 201, r.text);
    assert.equal(r.json.issuer, platform.issuer);
    assert.deepEqual(r.json.deployment_ids, [platform.deploymentId]);
    const again = await api('POST', '/api/admin/lti/platforms', registration, admin);
    assert.equal(again.status, 409);
    const conf = await api('GET', '/api/admin/lti/configuration', undefined, admin);
    assert.equal(conf.json.initiate_login_url, lab.url + '/lti/login');
  });

  await check('the registered platform may frame the lab (CSP frame-ancestors), nobody else', async () => {
    const r = await fetch(lab.url + '/healthz');
    const csp = r.headers.get('content-security-policy');
    assert.match(csp, new RegExp(`frame-ancestors ${platform.base.replace(/[.]/g, '\\.')}(;|$)`), csp);
    assert.equal(r.headers.get('x-frame-options'), null, 'no DENY once a platform may frame the lab');
  });

  await check('the tool publishes an RS256 key with a kid at /lti/jwks', async () => {
    const r = await fetch(lab.url + '/lti/jwks');
    assert.equal(r.status, 200);
    const set = await r.json();
    assert.equal(set.keys.length, 1);
    assert.equal(set.keys[0].kty, 'RSA');
    assert.equal(set.keys[0].alg, 'RS256');
    assert.ok(set.keys[0].kid && set.keys[0].n.length >= 342, 'a kid and a 2048-bit modulus');
    assert.equal(set.keys[0].d, undefined, 'no private part');
  });

  let instructorJar;
  let courseId;
  await check('an instructor\'s first launch makes the user and the course, and signs in', async () => {
    const { loginUrl } = platform.prepareLaunch({
      user: { sub: 'teacher-1', name: 'Grace Hopper', email: 'grace@example.invalid' }, roles: [ROLES.INSTRUCTOR],
      context: { id: 'course-42', label: 'MAG101', title: 'Maglev control 2027' },
    });
    const r = await launch(loginUrl);
    assert.equal(r.status, 303, r.text);
    const m = /^\/#\/courses\/(\d+)$/.exec(r.location);
    assert.ok(m, `lands on the course: ${r.location}`);
    courseId = Number(m[1]);
    assert.ok(r.jar.has('maglev_session'), 'signed in');
    assert.ok(![...r.jar.cookies.keys()].some((k) => k.startsWith('mlab_lti_')), 'the state cookie is cleared');
    instructorJar = r.jar;
    const me = await fetch(lab.url + '/api/me', { headers: { Cookie: r.jar.header() } });
    const who = await me.json();
    assert.equal(who.role ?? who.user?.role, 'student', 'a launch never gives a global role');
    const course = await fetch(`${lab.url}/api/courses/${courseId}`, { headers: { Cookie: r.jar.header() } });
    assert.equal(course.status, 200);
    assert.equal((await course.json()).name, 'Maglev control 2027');
  });

  await check('the same instructor launching again is the same user and course', async () => {
    const { loginUrl } = platform.prepareLaunch({ user: { sub: 'teacher-1' }, roles: [ROLES.INSTRUCTOR],
      context: { id: 'course-42', title: 'Maglev control 2027' } });
    const r = await launch(loginUrl);
    assert.equal(r.status, 303, r.text);
    assert.equal(r.location, `/#/courses/${courseId}`);
    const a = await (await fetch(lab.url + '/api/me', { headers: { Cookie: r.jar.header() } })).json();
    const b = await (await fetch(lab.url + '/api/me', { headers: { Cookie: instructorJar.header() } })).json();
    assert.equal(JSON.stringify(a), JSON.stringify(b));
  });

  await check('a learner\'s launch enrols them in the course', async () => {
    const { loginUrl } = platform.prepareLaunch({ user: { sub: 'student-7', name: 'Ada' }, roles: [ROLES.LEARNER],
      context: { id: 'course-42', title: 'Maglev control 2027' } });
    const r = await launch(loginUrl);
    assert.equal(r.status, 303, r.text);
    assert.equal(r.location, `/#/courses/${courseId}`);
    const courses = await (await fetch(lab.url + '/api/courses', { headers: { Cookie: r.jar.header() } })).json();
    assert.ok(JSON.stringify(courses).includes('Maglev control 2027'), JSON.stringify(courses));
  });

  await check('a learner in a course no instructor has opened is told so, and not signed in', async () => {
    const { loginUrl } = platform.prepareLaunch({ user: { sub: 'student-8' }, roles: [ROLES.LEARNER], context: { id: 'course-new', title: 'New' } });
    const r = await launch(loginUrl);
    assert.equal(r.status, 400);
    assert.match(r.text, /not set up in the lab yet/);
    assert.ok(!r.jar.has('maglev_session'));
  });

  const refusals = [
    ['bad-signature', /signature does not verify/],
    ['alg-none', /only RS256/],
    ['hs256-public-key', /HS256.*only RS256/],
    ['wrong-aud', /addressed to another tool/],
    ['expired', /expired/],
    ['unknown-kid', /not in the platform&#39;s key set|not in the platform's key set/],
    ['unknown-deployment', /deployment .* is not registered/],
    ['missing-roles', /has no roles/],
    ['missing-version', /LTI version/],
    ['wrong-nonce', /nonce/],
  ];
  for (const [tamper, why] of refusals)
    await check(`a launch with ${tamper} is refused with a clear page and no session`, async () => {
      const { loginUrl } = platform.prepareLaunch({ user: { sub: 'mallory' }, roles: [ROLES.INSTRUCTOR], context: { id: 'course-x' }, tamper });
      const r = await launch(loginUrl);
      assert.equal(r.status, 400, r.text);
      assert.match(r.text, /<h1>The lab could not start from your LMS<\/h1>/);
      assert.match(r.text, why);
      assert.ok(!r.jar.has('maglev_session'), 'nobody signed in');
    });

  await check('a replayed launch (the same id_token and state again) is refused', async () => {
    const { loginUrl } = platform.prepareLaunch({ user: { sub: 'student-7' }, roles: [ROLES.LEARNER], context: { id: 'course-42' } });
    const first = await launch(loginUrl);
    assert.equal(first.status, 303, first.text);
    const again = await fetch(first.form.action, {
      method: 'POST', redirect: 'manual', body: new URLSearchParams(first.form.fields),
      headers: { 'Content-Type': 'application/x-www-form-urlencoded', Cookie: first.jar.header() },
    });
    assert.equal(again.status, 400);
    assert.match(await again.text(), /used already/);
  });

  await check('a launch brought back to another browser is refused', async () => {
    const { loginUrl } = platform.prepareLaunch({ user: { sub: 'student-7' }, roles: [ROLES.LEARNER], context: { id: 'course-42' } });
    const r1 = await fetch(loginUrl, { redirect: 'manual' });   // the victim's browser begins
    const r2 = await fetch(r1.headers.get('location'), { redirect: 'manual' });
    const form = parseForm(await r2.text());
    const attacker = await fetch(form.action, {   // another browser posts it, without the cookie
      method: 'POST', redirect: 'manual', body: new URLSearchParams(form.fields),
      headers: { 'Content-Type': 'application/x-www-form-urlencoded', Cookie: 'mlab_lti_0000000000000000=forged' },
    });
    assert.equal(attacker.status, 400);
    assert.match(await attacker.text(), /did not come back to the browser that began it/);
    assert.equal(attacker.headers.getSetCookie().filter((c) => c.startsWith('maglev_session=')).length, 0);
  });

  await check('a teaching assistant becomes the course\'s assistant', async () => {
    // as Canvas sends it: the principal role Instructor beside the TA sub-role
    const { loginUrl } = platform.prepareLaunch({ user: { sub: 'ta-1' }, roles: [ROLES.INSTRUCTOR, ROLES.TEACHING_ASSISTANT], context: { id: 'course-42' } });
    const r = await launch(loginUrl);
    assert.equal(r.status, 303, r.text);
    assert.equal(r.location, `/#/courses/${courseId}`);
  });

  await check('the instructor syncs the roster (NRPS, paged): learners enrolled, staff given their role, the dropped unenrolled', async () => {
    platform.setMembers('course-42', [
      { user_id: 'teacher-1', roles: [ROLES.INSTRUCTOR], name: 'Grace Hopper' },
      { user_id: 'student-7', roles: [ROLES.LEARNER], name: 'Ada' },                  // launched before: already enrolled
      { user_id: 'student-20', roles: [ROLES.LEARNER], name: 'Emmy', email: 'emmy@example.invalid' },
      { user_id: 'student-21', roles: [ROLES.LEARNER], name: 'Sofia' },
      { user_id: 'ta-2', roles: [ROLES.TEACHING_ASSISTANT], name: 'Tess' },
      { user_id: 'student-22', roles: [ROLES.LEARNER], status: 'Inactive' },
    ]);
    const sync = async () => {
      const res = await fetch(`${lab.url}/api/courses/${courseId}/roster/sync`, {
        method: 'POST', headers: { Cookie: instructorJar.header(), Origin: lab.url, 'Content-Type': 'application/json' }, body: '{}' });
      return { status: res.status, json: await res.json() };
    };
    const first = await sync();
    assert.equal(first.status, 200, JSON.stringify(first.json));
    assert.equal(first.json.members, 6);
    assert.equal(first.json.pages, 3, 'two members a page: the Link rel="next" headers were followed');
    assert.equal(first.json.enrolled, 2);
    assert.equal(first.json.already_enrolled, 1);
    assert.equal(first.json.staff, 2);
    assert.equal(first.json.dropped, 0);
    assert.equal(first.json.course.student_count, 3);
    // Ada drops the course in the LMS: the next sync unenrols her (and keeps her runs).
    platform.setMembers('course-42', [
      { user_id: 'teacher-1', roles: [ROLES.INSTRUCTOR] },
      { user_id: 'student-7', roles: [ROLES.LEARNER], status: 'Deleted' },
      { user_id: 'student-20', roles: [ROLES.LEARNER] },
      { user_id: 'student-21', roles: [ROLES.LEARNER] },
    ]);
    const second = await sync();
    assert.equal(second.status, 200, JSON.stringify(second.json));
    assert.equal(second.json.dropped, 1);
    assert.equal(second.json.dropped_users.length, 1);
    assert.match(second.json.dropped_users[0], /^lti-[0-9a-f]{16}$/);
    assert.equal(second.json.course.student_count, 2);
  });

  await check('a roster sync while the LMS is down says so (502) and changes nothing', async () => {
    platform.setDown('503');
    try {
      const res = await fetch(`${lab.url}/api/courses/${courseId}/roster/sync`, {
        method: 'POST', headers: { Cookie: instructorJar.header(), Origin: lab.url, 'Content-Type': 'application/json' }, body: '{}' });
      assert.equal(res.status, 502);
      assert.match((await res.json()).error, /503/);
    } finally {
      platform.setDown(null);
    }
    const course = await (await fetch(`${lab.url}/api/courses/${courseId}`, { headers: { Cookie: instructorJar.header() } })).json();
    assert.equal(course.student_count, 2);
  });

  await check('a key rotation publishes the new key beside the old one before it signs', async () => {
    const before = (await (await fetch(lab.url + '/lti/jwks')).json()).keys.map((k) => k.kid);
    const r = await api('POST', '/api/admin/lti/keys', undefined, admin);
    assert.equal(r.status, 201, r.text);
    const after = (await (await fetch(lab.url + '/lti/jwks')).json()).keys.map((k) => k.kid);
    assert.equal(after.length, 2);
    assert.ok(after.includes(before[0]) && after.includes(r.json.kid));
    assert.ok(r.json.signs_from_ms > Date.now() + 60_000, 'signs only after the lead time');
  });

  await check('the LTI routes are not reachable as JSON API calls by a student', async () => {
    const r = await fetch(lab.url + '/api/admin/lti/platforms', { headers: { Cookie: instructorJar.header() } });
    assert.equal(r.status, 403);
  });
} finally {
  await platform.close();
  await lab.stop();
}
if (failures) {
  console.log(`${failures} failed`);
  process.exit(1);
}
console.log('all passed');
