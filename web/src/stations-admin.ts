// The admin page's rig stations (docs/rig-station.md): the machines beside the rigs at a lab
// site. Register one (its token is shown this once: the station's machine needs it; the lab keeps
// only its hash), see each one's state, revoke one. GET/POST /api/admin/stations,
// DELETE /api/admin/stations/{id}.
import { api, ApiError } from './api';
import { find } from './dom';
import { el, esc } from './format';
import { when } from './grades';

interface RigStation {
  id: number; name: string; created_at_ms: number; revoked_at_ms: number | null; last_seen_at_ms: number | null;
  state: 'online' | 'offline' | 'never_connected' | 'revoked' | string; token?: string;
  // online: its link
  software?: string; protocol?: number; rigs?: { id: string; preset: string }[]; rtt_ms?: number | null; connected_at_ms?: number;
  // offline: why its last link ended
  reason?: string | null; disconnected_at_ms?: number | null;
}

const STATE: Record<string, string> = {
  online: 'online', offline: 'offline', never_connected: 'never connected', revoked: 'revoked',
};

function linkText(s: RigStation): string {
  if (s.state === 'online') {
    const rigs = s.rigs?.length ? s.rigs.map((r) => `${r.id} (${r.preset})`).join(', ') : 'no rigs';
    return `maglev-lab ${s.software ?? '?'}, protocol ${s.protocol ?? '?'} · ${rigs} · round trip ${s.rtt_ms == null ? '…' : `${s.rtt_ms.toFixed(1)} ms`}`;
  }
  if (s.state === 'offline') return `${s.reason ?? 'the link ended'}${s.disconnected_at_ms ? ` (${when(s.disconnected_at_ms)})` : ''}`;
  return '';
}

export class StationsAdmin {
  private readonly els: { list: HTMLElement; error: HTMLElement; form: HTMLFormElement; name: HTMLInputElement; formError: HTMLElement; token: HTMLElement };

  constructor(root: HTMLElement) {
    root.innerHTML = `
      <section class="card adm-stations" aria-labelledby="adm-stations-h">
        <h2 id="adm-stations-h">Rig stations</h2>
        <p class="hint">The machines beside the rigs at a lab site, each with a name (the first part of its rigs' addresses) and a token it signs in with. The token is shown once, when the station is registered; a revoked token stops working at once.</p>
        <div class="form-error st-error" role="alert"></div>
        <div class="table-wrap"><table class="runs stlist" aria-label="Rig stations"><thead><tr>
          <th scope="col">name</th><th scope="col">state</th><th scope="col">link</th><th scope="col">registered</th><th scope="col">last link</th><th scope="col"><span class="sr-only">actions</span></th></tr></thead>
          <tbody><tr><td colspan="6" class="empty">Loading…</td></tr></tbody></table></div>
        <p class="hint">A station runs <code>maglev-lab rig-station --server wss://… --token-file …</code> (docs/rig-station.md). <button type="button" class="st-refresh">Refresh</button></p>
        <form class="st-form" novalidate aria-label="Register a rig station">
          <div class="field"><label for="st-name">New station <span class="unit">(a-z, 0-9 and -, e.g. etse-room-101)</span></label>
            <input id="st-name" name="name" autocomplete="off" spellcheck="false" aria-describedby="st-form-error"></div>
          <button type="submit">Register the station</button>
          <div class="form-error" id="st-form-error" role="alert"></div>
        </form>
        <div class="st-token" role="status"></div>
      </section>`;
    this.els = {
      list: find(root, '.stlist tbody', HTMLElement), error: find(root, '.st-error', HTMLElement), form: find(root, 'form.st-form', HTMLFormElement),
      name: find(root, '#st-name', HTMLInputElement), formError: find(root, '#st-form-error', HTMLElement), token: find(root, '.st-token', HTMLElement),
    };
    this.els.form.addEventListener('submit', (e) => { e.preventDefault(); void this.register(); });
    find(root, '.st-refresh', HTMLButtonElement).addEventListener('click', () => void this.load());
  }

  async load() {
    let stations: RigStation[];
    try {
      stations = (await api<{ stations: RigStation[] }>('GET', '/api/admin/stations')).stations;
    } catch (e) {
      this.els.error.textContent = `Could not load the stations: ${(e as Error).message}`;
      return;
    }
    this.els.error.textContent = '';
    const tb = this.els.list;
    tb.replaceChildren();
    if (!stations.length) tb.innerHTML = '<tr><td colspan="6" class="empty">No station registered yet.</td></tr>';
    for (const s of stations) {
      const tr = el('tr');
      tr.dataset.stationId = String(s.id);
      tr.innerHTML = `<td><code>${esc(s.name)}</code></td><td class="st ${esc(s.state)}">${esc(STATE[s.state] ?? s.state)}</td>
        <td class="st-link">${esc(linkText(s))}</td><td>${esc(when(s.created_at_ms))}</td><td>${s.last_seen_at_ms ? esc(when(s.last_seen_at_ms)) : 'never'}</td><td></td>`;
      if (!s.revoked_at_ms) {
        const b = el('button', { type: 'button', class: 'danger' }, 'Revoke');
        b.setAttribute('aria-label', `Revoke the station ${s.name}`);
        b.addEventListener('click', () => void this.revoke(s));
        tr.lastElementChild!.append(b);
      }
      tb.append(tr);
    }
  }

  private async register() {
    const name = this.els.name.value.trim();
    this.els.formError.textContent = '';
    this.els.token.replaceChildren();
    if (!name) { this.els.formError.textContent = 'Give the station a name.'; this.els.name.focus(); return; }
    let s: RigStation;
    try {
      s = await api<RigStation>('POST', '/api/admin/stations', { name });
    } catch (e) {
      this.els.formError.textContent = e instanceof ApiError && e.status === 409
        ? `A station named ${name} exists already (names are never reused).` : `Not registered: ${(e as Error).message}`;
      this.els.name.focus();
      return;
    }
    this.els.name.value = '';
    this.els.token.innerHTML = `<p class="note ok">Station <code>${esc(s.name)}</code> registered. Its token, shown this once: give it to the station's machine.</p>
      <input class="token-value" readonly aria-label="The token of ${esc(s.name)}" value="${esc(s.token ?? '')}">`;
    find(this.els.token, '.token-value', HTMLInputElement).select();
    await this.load();
  }

  private async revoke(s: RigStation) {
    if (!confirm(`Revoke the station ${s.name}? Its token stops working at once; the name is not given out again.`)) return;
    try {
      await api('DELETE', `/api/admin/stations/${s.id}`);
    } catch (e) {
      this.els.error.textContent = `Not revoked: ${(e as Error).message}`;
      return;
    }
    await this.load();
  }
}
