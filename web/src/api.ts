// Thin fetch wrapper: relative URLs, the HttpOnly session cookie (same-origin), JSON errors;
// and the shapes of the server's answers that the pages read (server/openapi.json).
import type { ExperimentDocument } from './experiment';
import type { Change } from './session';

export interface Issue { path: string; value?: unknown; message: string }

export class ApiError extends Error {
  status: number;
  issues: Issue[];
  constructor(status: number, message: string, issues: Issue[] = []) {
    super(message);
    this.status = status;
    this.issues = issues;
  }
}

/** The answer of `method url` (JSON, typed `T` by the caller), or throws an ApiError. */
export async function api<T = unknown>(method: string, url: string, body?: unknown): Promise<T> {
  const init: RequestInit = { method, credentials: 'same-origin', headers: {} };
  // The server carries out a state-changing request only when it says application/json (its
  // CSRF defence, docs/security.md), with or without a body.
  if (body !== undefined || (method !== 'GET' && method !== 'HEAD')) {
    (init.headers as Record<string, string>)['Content-Type'] = 'application/json';
  }
  if (body !== undefined) init.body = JSON.stringify(body);
  let res: Response;
  try {
    res = await fetch(url, init);
  } catch (e) {
    throw new ApiError(0, 'the server cannot be reached');
  }
  const text = await res.text();
  let data: unknown = null;
  if (text) {
    try { data = JSON.parse(text); } catch { data = text; }
  }
  if (!res.ok) {
    const err = data && typeof data === 'object' ? (data as { error?: unknown; issues?: unknown }) : null;
    const msg = err && typeof err.error === 'string' ? err.error : `${res.status} ${res.statusText}`;
    const issues = err && Array.isArray(err.issues) ? (err.issues as Issue[]) : [];
    throw new ApiError(res.status, msg, issues);
  }
  return data as T;
}

export interface User {
  id: number; username: string; role: string;
  /** the name the user's LMS gave (LTI), or null */
  display_name?: string | null;
  /** an instructor or assistant of some course (an LTI launch can make a student account one) */
  teaches?: boolean;
}

export interface ParamSpec { name: string; value: number; unit: string; min: number; max: number; description: string }
export interface SimParamSpec { name: string; min: number; max: number; description: string }
export interface Design { type: string; name: string; parameters: Record<string, unknown>; source?: string }
/** One controller parameter as the server's parser reads it (control/config controller_schema.h). */
export interface ControllerParam {
  name: string;
  kind: 'number' | 'choice' | 'vector' | 'matrix' | 'poles' | 'reference';
  required: boolean;
  description: string;
  unit?: string;
  min?: number;
  max?: number;
  min_exclusive?: boolean;
  max_exclusive?: boolean;
  choices?: string[];
  length?: number;
  default?: unknown;
  design?: string;   // the gain design it belongs to: lqr, place, gains
  below?: string;    // must be below this other parameter
}
export interface ControllerType {
  type: string;
  label: string;
  description: string;
  presets: string[];
  valid: boolean;
  designs: string[];
  parameters: ControllerParam[];
  suggested: Record<string, unknown>;
}
export interface Preset {
  preset: string;
  operating_gap_m: number;
  parameters: ParamSpec[];
  simulation_parameters: SimParamSpec[];
  designs: Design[];
  input: { min: number; max: number; unit: string };
  controllers: ControllerType[];
}
export interface PresetsResponse {
  presets: Preset[];
  min_sample_time_s: number;
  max_sample_time_s: number;
  max_session_s: number;
}

/** A run's outcome: running while its session lives, then how it ended (docs/storage.md). */
export type RunOutcome = 'running' | 'completed' | 'stopped' | 'aborted' | 'fault';

export interface RunSummary {
  id: number;
  owner?: string;
  preset: string;
  controller_type: string;
  rig?: string;
  outcome: RunOutcome;
  reason?: string;
  sample_time_s: number;
  samples_planned: number;
  samples_done: number;
  late_ticks?: number;
  started_at_ms: number;
  ended_at_ms?: number;
  metrics?: Record<string, number | null>;
}
export interface RunDetail extends RunSummary {
  document: ExperimentDocument;   // as run: the defaults explicit
  columns: string[];
  changes: { sample: number; at_ms?: number; change: Change }[];
}
export interface Trace { rows: number; columns: string[]; data: Record<string, number[]> }

// ---------- LTI 1.3 (docs/lti.md): the admin page and the LMS parts of the course page ----------

/** The user's role in one course (GET /api/courses: my_role). */
export type CourseRole = 'instructor' | 'assistant' | 'student';
/** The LMS course a lab course is linked to (GET /api/courses: lms, or null). */
export interface LmsLink { title: string; roster_sync: boolean; grade_sync: boolean }
/** POST /api/courses/{id}/roster/sync. */
export interface RosterSync {
  pages: number; members: number; enrolled: number; already_enrolled: number; staff: number; dropped: number;
  dropped_users: string[]; course?: unknown;
}
/** One score's delivery to the LMS (GET /api/assignments/{id}/scores). */
export interface ScoreDelivery {
  id: number; student_id: number; student: string;
  score: { scoreGiven?: number; scoreMaximum?: number; activityProgress?: string; gradingProgress?: string; timestamp?: string; comment?: string; userId?: string };
  state: 'pending' | 'sent' | 'failed'; attempts: number; created_at_ms: number;
  sent_at_ms: number | null; next_attempt_at_ms: number | null; last_error: string | null;
}
/** A registered LMS (GET /api/admin/lti/platforms). */
export interface LtiPlatform {
  id: number; name: string; issuer: string; client_id: string; auth_endpoint: string; token_endpoint: string; jwks_url: string;
  deployment_ids: string[]; created_at_ms: number;
}
/** What the admin pastes into the LMS (GET /api/admin/lti/configuration). */
export interface ToolConfiguration {
  tool_url: string; initiate_login_url: string; redirect_uris: string[]; public_jwks_url: string; deep_linking_url: string;
}
/** A JSON Web Key Set (GET /lti/jwks). */
export interface Jwks { keys: { kid: string; kty?: string; alg?: string; use?: string }[] }
/** POST /api/admin/lti/keys: the new key, published now, signing from signs_from_ms. */
export interface KeyRotation { kid: string; signs_from_ms: number; jwks: Jwks }
