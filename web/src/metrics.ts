import { el, metricInfo, metricText } from './format';

const ORDER = ['rmse_m', 'mae_m', 'error_std_m', 'iae', 'ise', 'itae', 'overshoot_pct', 'rise_time_s', 'settling_time_s',
  'steady_state_error_m', 'command_rms', 'saturation_fraction', 'contact_events', 'slip_events', 'current_estimate_mae_A'];

/** A table of every metric with its unit (null: not defined for this run). */
export function metricsTable(metrics: Record<string, number | null>, inputUnit: string): HTMLTableElement {
  const t = el('table', { class: 'metrics-table' });
  t.innerHTML = '<thead><tr><th scope="col">metric</th><th scope="col" class="num">value</th><th scope="col">unit</th><th scope="col">name</th></tr></thead>';
  const tb = el('tbody');
  const names = [...ORDER.filter((k) => k in metrics), ...Object.keys(metrics).filter((k) => !ORDER.includes(k)).sort()];
  for (const k of names) {
    const info = metricInfo(k, inputUnit);
    const tr = el('tr');
    tr.dataset.metric = k;
    tr.append(el('th', { scope: 'row' }, info.label), el('td', { class: 'num' }, metricText(k, metrics[k], inputUnit)),
      el('td', {}, metrics[k] === null ? '(not defined here)' : info.unit), el('td', { class: 'code' }, k));
    tb.append(tr);
  }
  t.append(tb);
  return t;
}
