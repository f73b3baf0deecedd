// maglev-lab front end: sign in, lab bench, history, courses (students) and the instructor's
// pages. Nothing secret is kept in the page: the session is the server's HttpOnly cookie.
import './style.css';
import { api, ApiError, type PresetsResponse, type User } from './api';
import { Bench } from './bench/bench';
import { StudentCourses } from './courses';
import { byId, find } from './dom';
import { History } from './history';
import { Instructor } from './instructor';
import { resetStats } from './traceview';

// index.html's elements
const ui = {
  nav: find(document, 'nav', HTMLElement),
  who: find(document, '.who', HTMLElement),
  logout: byId('logout', HTMLButtonElement),
  logoutAll: byId('logout-all', HTMLButtonElement),
  loginForm: byId('login-form', HTMLFormElement),
  username: byId('username', HTMLInputElement),
  password: byId('password', HTMLInputElement),
  loginError: byId('login-error', HTMLElement),
  courseTab: find(document, '.tab[data-tab="courses"]', HTMLButtonElement),
  instructorTab: find(document, '.tab[data-tab="instructor"]', HTMLButtonElement),
};
type View = 'login' | 'bench' | 'history' | 'courses' | 'instructor';
const section: Record<View, HTMLElement> = {
  login: byId('login', HTMLElement), bench: byId('bench', HTMLElement), history: byId('history', HTMLElement),
  courses: byId('courses', HTMLElement), instructor: byId('instructor', HTMLElement),
};
const VIEWS: View[] = ['login', 'bench', 'history', 'courses', 'instructor'];

let bench: Bench | null = null;
let history: History | null = null;
let courses: StudentCourses | null = null;   // students: their courses, assignments and grades
let teaching: Instructor | null = null;       // instructors and admins: courses, assignments, submissions

resetStats();

function show(id: View) {
  for (const s of VIEWS) section[s].hidden = s !== id;
  const signedIn = id !== 'login';
  ui.nav.hidden = !signedIn;
  ui.who.hidden = !signedIn;
  ui.logout.hidden = !signedIn;
  ui.logoutAll.hidden = !signedIn;
  document.querySelectorAll<HTMLButtonElement>('.tab').forEach((b) => {
    if (b.dataset.tab === id) b.setAttribute('aria-current', 'page');
    else b.removeAttribute('aria-current');
  });
}

async function enter(user: User) {
  ui.who.textContent = `${user.username} (${user.role})`;
  let presets: PresetsResponse;
  try {
    presets = await api<PresetsResponse>('GET', '/api/presets');
  } catch (e) {
    show('bench');
    section.bench.innerHTML = `<p class="form-error" role="alert">The server could not list the rigs (GET /api/presets: ${(e as Error).message}). The lab bench needs them; try again later or tell your instructor.</p>`;
    return;
  }
  bench = new Bench(section.bench, presets, user.role !== 'student');
  history = new History(section.history, presets.presets.map((p) => p.preset));
  bench.onRunEnded = () => void history?.load();
  const teacher = user.role === 'instructor' || user.role === 'admin';
  ui.courseTab.hidden = teacher;
  ui.instructorTab.hidden = !teacher;
  // the bench's current document (null while a field is invalid), for "submit the bench's controller"
  const benchDoc = () => bench?.currentDocument() ?? null;
  if (teacher) teaching = new Instructor(section.instructor, presets);
  else courses = new StudentCourses(section.courses, benchDoc);
  show('bench');
  void history.load();
}

async function boot() {
  try {
    const me = await api<User>('GET', '/api/me');
    await enter(me);
  } catch (e) {
    if (!(e instanceof ApiError) || e.status !== 401) ui.loginError.textContent = (e as Error).message;
    show('login');
    ui.username.focus();
  }
}

ui.loginForm.addEventListener('submit', async (e) => {
  e.preventDefault();
  const username = ui.username.value.trim();
  const password = ui.password.value;
  const err = ui.loginError;
  err.textContent = '';
  if (!username || !password) {
    err.textContent = 'Give your user name and password.';
    (username ? ui.password : ui.username).focus();
    return;
  }
  try {
    const r = await api<{ user: User }>('POST', '/api/login', { username, password });
    ui.password.value = '';
    await enter(r.user);
  } catch (ex) {
    err.textContent = ex instanceof ApiError && ex.status === 401 ? 'Wrong user name or password.' : (ex as Error).message;
  }
});

ui.logout.addEventListener('click', async () => {
  try { await api('POST', '/api/logout'); } catch { /* signed out anyway */ }
  location.reload();
});

// Every cookie and API token of the account, wherever it was made (a lost laptop, a leaked
// token): POST /api/logout?all=1.
ui.logoutAll.addEventListener('click', async () => {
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
