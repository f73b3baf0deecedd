// The WebSocket client of a session's stream (GET /api/sessions/{id}/stream, docs/streaming.md):
// the hello, the event messages and the binary sample frames, decoded, to the caller's handlers.
// Viewers only watch: starting, pausing and changing a run go through the REST API.
import { decodeFrame, type Frame } from './frames';
import { parseTextMessage, type Hello, type StreamEvent } from './messages';

export interface StreamHandlers {
  hello(h: Hello): void;
  event(ev: StreamEvent): void;
  frame(f: Frame): void;       // well-formed MLF1 frames only
  closed(): void;
  error(): void;
}

/** The stream's URL on this page's origin (ws: or wss: as the page). */
export function streamUrl(sessionId: string): string {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return `${proto}//${location.host}/api/sessions/${sessionId}/stream`;
}

export class StreamClient {
  private readonly ws: WebSocket;

  constructor(sessionId: string, on: StreamHandlers) {
    const ws = new WebSocket(streamUrl(sessionId));
    ws.binaryType = 'arraybuffer';
    ws.onmessage = (m) => {
      if (typeof m.data === 'string') {
        const msg = parseTextMessage(m.data);
        if (msg.type === 'hello') on.hello(msg);
        else if (msg.type === 'events') for (const ev of msg.events) on.event(ev);
      } else if (m.data instanceof ArrayBuffer) {   // binaryType 'arraybuffer': every binary message
        const f = decodeFrame(m.data);
        if (f) on.frame(f);
      }
    };
    ws.onclose = () => on.closed();
    ws.onerror = () => on.error();
    this.ws = ws;
  }

  close() {
    this.ws.close();
  }
}
