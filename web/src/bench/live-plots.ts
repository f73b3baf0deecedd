// The live run's plots: a TraceView over the stream's columns, fed by its frames, with the window
// and follow controls, the sample counts, and the page's diagnostics (window.__lab, and
// data-samples-received / data-state / data-run-id on the plot container).
import type { Marker } from '../plots';
import type { Frame } from '../stream/frames';
import type { Hello } from '../stream/messages';
import { resetStats, TraceView, type LabStats } from '../traceview';

export interface LivePlotElements {
  plots: HTMLElement;
  counts: HTMLElement;
  win: HTMLSelectElement;
  follow: HTMLButtonElement;
}

export class LivePlots {
  private view: TraceView | null = null;
  private lab: LabStats = resetStats();

  constructor(private readonly els: LivePlotElements) {
    els.win.addEventListener('change', () => this.view?.setWindow(Number(els.win.value)));
    els.follow.addEventListener('click', () => this.view && this.view.setFollow(!this.view.follow));
  }

  /** The current run's statistics (window.__lab). */
  get stats(): LabStats { return this.lab; }

  /** A new run: no plots until its hello, fresh statistics. */
  reset(runId: number) {
    this.view?.destroy();
    this.view = null;
    this.prediction = null;
    this.lab = resetStats();
    this.lab.runId = runId;
  }

  /** The run's session was created: the container says so, with no sample yet. */
  created(runId: number) {
    const d = this.els.plots.dataset;
    d.samplesReceived = '0';
    d.runId = String(runId);
    d.state = 'created';
  }

  private prediction: { t: number[]; gap: number[] } | null = null;

  /** The linear model's predicted gap (POST /api/design), drawn dashed on the gap plot. */
  overlay(t: number[], gap: number[]) {
    this.prediction = { t, gap };
    this.view?.setOverlay('gap', 'linear model', t, gap);
  }

  /** The stream's hello: the plots of its columns, following the last `win` seconds. */
  start(h: Hello, inputUnit: string) {
    const view = new TraceView(this.els.plots, h.columns, h.sample_time_s, h.samples_total, inputUnit, h.output_min, h.output_max, this.lab);
    view.live = true;
    view.windowS = Number(this.els.win.value);
    view.onModeChange = () => this.updateFollowBtn();
    this.view = view;
    if (this.prediction) view.setOverlay('gap', 'linear model', this.prediction.t, this.prediction.gap);
  }

  enableFollow() {
    this.els.follow.disabled = false;
    this.updateFollowBtn();
  }

  /** Plots a frame (frames before the hello are not plotted, nor counted); `total`: the run's samples. */
  frame(f: Frame, total: number) {
    if (!this.view) return;
    const st = this.lab;
    const N = f.rows;
    if (st.firstSample < 0) st.firstSample = f.firstSample;
    st.framesReceived++;
    st.samplesReceived += N;
    st.framesDropped = f.framesDropped;
    st.lastFrameSample = f.firstSample + N - 1;
    if (N > 0) st.frameLog.push([performance.now(), f.data[(N - 1) * f.columns]]);
    if (st.frameLog.length > 20000) st.frameLog.splice(0, 5000);
    this.view.append(f.data, f.firstSample, N);
    this.els.plots.dataset.samplesReceived = String(st.samplesReceived);
    this.updateCounts(total);
  }

  private updateCounts(total: number) {
    const st = this.lab;
    const t = this.view ? this.view.lastT() : 0;
    this.els.counts.textContent = `t = ${t.toFixed(2)} s · ${st.samplesReceived} / ${total} samples` + (st.framesDropped ? ` · ${st.framesDropped} frames dropped (the stored trace is complete)` : '');
  }

  addMarker(m: Marker) {
    this.view?.addMarker(m);
  }

  /** The run's state, on the container and in the statistics. */
  setState(state: string) {
    this.lab.state = state;
    this.els.plots.dataset.state = state;
  }

  private updateFollowBtn() {
    const b = this.els.follow;
    const f = this.view?.follow ?? true;
    b.textContent = f ? 'Pause view' : 'Follow live';
    b.setAttribute('aria-pressed', String(!f));
  }
}
