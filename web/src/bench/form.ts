// The bench's setup form: the rig (preset and plant parameters), the controller (a paper design
// or another type, its gain design and parameter fields from the server's table), the reference
// and the timing; every field checked in the page, the server's refusals shown where they point.
import { ApiError, type ControllerType, type Design, type Preset, type PresetsResponse } from '../api';
import { DESIGN_LABEL, paramField } from '../controller';
import { byId } from '../dom';
import type { ExperimentDocument } from '../experiment';
import { Field, showIssues, clearErrors } from '../fields';
import { el, fmt, PRESET_LABEL } from '../format';
import { referenceSpecs, type Travel } from '../reference';
import { schematic } from '../schematic';
import { readDocument } from './document';
import type { BenchElements } from './layout';
import type { PreviewedGain } from './preview';

const INITIAL_GAP: Record<string, number> = { 'cauca-lowcost': 0.008, 'ecp-730': 0.005, 'quanser-maglev': 0.009 };
// The design each paper settled on (seed 000's Table 4 levitates; Tables 2 and 3 are the ones
// the paper shows failing); a preset not listed starts from its first design.
const PREFERRED: Record<string, string> = { 'cauca-lowcost': 'table-4', 'quanser-maglev': 'cori' };

/** The gain design a parameter set uses, as the parser decides: K given, poles given, else Q/R. */
function designOf(params: Record<string, unknown>): string {
  return 'K' in params ? 'gains' : 'poles' in params ? 'place' : 'lqr';
}

export interface FormHooks {
  presetChosen(preset: string): void;      // right after the schematic, before the fields are rebuilt
  changed(): void;                         // the document may have changed: preview it
  lastK(): PreviewedGain | null;           // the gain the preview computed last
}

export class SetupForm {
  preset!: Preset;
  design: Design | null = null;            // the paper design chosen, or null for another type
  ctype!: ControllerType;                  // the chosen controller type's parameter table
  gainDesign = '';                         // lqr | place | gains, for laws with a designed gain
  private plantFields: Field[] = [];
  private ctrlFields: Field[] = [];
  private refFields: Field[] = [];
  private timeFields: Field[] = [];
  private refType = 'constant';

  constructor(private readonly els: BenchElements, private readonly P: PresetsResponse, private readonly hooks: FormHooks) {
    for (const p of P.presets) {
      const id = `preset-${p.preset}`;
      const lab = el('label', { class: 'preset', for: id });
      const r = el('input', { type: 'radio', name: 'preset', id, value: p.preset });
      lab.append(r, el('span', {}, PRESET_LABEL[p.preset] ?? p.preset));
      r.addEventListener('change', () => r.checked && this.selectPreset(p.preset));
      els.presets.append(lab);
    }
    els.design.addEventListener('change', () => this.selectController(els.design.value));
    els.gainDesign.addEventListener('change', () => this.selectGainDesign(els.gainDesign.value));
    els.reftype.addEventListener('change', () => this.selectRefType(els.reftype.value));
  }

  /** The travel of the plant as set now (its gap_min_m … gap_max_m fields), and the operating gap. */
  travel(): Travel {
    const get = (n: string) => {
      const f = this.plantFields.find((x) => x.spec.path === `plant.parameters.${n}`);
      const v = f ? Number(f.raw()) : NaN;
      return Number.isFinite(v) ? v : this.preset.parameters.find((p) => p.name === n)?.value ?? NaN;
    };
    return { min: get('gap_min_m'), max: get('gap_max_m'), op: this.preset.operating_gap_m };
  }

  selectPreset(name: string) {
    this.preset = this.P.presets.find((p) => p.preset === name)!;
    byId(`preset-${name}`, HTMLInputElement, this.els.presets).checked = true;
    this.els.schematic.innerHTML = schematic(name);
    this.hooks.presetChosen(name);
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
    const paper = el('optgroup', { label: "The paper's designs" });
    paper.append(...this.preset.designs.map((d, i) => el('option', { value: String(i) }, `${d.type} — ${d.name}`)));
    const others = el('optgroup', { label: 'Other controller types' });
    const withPaper = new Set(this.preset.designs.map((d) => d.type));
    others.append(...this.preset.controllers.filter((c) => c.valid && !withPaper.has(c.type))
      .map((c) => el('option', { value: `type:${c.type}` }, `${c.type} — ${c.label}`)));
    this.els.design.replaceChildren(...[paper, others].filter((g) => g.children.length));
    const best = this.preset.designs.findIndex((d) => d.name === PREFERRED[this.preset.preset]);
    this.selectController(String(best >= 0 ? best : 0));
    this.selectRefType(this.refType);
    this.buildTimeFields();
    this.hooks.changed();
  }

  /** A paper design (its index) or another type ("type:<type>"). */
  private selectController(value: string) {
    this.els.design.value = value;
    if (value.startsWith('type:')) {
      this.design = null;
      this.ctype = this.preset.controllers.find((c) => c.type === value.slice(5))!;
      this.els.designSrc.textContent = `${this.ctype.description}. No paper design for this rig: a suggested start, edit any value.`;
    } else {
      const design = this.preset.designs[Number(value)];
      this.design = design;
      this.ctype = this.preset.controllers.find((c) => c.type === design.type)!;
      this.els.designSrc.textContent = design.source ? `From ${design.source}. Edit any gain to override it.` : '';
    }
    const gd = this.els.gainDesign;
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

  /** The paper design when the document can name it (from_paper) and send only what differs. */
  private paperDesign(): Design | null {
    return this.design && (!this.gainDesign || designOf(this.design.parameters) === this.gainDesign) ? this.design : null;
  }

  /** The fields of the chosen type's parameters for the chosen gain design, from the server's table. */
  private buildCtrlFields() {
    const t = this.ctype;
    const paper = this.paperDesign()?.parameters ?? {};
    const sugg = t.suggested ?? {};
    const params = t.parameters.filter((p) => !p.design || p.design === this.gainDesign);
    const main: Field[] = [];
    const more: Field[] = [];
    const lastK = this.hooks.lastK();
    for (const p of params) {
      let v: unknown = p.name in paper ? paper[p.name] : p.name in sugg ? sugg[p.name] : p.default;
      if (p.name === 'K' && lastK?.type === t.type && lastK.K.length === p.length) v = lastK.K;   // the gain just previewed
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
    this.hooks.changed();
  }

  private selectRefType(t: string) {
    this.refType = t;
    this.els.reftype.value = t;
    this.refFields = referenceSpecs(t, this.travel()).map((s) => new Field(s));
    this.els.ref.replaceChildren(...this.refFields.map((f) => f.wrap));
    this.hooks.changed();
  }

  private buildTimeFields() {
    const tr = this.travel();
    const P = this.P;
    const old = new Map(this.timeFields.map((f) => [f.spec.path, f.raw()]));
    this.timeFields = [
      new Field({ path: 'sample_time_s', label: 'Sample time', unit: 's', kind: 'number', value: old.get('sample_time_s') ?? '0.001',
        min: P.min_sample_time_s, max: P.max_sample_time_s, hint: `${fmt(P.min_sample_time_s)} … ${fmt(P.max_sample_time_s)} s` }),
      new Field({ path: 'duration_s', label: 'Duration', unit: 's', kind: 'number', value: old.get('duration_s') ?? '5', gt: 0, max: P.max_session_s,
        hint: `at most ${fmt(P.max_session_s)} s, at least one sample`,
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

  /** The experiment document the form describes now, or null when a field is invalid. With
   * `show`, the invalid fields are marked, the first one focused and the form says which. */
  document(show: boolean): ExperimentDocument | null {
    const { doc, bad } = readDocument({
      preset: this.preset, ctype: this.ctype, paper: this.paperDesign(), refType: this.refType,
      plantFields: this.plantFields, ctrlFields: this.ctrlFields, refFields: this.refFields, timeFields: this.timeFields,
    }, show);
    if (bad.length) {
      if (show) {
        if (bad.some((f) => this.els.ctrlMore.contains(f.wrap))) this.els.more.open = true;
        bad[0].input.focus();
        this.showError(`${bad.length} field${bad.length > 1 ? 's need' : ' needs'} a fix before the run: ${bad.map((f) => f.spec.label).join(', ')}.`);
      }
      return null;
    }
    if (show) this.showError('');
    return doc;
  }

  private groups(): HTMLElement[] {
    return [...this.els.form.querySelectorAll<HTMLElement>('[data-path-group]')];
  }

  /** Before a run: no marks, no messages. */
  clearMessages() {
    clearErrors(this.allFields());
    this.showError('');
    for (const g of this.groups()) g.textContent = '';
  }

  showError(text: string) {
    this.els.formError.textContent = text;
  }

  /** The server's refusal: an issue naming a field goes next to it, one naming a group (e.g.
   * "controller.parameters") to its section, the message to the form. */
  showRefusal(e: ApiError) {
    const rest = showIssues(this.allFields(), e.issues).filter((is) => {
      const g = this.groups().find((x) => is.path === x.dataset.pathGroup || is.path.startsWith(x.dataset.pathGroup + '.'));
      if (!g) return true;
      g.textContent = `${g.textContent ? g.textContent + ' ' : ''}${is.path}: ${is.message}`;
      g.scrollIntoView({ block: 'nearest' });
      return false;
    });
    this.showError(e.issues.length && !rest.length ? `The server refused the experiment: see the marked section${e.issues.length > 1 ? 's' : ''}.` : e.message);
  }
}
