// History: the student's runs (server-side sort, filter, paging), a run's full trace, downloads, overlays.
import type uPlot from 'uplot';
import { api, type RunDetail, type RunSummary, type Trace } from './api';
import { changeLabel } from './describe';
import { byId, find } from './dom';
import { el, esc, fmt, INPUT_UNIT, metricText } from './format';
import { metricsTable } from './metrics';
import { overlayRuns } from './overlay';
import { pythonCopy, pythonSnippet } from './python-snippet';
import type { DesignResult } from './bench/design-views';
import { TraceView } from './traceview';

const COLS: { key: string; label: string; sort?: string; metric?: string; unit?: string }[] = [
  { key: 'id', label: 'Run', sort: 'id' },
  { key: 'started_at', label: 'Started', sort: 'started_at' },
  { key: 'preset', label: 'Rig', sort: 'preset' },
  { key: 'controller_type', label: 'Controller', sort: 'controller_type' },
  { key: 'outcome', label: 'Outcome', sort: 'outcome' },
  { key: 'duration', label: 'Length (s)' },
  { key: 'rmse_m', label: 'RMS error (mm)', sort: 'rmse_m', metric: 'rmse_m' },
  { key: 'iae', label: 'IAE (mm·s)', sort: 'iae', metric: 'iae' },
  { key: 'overshoot_pct', label: 'Overshoot (%)', sort: 'overshoot_pct', metric: 'overshoot_pct' },
  { key: 'settling_time_s', label: 'Settling (s)', sort: 'settling_time_s', metric: 'settling_time_s' },
  { key: 'contact_events', label: 'Contacts', sort: 'contact_events', metric: 'contact_events' },
];
const PAGE = 20;

export class History {
  private root: HTMLElement;
  private sort = 'started_at';
  private order: 'asc' | 'desc' = 'desc';
  private offset = 0;
  private total = 0;
  private selected = new Set<number>();
  private runs: RunSummary[] = [];
  private view: TraceView | null = null;
  private overlayPlots: uPlot[] = [];
  private readonly els: {
    preset: HTMLSelectElement; outcome: HTMLSelectElement; ctrl: HTMLSelectElement; tbody: HTMLTableSectionElement; page: HTMLElement;
    prev: HTMLButtonElement; next: HTMLButtonElement; overlay: HTMLButtonElement; detail: HTMLElement; error: HTMLElement;
  };

  constructor(root: HTMLElement, presets: string[]) {
    this.root = root;
    root.innerHTML = `
      <div class="filters" role="search" aria-label="Filter runs">
        <div class="field"><label for="h-preset">Rig</label><select id="h-preset"><option value="">all</option>${presets.map((p) => `<option>${p}</option>`).join('')}</select></div>
        <div class="field"><label for="h-outcome">Outcome</label><select id="h-outcome"><option value="">all</option>${['completed', 'stopped', 'running', 'aborted', 'fault'].map((o) => `<option>${o}</option>`).join('')}</select></div>
        <div class="field"><label for="h-ctrl">Controller</label><select id="h-ctrl"><option value="">all</option>${['pd', 'pid', 'feedback-linearization', 'fl-pi', 'fl-switched', 'lqr-integral-observer', 'state-feedback', 'transfer-function', 'state-space', 'open-loop'].map((o) => `<option>${o}</option>`).join('')}</select></div>
        <button type="button" id="h-refresh">Refresh</button>
        <span class="spacer"></span>
        <button type="button" id="h-overlay" class="primary" disabled>Overlay selected</button>
      </div>
      <div class="table-wrap"><table class="runs" aria-label="Your runs"><thead><tr><th scope="col"><span class="sr-only">select</span></th>${COLS.map((c) =>
        `<th scope="col" data-key="${c.key}">${c.sort ? `<button type="button" class="sort" data-sort="${c.sort}">${c.label}<span class="arrow" aria-hidden="true"></span></button>` : c.label}</th>`).join('')}<th scope="col"><span class="sr-only">open</span></th></tr></thead><tbody></tbody></table></div>
      <div class="pager"><button type="button" id="h-prev">← Newer</button><span id="h-page" aria-live="polite"></span><button type="button" id="h-next">Older →</button></div>
      <div class="h-error form-error" role="alert"></div>
      <section class="run-detail" hidden aria-label="Run"></section>`;
    this.els = {
      preset: byId('h-preset', HTMLSelectElement, root), outcome: byId('h-outcome', HTMLSelectElement, root), ctrl: byId('h-ctrl', HTMLSelectElement, root),
      tbody: find(root, 'tbody', HTMLTableSectionElement), page: byId('h-page', HTMLElement, root), prev: byId('h-prev', HTMLButtonElement, root),
      next: byId('h-next', HTMLButtonElement, root), overlay: byId('h-overlay', HTMLButtonElement, root), detail: find(root, '.run-detail', HTMLElement),
      error: find(root, '.h-error', HTMLElement),
    };
    for (const f of [this.els.preset, this.els.outcome, this.els.ctrl]) f.addEventListener('change', () => { this.offset = 0; void this.load(); });
    byId('h-refresh', HTMLButtonElement, root).addEventListener('click', () => void this.load());
    this.els.prev.addEventListener('click', () => { this.offset = Math.max(0, this.offset - PAGE); void this.load(); });
    this.els.next.addEventListener('click', () => { this.offset += PAGE; void this.load(); });
    this.els.overlay.addEventListener('click', () => void this.overlay());
    root.querySelectorAll<HTMLButtonElement>('button.sort').forEach((b) => b.addEventListener('click', () => {
      const s = b.dataset.sort!;
      if (this.sort === s) this.order = this.order === 'asc' ? 'desc' : 'asc';
      else { this.sort = s; this.order = ['started_at', 'id'].includes(s) ? 'desc' : 'asc'; }
      this.offset = 0;
      void this.load();
    }));
  }

  private loadSeq = 0;

  async load() {
    const p = new URLSearchParams({ sort: this.sort, order: this.order, limit: String(PAGE), offset: String(this.offset) });
    const preset = this.els.preset.value;
    const outcome = this.els.outcome.value;
    const ctrl = this.els.ctrl.value;
    if (preset) p.set('preset', preset);
    if (outcome) p.set('outcome', outcome);
    if (ctrl) p.set('controller_type', ctrl);
    this.els.error.textContent = '';
    const seq = ++this.loadSeq;   // only the latest request's answer is shown (quick clicks overtake)
    try {
      const r = await api<{ runs: RunSummary[]; total: number }>('GET', `/api/runs?${p}`);
      if (seq !== this.loadSeq) return;
      this.runs = r.runs;
      this.total = r.total;
    } catch (e) {
      if (seq !== this.loadSeq) return;
      this.els.error.textContent = `Could not load the runs: ${(e as Error).message}`;
      return;
    }
    this.renderTable();
  }

  private renderTable() {
    this.root.querySelectorAll<HTMLElement>('th[data-key]').forEach((th) => {
      const b = th.querySelector<HTMLButtonElement>('button.sort');
      const active = b?.dataset.sort === this.sort;
      th.setAttribute('aria-sort', active ? (this.order === 'asc' ? 'ascending' : 'descending') : 'none');
      const a = th.querySelector('.arrow');
      if (a) a.textContent = active ? (this.order === 'asc' ? ' ▲' : ' ▼') : '';
    });
    const tb = this.els.tbody;
    tb.replaceChildren();
    if (!this.runs.length) {
      const tr = el('tr');
      tr.append(el('td', { colspan: String(COLS.length + 2), class: 'empty' }, 'No runs match. Run an experiment on the lab bench.'));
      tb.append(tr);
    }
    for (const r of this.runs) {
      const tr = el('tr');
      tr.dataset.runId = String(r.id);
      const cb = el('input', { type: 'checkbox', 'aria-label': `Select run ${r.id} for overlay` });
      cb.checked = this.selected.has(r.id);
      cb.addEventListener('change', () => { cb.checked ? this.selected.add(r.id) : this.selected.delete(r.id); this.updateOverlayBtn(); });
      const td0 = el('td');
      td0.append(cb);
      tr.append(td0);
      for (const c of COLS) {
        let text: string;
        if (c.metric) text = metricText(c.metric, r.metrics?.[c.metric] ?? null);
        else if (c.key === 'started_at') text = new Date(r.started_at_ms).toLocaleString();
        else if (c.key === 'duration') text = fmt(r.samples_done * r.sample_time_s, 4);
        else text = String(r[c.key as keyof RunSummary] ?? '');
        const td = el('td', { class: c.metric || c.key === 'duration' || c.key === 'id' ? 'num' : '' }, text);
        if (c.key === 'outcome') td.className = `outcome ${r.outcome}`;
        tr.append(td);
      }
      const ob = el('button', { type: 'button', class: 'open' }, 'Open');
      ob.setAttribute('aria-label', `Open run ${r.id}`);
      ob.addEventListener('click', () => void this.open(r.id));
      const td = el('td');
      td.append(ob);
      tr.append(td);
      tb.append(tr);
    }
    const from = this.total ? this.offset + 1 : 0;
    this.els.page.textContent = `${from}–${this.offset + this.runs.length} of ${this.total}`;
    this.els.prev.disabled = this.offset === 0;
    this.els.next.disabled = this.offset + this.runs.length >= this.total;
    this.updateOverlayBtn();
  }

  private updateOverlayBtn() {
    const b = this.els.overlay;
    b.disabled = this.selected.size < 2;
    b.textContent = `Overlay selected (${this.selected.size})`;
  }

  private clearDetail() {
    this.view?.destroy();
    this.view = null;
    for (const u of this.overlayPlots) u.destroy();
    this.overlayPlots = [];
  }

  async open(id: number) {
    this.clearDetail();
    const d = this.els.detail;
    d.hidden = false;
    d.innerHTML = `<p class="status">Loading run #${id}…</p>`;
    let run: RunDetail, trace: Trace;
    try {
      [run, trace] = await Promise.all([api<RunDetail>('GET', `/api/runs/${id}`), api<Trace>('GET', `/api/runs/${id}/trace.json`)]);
    } catch (e) {
      d.innerHTML = `<p class="form-error">Could not load run #${id}: ${esc((e as Error).message)}</p>`;
      return;
    }
    const unit = INPUT_UNIT[run.preset] ?? '';
    d.innerHTML = `
      <div class="detail-head"><h2 tabindex="-1">Run #${run.id} · ${esc(run.preset)} · ${esc(run.controller_type)} · <span class="outcome ${esc(run.outcome)}">${esc(run.outcome)}</span></h2>
        <div class="downloads">
          <a class="button" href="/api/runs/${run.id}/trace.csv" download="run-${run.id}-trace.csv">Download CSV</a>
          <a class="button" href="/api/runs/${run.id}/trace.mat" download="run-${run.id}.mat" title="MATLAB: load('run-${run.id}.mat') gives every column, units, document, metrics and run">Download .mat</a>
          <a class="button" href="/api/runs/${run.id}/trace.json" download="run-${run.id}-trace.json">Download trace JSON</a>
          <a class="button" href="/api/runs/${run.id}" download="run-${run.id}.json">Download run JSON</a>
          <button type="button" class="close">Close</button>
        </div></div>
      <p class="hint">${trace.rows} samples at Ts = ${fmt(run.sample_time_s)} s${run.document?.name ? ` · ${esc(run.document.name)}` : ''}. Drag to zoom, double-click for the whole run.</p>
      <div class="plots" data-rows="${trace.rows}"></div>
      <div class="below"><section class="metrics"><h3>Metrics</h3></section><section class="changes-list"><h3>Live changes</h3><ol></ol>
        <details><summary>Experiment document</summary><pre></pre></details></section></div>`;
    find(d, '.close', HTMLButtonElement).addEventListener('click', () => { this.clearDetail(); d.hidden = true; });
    const python = pythonCopy(() => pythonSnippet(location.origin, run.id));
    find(d, '.downloads', HTMLElement).insertBefore(python.control, find(d, '.close', HTMLButtonElement));
    find(d, '.detail-head', HTMLElement).after(python.fallback);
    const plots = find(d, '.plots', HTMLElement);
    const ctl = run.document?.controller?.parameters ?? {};
    const num = (v: unknown) => (typeof v === 'number' ? v : undefined);   // the expanded document has both limits
    this.view = new TraceView(plots, trace.columns, run.sample_time_s, trace.rows, unit, num(ctl.output_min), num(ctl.output_max));
    this.view.load(trace.data, trace.rows);
    void this.modelOverlay(run, this.view);
    for (const c of run.changes ?? []) this.view.addMarker({ t: c.sample * run.sample_time_s, kind: 'changed', label: changeLabel(c.change) });
    find(d, '.metrics', HTMLElement).append(metricsTable(run.metrics ?? {}, unit));
    const ol = find(d, '.changes-list ol', HTMLOListElement);
    if (!run.changes?.length) ol.append(el('li', {}, 'none'));
    for (const c of run.changes ?? []) ol.append(el('li', {}, `${fmt(c.sample * run.sample_time_s)} s (sample ${c.sample}): ${changeLabel(c.change)}`));
    find(d, 'pre', HTMLPreElement).textContent = JSON.stringify(run.document, null, 2);
    find(d, 'h2', HTMLHeadingElement).focus();
  }

  /** The linear model's prediction of the stored run (POST /api/design on its document), dashed
   * on its gap plot; a law without a linear design, or a document no longer accepted, has none. */
  private async modelOverlay(run: RunDetail, view: TraceView) {
    try {
      const r = await api<DesignResult>('POST', '/api/design', { experiment: run.document, locus: { points: 3 }, bode_points: 20 });
      const label = run.changes?.length ? 'linear model (without the live changes)' : 'linear model';
      if (this.view === view) view.setOverlay('gap', label, r.prediction.t_s, r.prediction.gap_m);
    } catch { /* no linear model of this run */ }
  }

  async overlay() {
    const ids = [...this.selected].sort((a, b) => a - b);
    this.clearDetail();
    await overlayRuns(this.els.detail, ids, this.overlayPlots, () => this.clearDetail());
  }
}
