// The instructor's assignment editor: the experiment (rig, reference, duration, sample time,
// initial gap), the controller types allowed, deadline, attempt limit, rig required, the rubric
// rows {metric, comparison, bound, points} and the hidden test plants {name, seed, variations,
// parameters}. Everything is checked in the page first; the server's issues (their JSON paths,
// with or without the leading "spec.") are shown next to the field they name.
import { api, ApiError, type Issue, type Preset, type PresetsResponse } from './api';
import { byId, find } from './dom';
import type { Reference } from './experiment';
import { Field, showIssues, clearErrors, type FieldSpec } from './fields';
import { el, esc, fmt, metricInfo, PRESET_LABEL } from './format';
import { COMPARISONS, type Assignment, type Criterion, type HiddenPlant, type Spec } from './grades';
import { setPath } from './json-path';
import { REF_TYPES, referenceSpecs, parseSteps, type Travel } from './reference';

export const METRICS = ['settling_time_s', 'overshoot_pct', 'steady_state_error_m', 'rise_time_s', 'rmse_m', 'mae_m', 'error_std_m', 'iae', 'ise',
  'command_rms', 'saturation_fraction', 'contact_events', 'slip_events', 'current_estimate_mae_A'];
/** The bound's unit: the metric's own (SI) unit, as the spec takes it. */
export function boundUnit(metric: string): string {
  if (metric === 'iae') return 'm·s';
  if (metric === 'ise') return 'm²·s';
  if (metric === 'saturation_fraction') return 'fraction 0–1';
  if (metric === 'contact_events' || metric === 'slip_events') return 'count';
  for (const [suf, u] of [['_pct', '%'], ['_m', 'm'], ['_s', 's'], ['_A', 'A']] as const) if (metric.endsWith(suf)) return u;
  return '';
}

const isObjOfNumbers = (v: unknown, keys: string[], range?: [number, number]): string | null => {
  if (!v || typeof v !== 'object' || Array.isArray(v)) return 'must be an object, e.g. {"mass_kg": 0.1}';
  for (const [k, x] of Object.entries(v as Record<string, unknown>)) {
    if (!keys.includes(k)) return `${k}: not a parameter of this rig (${keys.join(', ')})`;
    if (typeof x !== 'number' || !Number.isFinite(x)) return `${k}: must be a finite number`;
    if (range && (x < range[0] || x > range[1])) return `${k}: must be in [${range[0]}, ${range[1]}]`;
  }
  return null;
};

function toLocalInput(ms: number | null): string {
  if (!ms) return '';
  const d = new Date(ms);
  const p = (n: number) => String(n).padStart(2, '0');
  return `${d.getFullYear()}-${p(d.getMonth() + 1)}-${p(d.getDate())}T${p(d.getHours())}:${p(d.getMinutes())}`;
}

interface Row { wrap: HTMLElement; fields: Field[] }

export class AssignmentEditor {
  private root: HTMLElement;
  private P: PresetsResponse;
  private courseId: number;
  private existing: Assignment | null;
  private preset!: Preset;
  private base: any;   // the spec being edited: fields the editor does not show are kept as they are
  private top: Field[] = [];
  private refFields: Field[] = [];
  private expFields: Field[] = [];
  private rubric: Row[] = [];
  private hidden: Row[] = [];
  private els!: {
    top: HTMLElement; preset: HTMLSelectElement; reftype: HTMLSelectElement; ref: HTMLElement; exp: HTMLElement; checks: HTMLElement;
    allowedErr: HTMLElement; rubric: HTMLElement; hidden: HTMLElement; pre: HTMLPreElement; error: HTMLElement; total: HTMLElement;
    names: HTMLElement; rig: HTMLInputElement;
  };
  onSaved?: (a: Assignment) => void;
  onCancel?: () => void;

  constructor(root: HTMLElement, presets: PresetsResponse, courseId: number, existing: Assignment | null) {
    this.root = root;
    this.P = presets;
    this.courseId = courseId;
    this.existing = existing;
    const spec: Spec = existing?.spec ?? {
      preset: 'cauca-lowcost', reference: { type: 'constant', value_m: 0.005 }, duration_s: 2, sample_time_s: 0.001,
      plant: { initial_state: { gap_m: 0.008 } }, allowed_controller_types: ['pd', 'pid'], max_contact_events: 0,
      rubric: [{ metric: 'settling_time_s', comparison: 'at_most', bound: 1, points: 30 }, { metric: 'overshoot_pct', comparison: 'at_most', bound: 10, points: 20 },
        { metric: 'steady_state_error_m', comparison: 'abs_at_most', bound: 1e-4, points: 50 }],
      hidden_plants: [],
    };
    this.base = JSON.parse(JSON.stringify(spec));
    this.build(spec);
  }

  private build(spec: Spec) {
    const a = this.existing;
    this.root.innerHTML = `
      <form class="card editor" novalidate aria-label="Assignment editor">
        <div class="detail-head"><h3 tabindex="-1">${a ? `Edit assignment “${esc(a.title)}” (rubric v${a.rubric_version})` : 'New assignment'}</h3></div>
        <div class="grid2 ed-top"></div>
        <fieldset><legend>Experiment</legend>
          <div class="grid2"><div class="field"><label for="ed-preset">Rig</label><select id="ed-preset" name="preset">${this.P.presets.map((p) => `<option value="${esc(p.preset)}">${esc(PRESET_LABEL[p.preset] ?? p.preset)}</option>`).join('')}</select></div>
            <div class="field"><label for="ed-reftype">Reference type</label><select id="ed-reftype" name="reftype">${REF_TYPES.map((t) => `<option>${t}</option>`).join('')}</select></div></div>
          <div class="grid2 ed-ref"></div>
          <div class="grid2 ed-exp"></div>
          <div class="field allowed" data-path="allowed_controller_types"><span class="label">Controller types allowed</span><div class="checks"></div><div class="err" role="alert"></div></div>
        </fieldset>
        <fieldset><legend>Rubric <span class="hint">(scored on every plant; the grade is the mean over the plants)</span></legend>
          <div class="rows ed-rubric"></div>
          <div class="err group-err" data-path-group="rubric" role="alert"></div>
          <button type="button" class="add-criterion">Add criterion</button> <span class="hint total-points"></span>
        </fieldset>
        <fieldset><legend>Hidden test plants <span class="hint">(students see only how many there are and how many they passed)</span></legend>
          <div class="rows ed-hidden"></div>
          <div class="err group-err" data-path-group="hidden_plants" role="alert"></div>
          <button type="button" class="add-hidden">Add hidden plant</button>
          <p class="hint ed-param-names"></p>
        </fieldset>
        <details class="doc-preview"><summary>Grading spec (JSON sent)</summary><pre></pre></details>
        <div class="form-error ed-error" role="alert"></div>
        <div class="submit-row"><button type="submit" class="primary">${a ? 'Save changes' : 'Create assignment'}</button><button type="button" class="cancel">Cancel</button>
          ${a ? '<span class="hint">Changing the spec raises the rubric version; existing grades keep theirs until you regrade.</span>' : ''}</div>
      </form>`;
    const root = this.root;
    const q = (s: string) => find(root, s, HTMLElement);
    this.top = [
      new Field({ path: 'title', label: 'Title', kind: 'text', value: a?.title ?? spec.name ?? '', check: (v) => (String(v).length > 200 ? 'at most 200 characters' : null) }),
      new Field({ path: 'deadline_ms', label: 'Deadline', kind: 'text', value: toLocalInput(a?.deadline_ms ?? null), optional: true, hint: 'your local time; empty: none' }),
      new Field({ path: 'attempt_limit', label: 'Attempt limit', kind: 'integer', value: a?.attempt_limit ? String(a.attempt_limit) : '', min: 1, optional: true, hint: 'empty: no limit' }),
    ];
    (this.top[1].input as HTMLInputElement).type = 'datetime-local';
    const rig = el('div', { class: 'field check-field', 'data-path': 'rig_required' });
    rig.innerHTML = `<label class="choice"><input type="checkbox" name="rig_required" ${a?.rig_required ? 'checked' : ''}> A run on a physical rig is required</label><div class="hint">the submission must come from a completed run on a rig (not sim)</div>`;
    this.els = {
      top: q('.ed-top'), preset: byId('ed-preset', HTMLSelectElement, root), reftype: byId('ed-reftype', HTMLSelectElement, root), ref: q('.ed-ref'),
      exp: q('.ed-exp'), checks: q('.allowed .checks'), allowedErr: q('.allowed .err'), rubric: q('.ed-rubric'), hidden: q('.ed-hidden'),
      pre: find(root, '.doc-preview pre', HTMLPreElement), error: q('.ed-error'), total: q('.total-points'), names: q('.ed-param-names'),
      rig: find(rig, 'input', HTMLInputElement),
    };
    this.els.top.append(...this.top.map((f) => f.wrap), rig);
    this.top[0].wrap.classList.add('title-field');

    this.els.preset.value = spec.preset;
    this.els.reftype.value = spec.reference?.type ?? 'constant';
    this.selectPreset(spec.preset, spec);
    this.els.preset.addEventListener('change', () => this.selectPreset(this.els.preset.value, null));
    this.els.reftype.addEventListener('change', () => { this.buildRef(this.els.reftype.value, null); this.preview(); });
    for (const c of spec.rubric ?? []) this.addCriterion(c);
    for (const h of spec.hidden_plants ?? []) this.addHidden(h);
    q('.add-criterion').addEventListener('click', () => { this.addCriterion(null); this.preview(); });
    q('.add-hidden').addEventListener('click', () => { this.addHidden(null); this.preview(); });
    const form = find(root, 'form.editor', HTMLFormElement);
    form.addEventListener('input', () => this.preview());
    form.addEventListener('change', () => this.preview());
    form.addEventListener('submit', (e) => { e.preventDefault(); void this.save(); });
    q('.cancel').addEventListener('click', () => this.onCancel?.());
    this.preview();
    q('h3').focus();
  }

  private travel(): Travel {
    const get = (n: string) => this.preset.parameters.find((p) => p.name === n)?.value ?? NaN;
    return { min: get('gap_min_m'), max: get('gap_max_m'), op: this.preset.operating_gap_m };
  }

  private selectPreset(name: string, spec: Spec | null) {
    this.preset = this.P.presets.find((p) => p.preset === name)!;
    if (!spec && this.base.preset !== name) {   // a preset's plant parameters and initial gap do not carry over to another
      delete this.base.plant;
    }
    this.buildRef(this.els.reftype.value, spec?.reference ?? null);
    const tr = this.travel();
    const old = new Map(this.expFields.map((f) => [f.spec.path, f.raw()]));
    const val = (p: string, fromSpec: unknown, dflt: string) => old.get(p) ?? (fromSpec === undefined || fromSpec === null ? dflt : String(fromSpec));
    this.expFields = [
      new Field({ path: 'duration_s', label: 'Duration', unit: 's', kind: 'number', value: val('duration_s', spec?.duration_s, '2'), gt: 0, max: 600 }),
      new Field({ path: 'sample_time_s', label: 'Sample time', unit: 's', kind: 'number', value: val('sample_time_s', spec?.sample_time_s, '0.001'),
        min: this.P.min_sample_time_s, max: this.P.max_sample_time_s }),
      new Field({ path: 'plant.initial_state.gap_m', label: 'Initial gap', unit: 'm', kind: 'number', optional: true,
        value: spec ? (spec.plant?.initial_state?.gap_m !== undefined ? String(spec.plant.initial_state.gap_m) : '') : '', min: tr.min, max: tr.max,
        hint: `within ${tr.min} … ${tr.max} m; empty: at rest on the stop` }),
      new Field({ path: 'max_contact_events', label: 'Contacts tolerated', kind: 'integer', value: val('max_contact_events', spec?.max_contact_events, '0'), min: 0,
        hint: 'more and the ball counts as lost on that plant' }),
    ];
    this.els.exp.replaceChildren(...this.expFields.map((f) => f.wrap));
    const allowed = new Set(spec?.allowed_controller_types ?? [...this.els.checks.querySelectorAll<HTMLInputElement>('input:checked')].map((i) => i.value));
    this.els.checks.replaceChildren(...this.preset.controllers.filter((c) => c.valid).map((c) => {
      const l = el('label', { class: 'choice', title: c.description });
      const i = el('input', { type: 'checkbox', name: 'allowed', value: c.type });
      i.checked = allowed.has(c.type);
      l.append(i, document.createTextNode(` ${c.type}`));
      return l;
    }));
    const params = this.preset.parameters.map((p) => p.name);
    const sim = (this.preset.simulation_parameters ?? []).map((p) => p.name);
    this.els.names.textContent = `Parameters of ${name}: ${params.join(', ')}; noise and sensor: ${sim.join(', ') || 'none'}. `
      + 'Variations multiply a parameter by (1 + spread·U), U uniform in [−1, 1] drawn from the seed; spread in [0, 0.5].';
    this.preview();
  }

  private buildRef(type: string, ref: Reference | null) {
    const specs = referenceSpecs(type, this.travel()).map((s): FieldSpec => {
      const k = s.path.slice('reference.'.length);
      if (ref && k in ref) return { ...s, value: k === 'steps' ? (ref.steps ?? []).map((x) => `${x.time_s} ${x.value_m}`).join('\n') : String(ref[k as keyof Reference]) };
      return s;
    });
    this.refFields = specs.map((s) => new Field(s));
    this.els.ref.replaceChildren(...this.refFields.map((f) => f.wrap));
  }

  private addCriterion(c: Criterion | null) {
    const i = this.rubric.length;
    const metric = c?.metric ?? 'rmse_m';
    const fields: Field[] = [];
    fields.push(
      new Field({ path: `rubric[${i}].metric`, label: 'Metric', kind: 'select', options: METRICS, value: metric }),
      new Field({ path: `rubric[${i}].comparison`, label: 'Comparison', kind: 'select', options: Object.keys(COMPARISONS), value: c?.comparison ?? 'at_most' }),
      new Field({ path: `rubric[${i}].bound`, label: 'Bound', kind: 'number', unit: boundUnit(metric), value: c ? String(c.bound) : '',
        check: (v) => (fields[1].input.value === 'abs_at_most' && (v as number) < 0 ? 'must be ≥ 0 for |value| at most' : null) }),
      new Field({ path: `rubric[${i}].points`, label: 'Points', kind: 'number', value: c ? String(c.points) : '10', min: 0 }),
    );
    (fields[0].input as HTMLSelectElement).querySelectorAll('option').forEach((o) => { o.textContent = `${metricInfo(o.value).label} (${o.value})`; });
    (fields[1].input as HTMLSelectElement).querySelectorAll('option').forEach((o) => { o.textContent = COMPARISONS[o.value as Criterion['comparison']]; });
    const wrap = el('div', { class: 'row rubric-row' });
    wrap.dataset.index = String(i);
    const rm = el('button', { type: 'button', class: 'danger remove' }, 'Remove');
    rm.setAttribute('aria-label', `Remove criterion ${i + 1}`);
    wrap.append(el('span', { class: 'row-n' }, `${i + 1}`), ...fields.map((f) => f.wrap), rm);
    const row = { wrap, fields };
    fields[0].input.addEventListener('change', () => {
      const u = boundUnit(fields[0].input.value);
      (fields[2].wrap.querySelector('.unit') ?? find(fields[2].wrap, 'label', HTMLElement).appendChild(el('span', { class: 'unit' }))).textContent = u ? ` (${u})` : '';
    });
    rm.addEventListener('click', () => { this.rubric = this.rubric.filter((r) => r !== row); this.renumber(); this.preview(); });
    this.rubric.push(row);
    this.els.rubric.append(wrap);
  }

  private addHidden(h: HiddenPlant | null) {
    const i = this.hidden.length;
    const params = () => this.preset.parameters.map((p) => p.name);
    const all = () => [...params(), ...(this.preset.simulation_parameters ?? []).map((p) => p.name)];
    const json = (v: unknown) => (v && Object.keys(v as object).length ? JSON.stringify(v).replace(/,/g, ', ').replace(/:/g, ': ') : '');
    const fields = [
      new Field({ path: `hidden_plants[${i}].name`, label: 'Name', kind: 'text', value: h?.name ?? '', optional: true, hint: `empty: hidden-${i + 1}` }),
      new Field({ path: `hidden_plants[${i}].seed`, label: 'Seed', kind: 'integer', value: h ? String(h.seed) : String(10 + i + 1), min: 0 }),
      new Field({ path: `hidden_plants[${i}].variations`, label: 'Variations (spreads)', kind: 'json', value: json(h?.variations), optional: true,
        hint: 'e.g. {"mass_kg": 0.1}', check: (v) => isObjOfNumbers(v, params(), [0, 0.5]) }),
      new Field({ path: `hidden_plants[${i}].parameters`, label: 'Parameters set', kind: 'json', value: json(h?.parameters), optional: true,
        hint: 'e.g. {"noise_std_m": 2e-5}', check: (v) => isObjOfNumbers(v, all()) }),
    ];
    const wrap = el('div', { class: 'row hidden-row' });
    wrap.dataset.index = String(i);
    const rm = el('button', { type: 'button', class: 'danger remove' }, 'Remove');
    rm.setAttribute('aria-label', `Remove hidden plant ${i + 1}`);
    wrap.append(el('span', { class: 'row-n' }, `${i + 1}`), ...fields.map((f) => f.wrap), rm);
    const row = { wrap, fields };
    rm.addEventListener('click', () => { this.hidden = this.hidden.filter((r) => r !== row); this.renumber(); this.preview(); });
    this.hidden.push(row);
    this.els.hidden.append(wrap);
  }

  /** After a removal: the rows' paths follow their new index (so the server's issues land on them). */
  private renumber() {
    for (const [rows, key] of [[this.rubric, 'rubric'], [this.hidden, 'hidden_plants']] as const) {
      rows.forEach((r, i) => {
        r.wrap.dataset.index = String(i);
        find(r.wrap, '.row-n', HTMLElement).textContent = String(i + 1);
        const rm = find(r.wrap, '.remove', HTMLElement);
        rm.setAttribute('aria-label', `Remove ${key === 'rubric' ? 'criterion' : 'hidden plant'} ${i + 1}`);
        for (const f of r.fields) {
          f.spec.path = f.spec.path.replace(/^[a-z_]+\[\d+\]/, `${key}[${i}]`);
          f.wrap.dataset.path = f.spec.path;
          f.input.name = f.spec.path;
        }
      });
      const box = key === 'rubric' ? this.els.rubric : this.els.hidden;
      box.replaceChildren(...rows.map((r) => r.wrap));
    }
  }

  private allFields(): Field[] {
    return [...this.top, ...this.refFields, ...this.expFields, ...this.rubric.flatMap((r) => r.fields), ...this.hidden.flatMap((r) => r.fields)];
  }

  /** The request body {title, spec, deadline_ms, attempt_limit, rig_required}, or null (errors shown when `show`). */
  private body(show: boolean): any | null {
    const bad: Field[] = [];
    const get = (f: Field): unknown => {
      try { return f.parse(); } catch (e) { bad.push(f); if (show) f.setError((e as Error).message); return undefined; }
    };
    const spec: any = JSON.parse(JSON.stringify(this.base));
    const title = String(get(this.top[0]) ?? '');
    spec.name = title;
    spec.preset = this.preset.preset;
    spec.reference = { type: this.els.reftype.value };
    for (const f of this.refFields) {
      let v = get(f);
      if (v === undefined) continue;
      if (f.spec.path === 'reference.steps') v = parseSteps(String(v));
      setPath(spec, f.spec.path, v);
    }
    if (spec.plant?.initial_state) delete spec.plant.initial_state.gap_m;
    for (const f of this.expFields) {
      const v = get(f);
      if (v !== undefined) setPath(spec, f.spec.path, v);
    }
    if (spec.plant?.initial_state && !Object.keys(spec.plant.initial_state).length) delete spec.plant.initial_state;
    if (spec.plant && !Object.keys(spec.plant).length) delete spec.plant;
    spec.allowed_controller_types = [...this.els.checks.querySelectorAll<HTMLInputElement>('input:checked')].map((i) => i.value);
    const allowedErr = spec.allowed_controller_types.length ? '' : 'Controller types allowed: choose at least one.';
    if (show) {
      this.els.allowedErr.textContent = allowedErr;
      this.els.allowedErr.parentElement!.classList.toggle('invalid', !!allowedErr);
    }
    spec.rubric = this.rubric.map((r) => {
      const [m, c, b, p] = r.fields.map(get);
      return { metric: m, comparison: c, bound: b, points: p };
    });
    const rubricErr = spec.rubric.length ? '' : 'Add at least one criterion.';
    if (show) find(this.root, '[data-path-group="rubric"]', HTMLElement).textContent = rubricErr;
    spec.hidden_plants = this.hidden.map((r) => {
      const [name, seed, variations, parameters] = r.fields.map(get);
      const h: any = { seed };
      if (name) h.name = name;
      if (variations && Object.keys(variations as object).length) h.variations = variations;
      if (parameters && Object.keys(parameters as object).length) h.parameters = parameters;
      return h;
    });
    let deadline: number | null = null;
    const dl = this.top[1].raw();
    if (dl) {
      const t = new Date(dl).getTime();
      if (!Number.isFinite(t)) { bad.push(this.top[1]); if (show) this.top[1].setError('must be a date and time'); } else deadline = t;
    }
    const limit = get(this.top[2]);
    if (bad.length || allowedErr || rubricErr) {
      if (show) {
        bad[0]?.input.focus();
        const n = bad.length + (allowedErr ? 1 : 0) + (rubricErr ? 1 : 0);
        this.els.error.textContent = `${n} field${n > 1 ? 's need' : ' needs'} a fix: ${[...bad.map((f) => f.spec.path), ...(allowedErr ? ['allowed_controller_types'] : []), ...(rubricErr ? ['rubric'] : [])].join(', ')}.`;
      }
      return null;
    }
    return { title, spec, deadline_ms: deadline, attempt_limit: limit ?? null, rig_required: this.els.rig.checked };
  }

  private preview() {
    const b = this.body(false);
    this.els.pre.textContent = b ? JSON.stringify(b.spec, null, 2) : '(fix the fields marked in red)';
    if (b && /needs? a fix/.test(this.els.error.textContent ?? '')) this.els.error.textContent = '';   // fixed since
    const total = this.rubric.reduce((s, r) => s + (Number(r.fields[3].raw()) || 0), 0);
    this.els.total.textContent = `${fmt(total)} points in all`;
  }

  private async save() {
    const fields = this.allFields();
    clearErrors(fields);
    this.els.error.textContent = '';
    this.root.querySelectorAll('[data-path-group]').forEach((g) => (g.textContent = ''));
    const body = this.body(true);
    if (!body) return;
    const btn = find(this.root, 'button[type=submit]', HTMLButtonElement);
    btn.disabled = true;
    try {
      const a = this.existing
        ? await api<Assignment>('PUT', `/api/assignments/${this.existing.id}`, body)
        : await api<Assignment>('POST', `/api/courses/${this.courseId}/assignments`, body);
      this.onSaved?.(a);
    } catch (e) {
      if (e instanceof ApiError) this.showServerIssues(e, fields);
      else this.els.error.textContent = String(e);
    } finally {
      btn.disabled = false;
    }
  }

  private showServerIssues(e: ApiError, fields: Field[]) {
    const issues: Issue[] = e.issues.map((i) => ({ ...i, path: i.path.replace(/^spec\./, '') }));
    const rest = showIssues(fields, issues).filter((is) => {
      if (is.path === 'allowed_controller_types' || is.path.startsWith('allowed_controller_types[')) {
        this.els.allowedErr.textContent = `${this.els.allowedErr.textContent} ${is.path}: ${is.message}`.trim();
        return false;
      }
      const g = [...this.root.querySelectorAll<HTMLElement>('[data-path-group]')].find((x) => is.path === x.dataset.pathGroup || is.path.startsWith(x.dataset.pathGroup!));
      if (!g) return true;
      g.textContent = `${g.textContent ? g.textContent + ' ' : ''}${is.path}: ${is.message}`;
      return false;
    });
    this.els.error.textContent = e.issues.length && !rest.length ? 'The server refused the assignment: see the marked fields.'
      : `The server refused the assignment: ${e.message}${rest.length ? ` (${rest.map((i) => `${i.path}: ${i.message}`).join('; ')})` : ''}`;
  }
}
