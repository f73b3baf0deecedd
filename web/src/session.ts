// A live session as the server reports it (POST /api/sessions, GET /api/sessions/{id}: the
// Session schema of server/openapi.json) and the live changes it records (docs/server.md).
import type { ControllerSpec, Reference } from './experiment';

export type SessionState = 'created' | 'running' | 'paused' | 'completed' | 'stopped' | 'fault' | 'aborted';

export interface Session {
  id: string;
  run_id: number;
  state: SessionState;
  preset: string;
  controller_type: string;
  rig?: string;                  // a physical rig's id, or sim:<preset>
  sample_time_s: number;
  samples_done: number;
  samples_total: number;
  t_s: number;
  late_ticks: number;
  viewers: number;
  columns: string[];
  reference: Reference;          // the current reference, live changes included
  controller: ControllerSpec;    // the current controller, expanded, live changes included
  reason?: string;               // once ended
  stopping?: boolean;
  stop_at_sample?: number;
}

/** A live change as recorded in the run: {kind, reference} or {kind, controller}. Flat records
 * (the reference's or the parameters' fields beside `kind`) are read too. */
export interface Change {
  kind?: 'reference' | 'controller';
  reference?: Partial<Reference>;
  controller?: Partial<ControllerSpec>;
  type?: string;
  value_m?: number;
  parameters?: Record<string, unknown>;
  sample?: number;
  requested_at_sample?: number;
  pending?: boolean;
}

/** The body of POST /api/sessions/{id}/changes: one of a reference (merged into the current one;
 * a new type replaces it) or controller parameters (merged into the current ones). */
export type ChangeRequest =
  | { reference: Partial<Reference> }
  | { controller: { parameters: Record<string, number> } };
