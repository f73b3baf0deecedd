// Courses, assignments, submissions and grades (issue 7; the REST API of docs/grading.md): the
// types both sides use, job polling, and the rendering of a grade — the instructor's full
// breakdown per plant, the student's nominal breakdown with only a count for the hidden plants.
import { api } from './api';
import type { ControllerSpec, MetricsWindow, PlantSpec, Reference } from './experiment';
import { el, esc, fmt, metricInfo, metricText } from './format';

export interface Course {
  id: number; name: string; instructor_id: number; instructor: string; join_code?: string;
  created_at_ms: number; student_count: number; students?: { id: number; username: string; display_name?: string | null }[];
  /** the instructor's name (the LMS's, else the user name) */
  instructor_name?: string;
  /** the caller's role in the course */
  my_role?: 'instructor' | 'assistant' | 'student';
  /** the LMS course it is linked to (LTI), or null */
  lms?: { title: string; roster_sync: boolean; grade_sync: boolean } | null;
}
export interface Criterion { metric: string; comparison: 'at_most' | 'at_least' | 'abs_at_most'; bound: number; points: number }
export interface HiddenPlant { name?: string; seed: number; variations?: Record<string, number>; parameters?: Record<string, number> }
export interface Spec {
  name?: string; description?: string; preset: string; plant?: Omit<PlantSpec, 'preset'>; reference: Reference; duration_s: number; sample_time_s?: number;
  metrics_window?: MetricsWindow; allowed_controller_types: string[]; max_contact_events?: number; rubric: Criterion[];
  hidden_plants?: HiddenPlant[]; hidden_plant_count?: number;
}
export interface Assignment {
  id: number; course_id: number; title: string; spec?: Spec; student_spec?: Spec; deadline_ms: number | null;
  attempt_limit: number | null; rig_required: boolean; rubric_version: number; created_at_ms: number; updated_at_ms: number;
  max_points: number; attempts_used?: number;
}
export interface CriterionResult extends Criterion { value?: number | null; passed: boolean; points_earned: number; reason?: string }
export interface PlantResult {
  name: string; hidden: boolean; plant?: { seed?: number; varied?: Record<string, number>; parameters?: Record<string, number> }; metrics?: Record<string, number | null>; contact_events?: number; ball_lost: boolean;
  reasons: string[]; criteria: CriterionResult[]; points_earned: number; passed: boolean;
}
/** grading::to_json (instructors) and grading::student_view (students) share the totals. */
export interface Grade {
  software_version: string; assignment?: string; preset?: string; controller?: ControllerSpec; points_earned: number; max_points: number;
  plants_passed?: number; plant_count?: number; plants?: PlantResult[];
  nominal?: Omit<PlantResult, 'name' | 'hidden'>;
  hidden_plants?: { count: number; passed: number; ball_lost: number; criteria: (Criterion & { passed_on: number })[]; summary: string };
}
export interface Submission {
  id: number; assignment_id: number; student_id: number; student: string; attempt: number; source: { run_id?: number; document?: boolean; controller?: boolean };
  controller?: ControllerSpec; submitted_at_ms: number; status: 'queued' | 'grading' | 'graded' | 'refused'; grade: Grade | null;
  rubric_version: number; override: null | { points: number; comment: string; by: string; at_ms: number };
  final_points: number | null; max_points: number; software_version?: string; error?: any;
}
export interface Job {
  id: number; kind: 'grade' | 'regrade'; assignment_id: number; status: 'queued' | 'running' | 'done' | 'failed';
  done: number; total: number; percent: number; error: string | null; created_at_ms: number; finished_at_ms: number | null;
}

export const COMPARISONS: Record<Criterion['comparison'], string> = { at_most: 'at most', at_least: 'at least', abs_at_most: '|value| at most' };
const SYMBOL: Record<string, string> = { at_most: '≤', at_least: '≥', abs_at_most: '|x| ≤' };

/** Polls a grading job until it is done or failed, reporting each state. */
export async function pollJob(id: number, onProgress: (j: Job) => void, intervalMs = 400): Promise<Job> {
  for (;;) {
    const j = await api<Job>('GET', `/api/jobs/${id}`);
    onProgress(j);
    if (j.status === 'done' || j.status === 'failed') return j;
    await new Promise((r) => setTimeout(r, intervalMs));
  }
}

export function plural(n: number, what: string): string {
  return `${n} ${what}${n === 1 ? '' : 's'}`;
}

export function when(ms: number | null | undefined): string {
  return ms ? new Date(ms).toLocaleString() : '—';
}

/** "Settling time (2 %) ≤ 1 s" with the bound in the metric's display unit. */
export function criterionText(c: Criterion): string {
  const info = metricInfo(c.metric);
  return `${info.label} ${SYMBOL[c.comparison] ?? c.comparison} ${metricText(c.metric, c.bound)}${info.unit ? ` ${info.unit}` : ''}`;
}

export function pointsText(p: number | null | undefined, max: number | null | undefined): string {
  return p === null || p === undefined ? '—' : `${fmt(p, 4)} / ${fmt(max ?? NaN, 4)}`;
}

/** Why a criterion failed, in the units of the measured column (the stored reason is in SI, for
 * scripts: "0.0012 > 0.001: must be at most 0.001"); a criterion not measured keeps the stored
 * reason (the run failed, the ball was lost, the metric is undefined). */
export function whyText(c: CriterionResult): string {
  if (c.passed) return '';
  if (typeof c.value !== 'number' || !Number.isFinite(c.value) || !(c.comparison in SYMBOL)) return c.reason ?? '';
  const unit = metricInfo(c.metric).unit;
  const v = (x: number) => `${metricText(c.metric, x)}${unit ? ` ${unit}` : ''}`;
  if (c.comparison === 'at_most') return `${v(c.value)} > ${v(c.bound)}: must be at most ${v(c.bound)}`;
  if (c.comparison === 'at_least') return `${v(c.value)} < ${v(c.bound)}: must be at least ${v(c.bound)}`;
  return `|${v(c.value)}| > ${v(c.bound)}: |value| must be at most ${v(c.bound)}`;
}

/** The criteria of one plant: bound, measured value, passed, points, why. */
export function criteriaTable(criteria: CriterionResult[], caption: string): HTMLTableElement {
  const t = el('table', { class: 'metrics-table breakdown' });
  t.innerHTML = `<caption>${esc(caption)}</caption><thead><tr><th scope="col">criterion</th><th scope="col" class="num">measured</th><th scope="col">result</th><th scope="col" class="num">points</th><th scope="col">why</th></tr></thead>`;
  const tb = el('tbody');
  for (const c of criteria) {
    const info = metricInfo(c.metric);
    const tr = el('tr', { class: c.passed ? 'pass' : 'fail' });
    tr.dataset.metric = c.metric;
    tr.append(el('th', { scope: 'row' }, criterionText(c)),
      el('td', { class: 'num' }, c.value === null || c.value === undefined ? '—' : `${metricText(c.metric, c.value)} ${info.unit}`.trim()),
      el('td', { class: c.passed ? 'ok' : 'bad' }, c.passed ? '✓ passed' : '✗ failed'),
      el('td', { class: 'num' }, `${fmt(c.points_earned)} / ${fmt(c.points)}`),
      el('td', { class: 'why' }, whyText(c)));   // a pass needs no explanation beyond the value
    tb.append(tr);
  }
  t.append(tb);
  return t;
}

function overrideNote(s: Submission): HTMLElement | null {
  if (!s.override) return null;
  const p = el('p', { class: 'override-note' });
  p.innerHTML = `<b>Grade changed by ${esc(s.override.by)}</b> on ${esc(when(s.override.at_ms))}: ${esc(fmt(s.override.points))} points (measured ${esc(fmt(s.grade?.points_earned ?? NaN))}). <q>${esc(s.override.comment)}</q>`;
  return p;
}

function refusal(s: Submission): HTMLElement {
  const d = el('div', { class: 'form-error refused' });
  const e = s.error;
  const issues: { path: string; message: string }[] = Array.isArray(e?.issues) ? e.issues : Array.isArray(e) ? e : [];
  d.textContent = `Refused: ${typeof e === 'string' ? e : e?.error ?? ''}${issues.length ? ` ${issues.map((i) => `${i.path}: ${i.message}`).join('; ')}` : ''}`;
  return d;
}

/** What a student sees of their grade: the total, the nominal breakdown, and only a count for the hidden plants. */
export function studentGrade(s: Submission): HTMLElement {
  const box = el('section', { class: 'grade', 'aria-label': `Grade of attempt ${s.attempt}` });
  box.dataset.submissionId = String(s.id);
  if (s.status === 'refused') { box.append(refusal(s)); return box; }
  if (!s.grade) { box.append(el('p', { class: 'status' }, s.status === 'grading' ? 'Being graded…' : 'Waiting to be graded…')); return box; }
  const g = s.grade;
  const head = el('div', { class: 'grade-total' });
  head.innerHTML = `<span class="big" data-testid="final-points">${esc(pointsText(s.final_points, s.max_points))}</span> points · attempt ${s.attempt} · graded by maglev-lab ${esc(g.software_version ?? s.software_version ?? '')}`;
  box.append(head);
  const on = overrideNote(s);
  if (on) box.append(on);
  if (g.nominal) {
    const n = g.nominal;
    box.append(criteriaTable(n.criteria, `Nominal plant: ${fmt(n.points_earned)} points${n.passed ? ', every criterion passed' : ''}`));
    if (n.reasons?.length) box.append(el('p', { class: 'why' }, n.reasons.join('; ')));
  }
  const h = g.hidden_plants;
  if (h) {
    const hp = el('div', { class: 'hidden-summary', 'data-testid': 'hidden-summary' });
    hp.innerHTML = `<b>Hidden plants: ${h.passed} of ${h.count} passed</b>${h.ball_lost ? ` · ball lost on ${h.ball_lost}` : ''}.
      <span class="hint">Your controller was also run on ${h.count} variation${h.count === 1 ? '' : 's'} of the plant that you do not see; the grade is the mean over all plants.</span>`;
    if (h.criteria?.length) {
      const ul = el('ul', { class: 'hidden-criteria' });
      for (const c of h.criteria) ul.append(el('li', {}, `${criterionText(c)}: passed on ${c.passed_on} of ${h.count}`));
      hp.append(ul);
    }
    box.append(hp);
  }
  return box;
}

/** The instructor's breakdown: every plant, hidden ones with their parameters. */
export function teacherBreakdown(s: Submission): HTMLElement {
  const box = el('div', { class: 'breakdown-all' });
  if (s.status === 'refused') { box.append(refusal(s)); return box; }
  if (!s.grade) { box.append(el('p', { class: 'status' }, `Not graded yet (${s.status}).`)); return box; }
  const g = s.grade;
  const on = overrideNote(s);
  if (on) box.append(on);
  const meta = el('p', { class: 'hint' });
  const n = g.plant_count ?? g.plants?.length ?? 0;
  meta.textContent = `Measured ${fmt(g.points_earned)} of ${fmt(g.max_points)} points (the mean over ${plural(n, 'plant')}); ${g.plants_passed ?? 0} of ${n} passed; `
    + `rubric v${s.rubric_version}; maglev-lab ${g.software_version ?? ''}. Controller: ${JSON.stringify(g.controller ?? s.controller)}`;
  box.append(meta);
  const grid = el('div', { class: 'plants' });
  for (const p of g.plants ?? []) {
    const sec = el('section', { class: `plant ${p.passed ? 'pass' : 'fail'}` });
    sec.dataset.plant = p.name;
    const varied = p.plant?.varied ? Object.entries(p.plant.varied).map(([k, v]) => `${k} = ${fmt(v as number)}`).join(', ') : '';
    const params = p.plant?.parameters && Object.keys(p.plant.parameters).length ? Object.entries(p.plant.parameters).map(([k, v]) => `${k} = ${fmt(v as number)}`).join(', ') : '';
    const h = el('h4', {}, `${p.hidden ? 'Hidden: ' : ''}${p.name} — ${fmt(p.points_earned)} points${p.ball_lost ? ' · ball lost' : ''}${p.passed ? ' · passed' : ''}`);
    sec.append(h);
    if (p.hidden) sec.append(el('p', { class: 'hint' }, `seed ${p.plant?.seed ?? '?'}${varied ? `; drawn: ${varied}` : ''}${params ? `; set: ${params}` : ''}`));
    if (p.reasons?.length) sec.append(el('p', { class: 'why' }, p.reasons.join('; ')));
    sec.append(criteriaTable(p.criteria, `${p.name}: criteria`));
    grid.append(sec);
  }
  box.append(grid);
  return box;
}
