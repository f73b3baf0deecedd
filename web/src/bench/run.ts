// Running the experiment: the session (POST /api/sessions, on the twin or a physical rig), its
// stream, start, pause, resume and stop, the run's state and status line, and when it ends its
// metrics (GET /api/runs/{id}).
import { api, ApiError, type RunDetail } from '../api';
import { INPUT_UNIT } from '../format';
import { metricsTable } from '../metrics';
import type { RigPanel } from '../rigs';
import type { ExperimentDocument } from '../experiment';
import type { Session, SessionState } from '../session';
import { StreamClient } from '../stream/client';
import type { Hello, StreamEvent } from '../stream/messages';
import { logEvent, markerLabel } from './event-log';
import type { DesignResult } from './design-views';
import type { SetupForm } from './form';
import type { BenchElements } from './layout';
import { LiveChanges } from './live-changes';
import { LivePlots } from './live-plots';

type Action = 'stop' | 'pause' | 'resume';

export class RunControl {
  private session: Session | null = null;
  private stream: StreamClient | null = null;
  private running = false;
  private readonly plots: LivePlots;
  private readonly changes: LiveChanges;
  onEnded?: () => void;

  constructor(private readonly els: BenchElements, private readonly form: SetupForm, private readonly rigs: RigPanel) {
    this.plots = new LivePlots(els);
    this.changes = new LiveChanges(els, form, () => this.session);
    els.stop.addEventListener('click', () => void this.control('stop'));
    els.pause.addEventListener('click', () => void this.control(this.session?.state === 'paused' ? 'resume' : 'pause'));
  }

  /** Checks the form, creates the session and follows its stream; the server's refusal goes to the form. */
  async run() {
    if (this.running) return;
    this.form.clearMessages();
    const doc = this.form.document(true);
    if (!doc) return;
    const where = this.rigs.target();
    if ('error' in where) {
      this.form.showError(where.error);
      return;
    }
    this.running = true;
    this.els.plots.dataset.state = 'creating';
    this.els.run.disabled = true;
    this.setStatus('Creating the session…');
    let s: Session;
    try {
      s = await api<Session>('POST', '/api/sessions', where.rig ? { experiment: doc, rig: where.rig } : doc);
    } catch (e) {
      this.running = false;
      this.els.plots.dataset.state = 'refused';
      this.els.run.disabled = false;
      this.setStatus('Not started.');
      if (e instanceof ApiError) this.form.showRefusal(e);
      else this.form.showError(String(e));
      return;
    }
    this.session = s;
    this.follow(s);
    void this.predict(doc, s.run_id);
  }

  /** The linear model's prediction of this run, overlaid on its gap plot; a law without a
   * linear design (open loop) has none, and says nothing. */
  private async predict(doc: ExperimentDocument, runId: number) {
    try {
      const r = await api<DesignResult>('POST', '/api/design', { experiment: doc, locus: { points: 3 }, bode_points: 20 });
      if (this.session?.run_id === runId) this.plots.overlay(r.prediction.t_s, r.prediction.gap_m);
    } catch { /* no linear model of this law */ }
  }

  /** Watches session `s`: its hello starts it, its frames are plotted, its events logged. */
  private follow(s: Session) {
    this.stream?.close();
    this.plots.reset(s.run_id);
    this.els.metrics.hidden = true;
    this.els.log.replaceChildren();
    this.changes.build(s);
    this.els.changes.hidden = false;
    this.plots.created(s.run_id);
    let started = false;
    const stream: StreamClient = new StreamClient(s.id, {
      hello: (h) => {
        this.onHello(h);
        if (!started && h.state === 'created') {
          started = true;
          api('POST', `/api/sessions/${s.id}/start`).then(() => this.setState('running')).catch((e: Error) => this.setStatus(`Could not start: ${e.message}`));
        }
      },
      event: (ev) => this.onEvent(ev),
      frame: (f) => this.plots.frame(f, this.session?.samples_total ?? 0),
      closed: () => {
        if (this.stream === stream) this.stream = null;
        if (this.running) void this.finish(null);
      },
      error: () => this.setStatus('The stream was interrupted; the run goes on and is stored on the server.'),
    });
    this.stream = stream;
  }

  private onHello(h: Hello) {
    this.plots.start(h, INPUT_UNIT[this.form.preset.preset] ?? '');
    if (this.session) {
      this.session.samples_total = h.samples_total;
      this.session.sample_time_s = h.sample_time_s;
    }
    this.plots.enableFollow();
    this.els.stop.disabled = false;
    this.els.pause.disabled = false;
    this.setState(h.state);
  }

  private onEvent(ev: StreamEvent) {
    this.plots.stats.events.push(ev);
    const t = Number(ev.t_s ?? (ev.sample ?? 0) * (this.session?.sample_time_s ?? 0.001));
    const label = markerLabel(ev);
    if (label !== null) this.plots.addMarker({ t, kind: ev.event, label });
    logEvent(this.els.log, ev, t);
    if (ev.event === 'paused') this.setState('paused');
    if (ev.event === 'resumed' || ev.event === 'started') this.setState('running');
    if (ev.event === 'stopped') void this.finish(ev);
  }

  private setState(state: SessionState) {
    if (this.session) this.session.state = state;
    this.plots.setState(state);
    this.els.pause.textContent = state === 'paused' ? 'Resume run' : 'Pause run';
    const msg: Partial<Record<SessionState, string>> = {
      created: 'Session created; starting…', running: `Running run #${this.session?.run_id} on ${this.form.preset.preset}…`, paused: 'Run paused.',
    };
    const m = msg[state];
    if (m) this.setStatus(m);
  }

  private setStatus(s: string) {
    this.els.status.textContent = s;
  }

  private async control(action: Action) {
    if (!this.session) return;
    try {
      await api('POST', `/api/sessions/${this.session.id}/${action}`);
      if (action === 'pause') this.setState('paused');
      if (action === 'resume') this.setState('running');
    } catch (e) {
      this.setStatus(`${action}: ${(e as Error).message}`);
    }
  }

  /** The run ended (its stopped event, or the stream closed): its outcome and metrics as stored. */
  private async finish(ev: StreamEvent | null) {
    if (!this.running) return;
    this.running = false;
    this.els.run.disabled = false;
    this.els.stop.disabled = true;
    this.els.pause.disabled = true;
    const id = this.session?.run_id;
    let metrics = ev?.metrics;
    let outcome = ev?.outcome;
    // The stopped event is sent once the run's end is stored: it is the answer. Only a stream
    // that closed without one (the server gone) asks for the stored run.
    if (!ev) {
      try {
        const run = await api<RunDetail>('GET', `/api/runs/${id}`);
        metrics = run.metrics ?? metrics;
        if (run.outcome !== 'running') outcome = run.outcome ?? outcome;
      } catch { /* nothing stored to say: "ended" */ }
    }
    this.setState(outcome ?? 'stopped');
    this.plots.setState('ended');
    this.setStatus(`Run #${id} ${outcome ?? 'ended'}${ev?.reason ? ` (${ev.reason})` : ''}: ${this.plots.stats.samplesReceived} samples received.`);
    this.els.changes.hidden = true;
    this.els.metrics.hidden = false;
    this.els.metricsBody.replaceChildren(metricsTable(metrics ?? {}, INPUT_UNIT[this.form.preset.preset] ?? ''));
    this.onEnded?.();
  }
}
