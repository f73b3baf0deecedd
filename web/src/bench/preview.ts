// What the bench will send, shown as it is typed: the experiment document, and for the designed
// laws (LQR with integral action and observer, state feedback, the feedback-linearization laws)
// the gains and closed-loop poles the server computes (POST /api/controllers/preview).
import { api, type ControllerType } from '../api';
import { el } from '../format';
import type { ControllerSpec, ExperimentDocument } from '../experiment';

// The laws whose gains and poles POST /api/controllers/preview reports before running.
const PREVIEWED = new Set(['lqr-integral-observer', 'state-feedback', 'feedback-linearization', 'fl-pi', 'fl-switched']);

type Pole = [number, number];   // [re, im] in rad/s

/** The answer of POST /api/controllers/preview. */
export interface ControllerPreview {
  controller?: ControllerSpec;
  output_min?: number;
  output_max?: number;
  design?: { K: number[]; K_order: string; closed_loop_poles: Pole[]; observer_poles?: Pole[]; observer_gain_L?: number[] } | null;
}

/** The gain the preview just computed, for its controller type (the gains design starts from it). */
export interface PreviewedGain { type: string; K: number[] }

/** The form's choices the design preview reads. */
export interface DesignChoice {
  readonly ctype: ControllerType;
  readonly gainDesign: string;   // lqr | place | gains, or '' for laws without a designed gain
}

export class Preview {
  lastK: PreviewedGain | null = null;
  private timer: number | undefined;
  private seq = 0;

  constructor(private readonly docBox: HTMLPreElement, private readonly designBox: HTMLElement, private readonly choice: DesignChoice) {}

  /** Shows `doc` (null: a field is invalid) and schedules its design preview. */
  update(doc: ExperimentDocument | null) {
    this.docBox.textContent = doc ? JSON.stringify(doc, null, 2) : '(fix the fields marked in red)';
    this.scheduleDesign(doc);
  }

  private scheduleDesign(doc: ExperimentDocument | null) {
    const box = this.designBox;
    window.clearTimeout(this.timer);
    const designed = this.choice.ctype && PREVIEWED.has(this.choice.ctype.type);
    if (!designed) { box.textContent = ''; return; }
    if (!doc) { box.textContent = 'Gains and poles: fix the fields marked in red.'; return; }
    const seq = ++this.seq;
    this.timer = window.setTimeout(async () => {
      try {
        const r = await api<ControllerPreview>('POST', '/api/controllers/preview',
          { plant: { preset: doc.plant.preset }, controller: doc.controller, sample_time_s: doc.sample_time_s });
        if (seq !== this.seq || !r.design) return;
        if (this.choice.gainDesign) this.lastK = { type: this.choice.ctype.type, K: r.design.K.map((x) => Number(x.toPrecision(6))) };
        box.replaceChildren(...designLines(r.design).map((t) => el('div', {}, t)));
      } catch (e) {
        if (seq === this.seq) box.textContent = `No design for these values: ${(e as Error).message}`;
      }
    }, 250);
  }
}

function designLines(d: NonNullable<ControllerPreview['design']>): string[] {
  const num = (x: number) => (Math.abs(x) >= 1e4 || (Math.abs(x) < 1e-3 && x !== 0) ? x.toExponential(3) : x.toPrecision(5));
  const pole = (p: Pole) => (p[1] === 0 ? num(p[0]) : `${num(p[0])} ${p[1] < 0 ? '−' : '+'} ${num(Math.abs(p[1]))}j`);
  const lines = [`Gain K = [${d.K.map(num).join(', ')}] (${d.K_order})`,
    `Closed-loop poles (rad/s): ${d.closed_loop_poles.map(pole).join(', ')}`];
  if (d.observer_poles) lines.push(`Observer poles (rad/s): ${d.observer_poles.map(pole).join(', ')}`);
  return lines;
}
