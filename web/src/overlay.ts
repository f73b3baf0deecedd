// The overlay of several stored runs (their gap, reference and command on one time axis), shared
// by the history page and the instructor's view of a student's runs.
import uPlot from 'uplot';
import { api, type RunDetail, type Trace } from './api';
import { find } from './dom';
import { el, esc, INPUT_UNIT, metricText } from './format';
import { PALETTE } from './plots';

/** Overlays runs `ids` in `d` (their gap, reference and command on one time axis); the plots are
 * pushed into `plots`; Close calls `onClose` and hides `d`. Also the instructor's overlay of a student's runs. */
export async function overlayRuns(d: HTMLElement, ids: number[], plots: uPlot[], onClose: () => void) {
  d.hidden = false;
  d.innerHTML = `<p class="status">Loading runs ${ids.join(', ')}…</p>`;
  let traces: Trace[], runs: RunDetail[];
  try {
    [traces, runs] = await Promise.all([
      Promise.all(ids.map((id) => api<Trace>('GET', `/api/runs/${id}/trace.json`))),
      Promise.all(ids.map((id) => api<RunDetail>('GET', `/api/runs/${id}`))),
    ]);
  } catch (e) {
    d.innerHTML = `<p class="form-error">Could not load the runs: ${esc((e as Error).message)}</p>`;
    return;
  }
  d.innerHTML = `<div class="detail-head"><h2 tabindex="-1">Overlay of runs ${ids.map((i) => `#${i}`).join(', ')}</h2><div class="downloads"><button type="button" class="close">Close</button></div></div>
    <p class="hint">Same time axis from each run's start; dashed: references. Drag to zoom, double-click to reset.</p>
    <div class="plots overlay" data-runs="${ids.join(',')}"></div>
    <table class="overlay-legend"><thead><tr><th scope="col">run</th><th scope="col">rig</th><th scope="col">controller</th><th scope="col" class="num">RMS error (mm)</th><th scope="col" class="num">IAE (mm·s)</th><th scope="col" class="num">overshoot (%)</th></tr></thead><tbody></tbody></table>`;
  find(d, '.close', HTMLButtonElement).addEventListener('click', () => { onClose(); d.hidden = true; });
  const tb = find(d, '.overlay-legend tbody', HTMLTableSectionElement);
  runs.forEach((r, i) => {
    const tr = el('tr');
    tr.innerHTML = `<td><span class="swatch"></span>#${r.id}</td><td>${esc(r.preset)}</td><td>${esc(r.controller_type)}</td>
      <td class="num">${metricText('rmse_m', r.metrics?.rmse_m ?? null)}</td><td class="num">${metricText('iae', r.metrics?.iae ?? null)}</td><td class="num">${metricText('overshoot_pct', r.metrics?.overshoot_pct ?? null)}</td>`;
    // through the CSSOM, not a style attribute: the page's Content-Security-Policy has no
    // 'unsafe-inline' for styles (docs/security.md)
    find(tr, '.swatch', HTMLElement).style.background = PALETTE[i % PALETTE.length];
    tb.append(tr);
  });
  // a common time grid: the finest sample time, at most 200 000 points
  const tsMin = Math.min(...runs.map((r) => r.sample_time_s));
  const tEnd = Math.max(...traces.map((t, i) => t.rows * runs[i].sample_time_s));
  const dt = Math.max(tsMin, tEnd / 200000);
  const n = Math.max(1, Math.ceil(tEnd / dt));
  const x = new Float64Array(n);
  for (let k = 0; k < n; k++) x[k] = k * dt;
  const sample = (t: Trace, ts: number, col: string): (number | null)[] => {
    const src = t.data[col];
    const out = new Array<number | null>(n);
    for (let k = 0; k < n; k++) {
      const j = Math.round(x[k] / ts);
      out[k] = src && j < t.rows ? src[j] : null;
    }
    return out;
  };
  const plotsEl = find(d, '.plots', HTMLElement);
  const width = Math.max(300, plotsEl.clientWidth - 4);
  const sync = uPlot.sync('overlay');
  const mk = (title: string, unit: string, scale: number, series: { label: string; color: string; dash?: number[]; data: (number | null)[] }[]) => {
    const fig = el('figure', { class: 'plot' });
    fig.append(el('figcaption', {}, `${title} (${unit})`));
    plotsEl.append(fig);
    const fmtv = (v: number) => Number((v * scale).toPrecision(4)).toString();
    const u = new uPlot({
      width, height: 240,
      cursor: { sync: { key: sync.key } },
      scales: { x: { time: false } },
      axes: [{ label: 'time (s)', labelSize: 18, size: 36, grid: { stroke: '#e4e7ec' } },
        { label: unit, labelSize: 18, size: 56, values: (_u, s) => s.map(fmtv), grid: { stroke: '#e4e7ec' } }],
      series: [{ label: 't (s)', value: (_u, v) => (v == null ? '—' : v.toFixed(3)) },
        ...series.map((s) => ({ label: s.label, stroke: s.color, dash: s.dash, width: s.dash ? 1 : 1.5, points: { show: false }, value: (_u: uPlot, v: number | null) => (v == null ? '—' : fmtv(v)) }))],
    }, [x, ...series.map((s) => s.data)] as uPlot.AlignedData, fig);
    plots.push(u);
  };
  mk('Gap', 'mm', 1e3, runs.flatMap((r, i) => [
    { label: `#${r.id} gap`, color: PALETTE[i % PALETTE.length], data: sample(traces[i], r.sample_time_s, 'gap_m') },
    { label: `#${r.id} ref`, color: PALETTE[i % PALETTE.length], dash: [5, 4], data: sample(traces[i], r.sample_time_s, 'reference_m') },
  ]));
  const units = new Set(runs.map((r) => INPUT_UNIT[r.preset]));
  mk('Command', units.size === 1 ? [...units][0] : 'input unit of each rig', 1, runs.map((r, i) => (
    { label: `#${r.id} u`, color: PALETTE[i % PALETTE.length], data: sample(traces[i], r.sample_time_s, 'command') })));
  window.__labOverlay = { runs: ids, points: n };
  find(d, 'h2', HTMLHeadingElement).focus();
}

declare global {
  interface Window { __labOverlay?: { runs: number[]; points: number } }
}
