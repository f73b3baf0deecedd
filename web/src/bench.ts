// The lab bench: rig, controller, reference, timing; run; live plots, live changes, metrics.
import { api, ApiError, type ControllerType, type Design, type Preset, type PresetsResponse } from './api';
import { DESIGN_LABEL, paramField } from './controller';
import { Field, showIssues, clearErrors } from './fields';
import { el, esc, fmt, INPUT_UNIT, PRESET_LABEL } from './format';
import { metricsTable } from './metrics';
import { REF_TYPES, referenceSpecs, parseSteps, type Travel } from './reference';
import { schematic } from './schematic';
import { resetStats, TraceView, type LabStats } from './traceview';
import { RigPanel } from './rigs';

const INITIAL_GAP: Record<string, number> = { 'cauca-lowcost': 0.008, 'ecp-730': 0.005, 'quanser-maglev': 0.009 };
// The laws whose gains and poles POST /api/controllers/preview reports before running.
const PREVIEWED = new Set(['lqr-integral-observer', 'state-feedback', 'feedback-linearization', 'fl-pi', 'fl-switched']);

/** The gain design a parameter set uses, as the parser decides: K given, poles given, else Q/R. */
function designOf(params: Record<string, unknown>): string {
  return 'K' in params ? 'gains' : 'poles' in params ? 'place' : 'lqr';
}

function setPath(obj: any, path: string, v: unknown) {
  const parts = path.split('.');
  let o = obj;
  for (let i = 0; i < parts.length - 1; i++) o = o[parts[i]] ??= {};
  o[parts[parts.length - 1]] = v;
}

export class Bench {
  private root: HTMLElement;
  private P: PresetsResponse;
  private preset!: Preset;
  private design: Design | null = null;   // the paper design chosen, or null for another type
  private ctype!: ControllerType;         // the chosen controller type's parameter table
  private gainDesign = '';                // lqr | place | gains, for laws with a designed gain
  private lastK: { type: string; K: number[] } | null = null;
  private plantFields: Field[] = [];
  private ctrlFields: Field[] = [];
  private refFields: Field[] = [];
  private timeFields: Field[] = [];
  private refType = 'constant';
  private form!: HTMLFormElement;
  private els: Record<string, HTMLElement> = {};
  private view: TraceView | null = null;
  private ws: WebSocket | null = null;
  private session: any = null;
  private stats: LabStats = resetStats();
  private liveFields: Field[] = [];
  private running = false;
  private rigs!: RigPanel;
  onRunEnded?: () => void;

  constructor(root: HTMLElement, presets: PresetsResponse, staff = false) {
    this.root = root;
    this.P = presets;
    this.build();
    this.rigs = new RigPanel(this.root.querySelector('.rig-where') as HTMLElement, staff);
    this.selectPreset(presets.presets[0].preset);
  }

  // ---------- setup form ----------

  private build() {
    this.root.innerHTML = `
      <form class="setup" novalidate aria-label="Experiment setup">
        <fieldset class="rig"><legend>1 · Rig</legend>
          <div class="preset-choice" role="radiogroup" aria-label="Simulated rig"></div>
          <div class="rig-where" aria-label="Physical rigs"></div>
          <div class="rig-body"><div class="schematic"></div>
            <details class="plant-params"><summary>Plant parameters (true plant; change to model error)</summary><div class="plant-fields grid2"></div></details>
          </div>
          <div class="form-error group-err" data-path-group="plant" role="alert"></div>
        </fieldset>
        <fieldset class="ctrl"><legend>2 · Controller</legend>
          <div class="field"><label for="design">Controller</label><select id="design" name="design"></select>
          <div class="hint design-src"></div></div>
          <div class="field gain-design-field" hidden><label for="gain-design">Gain design</label><select id="gain-design" name="gain-design"></select></div>
          <div class="ctrl-fields grid2"></div>
          <details class="more-params"><summary>Other parameters (defaults; output limits)</summary><div class="ctrl-more grid2"></div></details>
          <div class="design-preview hint" aria-live="polite" data-testid="design-preview"></div>
          <div class="form-error group-err" data-path-group="controller" role="alert"></div>
        </fieldset>
        <fieldset class="ref"><legend>3 · Reference</legend>
          <div class="field"><label for="reftype">Reference type</label><select id="reftype" name="reftype">${REF_TYPES.map((t) => `<option>${t}</option>`).join('')}</select></div>
          <div class="ref-fields grid2"></div>
          <div class="form-error group-err" data-path-group="reference" role="alert"></div>
        </fieldset>
        <fieldset class="timing"><legend>4 · Timing and start</legend><div class="time-fields grid2"></div></fieldset>
        <div class="form-error" role="alert"></div>
        <div class="actions"><button type="submit" class="primary" id="run-btn">Run experiment</button>
          <details class="doc-preview"><summary>Experiment document</summary><pre></pre></details></div>
      </form>
      <section class="live" aria-label="Live run">
        <div class="toolbar">
          <span class="status" id="run-status" aria-live="polite">Set up an experiment and run it.</span>
          <span class="counts" id="run-counts"></span>
          <span class="spacer"></span>
          <label for="win">Window</label>
          <select id="win"><option value="2">2 s</option><option value="5">5 s</option><option value="10" selected>10 s</option><option value="30">30 s</option><option value="60">60 s</option></select>
          <button type="button" id="follow-btn" disabled aria-pressed="false">Pause view</button>
          <button type="button" id="pause-btn" disabled>Pause run</button>
          <button type="button" id="stop-btn" class="danger" disabled>Stop</button>
        </div>
        <p class="hint view-hint">Drag across a plot to zoom in time (the run goes on); double-click to follow live again.</p>
        <div class="plots" id="live-plots" data-samples-received="0"><div class="empty">No run yet.</div></div>
        <div class="below">
          <section class="changes" aria-label="Live changes" hidden>
            <h3>Change while it runs</h3>
            <form class="change-ref" novalidate><div class="cr-fields"></div><button type="submit">Apply setpoint</button></form>
            <form class="change-gains" novalidate><div class="cg-fields grid2"></div><button type="submit">Apply gains</button></form>
            <div class="change-error form-error" role="alert"></div>
            <ol class="event-log" aria-label="Events"></ol>
          </section>
          <section class="metrics" aria-label="Metrics" hidden><h3>Metrics</h3><div class="metrics-body"></div></section>
        </div>
      </section>`;
    const q = <T extends HTMLElement>(s: string) => this.root.querySelector(s) as T;
    this.form = q('form.setup');
    for (const [k, s] of Object.entries({
      presets: '.preset-choice', schematic: '.schematic', plant: '.plant-fields', design: '#design', designSrc: '.design-src',
      ctrl: '.ctrl-fields', ctrlMore: '.ctrl-more', more: '.more-params', gainDesign: '#gain-design', gainDesignField: '.gain-design-field', reftype: '#reftype', ref: '.ref-fields', time: '.time-fields', formError: 'form.setup .form-error',
      doc: '.doc-preview pre', status: '#run-status', counts: '#run-counts', plots: '#live-plots', follow: '#follow-btn',
      pause: '#pause-btn', stop: '#stop-btn', win: '#win', changes: '.changes', cr: '.cr-fields', cg: '.cg-fields',
      changeError: '.change-error', log: '.event-log', metrics: '.metrics', metricsBody: '.metrics-body', run: '#run-btn',
    })) this.els[k] = q(s);

    for (const p of this.P.presets) {
      const id = `preset-${p.preset}`;
      const lab = el('label', { class: 'preset', for: id });
      const r = el('input', { type: 'radio', name: 'preset', id, value: p.preset });
      lab.append(r, el('span', {}, PRESET_LABEL[p.preset] ?? p.preset));
      r.addEventListener('change', () => r.checked && this.selectPreset(p.preset));
      this.els.presets.append(lab);
    }
    this.els.design.addEventListener('change', () => this.selectController((this.els.design as HTMLSelectElement).value));
    this.els.gainDesign.addEventListener('change', () => this.selectGainDesign((this.els.gainDesign as HTMLSelectElement).value));
    this.els.reftype.addEventListener('change', () => this.selectRefType((this.els.reftype as HTMLSelectElement).value));
    this.form.addEventListener('submit', (e) => { e.preventDefault(); void this.run(); });
    this.form.addEventListener('input', () => this.updatePreview());
    this.els.win.addEventListener('change', () => this.view?.setWindow(Number((this.els.win as HTMLSelectElement).value)));
    this.els.follow.addEventListener('click', () => this.view && this.view.setFollow(!this.view.follow));
    this.els.stop.addEventListener('click', () => void this.control('stop'));
    this.els.pause.addEventListener('click', () => void this.control(this.session?.state === 'paused' ? 'resume' : 'pause'));
    q<HTMLFormElement>('form.change-ref').addEventListener('submit', (e) => { e.preventDefault(); void this.changeRef(); });
    q<HTMLFormElement>('form.change-gains').addEventListener('submit', (e) => { e.preventDefault(); void this.changeGains(); });
  }

  private travel(): Travel {
    const get = (n: string) => {
      const f = this.plantFields.find((x) => x.spec.path === `plant.parameters.${n}`);
      const v = f ? Number(f.raw()) : NaN;
      return Number.isFinite(v) ? v : this.preset.parameters.find((p) => p.name === n)?.value ?? NaN;
    };
    return { min: get('gap_min_m'), max: get('gap_max_m'), op: this.preset.operating_gap_m };
  }

  selectPreset(name: string) {
    this.preset = this.P.presets.find((p) => p.preset === name)!;
    (this.root.querySelector(`#preset-${name}`) as HTMLInputElement).checked = true;
    this.els.schematic.innerHTML = schematic(name);
    this.rigs?.setPreset(name);
    this.plantFields = this.preset.parameters.map((p) => new Field({
      path: `plant.parameters.${p.name}`, label: p.name, unit: p.unit, kind: 'number', value: String(p.value), min: p.min, max: p.max,
      hint: `${p.description}; ${fmt(p.min)} … ${fmt(p.max)}`,
    }));
    for (const s of this.preset.simulation_parameters ?? []) {
      this.plantFields.push(new Field({
        path: `plant.parameters.${s.name}`, label: s.name, kind: 'number', value: '', min: s.min, max: s.max, optional: true,
        hint: `${s.description}; ${fmt(s.min)} … ${fmt(s.max)} (empty: the rig's default)`,
      }));
    }
    this.els.plant.replaceChildren(...this.plantFields.map((f) => f.wrap));
    // The paper's designs (value: their index), then every other controller type valid for this
    // rig (value: type:<type>), prefilled from the server's suggested start.
    const sel = this.els.design as HTMLSelectElement;
    const paper = el('optgroup', { label: "The paper's designs" });
    paper.append(...this.preset.designs.map((d, i) => el('option', { value: String(i) }, `${d.type} — ${d.name}`)));
    const others = el('optgroup', { label: 'Other controller types' });
    const withPaper = new Set(this.preset.designs.map((d) => d.type));
    others.append(...this.preset.controllers.filter((c) => c.valid && !withPaper.has(c.type))
      .map((c) => el('option', { value: `type:${c.type}` }, `${c.type} — ${c.label}`)));
    sel.replaceChildren(...[paper, others].filter((g) => g.children.length));
    // Start from the design each paper settled on (seed 000's Table 4 levitates; Tables 2 and 3
    // are the ones the paper shows failing), else the first listed.
    const preferred: Record<string, string> = { 'cauca-lowcost': 'table-4', 'quanser-maglev': 'cori' };
    const best = this.preset.designs.findIndex((d) => d.name === preferred[this.preset.preset]);
    this.selectController(String(best >= 0 ? best : 0));
    this.selectRefType(this.refType);
    this.buildTimeFields();
    this.updatePreview();
  }

  /** A paper design (its index) or another type ("type:<type>"). */
  private selectController(value: string) {
    const sel = this.els.design as HTMLSelectElement;
    sel.value = value;
    if (value.startsWith('type:')) {
      this.design = null;
      this.ctype = this.preset.controllers.find((c) => c.type === value.slice(5))!;
      this.els.designSrc.textContent = `${this.ctype.description}. No paper design for this rig: a suggested start, edit any value.`;
    } else {
      this.design = this.preset.designs[Number(value)];
      this.ctype = this.preset.controllers.find((c) => c.type === this.design!.type)!;
      this.els.designSrc.textContent = this.design.source ? `From ${this.design.source}. Edit any gain to override it.` : '';
    }
    const gd = this.els.gainDesign as HTMLSelectElement;
    gd.replaceChildren(...this.ctype.designs.map((d) => el('option', { value: d }, DESIGN_LABEL[d] ?? d)));
    this.els.gainDesignField.hidden = this.ctype.designs.length === 0;
    this.gainDesign = this.ctype.designs.length ? (this.design ? designOf(this.design.parameters) : this.ctype.designs[0]) : '';
    gd.value = this.gainDesign;
    this.buildCtrlFields();
  }

  private selectGainDesign(d: string) {
    this.gainDesign = d;
    this.buildCtrlFields();
  }

  /** Whether the document can name the paper design (from_paper) and send only what differs. */
  private usesPaper(): boolean {
    return !!this.design && (!this.gainDesign || designOf(this.design.parameters) === this.gainDesign);
  }

  /** The fields of the chosen type's parameters for the chosen gain design, from the server's table. */
  private buildCtrlFields() {
    const t = this.ctype;
    const paper = this.usesPaper() ? this.design!.parameters : {};
    const sugg = t.suggested ?? {};
    const params = t.parameters.filter((p) => !p.design || p.design === this.gainDesign);
    const main: Field[] = [];
    const more: Field[] = [];
    for (const p of params) {
      let v: unknown = p.name in paper ? paper[p.name] : p.name in sugg ? sugg[p.name] : p.default;
      if (p.name === 'K' && this.lastK?.type === t.type && this.lastK.K.length === p.length) v = this.lastK.K;   // the gain just previewed
      const f = new Field(paramField(p, v, (n) => {
        const o = this.ctrlFields.find((x) => x.spec.path === `controller.parameters.${n}`);
        try { return o?.parse(); } catch { return undefined; }
      }));
      f.wrap.title = p.description;
      if (p.kind !== 'number' && p.kind !== 'choice') f.wrap.classList.add('wide');   // lists and matrices get the whole row
      const prominent = p.required || p.name in paper || (p.name in sugg && !this.design) || (p.design && p.design === this.gainDesign);
      (prominent ? main : more).push(f);
    }
    this.ctrlFields = [...main, ...more];
    this.els.ctrl.replaceChildren(...main.map((f) => f.wrap));
    this.els.ctrlMore.replaceChildren(...more.map((f) => f.wrap));
    this.els.more.hidden = more.length === 0;
    this.updatePreview();
  }

  private selectRefType(t: string) {
    this.refType = t;
    (this.els.reftype as HTMLSelectElement).value = t;
    this.refFields = referenceSpecs(t, this.travel()).map((s) => new Field(s));
    this.els.ref.replaceChildren(...this.refFields.map((f) => f.wrap));
    this.updatePreview();
  }

  private buildTimeFields() {
    const tr = this.travel();
    const old = new Map(this.timeFields.map((f) => [f.spec.path, f.raw()]));
    this.timeFields = [
      new Field({ path: 'sample_time_s', label: 'Sample time', unit: 's', kind: 'number', value: old.get('sample_time_s') ?? '0.001',
        min: this.P.min_sample_time_s, max: this.P.max_sample_time_s, hint: `${fmt(this.P.min_sample_time_s)} … ${fmt(this.P.max_sample_time_s)} s` }),
      new Field({ path: 'duration_s', label: 'Duration', unit: 's', kind: 'number', value: old.get('duration_s') ?? '5', gt: 0, max: this.P.max_session_s,
        hint: `at most ${fmt(this.P.max_session_s)} s, at least one sample`,
        check: (v) => { const ts = Number(this.timeFields[0].raw()); return Number.isFinite(ts) && (v as number) < ts ? 'must be at least one sample time' : null; } }),
      new Field({ path: 'plant.initial_state.gap_m', label: 'Initial gap', unit: 'm', kind: 'number', value: String(INITIAL_GAP[this.preset.preset] ?? tr.op),
        min: tr.min, max: tr.max, optional: true, hint: `within the travel ${tr.min} … ${tr.max} m; empty: at rest on the stop` }),
      new Field({ path: 'plant.seed', label: 'Seed', kind: 'integer', value: old.get('plant.seed') ?? '0', min: 0, hint: 'integer ≥ 0 (noise)' }),
      new Field({ path: 'name', label: 'Name', kind: 'text', value: '', optional: true, hint: 'optional, kept with the run' }),
    ];
    this.els.time.replaceChildren(...this.timeFields.map((f) => f.wrap));
  }

  private allFields(): Field[] {
    return [...this.plantFields, ...this.ctrlFields, ...this.refFields, ...this.timeFields];
  }

  /** Validates every field; returns the document or null (errors shown, first invalid field focused). */
  /** The experiment document the form describes now (null when a field is invalid; errors shown). */
  currentDocument(): any | null { return this.buildDoc(false); }

  private buildDoc(show = true): any | null {
    const bad: Field[] = [];
    const paper = this.usesPaper() ? this.design : null;
    const doc: any = { plant: { preset: this.preset.preset }, controller: { type: this.ctype.type }, reference: { type: this.refType } };
    if (paper) doc.controller.from_paper = paper.name;
    for (const f of this.plantFields) {
      let v: unknown;
      try { v = f.parse(); } catch (e) { bad.push(f); if (show) f.setError((e as Error).message); continue; }
      const spec = this.preset.parameters.find((p) => `plant.parameters.${p.name}` === f.spec.path);
      if (v === undefined || (spec && v === spec.value)) continue;
      setPath(doc, f.spec.path, v);
    }
    for (const f of this.ctrlFields) {
      let v: unknown;
      try { v = f.parse(); } catch (e) { bad.push(f); if (show) f.setError((e as Error).message); continue; }
      if (v === undefined) continue;
      // sent when it differs from what the server would take: the paper's value, else the default
      const k = f.spec.path.slice('controller.parameters.'.length);
      const base = paper && k in paper.parameters ? paper.parameters[k] : this.ctype.parameters.find((p) => p.name === k)?.default;
      if (JSON.stringify(v) !== JSON.stringify(base)) setPath(doc, f.spec.path, v);
    }
    for (const f of [...this.refFields, ...this.timeFields]) {
      let v: unknown;
      try { v = f.parse(); } catch (e) { bad.push(f); if (show) f.setError((e as Error).message); continue; }
      if (v === undefined) continue;
      if (f.spec.path === 'reference.steps') v = parseSteps(String(v));
      setPath(doc, f.spec.path, v);
    }
    if (bad.length) {
      if (show) {
        if (bad.some((f) => this.els.ctrlMore.contains(f.wrap))) (this.els.more as HTMLDetailsElement).open = true;
        bad[0].input.focus();
        this.els.formError.textContent = `${bad.length} field${bad.length > 1 ? 's need' : ' needs'} a fix before the run: ${bad.map((f) => f.spec.label).join(', ')}.`;
      }
      return null;
    }
    if (show) this.els.formError.textContent = '';
    return doc;
  }

  private updatePreview() {
    const doc = this.buildDoc(false);
    (this.els.doc as HTMLElement).textContent = doc ? JSON.stringify(doc, null, 2) : '(fix the fields marked in red)';
    this.scheduleDesignPreview(doc);
  }

  // For the designed laws (LQR with integral action and observer, state feedback), the gains
  // and closed-loop poles the server computes from the weights, shown before running.
  private designTimer: number | undefined;
  private designSeq = 0;
  private scheduleDesignPreview(doc: any | null) {
    const box = this.root.querySelector('.design-preview') as HTMLElement | null;
    if (!box) return;
    window.clearTimeout(this.designTimer);
    const designed = this.ctype && PREVIEWED.has(this.ctype.type);
    if (!designed) { box.textContent = ''; return; }
    if (!doc) { box.textContent = 'Gains and poles: fix the fields marked in red.'; return; }
    const seq = ++this.designSeq;
    this.designTimer = window.setTimeout(async () => {
      try {
        const r = await api<any>('POST', '/api/controllers/preview',
          { plant: { preset: doc.plant.preset }, controller: doc.controller, sample_time_s: doc.sample_time_s });
        if (seq !== this.designSeq || !r.design) return;
        if (this.gainDesign) this.lastK = { type: this.ctype.type, K: r.design.K.map((x: number) => Number(x.toPrecision(6))) };
        const num = (x: number) => (Math.abs(x) >= 1e4 || (Math.abs(x) < 1e-3 && x !== 0) ? x.toExponential(3) : x.toPrecision(5));
        const pole = (p: [number, number]) => (p[1] === 0 ? num(p[0]) : `${num(p[0])} ${p[1] < 0 ? '−' : '+'} ${num(Math.abs(p[1]))}j`);
        const lines = [`Gain K = [${r.design.K.map(num).join(', ')}] (${r.design.K_order})`,
          `Closed-loop poles (rad/s): ${r.design.closed_loop_poles.map(pole).join(', ')}`];
        if (r.design.observer_poles) lines.push(`Observer poles (rad/s): ${r.design.observer_poles.map(pole).join(', ')}`);
        box.replaceChildren(...lines.map((t) => el('div', {}, t)));
      } catch (e) {
        if (seq === this.designSeq) box.textContent = `No design for these values: ${(e as Error).message}`;
      }
    }, 250);
  }

  // ---------- run ----------

  async run() {
    if (this.running) return;
    clearErrors(this.allFields());
    this.els.formError.textContent = '';
    this.form.querySelectorAll('[data-path-group]').forEach((g) => (g.textContent = ''));
    const doc = this.buildDoc(true);
    if (!doc) return;
    const where = this.rigs.target();
    if ('error' in where) {
      this.els.formError.textContent = where.error;
      return;
    }
    this.running = true;
    this.els.plots.dataset.state = 'creating';
    (this.els.run as HTMLButtonElement).disabled = true;
    this.setStatus('Creating the session…');
    try {
      this.session = await api('POST', '/api/sessions', where.rig ? { experiment: doc, rig: where.rig } : doc);
    } catch (e) {
      this.running = false;
      this.els.plots.dataset.state = 'refused';
      (this.els.run as HTMLButtonElement).disabled = false;
      this.setStatus('Not started.');
      if (e instanceof ApiError) {
        // an issue naming a field goes next to it; one naming a group (e.g. "controller.parameters") to its section
        const rest = showIssues(this.allFields(), e.issues).filter((is) => {
          const g = [...this.form.querySelectorAll<HTMLElement>('[data-path-group]')].find((x) => is.path === x.dataset.pathGroup || is.path.startsWith(x.dataset.pathGroup + '.'));
          if (!g) return true;
          g.textContent = `${g.textContent ? g.textContent + ' ' : ''}${is.path}: ${is.message}`;
          g.scrollIntoView({ block: 'nearest' });
          return false;
        });
        this.els.formError.textContent = e.issues.length && !rest.length ? `The server refused the experiment: see the marked section${e.issues.length > 1 ? 's' : ''}.` : e.message;
      } else this.els.formError.textContent = String(e);
      return;
    }
    this.startStream(this.session);
  }

  private startStream(s: any) {
    this.ws?.close();
    this.view?.destroy();
    this.view = null;
    this.stats = resetStats();
    this.stats.runId = s.run_id;
    this.els.metrics.hidden = true;
    this.els.log.replaceChildren();
    this.buildLiveFields(s);
    this.els.changes.hidden = false;
    this.els.plots.dataset.samplesReceived = '0';
    this.els.plots.dataset.runId = String(s.run_id);
    this.els.plots.dataset.state = 'created';
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    const ws = new WebSocket(`${proto}//${location.host}/api/sessions/${s.id}/stream`);
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    let started = false;
    ws.onmessage = (m) => {
      if (typeof m.data === 'string') {
        const msg = JSON.parse(m.data);
        if (msg.type === 'hello') {
          this.onHello(msg);
          if (!started && msg.state === 'created') {
            started = true;
            api('POST', `/api/sessions/${s.id}/start`).then(() => this.setState('running')).catch((e) => this.setStatus(`Could not start: ${e.message}`));
          }
        } else if (msg.type === 'events') for (const ev of msg.events) this.onEvent(ev);
      } else this.onFrame(m.data as ArrayBuffer);
    };
    ws.onclose = () => {
      if (this.ws === ws) this.ws = null;
      if (this.running) void this.finish(null);
    };
    ws.onerror = () => this.setStatus('The stream was interrupted; the run goes on and is stored on the server.');
  }

  private onHello(h: any) {
    const presetUnit = INPUT_UNIT[this.preset.preset] ?? '';
    this.view = new TraceView(this.els.plots, h.columns, h.sample_time_s, h.samples_total, presetUnit, h.output_min, h.output_max, this.stats);
    this.view.live = true;
    this.view.windowS = Number((this.els.win as HTMLSelectElement).value);
    this.view.onModeChange = () => this.updateFollowBtn();
    this.session.samples_total = h.samples_total;
    this.session.sample_time_s = h.sample_time_s;
    (this.els.follow as HTMLButtonElement).disabled = false;
    (this.els.stop as HTMLButtonElement).disabled = false;
    (this.els.pause as HTMLButtonElement).disabled = false;
    this.updateFollowBtn();
    this.setState(h.state);
  }

  private onFrame(buf: ArrayBuffer) {
    const dv = new DataView(buf);
    if (dv.getUint32(0, true) !== 0x31464c4d || !this.view) return;
    const C = dv.getUint32(4, true);
    const first = Number(dv.getBigUint64(8, true));
    const N = dv.getUint32(16, true);
    const dropped = dv.getUint32(20, true);
    const rows = new Float64Array(buf, 24, N * C);
    const st = this.stats;
    if (st.firstSample < 0) st.firstSample = first;
    st.framesReceived++;
    st.samplesReceived += N;
    st.framesDropped = dropped;
    st.lastFrameSample = first + N - 1;
    if (N > 0) st.frameLog.push([performance.now(), rows[(N - 1) * C]]);
    if (st.frameLog.length > 20000) st.frameLog.splice(0, 5000);
    this.view.append(rows, first, N);
    this.els.plots.dataset.samplesReceived = String(st.samplesReceived);
    this.updateCounts();
  }

  private updateCounts() {
    const st = this.stats;
    const tot = this.session?.samples_total ?? 0;
    const t = this.view ? this.view.lastT() : 0;
    this.els.counts.textContent = `t = ${t.toFixed(2)} s · ${st.samplesReceived} / ${tot} samples` + (st.framesDropped ? ` · ${st.framesDropped} frames dropped (the stored trace is complete)` : '');
  }

  private onEvent(ev: any) {
    this.stats.events.push(ev);
    const t = Number(ev.t_s ?? (ev.sample ?? 0) * (this.session?.sample_time_s ?? 0.001));
    let label: string = ev.event;
    if (ev.event === 'changed') label = changeLabel(ev.change);
    if (ev.event === 'contact') label = 'contact';
    if (ev.event === 'saturation') label = 'saturated';
    if (['changed', 'contact', 'saturation'].includes(ev.event)) this.view?.addMarker({ t, kind: ev.event, label });
    const li = el('li', { class: `ev-${ev.event}` });
    li.innerHTML = `<span class="t">${t.toFixed(3)} s</span> <b>${esc(ev.event)}</b> ${ev.event === 'changed' ? esc(label) : ev.event === 'stopped' ? esc(`${ev.outcome ?? ''} ${ev.reason ?? ''}`) : ev.event === 'contact' && ev.contact_events !== undefined ? `#${ev.contact_events}` : ''}`;
    this.els.log.prepend(li);
    while (this.els.log.children.length > 200) this.els.log.lastElementChild?.remove();
    if (ev.event === 'paused') this.setState('paused');
    if (ev.event === 'resumed' || ev.event === 'started') this.setState('running');
    if (ev.event === 'stopped') void this.finish(ev);
  }

  private setState(state: string) {
    if (this.session) this.session.state = state;
    this.stats.state = state;
    this.els.plots.dataset.state = state;
    (this.els.pause as HTMLButtonElement).textContent = state === 'paused' ? 'Resume run' : 'Pause run';
    const msg: Record<string, string> = {
      created: 'Session created; starting…', running: `Running run #${this.session?.run_id} on ${this.preset.preset}…`, paused: 'Run paused.',
    };
    if (msg[state]) this.setStatus(msg[state]);
  }

  private setStatus(s: string) {
    this.els.status.textContent = s;
  }

  private updateFollowBtn() {
    const b = this.els.follow as HTMLButtonElement;
    const f = this.view?.follow ?? true;
    b.textContent = f ? 'Pause view' : 'Follow live';
    b.setAttribute('aria-pressed', String(!f));
  }

  private async control(action: 'stop' | 'pause' | 'resume') {
    if (!this.session) return;
    try {
      await api('POST', `/api/sessions/${this.session.id}/${action}`);
      if (action === 'pause') this.setState('paused');
      if (action === 'resume') this.setState('running');
    } catch (e) {
      this.setStatus(`${action}: ${(e as Error).message}`);
    }
  }

  private async finish(ev: any | null) {
    if (!this.running) return;
    this.running = false;
    (this.els.run as HTMLButtonElement).disabled = false;
    (this.els.stop as HTMLButtonElement).disabled = true;
    (this.els.pause as HTMLButtonElement).disabled = true;
    const id = this.session?.run_id;
    let metrics = ev?.metrics;
    let outcome = ev?.outcome;
    try {
      const run = await api('GET', `/api/runs/${id}`);
      metrics = run.metrics ?? metrics;
      outcome = run.outcome ?? outcome;
    } catch { /* the stopped event's metrics stand */ }
    this.setState(outcome ?? 'stopped');
    this.stats.state = 'ended';
    this.els.plots.dataset.state = 'ended';
    this.setStatus(`Run #${id} ${outcome ?? 'ended'}${ev?.reason ? ` (${ev.reason})` : ''}: ${this.stats.samplesReceived} samples received.`);
    this.els.changes.hidden = true;
    this.els.metrics.hidden = false;
    this.els.metricsBody.replaceChildren(metricsTable(metrics ?? {}, INPUT_UNIT[this.preset.preset] ?? ''));
    this.onRunEnded?.();
  }

  // ---------- live changes ----------

  private buildLiveFields(s: any) {
    const tr = this.travel();
    const ref = s.reference ?? {};
    const cur = ref.type === 'constant' ? ref.value_m : ref.offset_m ?? ref.initial_m ?? tr.op;
    const sp = new Field({ path: 'reference.value_m', label: ref.type === 'constant' ? 'New setpoint value_m' : 'Hold a constant setpoint value_m', unit: 'm', kind: 'number',
      value: String(cur), min: tr.min, max: tr.max, hint: `within ${tr.min} … ${tr.max} m; takes effect at the next sample` });
    this.els.cr.replaceChildren(sp.wrap);
    const params = s.controller?.parameters ?? this.design?.parameters ?? {};
    const gains = Object.entries(params).filter(([k, v]) => typeof v === 'number' && !k.startsWith('output_') && k !== 'operating_gap_m');
    // with the limits of the server's table, checked before the change is sent
    const gf = gains.map(([k, v]) => {
      const p = this.ctype.parameters.find((x) => x.name === k);
      return new Field(p ? { ...paramField(p, v, () => undefined), optional: false } : { path: `controller.parameters.${k}`, label: k, kind: 'number', value: String(v) });
    });
    this.els.cg.replaceChildren(...gf.map((f) => f.wrap));
    (this.root.querySelector('form.change-gains') as HTMLElement).hidden = gf.length === 0;
    this.liveFields = [sp, ...gf];
  }

  private async sendChange(body: any, fields: Field[]) {
    this.els.changeError.textContent = '';
    try {
      await api('POST', `/api/sessions/${this.session.id}/changes`, body);
    } catch (e) {
      if (e instanceof ApiError) {
        const rest = showIssues(fields, e.issues);
        this.els.changeError.textContent = rest.length || !e.issues.length ? e.message : '';
      } else this.els.changeError.textContent = String(e);
    }
  }

  private async changeRef() {
    const f = this.liveFields[0];
    clearErrors([f]);
    if (!f.validate()) { f.input.focus(); return; }
    const v = f.parse() as number;
    const body = this.session.reference?.type === 'constant' ? { reference: { value_m: v } } : { reference: { type: 'constant', value_m: v } };
    await this.sendChange(body, [f]);
    this.session.reference = { type: 'constant', value_m: v };
  }

  private async changeGains() {
    const gf = this.liveFields.slice(1);
    clearErrors(gf);
    const params: Record<string, number> = {};
    const old = this.session.controller?.parameters ?? {};
    let bad: Field | null = null;
    for (const f of gf) {
      if (!f.validate()) { bad ??= f; continue; }
      const k = f.spec.path.slice('controller.parameters.'.length);
      const v = f.parse() as number;
      if (v !== old[k]) params[k] = v;
    }
    if (bad) { bad.input.focus(); return; }
    if (!Object.keys(params).length) { this.els.changeError.textContent = 'No gain changed.'; return; }
    await this.sendChange({ controller: { parameters: params } }, gf);
    this.session.controller = { ...(this.session.controller ?? {}), parameters: { ...old, ...params } };
  }
}

export function changeLabel(c: any): string {
  if (!c) return 'changed';
  const ref = c.reference ?? (c.kind === 'reference' ? c : null);
  if (ref && typeof ref === 'object') {
    if (typeof ref.value_m === 'number') return `r → ${fmt(ref.value_m * 1e3, 3)} mm`;
    return `reference → ${ref.type ?? ''}`;
  }
  const p = c.controller?.parameters ?? c.parameters;
  if (p) {
    const t = Object.entries(p).map(([k, v]) => `${k}=${typeof v === 'number' ? fmt(v) : JSON.stringify(v)}`).join(' ');
    return t.length > 34 ? `${t.slice(0, 32)}…` : t;
  }
  return 'changed';
}
