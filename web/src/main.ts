// maglev-lab front end: sign in, lab bench, history, courses (students) and the instructor's
// pages. Nothing secret is kept in the page: the session is the server's HttpOnly cookie.
import './style.css';
import { api, ApiError, type PresetsResponse, type User } from './api';
import { Bench } from './bench';
import { History } from './history';
import { StudentCourses } from './courses';
import { Instructor } from './instructor';
import { resetStats } from './traceview';

const $ = <T extends HTMLElement>(s: string) => document.querySelector(s) as T;
let bench: Bench | null = null;
let history: History | null = null;
let courses: StudentCourses | null = null;   // students: their courses, assignments and grades
let teaching: Instructor | null = null;       // instructors and admins: courses, assignments, submissions

resetStats();

type View = 'login' | 'bench' | 'history' | 'courses' | 'instructor';

function show(id: View) {
  for (const s of ['login', 'bench', 'history', 'courses', 'instructor']) $(`#${s}`).hidden = s !== id;
  const signedIn = id !== 'login';
  $('nav').hidden = !signedIn;
  $('.who').hidden = !signedIn;
  $('#logout').hidden = !signedIn;
  $('#logout-all').hidden = !signedIn;
  document.querySelectorAll<HTMLButtonElement>('.tab').forEach((b) => {
    if (b.dataset.tab === id) b.setAttribute('aria-current', 'page');
    else b.removeAttribute('aria-current');
  });
}

async function enter(user: User) {
  $('.who').textContent = `${user.username} (${user.role})`;
  let presets: PresetsResponse;
  try {
    presets = await api<PresetsResponse>('GET', '/api/presets');
  } catch (e) {
    show('bench');
    $('#bench').innerHTML = `<p class="form-error" role="alert">The server could not list the rigs (GET /api/presets: ${(e as Error).message}). The lab bench needs them; try again later or tell your instructor.</p>`;
    return;
  }
  bench = new Bench($('#bench'), presets, user.role !== 'student');
  history = new History($('#history'), presets.presets.map((p) => p.preset));
  bench.onRunEnded = () => void history?.load();
  const teacher = user.role === 'instructor' || user.role === 'admin';
  $('.tab[data-tab="courses"]').hidden = teacher;
  $('.tab[data-tab="instructor"]').hidden = !teacher;
  // the bench's current document (null while a field is invalid), for "submit the bench's controller"
  const benchDoc = () => bench?.currentDocument() ?? null;
  if (teacher) teaching = new Instructor($('#instructor'), presets);
  else courses = new StudentCourses($('#courses'), benchDoc);
  show('bench');
  void history.load();
}

async function boot() {
  try {
    const me = await api<User>('GET', '/api/me');
    await enter(me);
  } catch (e) {
    if (!(e instanceof ApiError) || e.status !== 401) $('#login-error').textContent = (e as Error).message;
    show('login');
    $('#username').focus();
  }
}

$('#login-form').addEventListener('submit', async (e) => {
  e.preventDefault();
  const username = ($('#username') as HTMLInputElement).value.trim();
  const password = ($('#password') as HTMLInputElement).value;
  const err = $('#login-error');
  err.textContent = '';
  if (!username || !password) {
    err.textContent = 'Give your user name and password.';
    (username ? $('#password') : $('#username')).focus();
    return;
  }
  try {
    const r = await api<{ user: User }>('POST', '/api/login', { username, password });
    ($('#password') as HTMLInputElement).value = '';
    await enter(r.user);
  } catch (ex) {
    err.textContent = ex instanceof ApiError && ex.status === 401 ? 'Wrong user name or password.' : (ex as Error).message;
  }
});

$('#logout').addEventListener('click', async () => {
  try { await api('POST', '/api/logout'); } catch { /* signed out anyway */ }
  location.reload();
});

// Every cookie and API token of the account, wherever it was made (a lost laptop, a leaked
// token): POST /api/logout?all=1.
$('#logout-all').addEventListener('click', async () => {
  try { await api('POST', '/api/logout?all=1'); } catch { /* signed out anyway */ }
  location.reload();
});

document.querySelectorAll<HTMLButtonElement>('.tab').forEach((b) => b.addEventListener('click', () => {
  const t = b.dataset.tab as View;
  show(t);
  if (t === 'history') void history?.load();
  if (t === 'courses') void courses?.load();
  if (t === 'instructor') void teaching?.load();
}));

void boot();
