// maglev-lab front end: sign in, lab bench, history, courses (students), the instructor's and
// the admin's pages, and the deep linking picker of an LMS. Nothing secret is kept in the page:
// the session is the server's HttpOnly cookie.
//
// Every view has an address (the hash), so that a link, a reload or an LMS launch opens it:
//   #/bench  #/history  #/courses  #/instructor  #/admin
//   #/courses/ID       a course: the instructor's page for its staff, the student's list else
//   #/assignments/ID   an assignment (an LMS resource link lands here)
//   #/deep-link/TOKEN  the LMS's "add an activity": pick a lab assignment
import './style.css';
import { Admin } from './admin';
import { api, ApiError, type PresetsResponse, type User } from './api';
import { Bench } from './bench/bench';
import { StudentCourses } from './courses';
import { DeepLinkPicker } from './deep-link';
import { byId, find } from './dom';
import { type Assignment, type Course } from './grades';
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
  adminTab: find(document, '.tab[data-tab="admin"]', HTMLButtonElement),
};
type View = 'login' | 'bench' | 'history' | 'courses' | 'instructor' | 'admin' | 'deeplink';
const section: Record<View, HTMLElement> = {
  login: byId('login', HTMLElement), bench: byId('bench', HTMLElement), history: byId('history', HTMLElement),
  courses: byId('courses', HTMLElement), instructor: byId('instructor', HTMLElement), admin: byId('admin', HTMLElement),
  deeplink: byId('deeplink', HTMLElement),
};
const VIEWS: View[] = ['login', 'bench', 'history', 'courses', 'instructor', 'admin', 'deeplink'];
const TABS: View[] = ['bench', 'history', 'courses', 'instructor', 'admin'];

let bench: Bench | null = null;
let history: History | null = null;
let courses: StudentCourses | null = null;   // students: their courses, assignments and grades
let teaching: Instructor | null = null;       // course staff and admins: courses, assignments, submissions
let admin: Admin | null = null;               // admins: LMS platforms and the lab's keys
let picker: DeepLinkPicker | null = null;     // an instructor launched from the LMS's "add an activity"
let me: User | null = null;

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
  me = user;
  // an LMS's user shows as the name the LMS gave (the lab's user name is a hash of the LMS's id)
  const role = user.role === 'student' && user.teaches ? 'course staff' : user.role;
  ui.who.textContent = `${user.display_name || user.username} (${role})`;
  ui.who.title = `user name ${user.username}`;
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
  // A student account can also be staff of a course an LMS launch made it staff of: both tabs.
  const teacher = user.role === 'instructor' || user.role === 'admin' || !!user.teaches;
  ui.courseTab.hidden = user.role !== 'student';
  ui.instructorTab.hidden = !teacher;
  ui.adminTab.hidden = user.role !== 'admin';
  // the bench's current document (null while a field is invalid), for "submit the bench's controller"
  const benchDoc = () => bench?.currentDocument() ?? null;
  if (teacher) teaching = new Instructor(section.instructor, presets);
  if (user.role === 'student') courses = new StudentCourses(section.courses, benchDoc);
  if (user.role === 'admin') admin = new Admin(section.admin);
  if (teacher) picker = new DeepLinkPicker(section.deeplink, presets);
  void history.load();
  await route();
}

// ---------------------------------------------------------------- addresses

/** The course's staff see it on the instructor's page, its students in their courses. */
async function openCourse(id: number, assignment?: number) {
  let c: Course | null = null;
  try { c = await api<Course>('GET', `/api/courses/${id}`); } catch { /* not visible: the list says so */ }
  if (c && c.my_role !== 'student' && teaching) {
    show('instructor');
    await teaching.load();
    await teaching.openCourse(id, true);
  } else if (courses) {
    show('courses');
    await courses.load();
    courses.focus(id, assignment);
  } else {
    show('bench');
  }
}

async function route() {
  if (!me) return;
  const [, view = '', arg = ''] = location.hash.split('/');
  const id = /^\d{1,15}$/.test(arg) ? Number(arg) : null;
  if (view === 'courses' && id !== null) return openCourse(id);
  if (view === 'assignments' && id !== null) {
    let a: Assignment | null = null;
    try { a = await api<Assignment>('GET', `/api/assignments/${id}`); } catch { /* not visible */ }
    if (a) return openCourse(a.course_id, a.id);
    show(courses ? 'courses' : 'bench');
    if (courses) { await courses.load(); courses.notFound(`The assignment ${id} is not one of your courses' (or it was deleted).`); }
    return;
  }
  if (view === 'deep-link' && arg && picker) {
    show('deeplink');
    let token = arg;
    try { token = decodeURIComponent(arg); } catch { /* a malformed escape: the server says it is no request */ }
    return picker.open(token);
  }
  const t = TABS.includes(view as View) && !find(document, `.tab[data-tab="${view}"]`, HTMLButtonElement).hidden ? view as View : 'bench';
  show(t);
  if (t === 'history') void history?.load();
  if (t === 'courses') void courses?.load();
  if (t === 'instructor') void teaching?.load();
  if (t === 'admin') void admin?.load();
}

window.addEventListener('hashchange', () => void route());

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

// A tab is an address: the hashchange opens it (and the same tab again reloads it).
document.querySelectorAll<HTMLButtonElement>('.tab').forEach((b) => b.addEventListener('click', () => {
  const h = `#/${b.dataset.tab}`;
  if (location.hash === h) void route();
  else location.hash = h;
}));

void boot();
