// The lab bench: the setup form (rig, controller, reference, timing) with its previews, where to
// run (the twin or a physical rig, ../rigs.ts), and the run: live plots, live changes, events,
// metrics. One module per part:
//   layout.ts        the markup and its elements
//   form.ts          the setup form's fields and choices
//   document.ts      the experiment document the fields describe
//   preview.ts       that document and the designed gains and poles, as they are typed
//   design-views.ts  Bode and margins, pole–zero maps, predicted run, root locus (POST /api/design)
//   run.ts           the session and its stream (../stream/), start, pause, stop, the end's metrics
//   live-plots.ts    the stream's plots, counts and window/follow controls
//   live-changes.ts  setpoint and gain changes while it runs
//   event-log.ts     the run's events, logged and marked
import type { PresetsResponse } from '../api';
import type { ExperimentDocument } from '../experiment';
import { RigPanel } from '../rigs';
import { SetupForm } from './form';
import { renderBench } from './layout';
import { DesignViews } from './design-views';
import { Preview } from './preview';
import { RunControl } from './run';

export class Bench {
  private readonly form: SetupForm;
  private readonly preview: Preview;
  private readonly views: DesignViews;
  private readonly rigs: RigPanel;
  private readonly runs: RunControl;
  onRunEnded?: () => void;

  constructor(root: HTMLElement, presets: PresetsResponse, staff = false) {
    const els = renderBench(root);
    // the form's hooks run from selectPreset on, when every part exists
    this.form = new SetupForm(els, presets, {
      presetChosen: (name) => this.rigs.setPreset(name),
      changed: () => this.updatePreview(),
      lastK: () => this.preview.lastK,
    });
    this.preview = new Preview(els.doc, els.designPreview, this.form);
    this.views = new DesignViews(els.designViews);
    this.rigs = new RigPanel(els.rigWhere, staff);
    this.runs = new RunControl(els, this.form, this.rigs);
    this.runs.onEnded = () => this.onRunEnded?.();
    els.form.addEventListener('submit', (e) => { e.preventDefault(); void this.runs.run(); });
    els.form.addEventListener('input', () => this.updatePreview());
    this.form.selectPreset(presets.presets[0].preset);
  }

  /** The experiment document the form describes now (null while a field is invalid; nothing marked). */
  currentDocument(): ExperimentDocument | null {
    return this.form.document(false);
  }

  private updatePreview() {
    const doc = this.form.document(false);
    this.preview.update(doc);
    this.views.update(doc);
  }
}
