// The lab bench's markup (one template, the page's ids and classes) and its elements, looked up
// once with their types.
import { byId, find } from '../dom';
import { REF_TYPES } from '../reference';

export interface BenchElements {
  // 1 · Rig
  form: HTMLFormElement;
  presets: HTMLElement;              // the preset radios
  rigWhere: HTMLElement;             // the physical rigs (RigPanel)
  schematic: HTMLElement;
  plant: HTMLElement;                // the plant parameter fields
  // 2 · Controller
  design: HTMLSelectElement;
  designSrc: HTMLElement;
  gainDesign: HTMLSelectElement;
  gainDesignField: HTMLElement;
  ctrl: HTMLElement;                 // the prominent controller fields
  ctrlMore: HTMLElement;             // the others, under "Other parameters"
  more: HTMLDetailsElement;
  designPreview: HTMLElement;        // the gains and poles of a designed law
  // 3 · Reference, 4 · Timing
  reftype: HTMLSelectElement;
  ref: HTMLElement;
  time: HTMLElement;
  /** The form's message box, just above the Run button (where the student looks after
   * pressing it): the summary of the fields that need a fix, the server's refusal. The sections'
   * own boxes (.group-err) take the issues that name them. */
  formError: HTMLElement;
  run: HTMLButtonElement;
  doc: HTMLPreElement;               // the experiment document preview
  designViews: HTMLDetailsElement;   // the design views (design-views.ts), below the live run
  // the live run
  status: HTMLElement;
  counts: HTMLElement;
  win: HTMLSelectElement;
  follow: HTMLButtonElement;
  pause: HTMLButtonElement;
  stop: HTMLButtonElement;
  plots: HTMLElement;
  changes: HTMLElement;
  changeRef: HTMLFormElement;
  changeGains: HTMLFormElement;
  cr: HTMLElement;                   // the setpoint field
  cg: HTMLElement;                   // the gain fields
  changeError: HTMLElement;
  log: HTMLOListElement;
  metrics: HTMLElement;
  metricsBody: HTMLElement;
}

/** Fills `root` with the bench and returns its elements. */
export function renderBench(root: HTMLElement): BenchElements {
  root.innerHTML = `
      <form class="setup" novalidate aria-label="Experiment setup">
        <fieldset class="rig"><legend>1 · Rig</legend>
          <div class="preset-choice" role="radiogroup" aria-label="Simulated rig"></div>
          <div class="rig-where" aria-label="Physical rigs"></div>
          <div class="rig-body"><div class="schematic"></div>
            <details class="plant-params"><summary>Plant parameters (true plant; change to model error)</summary><div class="plant-fields grid2"></div></details>
          </div>
          <div class="form-error group-err" data-path-group="plant" role="alert"></div>
        </fieldset>
        <fieldset class="ctrl"><legend>2 · Controller</legend>
          <div class="field"><label for="design">Controller</label><select id="design" name="design"></select>
          <div class="hint design-src"></div></div>
          <div class="field gain-design-field" hidden><label for="gain-design">Gain design</label><select id="gain-design" name="gain-design"></select></div>
          <div class="ctrl-fields grid2"></div>
          <details class="more-params"><summary>Other parameters (defaults; output limits)</summary><div class="ctrl-more grid2"></div></details>
          <div class="design-preview hint" aria-live="polite" data-testid="design-preview"></div>
          <div class="form-error group-err" data-path-group="controller" role="alert"></div>
        </fieldset>
        <fieldset class="ref"><legend>3 · Reference</legend>
          <div class="field"><label for="reftype">Reference type</label><select id="reftype" name="reftype">${REF_TYPES.map((t) => `<option>${t}</option>`).join('')}</select></div>
          <div class="ref-fields grid2"></div>
          <div class="form-error group-err" data-path-group="reference" role="alert"></div>
        </fieldset>
        <fieldset class="timing"><legend>4 · Timing and start</legend><div class="time-fields grid2"></div></fieldset>
        <div class="form-error run-error" role="alert"></div>
        <div class="actions"><button type="submit" class="primary" id="run-btn">Run experiment</button>
          <details class="doc-preview"><summary>Experiment document</summary><pre></pre></details></div>
      </form>
      <section class="live" aria-label="Live run">
        <div class="toolbar">
          <span class="status" id="run-status" aria-live="polite">Set up an experiment and run it.</span>
          <span class="counts" id="run-counts"></span>
          <span class="spacer"></span>
          <label for="win">Window</label>
          <select id="win"><option value="2">2 s</option><option value="5">5 s</option><option value="10" selected>10 s</option><option value="30">30 s</option><option value="60">60 s</option></select>
          <button type="button" id="follow-btn" disabled aria-pressed="false">Pause view</button>
          <button type="button" id="pause-btn" disabled>Pause run</button>
          <button type="button" id="stop-btn" class="danger" disabled>Stop</button>
        </div>
        <p class="hint view-hint">Drag across a plot to zoom in time (the run goes on); double-click to follow live again.</p>
        <div class="plots" id="live-plots" data-samples-received="0"><div class="empty">No run yet.</div></div>
        <div class="below">
          <section class="changes" aria-label="Live changes" hidden>
            <h3>Change while it runs</h3>
            <form class="change-ref" novalidate><div class="cr-fields"></div><button type="submit">Apply setpoint</button></form>
            <form class="change-gains" novalidate><div class="cg-fields grid2"></div><button type="submit">Apply gains</button></form>
            <div class="change-error form-error" role="alert"></div>
            <ol class="event-log" aria-label="Events"></ol>
          </section>
          <section class="metrics" aria-label="Metrics" hidden><h3>Metrics</h3><div class="metrics-body"></div></section>
        </div>
        <details class="design-views" data-testid="design-views"><summary>Design views: Bode and margins, poles and zeros, predicted run, root locus</summary></details>
      </section>`;

  const form = find(root, 'form.setup', HTMLFormElement);
  return {
    form,
    presets: find(root, '.preset-choice', HTMLElement),
    rigWhere: find(root, '.rig-where', HTMLElement),
    schematic: find(root, '.schematic', HTMLElement),
    plant: find(root, '.plant-fields', HTMLElement),
    design: byId('design', HTMLSelectElement, root),
    designSrc: find(root, '.design-src', HTMLElement),
    gainDesign: byId('gain-design', HTMLSelectElement, root),
    gainDesignField: find(root, '.gain-design-field', HTMLElement),
    ctrl: find(root, '.ctrl-fields', HTMLElement),
    ctrlMore: find(root, '.ctrl-more', HTMLElement),
    more: find(root, '.more-params', HTMLDetailsElement),
    designPreview: find(root, '.design-preview', HTMLElement),
    reftype: byId('reftype', HTMLSelectElement, root),
    ref: find(root, '.ref-fields', HTMLElement),
    time: find(root, '.time-fields', HTMLElement),
    formError: find(form, '.run-error', HTMLElement),
    run: byId('run-btn', HTMLButtonElement, root),
    doc: find(root, '.doc-preview pre', HTMLPreElement),
    designViews: find(root, 'details.design-views', HTMLDetailsElement),
    status: byId('run-status', HTMLElement, root),
    counts: byId('run-counts', HTMLElement, root),
    win: byId('win', HTMLSelectElement, root),
    follow: byId('follow-btn', HTMLButtonElement, root),
    pause: byId('pause-btn', HTMLButtonElement, root),
    stop: byId('stop-btn', HTMLButtonElement, root),
    plots: byId('live-plots', HTMLElement, root),
    changes: find(root, '.changes', HTMLElement),
    changeRef: find(root, 'form.change-ref', HTMLFormElement),
    changeGains: find(root, 'form.change-gains', HTMLFormElement),
    cr: find(root, '.cr-fields', HTMLElement),
    cg: find(root, '.cg-fields', HTMLElement),
    changeError: find(root, '.change-error', HTMLElement),
    log: find(root, '.event-log', HTMLOListElement),
    metrics: find(root, '.metrics', HTMLElement),
    metricsBody: find(root, '.metrics-body', HTMLElement),
  };
}
