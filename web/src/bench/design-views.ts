// The design views of the experiment the form describes (POST /api/design): the loop gain's Bode
// plot with its gain and phase margins marked, the closed loop's pole–zero maps (s-plane and
// z-plane with the unit circle), the linear model's predicted run on the chosen reference, and a
// root locus over one gain. All drawn with uPlot; the answer can be downloaded as JSON. The
// prediction is also what the run's gap plot overlays (run.ts), model against nonlinear plant.
import uPlot from 'uplot';
import { api, ApiError } from '../api';
import { el } from '../format';
import type { ExperimentDocument } from '../experiment';
import { COLORS, PALETTE } from '../plots';

type Pole = [number, number];
interface Margins {
  gain_margin_dB: number | null; phase_margin_deg: number | null;
  phase_crossover_rad_s: number | null; gain_crossover_rad_s: number | null;
}
interface Plane { poles: Pole[]; zeros: Pole[]; stable: boolean }
export interface Prediction {
  t_s: number[]; reference_m: number[]; gap_m: number[]; u?: number[]; u_unit?: string;
  leaves_travel_at_s: number | null; saturates_at_s?: number | null; diverged_at_s: number | null; starts: string;
}
/** The answer of POST /api/design. */
export interface DesignResult {
  law: string;
  operating_gap_m: number;
  sample_time_s: number;
  loop: { model: string; open_loop_unstable_poles: number; no_continuous?: string };
  margins: { continuous?: Margins; discrete: Margins };
  bode: { omega_rad_s: number[]; nyquist_rad_s: number; continuous?: { magnitude_dB: number[]; phase_deg: number[] };
    discrete: { magnitude_dB: (number | null)[]; phase_deg: (number | null)[] } };
  pole_zero: { continuous?: Plane; discrete: Plane & { sample_time_s: number }; observer_poles?: Pole[] };
  prediction: Prediction;
  locus: { parameter: string; nominal: number; values: number[]; branches: (Pole | null)[][]; domain: string;
    nominal_poles: Pole[]; skipped: number; first_skip_reason?: string; open_loop_poles?: Pole[]; open_loop_zeros?: Pole[] };
  experiment: ExperimentDocument;
}

declare global {
  interface Window { __design?: DesignResult }
}

const num = (x: number | null | undefined, digits = 4) => (x == null || !Number.isFinite(x) ? '—' : Number(x.toPrecision(digits)).toString());

/** "GM 6.02 dB at 120 rad/s, PM 45.1° at 31.6 rad/s". */
export function marginText(m: Margins | undefined): string {
  if (!m) return '—';
  const gm = m.gain_margin_dB == null ? 'no gain margin (the phase never crosses −180°)' : `GM ${num(m.gain_margin_dB)} dB at ${num(m.phase_crossover_rad_s)} rad/s`;
  const pm = m.phase_margin_deg == null ? 'no phase margin (|L| never crosses 1)' : `PM ${num(m.phase_margin_deg)}° at ${num(m.gain_crossover_rad_s)} rad/s`;
  return `${gm}, ${pm}`;
}

type Mark = { x?: number; y?: number; label: string; color: string };

function drawMarks(u: uPlot, marks: Mark[]) {
  const ctx = u.ctx;
  const { left, top, width, height } = u.bbox;
  const dpr = devicePixelRatio || 1;
  ctx.save();
  ctx.beginPath();
  ctx.rect(left, top, width, height);
  ctx.clip();
  ctx.font = `${11 * dpr}px system-ui, sans-serif`;
  for (const m of marks) {
    ctx.strokeStyle = m.color;
    ctx.fillStyle = m.color;
    ctx.setLineDash([5 * dpr, 4 * dpr]);
    ctx.lineWidth = dpr;
    ctx.beginPath();
    if (m.x !== undefined) {
      const x = u.valToPos(m.x, 'x', true);
      ctx.moveTo(x, top);
      ctx.lineTo(x, top + height);
      ctx.stroke();
      if (m.label) ctx.fillText(m.label, x + 4 * dpr, top + 14 * dpr);
    } else if (m.y !== undefined) {
      const y = u.valToPos(m.y, 'y', true);
      ctx.moveTo(left, y);
      ctx.lineTo(left + width, y);
      ctx.stroke();
      if (m.label) ctx.fillText(m.label, left + 4 * dpr, y - 4 * dpr);
    }
  }
  ctx.restore();
}

function figure(parent: HTMLElement, id: string, title: string): HTMLElement {
  const f = el('figure', { class: 'plot', 'data-plot': id });
  f.append(el('figcaption', {}, title));
  parent.append(f);
  return f;
}

/** A Bode curve pair (magnitude or phase) on a logarithmic frequency axis. */
function bodePlot(parent: HTMLElement, id: string, title: string, unit: string, w: number, omega: number[],
  curves: { label: string; values: (number | null)[]; color: string; dash?: number[] }[], marks: Mark[]): uPlot {
  const f = figure(parent, id, title);
  return new uPlot({
    width: w, height: 200, pxAlign: false,
    scales: { x: { time: false, distr: 3 } },
    axes: [{ label: 'ω (rad/s)', labelSize: 18, size: 36 }, { label: unit, labelSize: 18, size: 52 }],
    series: [{ label: 'ω', value: (_u, v) => num(v) },
      ...curves.map((c) => ({ label: c.label, stroke: c.color, dash: c.dash, width: 1.6, points: { show: false }, value: (_u: uPlot, v: number | null) => num(v) }))],
    hooks: { draw: [(u) => drawMarks(u, marks)] },
  }, [omega, ...curves.map((c) => c.values)] as unknown as uPlot.AlignedData, f);
}

interface PlaneSeries { label: string; pts: (Pole | null)[]; color: string; kind: 'pole' | 'zero' | 'line' }

/** A complex plane (real part across, imaginary up): poles (×) and zeros (○), locus branches as lines. */
function planePlot(parent: HTMLElement, id: string, title: string, w: number, series: PlaneSeries[], unitCircle: boolean): uPlot {
  const f = figure(parent, id, title);
  const data: (null | [(number | null)[], (number | null)[]])[] = [null];
  for (const s of series) data.push([s.pts.map((p) => (p ? p[0] : null)), s.pts.map((p) => (p ? p[1] : null))]);
  if (unitCircle) {   // an invisible series that keeps the circle in view
    data.push([[-1.05, 1.05, 0, 0], [0, 0, -1.05, 1.05]]);
  }
  const opts: uPlot.Options = {
    mode: 2, width: w, height: 260, pxAlign: false,
    scales: { x: { time: false } },
    cursor: { drag: { x: true, y: true } },
    axes: [{ label: 'real (rad/s)', labelSize: 18, size: 36 }, { label: 'imaginary', labelSize: 18, size: 52 }],
    legend: { live: false },
    series: [{}, ...series.map((s) => ({
      label: s.label,
      stroke: s.color,
      width: s.kind === 'line' ? 1.6 : 1.5,
      facets: [{ scale: 'x', auto: true }, { scale: 'y', auto: true }],
      paths: s.kind === 'line' ? uPlot.paths.linear!() : () => null,
      points: { show: false },
    })), ...(unitCircle ? [{ label: 'unit circle', stroke: '#777', facets: [{ scale: 'x', auto: true }, { scale: 'y', auto: true }], paths: () => null, points: { show: false } }] : [])] as uPlot.Series[],
    hooks: {
      draw: [(u) => {
        const ctx = u.ctx;
        const dpr = devicePixelRatio || 1;
        ctx.save();
        ctx.strokeStyle = '#777';
        ctx.lineWidth = dpr;
        ctx.setLineDash([4 * dpr, 3 * dpr]);
        const x0 = u.valToPos(0, 'x', true), y0 = u.valToPos(0, 'y', true);
        ctx.beginPath();
        if (unitCircle) {
          const rx = Math.abs(u.valToPos(1, 'x', true) - x0), ry = Math.abs(u.valToPos(1, 'y', true) - y0);
          ctx.ellipse(x0, y0, rx, ry, 0, 0, 2 * Math.PI);
        } else {   // the stability boundary, the imaginary axis
          ctx.moveTo(x0, u.bbox.top);
          ctx.lineTo(x0, u.bbox.top + u.bbox.height);
        }
        ctx.stroke();
        // poles as crosses, zeros as circles (the usual marks)
        ctx.setLineDash([]);
        ctx.lineWidth = 1.8 * dpr;
        const r = 4.5 * dpr;
        series.forEach((s) => {
          if (s.kind === 'line') return;
          ctx.strokeStyle = s.color;
          for (const p of s.pts) {
            if (!p) continue;
            const x = u.valToPos(p[0], 'x', true), y = u.valToPos(p[1], 'y', true);
            ctx.beginPath();
            if (s.kind === 'pole') {
              ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r);
              ctx.moveTo(x - r, y + r); ctx.lineTo(x + r, y - r);
            } else {
              ctx.arc(x, y, r, 0, 2 * Math.PI);
            }
            ctx.stroke();
          }
        });
        ctx.restore();
      }],
    },
  };
  if (unitCircle) opts.axes![0].label = 'real';
  return new uPlot(opts, data as unknown as uPlot.AlignedData, f);
}

/** The prediction plot: reference and the linear model's gap (mm). */
function predictionPlot(parent: HTMLElement, w: number, p: Prediction): uPlot {
  const f = figure(parent, 'predicted', 'Predicted run (linear model), gap and reference (mm)');
  const mm = (a: number[]) => a.map((v) => v * 1e3);
  return new uPlot({
    width: w, height: 220, pxAlign: false, scales: { x: { time: false } },
    axes: [{ label: 'time (s)', labelSize: 18, size: 36 }, { label: 'mm', labelSize: 18, size: 52 }],
    series: [{ label: 't (s)' },
      { label: 'reference', stroke: COLORS.reference, dash: [6, 3], width: 2, points: { show: false } },
      { label: 'gap (linear model)', stroke: COLORS.gap, width: 1.8, points: { show: false } }],
  }, [p.t_s, mm(p.reference_m), mm(p.gap_m)], f);
}

export class DesignViews {
  readonly root: HTMLDetailsElement;
  private readonly body: HTMLElement;
  private readonly status: HTMLElement;
  private readonly summary: HTMLElement;
  private readonly plots: HTMLElement;
  private readonly param: HTMLSelectElement;
  private readonly from: HTMLInputElement;
  private readonly to: HTMLInputElement;
  private readonly download: HTMLButtonElement;
  private charts: uPlot[] = [];
  private doc: ExperimentDocument | null = null;
  private timer: number | undefined;
  private seq = 0;
  result: DesignResult | null = null;

  constructor(root: HTMLDetailsElement) {
    this.root = root;
    this.body = el('div', { class: 'dv-body' });
    const bar = el('div', { class: 'dv-bar' });
    this.param = el('select', { 'aria-label': 'Root locus over', name: 'locus-parameter' });
    this.from = el('input', { type: 'text', inputmode: 'decimal', placeholder: 'nominal/10', 'aria-label': 'Locus from', size: '9' });
    this.to = el('input', { type: 'text', inputmode: 'decimal', placeholder: 'nominal×10', 'aria-label': 'Locus to', size: '9' });
    const update = el('button', { type: 'button' }, 'Update');
    this.download = el('button', { type: 'button', disabled: '' }, 'Download design (JSON)');
    bar.append(el('label', {}, 'Root locus over '), this.param, el('label', {}, ' from '), this.from, el('label', {}, ' to '), this.to, update, this.download);
    this.status = el('div', { class: 'dv-status hint', 'aria-live': 'polite', 'data-testid': 'design-status' });
    this.summary = el('div', { class: 'dv-summary', 'data-testid': 'design-summary' });
    this.plots = el('div', { class: 'dv-plots' });
    this.body.append(bar, this.status, this.summary, this.plots);
    root.append(this.body);
    root.addEventListener('toggle', () => { if (root.open) this.schedule(0); });
    update.addEventListener('click', () => this.schedule(0));
    this.param.addEventListener('change', () => { this.from.value = ''; this.to.value = ''; this.schedule(0); });
    for (const i of [this.from, this.to]) i.addEventListener('change', () => this.schedule(0));
    this.download.addEventListener('click', () => this.saveJson());
  }

  /** The form's document changed (null: a field is invalid): views of it when the panel is open. */
  update(doc: ExperimentDocument | null) {
    const type = (doc?.controller as { type?: string } | undefined)?.type;
    const before = (this.doc?.controller as { type?: string } | undefined)?.type;
    if (doc && before !== undefined && type !== before) {   // another law: its own default locus
      this.param.replaceChildren();
      this.from.value = '';
      this.to.value = '';
    }
    this.doc = doc;
    if (this.root.open) this.schedule(500);
  }

  private schedule(delay: number) {
    window.clearTimeout(this.timer);
    this.timer = window.setTimeout(() => void this.fetch(), delay);
  }

  private options(): { locus?: Record<string, unknown> } {
    const locus: Record<string, unknown> = {};
    if (this.param.value) locus.parameter = this.param.value;
    const a = this.from.value.trim(), b = this.to.value.trim();
    if (a !== '' || b !== '') {
      locus.from = a === '' ? null : Number(a);
      locus.to = b === '' ? null : Number(b);
    }
    return Object.keys(locus).length ? { locus } : {};
  }

  private async fetch() {
    const doc = this.doc;
    const seq = ++this.seq;   // an answer still coming for an earlier document is not shown
    if (!doc) { this.setStatus('error', 'Design views: fix the fields marked in red.'); return; }
    this.setStatus('loading', 'Computing the design views…');
    try {
      const r = await api<DesignResult>('POST', '/api/design', { experiment: doc, ...this.options() });
      if (seq !== this.seq) return;
      this.result = r;
      window.__design = r;
      this.render(r);
      this.download.disabled = false;
      this.setStatus('ready', `Linearized at ${num(r.operating_gap_m * 1e3)} mm · ${r.loop.model}.`);
    } catch (e) {
      if (seq !== this.seq) return;
      const msg = e instanceof ApiError ? e.message : String(e);
      this.setStatus('error', `No design views for this experiment: ${msg}`);
    }
  }

  private setStatus(state: string, text: string) {
    this.root.dataset.state = state;
    this.status.textContent = text;
  }

  private fillParams(r: DesignResult) {
    const params = (r.experiment.controller as { parameters?: Record<string, unknown> }).parameters ?? {};
    const names = ['loop_gain'];
    for (const [k, v] of Object.entries(params)) {
      if (typeof v === 'number') names.push(k);
      if ((k === 'K' || k === 'Q') && Array.isArray(v)) v.forEach((_x, i) => names.push(`${k}[${i}]`));
    }
    const keep = r.locus.parameter;
    this.param.replaceChildren(...names.map((n) => el('option', { value: n }, n === 'loop_gain' ? 'loop gain k (k·L)' : n)));
    this.param.value = keep;
  }

  private render(r: DesignResult) {
    for (const c of this.charts) c.destroy();
    this.charts = [];
    this.plots.replaceChildren();
    this.fillParams(r);
    const width = this.root.clientWidth || 800;
    const cols = width >= 660 ? 2 : 1;
    this.plots.style.gridTemplateColumns = cols === 2 ? '1fr 1fr' : '1fr';
    const w = Math.max(260, Math.floor((width - 24 - 8 * (cols - 1)) / cols) - 4);
    const m = r.margins;
    const lines = [
      m.continuous ? `Continuous loop: ${marginText(m.continuous)}.` : `Continuous loop: none (${r.loop.no_continuous}).`,
      `As it runs (T = ${num(r.sample_time_s * 1e3)} ms): ${marginText(m.discrete)}.`,
      `The loop gain has ${r.loop.open_loop_unstable_poles} unstable pole(s)${r.loop.open_loop_unstable_poles ? ': read the margins with Nyquist’s criterion (the plot must encircle −1 that many times)' : ''}.`,
      `Closed loop: ${r.pole_zero.continuous ? (r.pole_zero.continuous.stable ? 'stable' : 'UNSTABLE') + ' in continuous time, ' : ''}${r.pole_zero.discrete.stable ? 'stable' : 'UNSTABLE'} as it runs.`,
    ];
    const p = r.prediction;
    if (p.saturates_at_s != null) lines.push(`The predicted command leaves the actuator's range at t = ${num(p.saturates_at_s)} s: the real run saturates, the linear model does not.`);
    if (p.leaves_travel_at_s != null) lines.push(`The predicted gap leaves the travel at t = ${num(p.leaves_travel_at_s)} s.`);
    if (r.locus.skipped) lines.push(`Root locus: ${r.locus.skipped} value(s) without a design (${r.locus.first_skip_reason ?? ''}).`);
    this.summary.replaceChildren(...lines.map((t) => el('div', {}, t)));

    const b = r.bode;
    const gm = (mm: Margins | undefined, color: string): Mark[] => (mm ? [
      ...(mm.gain_crossover_rad_s != null ? [{ x: mm.gain_crossover_rad_s, label: `PM ${num(mm.phase_margin_deg, 3)}°`, color }] : []),
      ...(mm.phase_crossover_rad_s != null ? [{ x: mm.phase_crossover_rad_s, label: `GM ${num(mm.gain_margin_dB, 3)} dB`, color }] : []),
    ] : []);
    const marks = [...gm(m.continuous, COLORS.gap), ...gm(m.discrete, COLORS.command)];
    const mag = [], ph = [];
    if (b.continuous) {
      mag.push({ label: '|L| continuous', values: b.continuous.magnitude_dB, color: COLORS.gap });
      ph.push({ label: '∠L continuous', values: b.continuous.phase_deg, color: COLORS.gap });
    }
    mag.push({ label: '|L| as it runs', values: b.discrete.magnitude_dB, color: COLORS.command, dash: [5, 3] });
    ph.push({ label: '∠L as it runs', values: b.discrete.phase_deg, color: COLORS.command, dash: [5, 3] });
    this.charts.push(bodePlot(this.plots, 'bode-magnitude', 'Bode: loop gain magnitude (dB)', 'dB', w, b.omega_rad_s, mag, [...marks, { y: 0, label: '0 dB', color: '#777' }]));
    this.charts.push(bodePlot(this.plots, 'bode-phase', 'Bode: loop gain phase (°)', '°', w, b.omega_rad_s, ph, [...marks.map((k) => ({ ...k, label: '' })), { y: -180, label: '−180°', color: '#777' }]));

    const pz = r.pole_zero;
    if (pz.continuous) {
      const s: PlaneSeries[] = [{ label: 'poles', pts: pz.continuous.poles, color: COLORS.reference, kind: 'pole' },
        { label: 'zeros', pts: pz.continuous.zeros, color: COLORS.gap, kind: 'zero' }];
      if (pz.observer_poles) s.push({ label: 'observer poles', pts: pz.observer_poles, color: COLORS.estimate, kind: 'pole' });
      this.charts.push(planePlot(this.plots, 'pz-continuous', 'Closed-loop poles and zeros, s-plane (rad/s)', w, s, false));
    }
    this.charts.push(planePlot(this.plots, 'pz-discrete', `Closed-loop poles and zeros as it runs, z-plane (T = ${num(pz.discrete.sample_time_s * 1e3)} ms)`, w,
      [{ label: 'poles', pts: pz.discrete.poles, color: COLORS.reference, kind: 'pole' }, { label: 'zeros', pts: pz.discrete.zeros, color: COLORS.gap, kind: 'zero' }], true));
    this.charts.push(predictionPlot(this.plots, w, p));

    const l = r.locus;
    const ls: PlaneSeries[] = l.branches.map((br, i) => ({ label: l.branches.length === 1 ? `poles as ${l.parameter} varies` : `branch ${i + 1}`, pts: br, color: PALETTE[i % PALETTE.length], kind: 'line' as const }));
    ls.push({ label: `at ${l.parameter} = ${num(l.nominal)}`, pts: l.nominal_poles, color: '#000', kind: 'pole' });
    if (l.open_loop_poles) ls.push({ label: 'open-loop poles', pts: l.open_loop_poles, color: '#888', kind: 'pole' });
    if (l.open_loop_zeros) ls.push({ label: 'open-loop zeros', pts: l.open_loop_zeros, color: '#888', kind: 'zero' });
    const lo = l.values[0], hi = l.values[l.values.length - 1];
    this.charts.push(planePlot(this.plots, 'root-locus', `Root locus over ${l.parameter} from ${num(lo)} to ${num(hi)} (${l.domain === 'continuous' ? 's-plane' : 'z-plane'})`, w, ls, l.domain !== 'continuous'));
  }

  private saveJson() {
    const r = this.result;
    if (!r) return;
    const blob = new Blob([JSON.stringify(r, null, 1)], { type: 'application/json' });
    const a = el('a', { href: URL.createObjectURL(blob), download: `design-${r.experiment.plant.preset}-${r.law}.json` });
    document.body.append(a);
    a.click();
    a.remove();
    window.setTimeout(() => URL.revokeObjectURL(a.href), 10_000);
  }
}
