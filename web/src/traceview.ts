// A run's trace in column buffers and its plots. Live runs append the rows of MLF1 frames
// (stream/frames.ts) and redraw at most once per animation frame; the view follows the last
// `windowS` seconds, or holds still (paused view or a zoom) while samples keep arriving. Stored
// runs are loaded whole.
import type uPlot from 'uplot';
import { TracePlot, plotDefs, type Marker, type PlotDef } from './plots';
import type { StreamEvent } from './stream/messages';

export interface LabStats {
  samplesReceived: number;
  framesReceived: number;
  framesDropped: number;
  lastFrameSample: number;
  firstSample: number;
  redrawMs: number[];
  frameLog: [number, number][]; // [performance.now() at arrival, t_s of the frame's last sample]
  events: StreamEvent[];
  state: string;
  runId: number | null;
}

declare global {
  interface Window { __lab: LabStats }
}

export function resetStats(): LabStats {
  const s: LabStats = {
    samplesReceived: 0, framesReceived: 0, framesDropped: 0, lastFrameSample: -1, firstSample: -1,
    redrawMs: [], frameLog: [], events: [], state: 'idle', runId: null,
  };
  window.__lab = s;
  return s;
}

const MAX_ROWS = 1_500_000; // per column kept in the page; older rows are dropped beyond it (the stored trace keeps all)

export class TraceView {
  readonly columns: string[];
  readonly ts: number;
  private cols: Float64Array[];
  private colIndex: number[][] = []; // per plot: column indices [t, series...]; -2 an overlay
  private overlays = new Map<number, { t: number[]; y: number[] }>();
  base = 0;        // sample index of row 0
  n = 0;           // rows held
  plots: TracePlot[] = [];
  defs: PlotDef[];
  markers: Marker[] = [];
  follow = true;
  windowS = 10;
  range: [number, number] | null = null; // held view range when not following
  private pending = false;
  private root: HTMLElement;
  private resizeObs: ResizeObserver;
  onModeChange?: () => void;
  stats: LabStats | null;

  constructor(root: HTMLElement, columns: string[], ts: number, capacity: number, inputUnit: string, outMin?: number, outMax?: number, stats: LabStats | null = null) {
    this.root = root;
    this.columns = columns;
    this.ts = ts;
    this.stats = stats;
    const cap = Math.max(16, Math.min(capacity, MAX_ROWS));
    this.cols = columns.map(() => new Float64Array(cap));
    this.defs = plotDefs(columns, inputUnit, outMin, outMax);
    root.replaceChildren();
    const { w, h } = this.plotSize();
    const sync = `sync-${Math.random().toString(36).slice(2)}`;
    for (const def of this.defs) {
      const p = new TracePlot(root, def, w, h, sync);
      p.markers = this.markers;
      p.onZoom = (a, b) => this.zoom(a, b);
      p.root.addEventListener('dblclick', () => this.resetView());
      this.plots.push(p);
      this.colIndex.push([0, ...def.series.map((s) => columns.indexOf(s.col))]);
    }
    this.resizeObs = new ResizeObserver(() => this.resize());
    this.resizeObs.observe(root);
  }

  destroy() {
    this.resizeObs.disconnect();
    for (const p of this.plots) p.u.destroy();
    this.root.replaceChildren();
  }

  private plotSize() {
    const width = this.root.clientWidth || 800;
    const wide = width >= 760 && this.plots.length !== 1;
    this.root.classList.toggle('two', wide);
    const w = Math.floor(wide ? (width - 8) / 2 : width) - 4;
    const h = wide ? 230 : 210;
    return { w: Math.max(280, w), h };
  }

  private resize() {
    const { w, h } = this.plotSize();
    for (const p of this.plots) if (p.u.width !== w || p.u.height !== h) p.setSize(w, h);
    this.scheduleDraw();
  }

  /** Appends rows (row-major, C columns) whose first row is sample `first`. */
  append(rows: Float64Array, first: number, count: number) {
    const C = this.columns.length;
    if (this.n === 0 && this.base === 0) this.base = first;
    let pos = first - this.base;
    if (pos < this.n) { // overlap (should not happen): skip what we have
      const skip = this.n - pos;
      if (skip >= count) return;
      rows = rows.subarray(skip * C);
      count -= skip;
      pos = this.n;
    }
    const need = pos + count;
    const cap = this.cols[0].length;
    if (need > cap) {
      if (need <= MAX_ROWS) this.grow(Math.min(MAX_ROWS, Math.max(need, cap * 2)));
      else this.dropOldest(need - cap + Math.floor(cap / 4));
      pos = first - this.base;
    }
    // a gap (dropped frames): rows with the sample's time and NaN values
    for (let r = this.n; r < pos; r++) {
      this.cols[0][r] = (this.base + r) * this.ts;
      for (let c = 1; c < C; c++) this.cols[c][r] = NaN;
    }
    for (let c = 0; c < C; c++) {
      const col = this.cols[c];
      for (let r = 0; r < count; r++) col[pos + r] = rows[r * C + c];
    }
    this.n = pos + count;
    this.scheduleDraw();
  }

  /** Loads a whole stored trace (trace.json's data columns). */
  load(data: Record<string, number[]>, rows: number) {
    if (this.cols[0].length < rows) this.grow(rows);
    this.columns.forEach((c, i) => {
      const src = data[c];
      if (src) for (let r = 0; r < rows; r++) this.cols[i][r] = src[r] ?? NaN;
    });
    this.base = 0;
    this.n = rows;
    this.follow = false;
    this.range = null;
    this.scheduleDraw();
  }

  private grow(cap: number) {
    this.cols = this.cols.map((old) => {
      const nw = new Float64Array(cap);
      nw.set(old.subarray(0, this.n));
      return nw;
    });
  }

  private dropOldest(k: number) {
    k = Math.min(k, this.n);
    for (const col of this.cols) col.copyWithin(0, k, this.n);
    this.n -= k;
    this.base += k;
  }

  lastT(): number {
    return this.n > 0 ? this.cols[0][this.n - 1] : 0;
  }
  firstT(): number {
    return this.n > 0 ? this.cols[0][0] : 0;
  }

  setWindow(s: number) {
    this.windowS = s;
    this.scheduleDraw();
  }

  setFollow(f: boolean) {
    if (f === this.follow) return;
    this.follow = f;
    if (f) this.range = null;
    else this.range = this.currentRange();
    this.onModeChange?.();
    this.scheduleDraw();
  }

  zoom(a: number, b: number) {
    if (!(b > a)) return;
    this.follow = false;
    this.range = [a, b];
    this.onModeChange?.();
    this.scheduleDraw();
  }

  /** Double click: back to following (live) or to the whole run (stored). */
  resetView() {
    if (this.live) this.setFollow(true);
    else { this.range = null; this.scheduleDraw(); }
    this.onModeChange?.();
  }

  live = false;

  currentRange(): [number, number] {
    if (this.range) return this.range;
    if (this.follow) {
      const end = Math.max(this.lastT(), this.firstT() + this.windowS);
      return [end - this.windowS, end];
    }
    const a = this.firstT();
    const b = Math.max(this.lastT(), a + this.ts);
    return [a, b];
  }

  addMarker(m: Marker) {
    this.markers.push(m);
    this.scheduleDraw();
  }

  scheduleDraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.draw();
    });
  }

  private draw() {
    const t0 = performance.now();
    const [xmin, xmax] = this.currentRange();
    const t = this.cols[0];
    // rows are evenly spaced from `base`: index from time
    const i0 = Math.max(0, Math.min(this.n, Math.floor((xmin - this.firstT()) / this.ts) - 1));
    const i1 = Math.max(i0, Math.min(this.n, Math.ceil((xmax - this.firstT()) / this.ts) + 2));
    for (let p = 0; p < this.plots.length; p++) {
      const idx = this.colIndex[p];
      const data = idx.map((c) => (c === -2 ? this.overlayValues(p, i0, i1) : c < 0 ? new Float64Array(i1 - i0).fill(NaN) : this.cols[c].subarray(i0, i1))) as unknown as uPlot.AlignedData;
      this.plots[p].setData(data, xmin, xmax);
    }
    void t;
    const dt = performance.now() - t0;
    if (this.stats) {
      this.stats.redrawMs.push(dt);
      if (this.stats.redrawMs.length > 5000) this.stats.redrawMs.splice(0, 1000);
    }
    this.root.dataset.rowsShown = String(i1 - i0);
  }

  /** A model's prediction drawn beside plot `plotId`'s series (the design views' linear model on
   * the gap): values at the times t (evenly spaced), interpolated onto the trace's rows. */
  setOverlay(plotId: string, label: string, t: number[], y: number[]) {
    const p = this.defs.findIndex((d) => d.id === plotId);
    if (p < 0 || t.length < 2 || this.overlays.has(p)) return;
    this.overlays.set(p, { t, y });
    const scale = this.defs[p].scale;
    this.plots[p].u.addSeries({ label, stroke: '#444', dash: [2, 3], width: 1.5, points: { show: false },
      value: (_u: uPlot, v: number | null) => (v == null ? '—' : String(Number((v * scale).toPrecision(4)))) });
    this.colIndex[p].push(-2);
    this.root.dataset.overlay = label;
    this.scheduleDraw();
  }

  private overlayValues(p: number, i0: number, i1: number): Float64Array {
    const o = this.overlays.get(p)!;
    const out = new Float64Array(i1 - i0).fill(NaN);
    // evenly spaced but for the last point (the run's last sample): index from time, then step
    // to the interval that holds t
    const t0 = o.t[0], dt = o.t[1] - o.t[0], last = o.t.length - 1;
    for (let i = i0; i < i1; i++) {
      const t = this.cols[0][i];
      if (!(t >= t0) || t > o.t[last] || !(dt > 0)) continue;
      let k = Math.min(last - 1, Math.floor((t - t0) / dt));
      while (k > 0 && o.t[k] > t) k--;
      while (k < last - 1 && o.t[k + 1] < t) k++;
      const a = o.y[k], b = o.y[k + 1];
      if (a == null || b == null) continue;   // a value the server could not give (null in JSON)
      out[i - i0] = a + (b - a) * ((t - o.t[k]) / (o.t[k + 1] - o.t[k]));
    }
    return out;
  }

  column(name: string): Float64Array | null {
    const i = this.columns.indexOf(name);
    return i < 0 ? null : this.cols[i].subarray(0, this.n);
  }
}
