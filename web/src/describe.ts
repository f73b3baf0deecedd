// Short texts of an experiment's parts, shared by the pages: a live change (the bench's event
// log and plot markers, a stored run's changes) and a reference (the course pages).
import type { Reference } from './experiment';
import { fmt } from './format';
import type { Change } from './session';

/** "r → 9.5 mm", "reference → sine", "Kp=-0.7 Td_s=0.02", or "changed". */
export function changeLabel(c: Change | null | undefined): string {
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

/** "constant setpoint 5 mm", "steps from 5 mm (1 s → 6 mm, …)", "sine reference about 5 mm". */
export function refText(r: Reference | null | undefined): string {
  if (!r) return '';
  const mm = (v: number | undefined) => `${fmt(v === undefined ? NaN : v * 1e3, 4)} mm`;
  if (r.type === 'constant') return `constant setpoint ${mm(r.value_m)}`;
  if (r.type === 'steps') return `steps from ${mm(r.initial_m)}${Array.isArray(r.steps) ? ` (${r.steps.map((s) => `${fmt(s.time_s)} s → ${mm(s.value_m)}`).join(', ')})` : ''}`;
  return `${r.type} reference${r.offset_m !== undefined ? ` about ${mm(r.offset_m)}` : ''}`;
}
