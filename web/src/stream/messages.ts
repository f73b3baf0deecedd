// The text messages of a session's WebSocket (docs/streaming.md, "Messages from the server",
// items 1 and 3, and the answer to a client's "ping").
import type { Change, SessionState } from '../session';

/** The first message: the run's columns and timing, and where this viewer's frames begin. */
export interface Hello {
  type: 'hello';
  session: string;
  run_id: number;
  state: SessionState;
  columns: string[];           // the trace columns, in the order of every row
  sample_time_s: number;
  samples_total: number;
  next_sample: number;         // this viewer's first frame starts here
  output_min: number;          // the range of the command that is applied
  output_max: number;
  rig_command_min?: number;    // a physical rig's own range
  rig_command_max?: number;
  frame_format: 'MLF1';
}

export type StreamEventKind = 'started' | 'paused' | 'resumed' | 'changed' | 'change_refused' | 'contact' | 'saturation' | 'stopped';

/** One event of a run, sent just before the frame that holds its sample. */
export interface StreamEvent {
  event: StreamEventKind;
  sample: number;
  t_s: number;
  change?: Change;                              // changed
  contact_events?: number;                      // contact: the count so far
  outcome?: SessionState;                       // stopped: completed, stopped, fault
  reason?: string;                              // stopped
  metrics?: Record<string, number | null>;      // stopped
  change_seq?: number;                          // change_refused: the number its answer gave
  error?: string;                               // change_refused: why the rig's station refused it
}

export interface EventsMessage { type: 'events'; events: StreamEvent[] }
export interface Pong { type: 'pong' }

export type TextMessage = Hello | EventsMessage | Pong;

/** A text message as the server sends it (JSON; throws on anything else). */
export function parseTextMessage(text: string): TextMessage {
  return JSON.parse(text) as TextMessage;
}
