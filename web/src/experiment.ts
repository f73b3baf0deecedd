// The experiment document (docs/experiment.md): what the bench sends to POST /api/sessions, what
// a run keeps (GET /api/runs/{id} `document`) and what an assignment's controller is made of.

/** The true plant. */
export interface PlantSpec {
  preset: string;                          // cauca-lowcost, ecp-730, quanser-maglev
  parameters?: Record<string, number>;     // overrides of the preset's parameters, by name
  seed?: number;                           // integer ≥ 0: noise and random variations
  variations?: Record<string, number>;     // name → spread in [0, 0.5]
  initial_state?: { gap_m?: number; velocity_m_per_s?: number; coil_current_A?: number };
}

/** The control law (docs/controllers.md lists each type's parameters). */
export interface ControllerSpec {
  type: string;
  from_paper?: string;                     // a named design of the preset: the base of `parameters`
  /** Numbers, vectors, matrices, poles or a profile, per the type's parameter table. */
  parameters?: Record<string, unknown>;
  model?: Record<string, number>;          // the nominal model's overrides
}

export interface Step { time_s: number; value_m: number }

/** r(t) for the gap, in m and s: `type` (constant, steps, sine, square, trapezoid, ramp, chirp,
 * prbs) and that type's fields; those marked * in docs/experiment.md default to the operating gap. */
export interface Reference {
  type: string;
  value_m?: number;                                  // constant
  initial_m?: number; steps?: Step[];                // steps
  offset_m?: number; amplitude_m?: number;           // sine, square, trapezoid, chirp, prbs (offset also ramp)
  period_s?: number; phase_rad?: number; duty?: number;
  start_s?: number; rise_s?: number; hold_s?: number; fall_s?: number;
  slope_m_per_s?: number; end_s?: number;            // ramp
  f0_Hz?: number; f1_Hz?: number; duration_s?: number; method?: 'linear' | 'logarithmic';   // chirp
  bit_period_s?: number; order?: number; seed?: number;                                      // prbs
}

export interface MetricsWindow { start_s?: number; end_s?: number }

export interface ExperimentDocument {
  name?: string;
  description?: string;
  plant: PlantSpec;
  controller: ControllerSpec;
  reference: Reference;
  sample_time_s?: number;                  // default: the preset's
  duration_s: number;
  metrics_window?: MetricsWindow;
}
