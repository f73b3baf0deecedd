// Number formatting and the units of metrics and trace columns.

export function fmt(v: number | null | undefined, digits = 4): string {
  if (v === null || v === undefined || !Number.isFinite(v)) return '—';
  if (v === 0) return '0';
  const a = Math.abs(v);
  if (a >= 1e5 || a < 1e-3) return Number(v.toPrecision(digits)).toExponential();
  return Number(v.toPrecision(digits)).toString();
}

export const PRESET_LABEL: Record<string, string> = {
  'cauca-lowcost': 'Cauca low-cost ball (seed 000)',
  'ecp-730': 'ECP 730 magnet (seed 001)',
  'quanser-maglev': 'Quanser MagLev ball (seed 002)',
};

export const INPUT_UNIT: Record<string, string> = {
  'cauca-lowcost': 'duty (0–1)',
  'ecp-730': 'V',
  'quanser-maglev': 'V',
};

interface MetricInfo { label: string; unit: string; scale?: number }

const METRICS: Record<string, MetricInfo> = {
  mae_m: { label: 'Mean absolute error', unit: 'mm', scale: 1e3 },
  rmse_m: { label: 'RMS error', unit: 'mm', scale: 1e3 },
  error_std_m: { label: 'Error ε_e (measured gap)', unit: 'mm', scale: 1e3 },
  command_rms: { label: 'Command RMS ε_u', unit: 'input' },
  iae: { label: 'IAE', unit: 'mm·s', scale: 1e3 },
  ise: { label: 'ISE', unit: 'mm²·s', scale: 1e6 },
  itae: { label: 'ITAE', unit: 'mm·s²', scale: 1e3 },
  overshoot_pct: { label: 'Overshoot', unit: '%' },
  rise_time_s: { label: 'Rise time (10–90 %)', unit: 's' },
  settling_time_s: { label: 'Settling time (2 %)', unit: 's' },
  steady_state_error_m: { label: 'Steady-state error', unit: 'mm', scale: 1e3 },
  saturation_fraction: { label: 'Saturated samples', unit: '%', scale: 100 },
  contact_events: { label: 'Contact events', unit: 'count' },
  slip_events: { label: 'Slip events', unit: 'count' },
  current_estimate_mae_A: { label: 'Current estimate MAE', unit: 'mA', scale: 1e3 },
  // a run on a physical rig (docs/rig.md)
  rig_samples_received: { label: 'Samples from the rig', unit: 'count' },
  rig_commands_clamped: { label: 'Commands clamped to the rig’s range', unit: 'count' },
  rig_latency_p50_s: { label: 'Rig latency p50 (sample in → command out)', unit: 'µs', scale: 1e6 },
  rig_latency_p99_s: { label: 'Rig latency p99 (sample in → command out)', unit: 'µs', scale: 1e6 },
};

/** Label, unit and scaled value of a metric; unknown metrics get their unit from the name's suffix. */
export function metricInfo(name: string, inputUnit = ''): MetricInfo {
  const m = METRICS[name];
  if (m) return m.unit === 'input' ? { ...m, unit: inputUnit } : m;
  const suffixes: [string, string, number][] = [
    ['_m_per_s', 'm/s', 1], ['_m', 'mm', 1e3], ['_s', 's', 1], ['_A', 'A', 1], ['_V', 'V', 1], ['_pct', '%', 1], ['_Hz', 'Hz', 1],
  ];
  for (const [suf, unit, scale] of suffixes) if (name.endsWith(suf)) return { label: name, unit, scale };
  return { label: name, unit: '' };
}

export function metricText(name: string, v: number | null | undefined, inputUnit = ''): string {
  const info = metricInfo(name, inputUnit);
  if (v === null || v === undefined) return '—';
  return fmt(v * (info.scale ?? 1));
}

/** Unit of a trace column from its name (docs/experiment.md: every column carries its unit). */
export function columnUnit(col: string, inputUnit: string): string {
  if (col === 'command') return inputUnit;
  if (col.endsWith('_m_per_s')) return 'm/s';
  if (col.endsWith('_m_s')) return 'm·s';
  if (col.endsWith('_m')) return 'mm';
  if (col.endsWith('_A')) return 'A';
  if (col.endsWith('_s')) return 's';
  return '';
}

export function esc(s: string): string {
  return s.replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]!);
}

export function el<K extends keyof HTMLElementTagNameMap>(tag: K, attrs: Record<string, string> = {}, text?: string): HTMLElementTagNameMap[K] {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else e.setAttribute(k, v);
  }
  if (text !== undefined) e.textContent = text;
  return e;
}
