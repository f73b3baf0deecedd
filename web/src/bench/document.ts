// The experiment document (docs/experiment.md) the bench's fields describe: the preset, the
// controller (from_paper plus what differs from the paper design or the defaults), the reference
// and the timing; each field's value goes to its data-path.
import type { ControllerType, Design, Preset } from '../api';
import type { ExperimentDocument } from '../experiment';
import type { Field } from '../fields';
import { setPath } from '../json-path';
import { parseSteps } from '../reference';

/** What the document is made of: the setup form's choices and fields. */
export interface DocumentSource {
  preset: Preset;
  ctype: ControllerType;
  paper: Design | null;       // the paper design the controller names (from_paper), or null
  refType: string;
  plantFields: Field[];
  ctrlFields: Field[];
  refFields: Field[];
  timeFields: Field[];
}

/** The document, or null with the fields that do not parse (each marked when `mark`). */
export function readDocument(src: DocumentSource, mark: boolean): { doc: ExperimentDocument | null; bad: Field[] } {
  const bad: Field[] = [];
  const paper = src.paper;
  // the required fields (duration_s among the timing fields) are set below, or listed in `bad`
  const doc = { plant: { preset: src.preset.preset }, controller: { type: src.ctype.type }, reference: { type: src.refType } } as ExperimentDocument;
  if (paper) doc.controller.from_paper = paper.name;
  const parse = (f: Field): { ok: true; v: unknown } | { ok: false } => {
    try { return { ok: true, v: f.parse() }; } catch (e) { bad.push(f); if (mark) f.setError((e as Error).message); return { ok: false }; }
  };
  for (const f of src.plantFields) {
    const r = parse(f);
    if (!r.ok) continue;
    const spec = src.preset.parameters.find((p) => `plant.parameters.${p.name}` === f.spec.path);
    if (r.v === undefined || (spec && r.v === spec.value)) continue;
    setPath(doc, f.spec.path, r.v);
  }
  for (const f of src.ctrlFields) {
    const r = parse(f);
    if (!r.ok || r.v === undefined) continue;
    // sent when it differs from what the server would take: the paper's value, else the default
    const k = f.spec.path.slice('controller.parameters.'.length);
    const base = paper && k in paper.parameters ? paper.parameters[k] : src.ctype.parameters.find((p) => p.name === k)?.default;
    if (JSON.stringify(r.v) !== JSON.stringify(base)) setPath(doc, f.spec.path, r.v);
  }
  for (const f of [...src.refFields, ...src.timeFields]) {
    const r = parse(f);
    if (!r.ok || r.v === undefined) continue;
    setPath(doc, f.spec.path, f.spec.path === 'reference.steps' ? parseSteps(String(r.v)) : r.v);
  }
  return { doc: bad.length ? null : doc, bad };
}
