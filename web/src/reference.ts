// Reference fields per type (docs/experiment.md), with the page-side limits.
import type { FieldSpec } from './fields';

export const REF_TYPES = ['constant', 'steps', 'sine', 'square', 'trapezoid', 'ramp', 'chirp', 'prbs'] as const;

export interface Travel { min: number; max: number; op: number }

export function referenceSpecs(type: string, tr: Travel): FieldSpec[] {
  const g = (name: string, label: string, value: number, optional = false): FieldSpec => ({
    path: `reference.${name}`, label, unit: 'm', kind: 'number', value: String(value), min: tr.min, max: tr.max, optional,
    hint: `within the travel ${tr.min} … ${tr.max} m`,
  });
  const n = (name: string, label: string, unit: string, value: string, more: Partial<FieldSpec> = {}): FieldSpec => ({
    path: `reference.${name}`, label, unit, kind: 'number', value, ...more,
  });
  const op = tr.op;
  const span = tr.max - tr.min;
  const amp = round(Math.min(span / 8, op - tr.min, tr.max - op) || span / 8);
  const stepTo = round(Math.min(tr.max, op + amp));
  switch (type) {
    case 'constant':
      return [g('value_m', 'Setpoint value_m', op)];
    case 'steps':
      return [
        g('initial_m', 'Initial value initial_m', op),
        {
          path: 'reference.steps', label: 'Steps (one per line: time_s value_m)', kind: 'lines',
          value: `1 ${stepTo}\n2 ${op}`, hint: 'strictly increasing times; values within the travel',
          check: (v) => stepsCheck(String(v), tr),
        },
      ];
    case 'sine':
      return [g('offset_m', 'Offset offset_m', op), n('amplitude_m', 'Amplitude amplitude_m', 'm', String(amp)),
        n('period_s', 'Period period_s', 's', '2', { gt: 0 }), n('phase_rad', 'Phase phase_rad', 'rad', '0', { optional: true })];
    case 'square':
      return [g('offset_m', 'Offset offset_m', op), n('amplitude_m', 'Amplitude amplitude_m', 'm', String(amp)),
        n('period_s', 'Period period_s', 's', '2', { gt: 0 }), n('duty', 'Duty', '', '0.5', { gt: 0, lt: 1, optional: true })];
    case 'trapezoid':
      return [g('offset_m', 'Offset offset_m', op), n('amplitude_m', 'Amplitude amplitude_m', 'm', String(amp)),
        n('start_s', 'Start start_s', 's', '0.5', { min: 0, optional: true }), n('rise_s', 'Rise rise_s', 's', '0.5', { gt: 0 }),
        n('hold_s', 'Hold hold_s', 's', '1', { min: 0 }), n('fall_s', 'Fall fall_s', 's', '0.5', { gt: 0 }),
        n('period_s', 'Period period_s (0 = once)', 's', '0', { min: 0, optional: true })];
    case 'ramp':
      return [g('offset_m', 'Offset offset_m', op), n('slope_m_per_s', 'Slope slope_m_per_s', 'm/s', String(round(amp / 2))),
        n('start_s', 'Start start_s', 's', '0.5', { optional: true }), n('end_s', 'End end_s (held after)', 's', '2.5', { optional: true })];
    case 'chirp':
      return [g('offset_m', 'Offset offset_m', op), n('amplitude_m', 'Amplitude amplitude_m', 'm', String(amp)),
        n('f0_Hz', 'Start frequency f0_Hz', 'Hz', '0.1', { min: 0 }), n('f1_Hz', 'End frequency f1_Hz', 'Hz', '2', { min: 0 }),
        n('duration_s', 'Sweep duration_s', 's', '10', { gt: 0 }),
        { path: 'reference.method', label: 'Method', kind: 'select', value: 'linear', options: ['linear', 'logarithmic'] }];
    case 'prbs':
      return [g('offset_m', 'Offset offset_m', op), n('amplitude_m', 'Amplitude amplitude_m', 'm', String(amp)),
        n('bit_period_s', 'Bit period bit_period_s', 's', '0.2', { gt: 0 }),
        { path: 'reference.order', label: 'Order', kind: 'integer', value: '9', min: 2, max: 20 },
        { path: 'reference.seed', label: 'Seed', kind: 'integer', value: '1', min: 0 }];
  }
  return [];
}

function round(v: number): number {
  return Number(v.toPrecision(3));
}

export function parseSteps(text: string): { time_s: number; value_m: number }[] {
  const out: { time_s: number; value_m: number }[] = [];
  for (const line of text.split(/\n|;/)) {
    const t = line.trim();
    if (!t) continue;
    const parts = t.split(/[\s,:]+/);
    if (parts.length !== 2) throw new Error(`"${t}": give a time and a value`);
    const [a, b] = parts.map(Number);
    if (!Number.isFinite(a) || !Number.isFinite(b)) throw new Error(`"${t}": both must be finite numbers`);
    out.push({ time_s: a, value_m: b });
  }
  return out;
}

function stepsCheck(text: string, tr: Travel): string | null {
  let steps;
  try { steps = parseSteps(text); } catch (e) { return (e as Error).message; }
  if (steps.length === 0) return 'give at least one step';
  for (let i = 0; i < steps.length; i++) {
    if (steps[i].time_s < 0) return `step ${i + 1}: time must be ≥ 0`;
    if (i > 0 && !(steps[i].time_s > steps[i - 1].time_s)) return `step ${i + 1}: times must be strictly increasing`;
    if (steps[i].value_m < tr.min || steps[i].value_m > tr.max) return `step ${i + 1}: value must be within ${tr.min} … ${tr.max} m`;
  }
  return null;
}
