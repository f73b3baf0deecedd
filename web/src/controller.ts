// Controller fields built from the server's controller-parameter table (GET /api/presets
// `controllers`, the table control/config's parse_controller reads): every parameter's kind,
// unit, limits, accepted values, length and default, checked in the page before anything is sent.
import type { ControllerParam } from './api';
import type { FieldSpec } from './fields';
import { fmt } from './format';

export const DESIGN_LABEL: Record<string, string> = {
  lqr: 'LQR weights (Q, R)',
  place: 'Pole placement (closed-loop poles)',
  gains: 'Gains K given',
};

/** The page-side check of one value against its table entry; a message or null. */
export function checkParam(p: ControllerParam, v: unknown): string | null {
  const inRange = (x: number): string | null => {
    if (p.min !== undefined && (p.min_exclusive ? !(x > p.min) : !(x >= p.min))) return `must be ${p.min_exclusive ? '>' : '≥'} ${fmt(p.min)}`;
    if (p.max !== undefined && (p.max_exclusive ? !(x < p.max) : !(x <= p.max))) return `must be ${p.max_exclusive ? '<' : '≤'} ${fmt(p.max)}`;
    return null;
  };
  const finite = (x: unknown): x is number => typeof x === 'number' && Number.isFinite(x);
  switch (p.kind) {
    case 'number':
      return finite(v) ? inRange(v) : 'must be a finite number';
    case 'choice':
      return p.choices?.includes(String(v)) ? null : `must be one of ${p.choices?.join(', ')}`;
    case 'vector': {
      if (!Array.isArray(v)) return 'must be a list of numbers, e.g. [1, 2]';
      if (p.length !== undefined && v.length !== p.length) return `must have ${p.length} entries, has ${v.length}`;
      if (v.length === 0) return 'must have at least one entry';
      for (let i = 0; i < v.length; i++) {
        if (!finite(v[i])) return `entry ${i + 1} must be a finite number`;
        const m = inRange(v[i]);
        if (m) return `entry ${i + 1} ${m}`;
      }
      return null;
    }
    case 'matrix': {
      if (!Array.isArray(v) || v.length === 0) return p.length ? `must be ${p.length} weights or a ${p.length}×${p.length} matrix` : 'must be a matrix: a list of rows, e.g. [[1, 0], [0, 1]]';
      if (p.length !== undefined && !Array.isArray(v[0])) {   // diagonal weights
        if (v.length !== p.length) return `must have ${p.length} weights (or be a ${p.length}×${p.length} matrix), has ${v.length}`;
        for (let i = 0; i < v.length; i++) {
          if (!finite(v[i])) return `weight ${i + 1} must be a finite number`;
          const m = inRange(v[i]);
          if (m) return `weight ${i + 1} ${m}`;
        }
        return null;
      }
      if (!v.every((r) => Array.isArray(r))) return 'must be a matrix: a list of rows, each a list of numbers';
      const cols = (v[0] as unknown[]).length;
      if (!v.every((r) => (r as unknown[]).length === cols)) return `every row must have ${cols} entries`;
      if (!v.every((r) => (r as unknown[]).every(finite))) return 'every entry must be a finite number';
      if (p.length !== undefined && (v.length !== p.length || cols !== p.length)) return `must be ${p.length}×${p.length}, is ${v.length}×${cols}`;
      return null;
    }
    case 'poles': {
      if (!Array.isArray(v) || v.length === 0) return 'must be a list of poles, each a number or [re, im]';
      if (p.length !== undefined && v.length !== p.length) return `must have ${p.length} poles, has ${v.length}`;
      for (let i = 0; i < v.length; i++) {
        const x = v[i];
        if (!(finite(x) || (Array.isArray(x) && x.length === 2 && finite(x[0]) && finite(x[1])))) return `pole ${i + 1} must be a number or a [re, im] pair`;
      }
      return null;
    }
    case 'reference':
      return v && typeof v === 'object' && !Array.isArray(v) && typeof (v as { type?: unknown }).type === 'string' ? null : 'must be a profile object with a "type", e.g. {"type": "constant", "value": 0.3}';
  }
  return null;
}

function limitsText(p: ControllerParam): string {
  const lo = p.min !== undefined ? `${fmt(p.min)} ${p.min_exclusive ? '<' : '≤'}` : '';
  const hi = p.max !== undefined ? `${p.max_exclusive ? '<' : '≤'} ${fmt(p.max)}` : '';
  const what = p.kind === 'number' ? 'value' : p.kind === 'matrix' && p.length ? 'each weight' : 'each entry';
  return lo || hi ? `${lo} ${what} ${hi}`.trim() : '';
}

/** The field for a parameter, its value `value` (the design's, suggested, or the default). */
export function paramField(p: ControllerParam, value: unknown, other: (name: string) => unknown, prefix = 'controller.parameters.'): FieldSpec {
  const hintParts: string[] = [];
  if (p.kind === 'vector' || p.kind === 'poles' || p.kind === 'matrix') {
    hintParts.push(p.kind === 'poles' ? `${p.length ?? ''} pole${p.length === 1 ? '' : 's'}: numbers or [re, im]`.trim()
      : p.kind === 'vector' ? `${p.length ? `${p.length} numbers` : 'numbers'}, as [a, b, …]`
        : p.length ? `${p.length} weights or a ${p.length}×${p.length} matrix` : 'rows, as [[a, b], [c, d]]');
  }
  if (p.kind === 'reference') hintParts.push('JSON profile');
  const lim = limitsText(p);
  if (lim) hintParts.push(lim);
  if (p.below) hintParts.push(`below ${p.below}`);
  if (p.default !== undefined && p.kind !== 'choice') hintParts.push(`default ${typeof p.default === 'number' ? fmt(p.default) : JSON.stringify(p.default)}`);
  if (!hintParts.length && p.kind === 'number') hintParts.push(p.description);
  const text = value === undefined || value === null ? '' : typeof value === 'string' ? value : typeof value === 'number' ? String(value)
    : JSON.stringify(value).replace(/,/g, ', ');
  const check = (v: unknown): string | null => {
    const m = checkParam(p, v);
    if (m) return m;
    if (p.below) {
      const o = other(p.below);
      if (typeof o === 'number' && typeof v === 'number' && !(v < o)) return `must be below ${p.below} (${fmt(o)})`;
    }
    return null;
  };
  const base: FieldSpec = {
    path: prefix + p.name, label: p.name, unit: p.unit, value: text, optional: !p.required, hint: hintParts.join('; '),
    kind: p.kind === 'number' ? 'number' : p.kind === 'choice' ? 'select' : 'json', check,
  };
  if (p.kind === 'choice') base.options = p.choices;
  if (p.kind === 'choice' && !text && typeof p.default === 'string') base.value = p.default;
  return base;
}
