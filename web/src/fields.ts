// Form fields with the server's limits, validated in the page before any request, and the
// server's issues (issues[].path) shown next to the field whose data-path they name.
import type { Issue } from './api';
import { el, fmt } from './format';

export type Kind = 'number' | 'integer' | 'text' | 'json' | 'select' | 'lines';

export interface FieldSpec {
  path: string;           // JSON path in the document, e.g. "controller.parameters.Kp"
  label: string;
  unit?: string;
  kind: Kind;
  value: string;
  min?: number;           // inclusive
  max?: number;           // inclusive
  gt?: number;            // exclusive lower bound
  lt?: number;            // exclusive upper bound
  optional?: boolean;
  options?: string[];
  hint?: string;
  /** an extra check; returns a message or null */
  check?: (v: unknown) => string | null;
}

let uid = 0;

export class Field {
  spec: FieldSpec;
  wrap: HTMLDivElement;
  input: HTMLInputElement | HTMLSelectElement | HTMLTextAreaElement;
  err: HTMLDivElement;

  constructor(spec: FieldSpec) {
    this.spec = spec;
    const id = `f${++uid}`;
    this.wrap = el('div', { class: 'field' });
    this.wrap.dataset.path = spec.path;
    const label = el('label', { for: id });
    label.append(document.createTextNode(spec.label));
    if (spec.unit) label.append(el('span', { class: 'unit' }, ` (${spec.unit})`));
    if (spec.kind === 'select') {
      const s = el('select', { id, name: spec.path });
      for (const o of spec.options ?? []) s.append(el('option', { value: o }, o));
      s.value = spec.value;
      this.input = s;
    } else if (spec.kind === 'lines') {
      const t = el('textarea', { id, name: spec.path, rows: '3', spellcheck: 'false' });
      t.value = spec.value;
      this.input = t;
    } else {
      const i = el('input', { id, name: spec.path, type: 'text', autocomplete: 'off', spellcheck: 'false' });
      if (spec.kind === 'number' || spec.kind === 'integer') i.inputMode = 'decimal';
      i.value = spec.value;
      this.input = i;
    }
    this.err = el('div', { class: 'err', id: `${id}-err`, role: 'alert' });
    this.input.setAttribute('aria-describedby', `${id}-err${spec.hint ? ` ${id}-hint` : ''}`);
    this.wrap.append(label, this.input);
    if (spec.hint || spec.min !== undefined || spec.max !== undefined || spec.gt !== undefined || spec.lt !== undefined) {
      this.wrap.append(el('div', { class: 'hint', id: `${id}-hint` }, spec.hint ?? rangeText(spec)));
    }
    this.wrap.append(this.err);
    this.input.addEventListener('input', () => this.setError(null));
    // validate when leaving the field for another one; not when a button takes the focus (its own
    // validation runs, and a message appearing mid-click would move the button from under the pointer)
    this.input.addEventListener('blur', (e) => {
      if ((e as FocusEvent).relatedTarget instanceof HTMLButtonElement) return;
      if (!this.isEmpty() || !this.spec.optional) this.validate();
    });
  }

  raw(): string {
    return this.input.value.trim();
  }

  isEmpty(): boolean {
    return this.raw() === '';
  }

  /** The parsed value, or throws the message to show. */
  parse(): unknown {
    const s = this.spec;
    const raw = this.raw();
    if (raw === '') {
      if (s.optional) return undefined;
      throw new Error('is required');
    }
    let v: unknown;
    switch (s.kind) {
      case 'number':
      case 'integer': {
        const n = Number(raw);
        if (!Number.isFinite(n) || !/^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/.test(raw)) throw new Error('must be a finite number');
        if (s.kind === 'integer' && !Number.isInteger(n)) throw new Error('must be an integer');
        v = n;
        break;
      }
      case 'json':
        try { v = JSON.parse(raw); } catch { throw new Error('must be valid JSON (e.g. [1, 2] or [[-200, 100], [-200, -100]])'); }
        break;
      case 'lines':
        v = raw;
        break;
      default:
        v = raw;
    }
    if (typeof v === 'number') {
      if (s.min !== undefined && v < s.min) throw new Error(`must be ≥ ${fmt(s.min)}${rangeTail(s)}`);
      if (s.max !== undefined && v > s.max) throw new Error(`must be ≤ ${fmt(s.max)}${rangeTail(s)}`);
      if (s.gt !== undefined && !(v > s.gt)) throw new Error(`must be > ${fmt(s.gt)}${rangeTail(s)}`);
      if (s.lt !== undefined && !(v < s.lt)) throw new Error(`must be < ${fmt(s.lt)}${rangeTail(s)}`);
    }
    if (s.kind === 'select' && s.options && !s.options.includes(String(v))) throw new Error(`must be one of ${s.options.join(', ')}`);
    if (s.check) {
      const m = s.check(v);
      if (m) throw new Error(m);
    }
    return v;
  }

  validate(): boolean {
    try {
      this.parse();
      this.setError(null);
      return true;
    } catch (e) {
      this.setError((e as Error).message);
      return false;
    }
  }

  setError(msg: string | null) {
    this.err.textContent = msg ? `${this.spec.label}: ${msg}` : '';
    this.wrap.classList.toggle('invalid', !!msg);
    if (msg) this.input.setAttribute('aria-invalid', 'true');
    else this.input.removeAttribute('aria-invalid');
  }
}

function rangeTail(_s: FieldSpec): string {
  return '';
}

export function rangeText(s: FieldSpec): string {
  const lo = s.min !== undefined ? `${fmt(s.min)} ≤` : s.gt !== undefined ? `${fmt(s.gt)} <` : '';
  const hi = s.max !== undefined ? `≤ ${fmt(s.max)}` : s.lt !== undefined ? `< ${fmt(s.lt)}` : '';
  if (!lo && !hi) return '';
  return `${lo} value ${hi}`.trim().replace(/\s+/g, ' ');
}

/** Shows each issue next to the field it names (exact path, else the longest prefix); returns those left over. */
export function showIssues(fields: Field[], issues: Issue[]): Issue[] {
  const rest: Issue[] = [];
  const byField = new Map<Field, string[]>();
  for (const is of issues) {
    let best: Field | null = null;
    for (const f of fields) {
      const p = f.spec.path;
      if (is.path === p || is.path.startsWith(p + '.') || is.path.startsWith(p + '[')) {
        if (!best || p.length > best.spec.path.length) best = f;
      }
    }
    if (best) {
      const arr = byField.get(best) ?? [];
      arr.push(is.path === best.spec.path ? is.message : `${is.path}: ${is.message}`);
      byField.set(best, arr);
    } else rest.push(is);
  }
  let first: Field | null = null;
  for (const [f, msgs] of byField) {
    f.err.textContent = `${f.spec.label}: ${msgs.join('; ')}`;
    f.wrap.classList.add('invalid');
    f.input.setAttribute('aria-invalid', 'true');
    f.wrap.dataset.serverError = 'true';
    if (!first) first = f;
  }
  first?.input.focus();
  return rest;
}

export function clearErrors(fields: Field[]) {
  for (const f of fields) {
    f.setError(null);
    delete f.wrap.dataset.serverError;
  }
}
