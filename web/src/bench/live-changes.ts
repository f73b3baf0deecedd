// Changes while a run goes on (POST /api/sessions/{id}/changes): a constant setpoint, and the
// controller's numeric gains with the limits of the server's table, checked before they are sent.
import { api, ApiError } from '../api';
import { paramField } from '../controller';
import { Field, showIssues, clearErrors } from '../fields';
import type { Reference } from '../experiment';
import type { Session, ChangeRequest } from '../session';
import type { SetupForm } from './form';

export interface LiveChangeElements {
  changeRef: HTMLFormElement;
  changeGains: HTMLFormElement;
  cr: HTMLElement;
  cg: HTMLElement;
  changeError: HTMLElement;
}

export class LiveChanges {
  private setpoint: Field | null = null;
  private gains: Field[] = [];

  /** `session()`: the session the changes go to; its reference and controller are kept up to date. */
  constructor(private readonly els: LiveChangeElements, private readonly form: SetupForm, private readonly session: () => Session | null) {
    els.changeRef.addEventListener('submit', (e) => { e.preventDefault(); void this.changeRef(); });
    els.changeGains.addEventListener('submit', (e) => { e.preventDefault(); void this.changeGains(); });
  }

  /** The fields for session `s`: its setpoint, and its controller's numeric gains. */
  build(s: Session) {
    const tr = this.form.travel();
    const ref: Partial<Reference> = s.reference ?? {};
    const cur = ref.type === 'constant' ? ref.value_m : ref.offset_m ?? ref.initial_m ?? tr.op;
    const sp = new Field({ path: 'reference.value_m', label: ref.type === 'constant' ? 'New setpoint value_m' : 'Hold a constant setpoint value_m', unit: 'm', kind: 'number',
      value: String(cur), min: tr.min, max: tr.max, hint: `within ${tr.min} … ${tr.max} m; takes effect at the next sample` });
    this.els.cr.replaceChildren(sp.wrap);
    const params = s.controller?.parameters ?? this.form.design?.parameters ?? {};
    const gains = Object.entries(params).filter(([k, v]) => typeof v === 'number' && !k.startsWith('output_') && k !== 'operating_gap_m');
    // with the limits of the server's table, checked before the change is sent
    const gf = gains.map(([k, v]) => {
      const p = this.form.ctype.parameters.find((x) => x.name === k);
      return new Field(p ? { ...paramField(p, v, () => undefined), optional: false } : { path: `controller.parameters.${k}`, label: k, kind: 'number', value: String(v) });
    });
    this.els.cg.replaceChildren(...gf.map((f) => f.wrap));
    this.els.changeGains.hidden = gf.length === 0;
    this.setpoint = sp;
    this.gains = gf;
  }

  private async send(s: Session, body: ChangeRequest, fields: Field[]) {
    this.els.changeError.textContent = '';
    try {
      await api('POST', `/api/sessions/${s.id}/changes`, body);
    } catch (e) {
      if (e instanceof ApiError) {
        const rest = showIssues(fields, e.issues);
        this.els.changeError.textContent = rest.length || !e.issues.length ? e.message : '';
      } else this.els.changeError.textContent = String(e);
    }
  }

  private async changeRef() {
    const f = this.setpoint;
    if (!f) return;
    clearErrors([f]);
    if (!f.validate()) { f.input.focus(); return; }
    const v = f.parse() as number;
    const s = this.session();
    if (!s) return;
    const body: ChangeRequest = s.reference?.type === 'constant' ? { reference: { value_m: v } } : { reference: { type: 'constant', value_m: v } };
    await this.send(s, body, [f]);
    s.reference = { type: 'constant', value_m: v };
  }

  private async changeGains() {
    const gf = this.gains;
    const s = this.session();
    clearErrors(gf);
    const params: Record<string, number> = {};
    const old = s?.controller?.parameters ?? {};
    let bad: Field | null = null;
    for (const f of gf) {
      if (!f.validate()) { bad ??= f; continue; }
      const k = f.spec.path.slice('controller.parameters.'.length);
      const v = f.parse() as number;
      if (v !== old[k]) params[k] = v;
    }
    if (bad) { bad.input.focus(); return; }
    if (!Object.keys(params).length) { this.els.changeError.textContent = 'No gain changed.'; return; }
    if (!s) return;
    await this.send(s, { controller: { parameters: params } }, gf);
    s.controller = { ...s.controller, parameters: { ...old, ...params } };
  }
}
