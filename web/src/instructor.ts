// The instructor's pages (instructors and admins): courses (create, join code, enrol by list,
// students), assignments (the editor), a submissions table per assignment with grades, the
// breakdown per plant, override with a comment, regrade with the job's progress and the CSV
// export; and a student's runs in the course, overlaid with the history's overlay. A course linked
// to an LMS (LTI 1.3, docs/lti.md) shows its LMS course, syncs its roster from the LMS and shows
// each score's delivery to the LMS's gradebook. Only the courses the user teaches or assists in are
// listed (an LTI user can be a student in one course and staff in another); a teaching assistant
// does not see the controls the server keeps for the course's instructors.
import type uPlot from 'uplot';
import { api, ApiError, type CourseRole, type LmsLink, type PresetsResponse, type RosterSync, type RunSummary, type ScoreDelivery, type User } from './api';
import { AssignmentEditor } from './assignment-editor';
import { refText } from './describe';
import { byId, find } from './dom';
import { el, esc, fmt, metricText, PRESET_LABEL } from './format';
import { plural, pollJob, pointsText, teacherBreakdown, when, type Assignment, type Course, type Submission } from './grades';
import { overlayRuns } from './overlay';

/** A student of the course as its staff see them: the name their LMS gave them, when it did. */
interface CourseStudent { id: number; username: string; display_name?: string | null }
/** A course as its staff see it (GET /api/courses/{id}): the user's role in it, its LMS link. */
interface StaffCourse extends Omit<Course, 'students'> {
  students?: CourseStudent[]; my_role?: CourseRole; lms?: LmsLink | null;
}

const ASSISTANT_HINT = 'You assist in this course: you see and grade its submissions; its instructors change the course, its students and its assignments.';

/** The name to show for a student: the LMS's name beside the lab's user name. */
function studentCell(s: CourseStudent): string {
  return s.display_name ? `<span class="display-name">${esc(s.display_name)}</span> <span class="hint uname">${esc(s.username)}</span>` : esc(s.username);
}

/** The courses the user teaches or assists in (an answer without my_role: every course, as before). */
function staffOnly(courses: StaffCourse[]): StaffCourse[] {
  return courses.filter((c) => c.my_role === undefined || c.my_role === 'instructor' || c.my_role === 'assistant');
}

const STATE_TEXT: Record<ScoreDelivery['state'], string> = { pending: 'waiting', sent: 'sent', failed: 'failed' };

export class Instructor {
  private root: HTMLElement;
  private P: PresetsResponse;
  private courses: StaffCourse[] = [];
  private course: StaffCourse | null = null;
  private me: User | null | undefined;   // undefined: not asked yet
  private assignments: Assignment[] = [];
  private readonly els: {
    list: HTMLUListElement; name: HTMLInputElement; ncError: HTMLElement; error: HTMLElement; none: HTMLElement; detail: HTMLElement; panel: HTMLElement;
  };
  private plots: uPlot[] = [];
  private pollTimer: number | undefined;

  constructor(root: HTMLElement, presets: PresetsResponse) {
    this.root = root;
    this.P = presets;
    root.innerHTML = `
      <div class="teach">
        <aside class="card course-list" aria-label="Your courses">
          <h2>Courses</h2>
          <ul class="clist"></ul>
          <p class="hint lms-courses" hidden>Your courses come from your LMS: start the lab from a course's link there.</p>
          <form class="new-course" novalidate aria-label="Create a course">
            <div class="field"><label for="new-course-name">New course</label><input id="new-course-name" name="name" autocomplete="off" placeholder="e.g. Control Lab 2027-1"></div>
            <button type="submit">Create course</button>
            <div class="form-error nc-error" role="alert"></div>
          </form>
        </aside>
        <div class="course-main">
          <div class="i-error form-error" role="alert"></div>
          <p class="hint no-course">Choose a course, or create one.</p>
          <section class="course-detail" hidden aria-label="Course"></section>
          <section class="panel" hidden aria-label="Details"></section>
        </div>
      </div>`;
    this.els = {
      list: find(root, '.clist', HTMLUListElement), name: byId('new-course-name', HTMLInputElement, root), ncError: find(root, '.nc-error', HTMLElement),
      error: find(root, '.i-error', HTMLElement), none: find(root, '.no-course', HTMLElement), detail: find(root, '.course-detail', HTMLElement),
      panel: find(root, '.panel', HTMLElement),
    };
    find(root, 'form.new-course', HTMLFormElement).addEventListener('submit', (e) => { e.preventDefault(); void this.createCourse(); });
  }

  async load() {
    this.els.error.textContent = '';
    if (this.me === undefined) {
      // a student account that is staff of LMS courses cannot create courses (403): no form
      this.me = await api<User>('GET', '/api/me').catch(() => null);
      const lmsOnly = this.me?.role === 'student';
      find(this.root, 'form.new-course', HTMLElement).hidden = lmsOnly;
      find(this.root, '.lms-courses', HTMLElement).hidden = !lmsOnly;
    }
    try {
      this.courses = staffOnly((await api<{ courses: StaffCourse[] }>('GET', '/api/courses')).courses);
    } catch (e) {
      this.els.error.textContent = `Could not load the courses: ${(e as Error).message}`;
      return;
    }
    this.renderList();
    if (this.course) await this.openCourse(this.course.id, false);
  }

  private renderList() {
    const ul = this.els.list;
    ul.replaceChildren();
    if (!this.courses.length) ul.append(el('li', { class: 'hint' }, 'No courses yet.'));
    for (const c of this.courses) {
      const li = el('li');
      const b = el('button', { type: 'button', class: 'course-btn' });
      b.dataset.courseId = String(c.id);
      b.innerHTML = `<b>${esc(c.name)}</b><span class="hint">${c.student_count} student${c.student_count === 1 ? '' : 's'}${c.instructor_name ?? c.instructor ? ` · ${esc(c.instructor_name ?? c.instructor)}` : ''}</span>`;
      if (this.course?.id === c.id) b.setAttribute('aria-current', 'true');
      b.addEventListener('click', () => void this.openCourse(c.id, true));
      li.append(b);
      ul.append(li);
    }
  }

  private async createCourse() {
    const input = this.els.name;
    const name = input.value.trim();
    this.els.ncError.textContent = '';
    if (!name) { this.els.ncError.textContent = 'Give the course a name.'; input.focus(); return; }
    try {
      const c = await api<StaffCourse>('POST', '/api/courses', { name });
      input.value = '';
      this.course = c;
      await this.load();
    } catch (e) {
      this.els.ncError.textContent = `Not created: ${(e as Error).message}`;
    }
  }

  private closePanel() {
    for (const u of this.plots) u.destroy();
    this.plots = [];
    window.clearTimeout(this.pollTimer);
    this.els.panel.hidden = true;
    this.els.panel.replaceChildren();
    delete this.els.panel.dataset.view;
  }

  async openCourse(id: number, closePanel: boolean) {
    let c: StaffCourse;
    try {
      [c, this.assignments] = await Promise.all([api<StaffCourse>('GET', `/api/courses/${id}`),
        api<{ assignments: Assignment[] }>('GET', `/api/courses/${id}/assignments`).then((r) => r.assignments)]);
    } catch (e) {
      this.els.error.textContent = `Could not open the course: ${(e as Error).message}`;
      return;
    }
    this.course = c;
    if (closePanel) this.closePanel();
    this.renderList();
    this.els.none.hidden = true;
    const d = this.els.detail;
    d.hidden = false;
    d.dataset.courseId = String(c.id);
    const assistant = c.my_role === 'assistant';
    const lms = c.lms ?? null;
    d.dataset.myRole = c.my_role ?? '';
    d.dataset.lms = lms ? '1' : '';
    d.innerHTML = `
      <div class="card course-head">
        <h2 tabindex="-1">${esc(c.name)}</h2>
        <div class="join-code">Join code <code data-testid="join-code">${esc(c.join_code ?? '')}</code>${assistant ? '' : ' <button type="button" class="rotate">New code</button>'}
          <span class="hint">students join with it under Courses${assistant ? '' : '; a new code stops the old one working'}</span></div>
        ${assistant ? `<p class="hint role-hint" data-testid="assistant-hint">${esc(ASSISTANT_HINT)}</p>` : ''}
        ${lms ? `<div class="lms-link" data-testid="lms-link">
          <p>Linked to LMS course <b>${esc(lms.title || '(untitled)')}</b><span class="hint"> · ${lms.roster_sync ? 'roster from the LMS' : 'the LMS offers no roster'} · ${lms.grade_sync ? 'grades sent to the LMS' : 'the LMS takes no grades'}</span></p>
          ${lms.roster_sync ? `<div class="sync-row"><button type="button" class="roster-sync"${assistant ? ' disabled aria-describedby="sync-hint"' : ''}>Sync roster from the LMS</button>
            ${assistant ? '<span class="hint" id="sync-hint">only an instructor of the course syncs its roster</span>' : '<span class="hint">enrols the LMS course\'s learners here and drops those no longer there</span>'}</div>
          <div class="sync-msg" role="status"></div><div class="form-error sync-error" role="alert"></div>` : ''}
        </div>` : ''}
      </div>
      <div class="course-grid">
        <section class="card students" aria-label="Students">
          <h3>Students (${c.students?.length ?? c.student_count})</h3>
          <table class="runs stud"><thead><tr><th scope="col">user</th><th scope="col"><span class="sr-only">actions</span></th></tr></thead><tbody></tbody></table>
          ${c.lms && !assistant ? '<p class="hint">Students of the LMS course come with its roster (Sync) or their first launch; the lab enrols nobody by name here. A join code still works.</p>' : ''}
          <form class="enrol" novalidate${assistant || c.lms ? ' hidden' : ''}>
            <div class="field"><label for="enrol-names">Enrol by user name</label><textarea id="enrol-names" name="usernames" rows="3" placeholder="one per line, or separated by commas"></textarea></div>
            <button type="submit">Enrol</button> <span class="enrol-msg" role="status"></span>
          </form>
        </section>
        <section class="card assigns" aria-label="Assignments">
          <div class="detail-head"><h3>Assignments</h3>${assistant ? '' : '<button type="button" class="primary new-assignment">New assignment</button>'}</div>
          <table class="runs alist"><thead><tr><th scope="col">title</th><th scope="col">rig</th><th scope="col">deadline</th><th scope="col" class="num">attempts</th>
            <th scope="col" class="num">points</th><th scope="col"><span class="sr-only">actions</span></th></tr></thead><tbody></tbody></table>
        </section>
      </div>`;
    d.querySelector('.rotate')?.addEventListener('click', () => void this.rotateCode());
    find(d, 'form.enrol', HTMLElement).addEventListener('submit', (e) => { e.preventDefault(); void this.enrol(); });
    d.querySelector('.new-assignment')?.addEventListener('click', () => this.edit(null));
    d.querySelector('.roster-sync')?.addEventListener('click', () => void this.syncRoster());
    const stb = find(d, '.stud tbody', HTMLElement);
    if (!c.students?.length) stb.append(Object.assign(el('tr'), { innerHTML: '<td colspan="2" class="empty">No students yet: enrol them below or give them the join code.</td>' }));
    for (const s of c.students ?? []) {
      const tr = el('tr');
      tr.dataset.student = s.username;
      tr.append(Object.assign(el('td', { class: 'who-cell' }), { innerHTML: studentCell(s) }));
      const td = el('td', { class: 'acts' });
      const runs = el('button', { type: 'button' }, 'Runs');
      runs.setAttribute('aria-label', `Runs of ${s.username}`);
      runs.addEventListener('click', () => void this.studentRuns(s));
      const rm = el('button', { type: 'button', class: 'danger' }, 'Remove');
      rm.setAttribute('aria-label', `Remove ${s.username} from the course`);
      rm.addEventListener('click', () => void this.unenrol(s));
      td.append(runs);
      if (!assistant) td.append(rm);
      tr.append(td);
      stb.append(tr);
    }
    const atb = find(d, '.alist tbody', HTMLElement);
    if (!this.assignments.length) atb.append(Object.assign(el('tr'), { innerHTML: '<td colspan="6" class="empty">No assignments yet.</td>' }));
    for (const a of this.assignments) {
      const s = a.spec ?? a.student_spec!;
      const tr = el('tr');
      tr.dataset.assignmentId = String(a.id);
      const nh = s.hidden_plants?.length ?? s.hidden_plant_count ?? 0;
      tr.innerHTML = `<td><b>${esc(a.title)}</b><br><span class="hint">rubric v${a.rubric_version} · ${s.rubric.length} criteri${s.rubric.length === 1 ? 'on' : 'a'} · ${plural(nh, 'hidden plant')}</span>${a.rig_required ? ' <span class="tag">rig required</span>' : ''}</td>
        <td>${esc(s.preset)}</td><td>${esc(a.deadline_ms ? when(a.deadline_ms) : 'none')}</td>
        <td class="num">${a.attempt_limit ?? '∞'}</td><td class="num">${fmt(a.max_points)}</td><td class="acts"></td>`;
      const acts = find(tr, '.acts', HTMLElement);
      const subs = el('button', { type: 'button', class: 'primary' }, 'Submissions');
      subs.setAttribute('aria-label', `Submissions of ${a.title}`);
      subs.addEventListener('click', () => void this.submissions(a));
      acts.append(subs);
      if (lms?.grade_sync) {
        const lg = el('button', { type: 'button', class: 'lms-grades' }, 'Grades in the LMS');
        lg.setAttribute('aria-label', `Grades in the LMS of ${a.title}`);
        lg.addEventListener('click', () => void this.lmsScores(a));
        acts.append(lg);
      }
      if (assistant) { atb.append(tr); continue; }
      const ed = el('button', { type: 'button' }, 'Edit');
      ed.setAttribute('aria-label', `Edit ${a.title}`);
      ed.addEventListener('click', () => this.edit(a));
      const del = el('button', { type: 'button', class: 'danger' }, 'Delete');
      del.setAttribute('aria-label', `Delete ${a.title}`);
      del.addEventListener('click', () => void this.deleteAssignment(a));
      acts.append(ed, del);
      atb.append(tr);
    }
    if (closePanel) find(d, 'h2', HTMLElement).focus();
  }

  // ---------- the LMS (LTI: roster sync) ----------

  /** POST /api/courses/{id}/roster/sync, then the course afresh with what changed. */
  private async syncRoster() {
    if (!this.course) return;
    const course = this.course;
    const d = this.els.detail;
    const btn = find(d, '.roster-sync', HTMLButtonElement);
    const before = new Map((course.students ?? []).map((s) => [s.username, s.display_name ?? null]));
    find(d, '.sync-error', HTMLElement).textContent = '';
    find(d, '.sync-msg', HTMLElement).textContent = 'Asking the LMS for the roster…';
    btn.disabled = true;
    let r: RosterSync;
    try {
      r = await api<RosterSync>('POST', `/api/courses/${course.id}/roster/sync`);
    } catch (e) {
      btn.disabled = false;
      find(d, '.sync-msg', HTMLElement).textContent = '';
      const status = e instanceof ApiError ? e.status : 0;
      find(d, '.sync-error', HTMLElement).textContent = status === 502
        ? `The LMS did not give the roster: ${(e as Error).message}. Nothing changed; try again later.`
        : `Roster not synced: ${(e as Error).message}`;
      return;
    }
    await this.openCourse(course.id, false);
    void this.refreshCounts();
    const dropped = (r.dropped_users ?? []).map((u) => (before.get(u) ? `${before.get(u)} (${u})` : u));
    const msg = find(this.els.detail, '.sync-msg', HTMLElement);
    msg.dataset.enrolled = String(r.enrolled);
    msg.innerHTML = `Roster synced from the LMS (${plural(r.members, 'member')}): `
      + `<span data-testid="sync-enrolled">enrolled ${r.enrolled}</span> · already enrolled ${r.already_enrolled} · staff ${r.staff} · dropped ${r.dropped}`
      + `${dropped.length ? `: ${esc(dropped.join(', '))}` : ''}.`;
    msg.className = 'sync-msg ok';
  }

  private async rotateCode() {
    if (!this.course) return;
    try {
      await api('POST', `/api/courses/${this.course.id}/join-code`);
    } catch (e) {
      this.els.error.textContent = `Could not change the code: ${(e as Error).message}`;
      return;
    }
    await this.openCourse(this.course.id, false);
  }

  private async enrol() {
    if (!this.course) return;
    const ta = find(this.root, '#enrol-names', HTMLTextAreaElement);
    const msg = find(this.root, '.enrol-msg', HTMLElement);
    const usernames = ta.value.split(/[\s,;]+/).map((s) => s.trim()).filter(Boolean);
    if (!usernames.length) { msg.textContent = 'Give at least one user name.'; ta.focus(); return; }
    let r: { enrolled: (string | { id: number; username?: string })[]; unknown: string[]; not_students?: string[] };
    try {
      r = await api('POST', `/api/courses/${this.course.id}/students`, { usernames });
    } catch (e) {
      msg.textContent = `Not enrolled: ${(e as Error).message}`;
      return;
    }
    const names = (r.enrolled ?? []).map((x) => (typeof x === 'string' ? x : x.username ?? String(x.id)));
    await this.openCourse(this.course.id, false);
    const m = find(this.root, '.enrol-msg', HTMLElement);
    const notStudents = r.not_students ?? [];
    m.textContent = `${names.length ? `Enrolled: ${names.join(', ')}.` : ''}${r.unknown?.length ? ` No such user: ${r.unknown.join(', ')} (kept in the box).` : ''}`
      + `${notStudents.length ? ` Not students (instructors or admins are not enrolled): ${notStudents.join(', ')}.` : ''}`;
    m.className = `enrol-msg ${r.unknown?.length || notStudents.length ? 'bad' : 'ok'}`;
    find(this.root, '#enrol-names', HTMLTextAreaElement).value = (r.unknown ?? []).join('\n');
    void this.refreshCounts();
  }

  private async refreshCounts() {
    try {
      this.courses = (await api<{ courses: Course[] }>('GET', '/api/courses')).courses;
      this.renderList();
    } catch { /* the list stays as it was */ }
  }

  private async unenrol(s: { id: number; username: string }) {
    if (!this.course || !confirm(`Remove ${s.username} from ${this.course.name}? Their runs and submissions are kept.`)) return;
    try {
      await api('DELETE', `/api/courses/${this.course.id}/students/${s.id}`);
    } catch (e) {
      this.els.error.textContent = `Could not remove ${s.username}: ${(e as Error).message}`;
      return;
    }
    await this.openCourse(this.course.id, false);
    void this.refreshCounts();
  }

  private showPanel(): HTMLElement {
    this.closePanel();
    const p = this.els.panel;
    p.hidden = false;
    return p;
  }

  private edit(a: Assignment | null) {
    if (!this.course) return;
    const p = this.showPanel();
    const ed = new AssignmentEditor(p, this.P, this.course.id, a);
    ed.onCancel = () => this.closePanel();
    ed.onSaved = async (saved) => {
      await this.openCourse(this.course!.id, false);
      const fresh = this.assignments.find((x) => x.id === saved.id) ?? saved;
      void this.submissions(fresh, a ? `Saved; the rubric is now v${fresh.rubric_version}. Regrade to score the submissions on it.` : `Created “${fresh.title}”.`);
    };
  }

  private async deleteAssignment(a: Assignment) {
    if (!confirm(`Delete the assignment “${a.title}” with its submissions and grades?`)) return;
    try {
      await api('DELETE', `/api/assignments/${a.id}`);
    } catch (e) {
      this.els.error.textContent = `Could not delete: ${(e as Error).message}`;
      return;
    }
    this.closePanel();
    await this.openCourse(this.course!.id, false);
  }

  // ---------- submissions ----------

  private async submissions(a: Assignment, note = '') {
    const p = this.showPanel();
    const s = a.spec ?? a.student_spec!;
    p.dataset.assignmentId = String(a.id);
    p.innerHTML = `
      <div class="card subs-view">
        <div class="detail-head"><h3 tabindex="-1">Submissions · ${esc(a.title)}</h3>
          <div class="downloads">
            <button type="button" class="refresh">Refresh</button>
            <button type="button" class="regrade">Regrade all</button>
            <a class="button" href="/api/assignments/${a.id}/grades.csv?format=moodle" download="grades-${a.id}-moodle.csv">Export CSV (Moodle)</a>
            <a class="button" href="/api/assignments/${a.id}/grades.csv?format=canvas" download="grades-${a.id}-canvas.csv">Export CSV (Canvas)</a>
            <button type="button" class="close">Close</button>
          </div></div>
        <p class="hint">${esc(PRESET_LABEL[s.preset] ?? s.preset)} · ${esc(refText(s.reference))} · ${fmt(s.duration_s)} s · ${fmt(a.max_points)} points · ${plural(s.hidden_plants?.length ?? 0, 'hidden plant')} · rubric v${a.rubric_version}.
          The points are the mean over the nominal and hidden plants; an override replaces them.</p>
        <div class="job-row" hidden><progress max="100" value="0"></progress> <span class="job" role="status" aria-live="polite"></span></div>
        <p class="note ok" role="status">${esc(note)}</p>
        <div class="table-wrap"><table class="runs subs" aria-label="Submissions"><thead><tr>
          <th scope="col">student</th><th scope="col" class="num">attempt</th><th scope="col">submitted</th><th scope="col">from</th><th scope="col">controller</th>
          <th scope="col">status</th><th scope="col" class="num">points</th><th scope="col" class="num">plants passed</th><th scope="col" class="num">rubric</th><th scope="col"><span class="sr-only">actions</span></th>
        </tr></thead><tbody><tr><td colspan="10" class="empty">Loading…</td></tr></tbody></table></div>
        <div class="form-error subs-error" role="alert"></div>
      </div>`;
    find(p, '.close', HTMLElement).addEventListener('click', () => this.closePanel());
    find(p, '.refresh', HTMLElement).addEventListener('click', () => void this.loadSubs(a));
    find(p, '.regrade', HTMLElement).addEventListener('click', () => void this.regrade(a));
    find(p, 'h3', HTMLElement).focus();
    await this.loadSubs(a);
  }

  private open = new Set<string>();   // rows with their breakdown or override form open, kept across refreshes

  private async loadSubs(a: Assignment) {
    const p = this.els.panel;
    const err = p.querySelector<HTMLElement>('.subs-error');
    if (!err) return;
    window.clearTimeout(this.pollTimer);
    let subs: Submission[];
    try {
      subs = (await api<{ submissions: Submission[] }>('GET', `/api/assignments/${a.id}/submissions`)).submissions;
    } catch (e) {
      err.textContent = `Could not load the submissions: ${(e as Error).message}`;
      return;
    }
    if (p.dataset.assignmentId !== String(a.id) || p.hidden) return;
    err.textContent = '';
    const tb = find(p, 'table.subs tbody', HTMLElement);
    tb.replaceChildren();
    if (!subs.length) tb.append(Object.assign(el('tr'), { innerHTML: '<td colspan="10" class="empty">No submissions yet.</td>' }));
    for (const s of subs) {
      const tr = el('tr', { class: 'sub' });
      tr.dataset.submissionId = String(s.id);
      tr.dataset.student = s.student;
      tr.dataset.status = s.status;
      const g = s.grade;
      const plants = g ? `${g.plants_passed ?? '?'} / ${g.plant_count ?? g.plants?.length ?? '?'}` : '—';
      tr.innerHTML = `<td>${esc(s.student)}</td><td class="num">${s.attempt}</td><td>${esc(when(s.submitted_at_ms))}</td>
        <td>${s.source?.run_id ? `run #${s.source.run_id}` : s.source?.document ? 'document' : 'controller'}</td>
        <td>${esc(s.controller?.type ?? '')}${s.controller?.from_paper ? ` <span class="hint">${esc(s.controller.from_paper)}</span>` : ''}</td>
        <td class="st ${esc(s.status)}">${esc(s.status)}</td>
        <td class="num pts">${esc(pointsText(s.final_points, s.max_points))}${s.override ? ' <span class="tag" title="overridden">override</span>' : ''}</td>
        <td class="num">${plants}</td><td class="num">v${s.rubric_version}${s.rubric_version !== a.rubric_version ? ' <span class="tag warn" title="graded on an older rubric">old</span>' : ''}</td><td class="acts"></td>`;
      const acts = find(tr, '.acts', HTMLElement);
      const bd = el('button', { type: 'button' }, 'Breakdown');
      bd.setAttribute('aria-label', `Breakdown of ${s.student}'s attempt ${s.attempt}`);
      bd.setAttribute('aria-expanded', 'false');
      const ov = el('button', { type: 'button' }, 'Override');
      ov.setAttribute('aria-label', `Override ${s.student}'s grade (attempt ${s.attempt})`);
      ov.disabled = s.status !== 'graded';
      const runs = el('button', { type: 'button' }, 'Runs');
      runs.setAttribute('aria-label', `Runs of ${s.student}`);
      runs.addEventListener('click', () => void this.studentRuns({ id: s.student_id, username: s.student }));
      acts.append(bd, ov, runs);
      tb.append(tr);
      const extra = el('tr', { class: 'sub-extra' });
      extra.hidden = true;
      const td = el('td', { colspan: '10' });
      extra.append(td);
      tb.append(extra);
      const toggle = (what: 'breakdown' | 'override') => {
        const key = `${s.id}:${what}`;
        const wasOpen = !extra.hidden && extra.dataset.what === what;
        this.open.delete(`${s.id}:breakdown`);
        this.open.delete(`${s.id}:override`);
        if (wasOpen) { extra.hidden = true; bd.setAttribute('aria-expanded', 'false'); return; }
        this.open.add(key);
        extra.hidden = false;
        extra.dataset.what = what;
        bd.setAttribute('aria-expanded', String(what === 'breakdown'));
        td.replaceChildren(what === 'breakdown' ? teacherBreakdown(s) : this.overrideForm(a, s));
        if (what === 'breakdown') void this.history(s.id, td);
        if (what === 'override') find(td, 'input', HTMLInputElement).focus();
      };
      bd.addEventListener('click', () => toggle('breakdown'));
      ov.addEventListener('click', () => toggle('override'));
      if (this.open.has(`${s.id}:breakdown`)) { this.open.delete(`${s.id}:breakdown`); toggle('breakdown'); }
    }
    if (subs.some((s) => s.status === 'queued' || s.status === 'grading')) this.pollTimer = window.setTimeout(() => void this.loadSubs(a), 1000);
  }

  /** The submission's grades and overrides over time (GET /api/submissions/{id}: history). */
  private async history(id: number, td: HTMLElement) {
    let h: { grades?: { rubric_version: number; points: number; max_points: number; software_version: string; graded_at_ms: number }[];
      overrides?: { points: number; comment: string; by: string; at_ms: number }[] } | undefined;
    try {
      h = (await api<Submission & { history?: typeof h }>('GET', `/api/submissions/${id}`)).history;
    } catch { return; }
    if (!h || (!h.grades?.length && !h.overrides?.length)) return;
    const items = [
      ...(h.grades ?? []).map((g) => ({ at: g.graded_at_ms, text: `graded on rubric v${g.rubric_version}: ${pointsText(g.points, g.max_points)} (maglev-lab ${g.software_version})` })),
      ...(h.overrides ?? []).map((o) => ({ at: o.at_ms, text: `override by ${o.by}: ${fmt(o.points)} points — “${o.comment}”` })),
    ].sort((x, y) => x.at - y.at);
    const d = el('details', { class: 'sub-history' });
    d.append(el('summary', {}, `History (${items.length})`));
    const ol = el('ol');
    for (const i of items) ol.append(el('li', {}, `${when(i.at)}: ${i.text}`));
    d.append(ol);
    td.querySelector('.breakdown-all')?.append(d);
  }

  private overrideForm(a: Assignment, s: Submission): HTMLElement {
    const f = el('form', { class: 'override', novalidate: '' });
    f.setAttribute('aria-label', `Override ${s.student}'s grade`);
    const id = `ov-${s.id}`;
    f.innerHTML = `
      <div class="field"><label for="${id}-p">Points <span class="unit">(0 … ${fmt(s.max_points)}; measured ${fmt(s.grade?.points_earned ?? NaN)})</span></label>
        <input id="${id}-p" name="points" inputmode="decimal" autocomplete="off" value="${s.override ? fmt(s.override.points) : ''}"></div>
      <div class="field wide"><label for="${id}-c">Comment <span class="unit">(required; the student sees it)</span></label>
        <input id="${id}-c" name="comment" autocomplete="off" value="${esc(s.override?.comment ?? '')}"></div>
      <button type="submit" class="primary">Save override</button>
      <div class="form-error ov-error" role="alert"></div>`;
    f.addEventListener('submit', async (e) => {
      e.preventDefault();
      const pIn = find(f, 'input[name=points]', HTMLInputElement);
      const cIn = find(f, 'input[name=comment]', HTMLInputElement);
      const err = find(f, '.ov-error', HTMLElement);
      const points = Number(pIn.value.trim());
      const comment = cIn.value.trim();
      if (pIn.value.trim() === '' || !Number.isFinite(points) || points < 0 || points > s.max_points) {
        err.textContent = `Points: must be a number in [0, ${fmt(s.max_points)}].`; pIn.focus(); return;
      }
      if (!comment) { err.textContent = 'Comment: say why the grade changes.'; cIn.focus(); return; }
      try {
        await api('POST', `/api/submissions/${s.id}/override`, { points, comment });
      } catch (ex) {
        err.textContent = `Not saved: ${(ex as Error).message}${ex instanceof ApiError && ex.issues.length ? ` (${ex.issues.map((i) => `${i.path}: ${i.message}`).join('; ')})` : ''}`;
        return;
      }
      this.open.delete(`${s.id}:override`);
      const note = this.els.panel.querySelector<HTMLElement>('.note');
      await this.loadSubs(a);
      if (note) note.textContent = `${s.student}'s attempt ${s.attempt}: ${fmt(points)} points (override recorded).`;
    });
    return f;
  }

  private async regrade(a: Assignment) {
    const p = this.els.panel;
    const row = find(p, '.job-row', HTMLElement);
    const bar = find(row, 'progress', HTMLProgressElement);
    const txt = find(row, '.job', HTMLElement);
    const btn = find(p, '.regrade', HTMLButtonElement);
    row.hidden = false;
    btn.disabled = true;
    txt.textContent = 'Starting the regrade…';
    try {
      const r = await api<{ job: { id: number } }>('POST', `/api/assignments/${a.id}/regrade`);
      const j = await pollJob(r.job.id, (j) => {
        bar.value = j.percent;
        row.dataset.percent = String(j.percent);
        txt.textContent = `Regrading: ${fmt(j.percent, 3)} % (${j.done} of ${j.total} runs)`;
      });
      row.dataset.status = j.status;
      txt.textContent = j.status === 'done' ? `Regraded: ${j.total} runs on rubric v${a.rubric_version}.` : `Regrade failed: ${j.error ?? ''}`;
    } catch (e) {
      txt.textContent = `Regrade: ${(e as Error).message}`;
    } finally {
      btn.disabled = false;
    }
    await this.loadSubs(a);
  }

  // ---------- each score's delivery to the LMS (LTI Assignment and Grade Services) ----------

  private async lmsScores(a: Assignment, note = '') {
    const p = this.showPanel();
    p.dataset.assignmentId = String(a.id);
    p.dataset.view = 'lms-scores';
    p.innerHTML = `
      <div class="card lms-scores">
        <div class="detail-head"><h3 tabindex="-1">Grades in the LMS · ${esc(a.title)}</h3>
          <div class="downloads">
            <button type="button" class="refresh">Refresh</button>
            <button type="button" class="resend">Send all scores again</button>
            <button type="button" class="close">Close</button>
          </div></div>
        <p class="hint">Each grade, regrade and override sends the student's score to the LMS's gradebook (${esc(this.course?.lms?.title ?? 'the LMS course')}); a score the LMS does not take stays here and is tried again.
          “Send all scores again” sends every enrolled student's current score.</p>
        <p class="note ok scores-note" role="status">${esc(note)}</p>
        <div class="table-wrap"><table class="runs scores" aria-label="Scores sent to the LMS"><thead><tr>
          <th scope="col">student</th><th scope="col" class="num">points</th><th scope="col">state</th><th scope="col" class="num">attempts</th>
          <th scope="col">made</th><th scope="col">sent / next attempt</th><th scope="col">last error</th>
        </tr></thead><tbody><tr><td colspan="7" class="empty">Loading…</td></tr></tbody></table></div>
        <div class="form-error scores-error" role="alert"></div>
      </div>`;
    find(p, '.close', HTMLElement).addEventListener('click', () => this.closePanel());
    find(p, '.refresh', HTMLElement).addEventListener('click', () => void this.loadScores(a));
    find(p, '.resend', HTMLElement).addEventListener('click', () => void this.resendScores(a));
    find(p, 'h3', HTMLElement).focus();
    await this.loadScores(a);
  }

  private async loadScores(a: Assignment) {
    const p = this.els.panel;
    const err = p.querySelector<HTMLElement>('.scores-error');
    if (!err) return;
    window.clearTimeout(this.pollTimer);
    let scores: ScoreDelivery[];
    try {
      scores = (await api<{ scores: ScoreDelivery[] }>('GET', `/api/assignments/${a.id}/scores`)).scores ?? [];
    } catch (e) {
      err.textContent = `Could not load the scores: ${(e as Error).message}`;
      return;
    }
    if (p.dataset.assignmentId !== String(a.id) || p.dataset.view !== 'lms-scores' || p.hidden) return;
    err.textContent = '';
    const names = new Map((this.course?.students ?? []).map((s) => [s.id, s]));
    const tb = find(p, 'table.scores tbody', HTMLElement);
    tb.replaceChildren();
    if (!scores.length) tb.append(Object.assign(el('tr'), { innerHTML: '<td colspan="7" class="empty">No score sent yet: a student\'s first graded submission sends one.</td>' }));
    for (const o of scores) {
      const tr = el('tr', { class: `score ${o.state}` });
      tr.dataset.scoreId = String(o.id);
      tr.dataset.state = o.state;
      const st = names.get(o.student_id) ?? { id: o.student_id, username: o.student || `user #${o.student_id}` };
      const sc = o.score ?? {};
      const next = o.state === 'pending' ? (o.next_attempt_at_ms ? `next attempt ${when(o.next_attempt_at_ms)}` : 'next attempt soon') : '';
      tr.innerHTML = `<td class="who-cell">${studentCell(st)}</td><td class="num">${esc(pointsText(sc.scoreGiven, sc.scoreMaximum))}</td>
        <td class="st ${esc(o.state)}">${esc(STATE_TEXT[o.state] ?? o.state)}${sc.gradingProgress && sc.gradingProgress !== 'FullyGraded' ? ` <span class="hint">${esc(sc.gradingProgress)}</span>` : ''}</td>
        <td class="num">${o.attempts}</td><td>${esc(when(o.created_at_ms))}</td>
        <td>${o.sent_at_ms ? esc(when(o.sent_at_ms)) : esc(next)}</td><td class="why">${esc(o.last_error ?? '')}</td>`;
      tb.append(tr);
    }
    if (scores.some((o) => o.state === 'pending')) this.pollTimer = window.setTimeout(() => void this.loadScores(a), 2000);
  }

  private async resendScores(a: Assignment) {
    const p = this.els.panel;
    const btn = find(p, '.resend', HTMLButtonElement);
    const note = find(p, '.scores-note', HTMLElement);
    const err = find(p, '.scores-error', HTMLElement);
    note.textContent = '';
    err.textContent = '';
    btn.disabled = true;
    let r: { queued: number };
    try {
      r = await api<{ queued: number }>('POST', `/api/assignments/${a.id}/scores/resend`);
    } catch (e) {
      err.textContent = e instanceof ApiError && e.status === 503 ? `Not sent: ${(e as Error).message}.` : `Not sent: ${(e as Error).message}`;
      return;
    } finally {
      btn.disabled = false;
    }
    note.textContent = r.queued ? `${plural(r.queued, 'score')} on the way to the LMS.` : 'No score to send: no enrolled student has a grade yet.';
    await this.loadScores(a);
  }

  // ---------- a student's runs ----------

  private async studentRuns(st: { id: number; username: string }) {
    if (!this.course) return;
    const course = this.course;
    const p = this.showPanel();
    p.dataset.assignmentId = '';
    p.innerHTML = `<div class="card student-runs"><div class="detail-head"><h3 tabindex="-1">Runs of ${esc(st.username)}</h3>
        <div class="downloads"><button type="button" class="overlay-btn primary" disabled>Overlay selected</button><button type="button" class="close">Close</button></div></div>
      <div class="table-wrap"><table class="runs" aria-label="Runs of ${esc(st.username)}"><thead><tr><th scope="col"><span class="sr-only">select</span></th><th scope="col" class="num">run</th><th scope="col">started</th>
        <th scope="col">rig</th><th scope="col">controller</th><th scope="col">outcome</th><th scope="col" class="num">RMS error (mm)</th><th scope="col" class="num">overshoot (%)</th>
        <th scope="col" class="num">settling (s)</th></tr></thead><tbody><tr><td colspan="9" class="empty">Loading…</td></tr></tbody></table></div>
      <h4>Submissions in ${esc(course.name)}</h4><div class="st-subs"></div>
      <section class="run-detail" hidden aria-label="Overlay"></section></div>`;
    find(p, '.close', HTMLElement).addEventListener('click', () => this.closePanel());
    find(p, 'h3', HTMLElement).focus();
    let runs: RunSummary[], subs: Submission[];
    try {
      [runs, subs] = await Promise.all([
        api<{ runs: RunSummary[] }>('GET', `/api/courses/${course.id}/students/${st.id}/runs`).then((r) => r.runs),
        api<{ submissions: Submission[] }>('GET', `/api/courses/${course.id}/students/${st.id}/submissions`).then((r) => r.submissions),
      ]);
    } catch (e) {
      find(p, 'tbody', HTMLElement).innerHTML = `<tr><td colspan="9" class="empty">Could not load: ${esc((e as Error).message)}</td></tr>`;
      return;
    }
    const selected = new Set<number>();
    const ob = find(p, '.overlay-btn', HTMLButtonElement);
    const upd = () => { ob.disabled = selected.size < 2; ob.textContent = `Overlay selected (${selected.size})`; };
    const tb = find(p, 'tbody', HTMLElement);
    tb.replaceChildren();
    if (!runs.length) tb.append(Object.assign(el('tr'), { innerHTML: '<td colspan="9" class="empty">No runs.</td>' }));
    for (const r of runs) {
      const tr = el('tr');
      tr.dataset.runId = String(r.id);
      const cb = el('input', { type: 'checkbox', 'aria-label': `Select run ${r.id} for overlay` });
      cb.addEventListener('change', () => { cb.checked ? selected.add(r.id) : selected.delete(r.id); upd(); });
      const td0 = el('td');
      td0.append(cb);
      tr.append(td0);
      tr.insertAdjacentHTML('beforeend', `<td class="num">${r.id}</td><td>${esc(new Date(r.started_at_ms).toLocaleString())}</td><td>${esc(r.preset)}</td><td>${esc(r.controller_type)}</td>
        <td class="outcome ${esc(r.outcome)}">${esc(r.outcome)}</td><td class="num">${metricText('rmse_m', r.metrics?.rmse_m ?? null)}</td>
        <td class="num">${metricText('overshoot_pct', r.metrics?.overshoot_pct ?? null)}</td><td class="num">${metricText('settling_time_s', r.metrics?.settling_time_s ?? null)}</td>`);
      tb.append(tr);
    }
    upd();
    const detail = find(p, '.run-detail', HTMLElement);
    ob.addEventListener('click', async () => {
      for (const u of this.plots) u.destroy();
      this.plots = [];
      await overlayRuns(detail, [...selected].sort((x, y) => x - y), this.plots, () => { for (const u of this.plots) u.destroy(); this.plots = []; });
    });
    const box = find(p, '.st-subs', HTMLElement);
    if (!subs.length) box.append(el('p', { class: 'hint' }, 'None.'));
    else {
      const byA = new Map(this.assignments.map((a) => [a.id, a.title]));
      const t = el('table', { class: 'runs' });
      t.innerHTML = '<thead><tr><th scope="col">assignment</th><th scope="col" class="num">attempt</th><th scope="col">submitted</th><th scope="col">status</th><th scope="col" class="num">points</th></tr></thead>';
      const b = el('tbody');
      for (const s of subs) b.append(Object.assign(el('tr'), { innerHTML: `<td>${esc(byA.get(s.assignment_id) ?? `#${s.assignment_id}`)}</td><td class="num">${s.attempt}</td><td>${esc(when(s.submitted_at_ms))}</td><td class="st ${esc(s.status)}">${esc(s.status)}</td><td class="num">${esc(pointsText(s.final_points, s.max_points))}</td>` }));
      t.append(b);
      box.append(t);
    }
  }
}
