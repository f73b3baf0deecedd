// Where an experiment runs: the simulated twin, or one of the server's physical rigs of the same
// preset (GET /api/rigs, docs/rig.md). A physical rig is shared: the panel shows its state
// (online, busy, offline, out of service), lets the student join its queue and shows the
// position and the estimated wait; the run goes to the rig only while the student holds its slot.
// Instructors also see the queue and can end a slot or take the rig out of service.
import { api, ApiError } from './api';
import { el } from './format';

export interface Rig {
  id: string;                // rig@station for a rig station's rig (docs/rig-station.md)
  station: string | null;    // its rig station, null for the server's own rigs
  preset: string;
  description: string;
  state: 'offline' | 'online' | 'busy' | 'out_of_service';
  reason: string;
  in_service: boolean;
  firmware: string | null;
  sample_time_s: number | null;
  slot_s: number;
  gating: boolean;
  holder: string | null;
  you_hold: boolean;
  slot_remaining_s: number;
  queue_length: number;
  position: number;          // 0: you hold the slot, 1..: waiting, -1: not in the queue
  estimated_wait_s: number;  // -1 when not in the queue
  session_id: string | null;
  queue?: string[];          // instructors only: the waiting users in order
}

function clock(s: number): string {
  const m = Math.floor(s / 60);
  const r = Math.floor(s % 60);
  return `${m}:${String(r).padStart(2, '0')}`;
}

export function rigStateText(r: Rig): string {
  if (!r.in_service) return 'out of service';
  if (r.state === 'offline') return `offline${r.reason ? ` (${r.reason})` : ''}`;
  if (r.position === 0) return `your slot: ${clock(r.slot_remaining_s)} left`;
  if (r.position > 0) return `in the queue: position ${r.position} of ${r.queue_length}, about ${clock(r.estimated_wait_s)} to wait`;
  if (r.holder || r.state === 'busy') return `busy${r.queue_length ? `, ${r.queue_length} waiting` : ''}`;
  return 'online, free';
}

export class RigPanel {
  private root: HTMLElement;
  private preset = '';
  private rigs: Rig[] = [];
  private chosen = '';          // '' = the simulated twin
  private timer: number | undefined;
  private polling = false;        // a GET /api/rigs is on its way
  private staff: boolean;
  onChange?: () => void;

  constructor(root: HTMLElement, staff: boolean) {
    this.root = root;
    this.staff = staff;
    this.root.hidden = true;
    void this.refresh();
    this.timer = window.setInterval(() => void this.refresh(), 2000);
  }

  destroy() { window.clearInterval(this.timer); }

  setPreset(preset: string) {
    this.preset = preset;
    if (this.chosen && !this.rigs.some((r) => r.id === this.chosen && r.preset === preset)) this.chosen = '';
    this.render();
  }

  /** The rig id a run must go to ('' for the twin), or an error text when the chosen rig is not yours now. */
  target(): { rig: string } | { error: string } {
    if (!this.chosen) return { rig: '' };
    const r = this.rigs.find((x) => x.id === this.chosen);
    if (!r) return { error: `The rig ${this.chosen} is no longer declared on the server.` };
    if (r.position !== 0) return { error: `Rig ${r.id}: ${rigStateText(r)}. Ask for the rig and wait for your slot, or run on the simulated twin.` };
    if (r.state === 'offline') return { error: `Rig ${r.id} is offline: it cannot run now.` };
    return { rig: r.id };
  }

  async refresh(force = false) {
    // One poll at a time: a slow answer (a lab server of the cluster not answering) is not asked
    // again every 2 s on top of itself. After an action of the user's it is asked at once.
    if (this.polling && !force) return;
    this.polling = true;
    try {
      const res = await api<{ rigs: Rig[] }>('GET', '/api/rigs');
      this.rigs = res.rigs;
    } catch {
      return;   // keep the last state; the next poll tries again
    } finally {
      this.polling = false;
    }
    this.render();
  }

  private async act(method: string, url: string, body?: unknown) {
    const err = this.root.querySelector('.rig-error') as HTMLElement | null;
    try {
      await api(method, url, body);
      if (err) err.textContent = '';
    } catch (e) {
      if (err) err.textContent = e instanceof ApiError ? e.message : String(e);
    }
    await this.refresh(true);
  }

  private render() {
    const mine = this.rigs.filter((r) => r.preset === this.preset);
    this.root.hidden = mine.length === 0;
    if (!mine.length) { this.root.replaceChildren(); return; }
    const group = el('div', { class: 'where', role: 'radiogroup', 'aria-label': 'Where to run' });
    const option = (value: string, label: string, state?: string) => {
      const id = `where-${value || 'twin'}`;
      const lab = el('label', { class: 'where-option', for: id });
      const input = el('input', { type: 'radio', name: 'where', id, value });
      input.checked = this.chosen === value;
      input.addEventListener('change', () => { if (input.checked) { this.chosen = value; this.render(); this.onChange?.(); } });
      lab.append(input, el('span', {}, label));
      if (state) lab.append(el('span', { class: 'rig-state', 'data-rig': value }, state));
      group.append(lab);
    };
    option('', 'Simulated twin');
    for (const r of mine) option(r.id, `Physical rig ${r.id}${r.description ? ` — ${r.description}` : ''}`, rigStateText(r));
    const parts: HTMLElement[] = [el('div', { class: 'hint' }, 'Where to run'), group];
    const r = mine.find((x) => x.id === this.chosen);
    if (r) {
      const box = el('div', { class: 'rig-box', 'data-testid': 'rig-status', 'data-position': String(r.position), 'data-state': r.state });
      box.append(el('div', {}, `Rig ${r.id} (${r.firmware ? `firmware ${r.firmware}, ` : ''}${r.sample_time_s ? `${r.sample_time_s * 1000} ms samples, ` : ''}slots of ${clock(r.slot_s)}${r.gating ? ', needs a completed run of the same experiment on the twin without contacts first' : ''}): ${rigStateText(r)}`));
      const buttons = el('div', { class: 'rig-actions' });
      if (r.in_service && r.position < 0) {
        const b = el('button', { type: 'button', id: 'rig-join' }, 'Ask for the rig');
        b.addEventListener('click', () => void this.act('POST', `/api/rigs/${r.id}/queue`));
        buttons.append(b);
      } else if (r.position >= 0) {
        const b = el('button', { type: 'button', id: 'rig-leave' }, r.position === 0 ? 'Give up my slot' : 'Leave the queue');
        b.addEventListener('click', () => void this.act('DELETE', `/api/rigs/${r.id}/queue`));
        buttons.append(b);
      }
      if (this.staff) {
        if (r.holder) {
          const b = el('button', { type: 'button', class: 'danger', id: 'rig-end-slot' }, `End ${r.holder}'s slot`);
          b.addEventListener('click', () => void this.act('POST', `/api/rigs/${r.id}/end-slot`));
          buttons.append(b);
        }
        const s = el('button', { type: 'button', id: 'rig-service' }, r.in_service ? 'Take out of service' : 'Return to service');
        s.addEventListener('click', () => void this.act('POST', `/api/rigs/${r.id}/service`, { in_service: !r.in_service }));
        buttons.append(s);
        if (r.queue && r.queue.length) box.append(el('div', { class: 'hint' }, `Waiting: ${r.queue.join(', ')}`));
      }
      box.append(buttons, el('div', { class: 'rig-error form-error', role: 'alert' }));
      parts.push(box);
    }
    this.root.replaceChildren(...parts);
  }
}
