// The student's "Courses" view: join a course by its code, see its assignments (deadline,
// attempts left, the rubric, how many hidden plants), submit a controller — from one of their
// runs or the lab bench's current controller — and see their grade: the nominal plant's
// breakdown and, for the hidden plants, only "k of n passed".
import { api, ApiError, type RunSummary } from './api';
import { refText } from './describe';
import { byId, find } from './dom';
import type { ControllerSpec, ExperimentDocument } from './experiment';
import { el, esc, fmt, metricText, PRESET_LABEL } from './format';
import { criterionText, pollJob, pointsText, studentGrade, when, type Assignment, type Course, type Job, type Submission } from './grades';

/** The lab bench's current experiment document, or null while a field is invalid. */
export type BenchDocument = () => ExperimentDocument | null;

export class StudentCourses {
  private root: HTMLElement;
  private bench: BenchDocument;
  private readonly els: { code: HTMLInputElement; msg: HTMLElement; error: HTMLElement; list: HTMLElement };

  constructor(root: HTMLElement, bench: BenchDocument) {
    this.root = root;
    this.bench = bench;
    root.innerHTML = `
      <form class="card join" novalidate aria-label="Join a course">
        <div class="field"><label for="join-code">Join a course with its code</label><input id="join-code" name="join_code" autocomplete="off" spellcheck="false" placeholder="e.g. K7MQ2X9A"></div>
        <button type="submit" class="primary">Join</button>
        <div class="join-msg" role="status"></div>
      </form>
      <div class="c-error form-error" role="alert"></div>
      <div class="my-courses"></div>`;
    this.els = {
      code: byId('join-code', HTMLInputElement, root), msg: find(root, '.join-msg', HTMLElement), error: find(root, '.c-error', HTMLElement),
      list: find(root, '.my-courses', HTMLElement),
    };
    find(root, 'form.join', HTMLFormElement).addEventListener('submit', (e) => { e.preventDefault(); void this.join(); });
  }

  private async join() {
    const input = this.els.code;
    const code = input.value.trim();
    const msg = this.els.msg;
    msg.className = 'join-msg';
    if (!code) { msg.textContent = 'Give the code your instructor gave you.'; msg.classList.add('bad'); input.focus(); return; }
    try {
      const c = await api<Course>('POST', '/api/courses/join', { join_code: code });
      msg.textContent = `You joined ${c.name}.`;
      msg.classList.add('ok');
      input.value = '';
      await this.load();
    } catch (e) {
      msg.textContent = e instanceof ApiError && e.status === 404 ? `No course has the code “${code}”.` : `Could not join: ${(e as Error).message}`;
      msg.classList.add('bad');
    }
  }

  async load() {
    this.els.error.textContent = '';
    let courses: Course[];
    try {
      courses = (await api<{ courses: Course[] }>('GET', '/api/courses')).courses;
    } catch (e) {
      this.els.error.textContent = `Could not load your courses: ${(e as Error).message}`;
      return;
    }
    courses = courses.filter((c) => (c.my_role ?? 'student') === 'student');   // staff see theirs on the instructor's page
    const list = this.els.list;
    list.replaceChildren();
    if (!courses.length) list.append(el('p', { class: 'hint empty-note' }, 'You are not in any course yet. Join one with the code your instructor gave you.'));
    const loading: Promise<void>[] = [];
    for (const c of courses) {
      const sec = el('section', { class: 'card course', 'aria-label': c.name });
      sec.dataset.courseId = String(c.id);
      sec.innerHTML = `<h2 tabindex="-1">${esc(c.name)}</h2><p class="hint">Instructor: ${esc(c.instructor_name ?? c.instructor ?? '')}${c.lms ? ` · in your LMS: ${esc(c.lms.title)}` : ''}</p><div class="assignments"><p class="status">Loading assignments…</p></div>`;
      list.append(sec);
      loading.push(this.loadAssignments(c, find(sec, '.assignments', HTMLElement)));
    }
    await Promise.all(loading);
  }

  /** Brings a course, or one of its assignments, into view (an address: #/courses/ID, #/assignments/ID). */
  focus(courseId: number, assignmentId?: number) {
    this.root.querySelectorAll('.focused').forEach((e) => e.classList.remove('focused'));
    const sel = assignmentId !== undefined ? `article.assignment[data-assignment-id="${assignmentId}"]` : `section.course[data-course-id="${courseId}"]`;
    const target = this.root.querySelector<HTMLElement>(sel);
    if (!target) {
      this.notFound(assignmentId !== undefined ? `The assignment ${assignmentId} is not in your courses.` : `You are not in the course ${courseId}.`);
      return;
    }
    target.classList.add('focused');
    target.scrollIntoView({ block: 'start' });
    target.querySelector<HTMLElement>('h2, h3')?.focus();
  }

  notFound(message: string) { this.els.error.textContent = message; }

  private async loadAssignments(c: Course, box: HTMLElement) {
    let as: Assignment[];
    try {
      as = (await api<{ assignments: Assignment[] }>('GET', `/api/courses/${c.id}/assignments`)).assignments;
    } catch (e) {
      box.innerHTML = `<p class="form-error">Could not load the assignments: ${esc((e as Error).message)}</p>`;
      return;
    }
    box.replaceChildren();
    if (!as.length) box.append(el('p', { class: 'hint' }, 'No assignments yet.'));
    const cards: Promise<void>[] = [];
    for (const a of as) {
      const art = el('article', { class: 'assignment', 'aria-label': a.title });
      art.dataset.assignmentId = String(a.id);
      box.append(art);
      cards.push(new AssignmentCard(art, a, this.bench).render());
    }
    await Promise.all(cards);
  }
}

class AssignmentCard {
  private subs: Submission[] = [];
  private shown: number | null = null;   // the submission whose grade is shown
  constructor(private root: HTMLElement, private a: Assignment, private bench: BenchDocument) {}

  private get spec() { return this.a.student_spec ?? this.a.spec!; }

  async render() {
    const a = this.a;
    const s = this.spec;
    const past = a.deadline_ms !== null && Date.now() > a.deadline_ms;
    const hiddenN = s.hidden_plant_count ?? s.hidden_plants?.length ?? 0;
    this.root.innerHTML = `
      <div class="a-head"><h3 tabindex="-1">${esc(a.title)}</h3><span class="points-max">${fmt(a.max_points)} points</span></div>
      <p class="a-meta">${esc(PRESET_LABEL[s.preset] ?? s.preset)} · ${esc(refText(s.reference))} · ${fmt(s.duration_s)} s
        · controllers: ${esc(s.allowed_controller_types.join(', '))}${a.rig_required ? ' · <b>a run on a physical rig is required</b>' : ''}</p>
      <p class="a-meta">Deadline: <span class="${past ? 'bad' : ''}">${a.deadline_ms ? esc(when(a.deadline_ms)) + (past ? ' (passed)' : '') : 'none'}</span>
        · <span class="attempts"></span>${hiddenN ? ` · graded also on <b>${hiddenN} hidden plant${hiddenN === 1 ? '' : 's'}</b>` : ''}</p>
      <details class="rubric-view"><summary>Rubric</summary><ul>${s.rubric.map((c) => `<li>${esc(criterionText(c))}: ${fmt(c.points)} points</li>`).join('')}</ul>
        <p class="hint">On each plant a criterion earns all its points or none; a plant where the ball is lost (more than ${s.max_contact_events ?? 0} contact events) earns none. The grade is the mean over the nominal and the hidden plants.</p></details>
      <form class="submit-form" novalidate aria-label="Submit a controller for ${esc(a.title)}">
        <fieldset><legend>Submit a controller</legend>
          <label class="choice"><input type="radio" name="src-${a.id}" value="run" checked> from one of my runs</label>
          <div class="field run-pick"><label for="run-${a.id}">Run</label><select id="run-${a.id}" name="run_id"><option value="">loading your runs…</option></select></div>
          <label class="choice"><input type="radio" name="src-${a.id}" value="bench"> the lab bench's current controller</label>
          <p class="hint bench-ctrl" hidden></p>
          <div class="submit-row"><button type="submit" class="primary">Submit</button><span class="job" role="status" aria-live="polite"></span></div>
          <div class="form-error submit-error" role="alert"></div>
        </fieldset>
      </form>
      <div class="my-subs"></div>
      <div class="grade-box"></div>`;
    const f = find(this.root, 'form.submit-form', HTMLFormElement);
    f.addEventListener('submit', (e) => { e.preventDefault(); void this.submit(); });
    f.addEventListener('change', () => this.updateSource());
    await Promise.all([this.loadRuns(), this.loadSubs()]);
  }

  private source(): 'run' | 'bench' {
    return find(this.root, `input[name="src-${this.a.id}"]:checked`, HTMLInputElement).value === 'bench' ? 'bench' : 'run';
  }

  private updateSource() {
    const src = this.source();
    find(this.root, '.run-pick', HTMLElement).hidden = src !== 'run';
    const bc = find(this.root, '.bench-ctrl', HTMLElement);
    bc.hidden = src !== 'bench';
    if (src === 'bench') {
      const d = this.bench();
      bc.textContent = !d ? 'The lab bench has a field to fix first.'
        : `${d.controller.type}${d.controller.from_paper ? ` (${d.controller.from_paper})` : ''} on ${d.plant.preset}${d.controller.parameters ? `: ${JSON.stringify(d.controller.parameters)}` : ''}`;
    }
  }

  private async loadRuns() {
    const sel = find(this.root, 'select[name="run_id"]', HTMLSelectElement);
    try {
      const p = new URLSearchParams({ preset: this.spec.preset, sort: 'started_at', order: 'desc', limit: '50' });
      const r = await api<{ runs: RunSummary[] }>('GET', `/api/runs?${p}`);
      sel.replaceChildren();
      if (!r.runs.length) sel.append(el('option', { value: '' }, `no runs on ${this.spec.preset} yet: run one on the lab bench`));
      for (const run of r.runs) {
        const o = el('option', { value: String(run.id) },
          `#${run.id} · ${new Date(run.started_at_ms).toLocaleString()} · ${run.controller_type} · ${run.outcome} · RMS ${metricText('rmse_m', run.metrics?.rmse_m ?? null)} mm`);
        sel.append(o);
      }
    } catch (e) {
      sel.replaceChildren(el('option', { value: '' }, `could not list your runs: ${(e as Error).message}`));
    }
  }

  async loadSubs() {
    try {
      this.subs = (await api<{ submissions: Submission[] }>('GET', `/api/assignments/${this.a.id}/submissions`)).submissions;
    } catch (e) {
      find(this.root, '.my-subs', HTMLElement).innerHTML = `<p class="form-error">Could not load your submissions: ${esc((e as Error).message)}</p>`;
      return;
    }
    this.subs.sort((x, y) => y.attempt - x.attempt);
    const used = Math.max(this.subs.length, this.a.attempts_used ?? 0);   // attempts_used: the student view's count
    const lim = this.a.attempt_limit;
    const left = lim === null ? null : Math.max(0, lim - used);
    find(this.root, '.attempts', HTMLElement).textContent = lim === null ? `${used} attempt${used === 1 ? '' : 's'} used, no limit` : `${left} of ${lim} attempts left`;
    const past = this.a.deadline_ms !== null && Date.now() > this.a.deadline_ms;
    find(this.root, '.submit-form button[type=submit]', HTMLButtonElement).disabled = left === 0 || past;
    const box = find(this.root, '.my-subs', HTMLElement);
    box.replaceChildren();
    if (this.subs.length) {
      const t = el('table', { class: 'runs subs', 'aria-label': 'My submissions' });
      t.innerHTML = '<thead><tr><th scope="col">attempt</th><th scope="col">submitted</th><th scope="col">from</th><th scope="col">status</th><th scope="col" class="num">points</th><th scope="col"><span class="sr-only">show</span></th></tr></thead>';
      const tb = el('tbody');
      for (const s of this.subs) {
        const tr = el('tr');
        tr.dataset.submissionId = String(s.id);
        tr.dataset.status = s.status;
        tr.innerHTML = `<td class="num">${s.attempt}</td><td>${esc(when(s.submitted_at_ms))}</td><td>${s.source?.run_id ? `run #${s.source.run_id}` : 'controller'}</td>
          <td class="st ${esc(s.status)}">${esc(s.status)}${s.override ? ' (changed by the instructor)' : ''}</td><td class="num">${esc(pointsText(s.final_points, s.max_points))}</td><td></td>`;
        const b = el('button', { type: 'button' }, 'Show grade');
        b.setAttribute('aria-label', `Show the grade of attempt ${s.attempt}`);
        b.addEventListener('click', () => { this.shown = s.id; this.showGrade(); });
        tr.lastElementChild!.append(b);
        tb.append(tr);
      }
      t.append(tb);
      box.append(t);
    }
    if (this.shown === null || !this.subs.some((s) => s.id === this.shown)) this.shown = this.subs[0]?.id ?? null;
    this.showGrade();
  }

  private showGrade() {
    const box = find(this.root, '.grade-box', HTMLElement);
    const s = this.subs.find((x) => x.id === this.shown);
    box.replaceChildren(...(s ? [studentGrade(s)] : []));
  }

  private async submit() {
    const err = find(this.root, '.submit-error', HTMLElement);
    const job = find(this.root, '.job', HTMLElement);
    err.textContent = '';
    let body: { run_id: number } | { controller: ControllerSpec };
    if (this.source() === 'run') {
      const v = find(this.root, 'select[name="run_id"]', HTMLSelectElement).value;
      if (!v) { err.textContent = 'Choose one of your runs (or submit the lab bench\'s controller).'; return; }
      body = { run_id: Number(v) };
    } else {
      const d = this.bench();
      if (!d) { err.textContent = 'The lab bench has a field to fix first (see the Lab bench tab).'; return; }
      if (d.plant.preset !== this.spec.preset) { err.textContent = `The lab bench is set up for ${d.plant.preset}; this assignment is on ${this.spec.preset}. Choose ${this.spec.preset} on the lab bench first.`; return; }
      body = { controller: d.controller };
    }
    const btn = find(this.root, '.submit-form button[type=submit]', HTMLButtonElement);
    btn.disabled = true;
    job.textContent = 'Submitting…';
    let r: { submission: Submission; job: Job };
    try {
      r = await api('POST', `/api/assignments/${this.a.id}/submissions`, body);
    } catch (e) {
      job.textContent = '';
      btn.disabled = false;
      const issues = e instanceof ApiError ? e.issues : [];
      err.textContent = `Not accepted: ${(e as Error).message}${issues.length && !(e as Error).message.includes(issues[0].message) ? ` (${issues.map((i) => `${i.path}: ${i.message}`).join('; ')})` : ''}`;
      return;
    }
    this.shown = r.submission.id;
    await this.loadSubs();
    try {
      const j = await pollJob(r.job.id, (j) => { job.textContent = `Grading attempt ${r.submission.attempt}: ${fmt(j.percent, 3)} % (${j.done} of ${j.total} runs)`; });
      job.textContent = j.status === 'done' ? `Attempt ${r.submission.attempt} graded.` : `Grading failed: ${j.error ?? ''}`;
    } catch (e) {
      job.textContent = `Could not follow the grading: ${(e as Error).message}`;
    }
    await this.loadSubs();
  }
}
