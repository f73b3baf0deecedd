// The live run's events: their labels (on the plots' markers) and the event log, newest first.
import { changeLabel } from '../describe';
import { el, esc } from '../format';
import type { StreamEvent } from '../stream/messages';

const MAX_LOGGED = 200;

/** The events marked on the plots, and their labels there. */
export function markerLabel(ev: StreamEvent): string | null {
  if (ev.event === 'changed') return changeLabel(ev.change);
  if (ev.event === 'contact') return 'contact';
  if (ev.event === 'saturation') return 'saturated';
  return null;
}

/** Puts `ev` (at `t` s) at the top of the log. */
export function logEvent(log: HTMLOListElement, ev: StreamEvent, t: number) {
  const li = el('li', { class: `ev-${ev.event}` });
  const detail = ev.event === 'changed' ? esc(changeLabel(ev.change))
    : ev.event === 'stopped' ? esc(`${ev.outcome ?? ''} ${ev.reason ?? ''}`)
      : ev.event === 'change_refused' ? esc(`the rig's station refused the change: ${ev.error ?? ''}`)
      : ev.event === 'contact' && ev.contact_events !== undefined ? `#${ev.contact_events}` : '';
  li.innerHTML = `<span class="t">${t.toFixed(3)} s</span> <b>${esc(ev.event)}</b> ${detail}`;
  log.prepend(li);
  while (log.children.length > MAX_LOGGED) log.lastElementChild?.remove();
}
