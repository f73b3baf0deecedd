// The administrator's page (issue 17, docs/lti.md): the LMSs registered as LTI 1.3 platforms
// (list, register, remove), the values to paste into an LMS when adding the lab to it, and the
// lab's signing keys (the key set the LMSs fetch, and rotation). Everything goes through the
// admin API (GET/POST /api/admin/lti/platforms, DELETE …/{id}, POST /api/admin/lti/keys,
// GET /api/admin/lti/configuration) and the public GET /lti/jwks.
import { api, ApiError, type Jwks, type KeyRotation, type LtiPlatform, type ToolConfiguration } from './api';
import { find } from './dom';
import { el, esc } from './format';
import { when } from './grades';
import { StationsAdmin } from './stations-admin';

/** The registration form's fields, in the order of the form, with the server's names. */
const FIELDS: { name: keyof Omit<LtiPlatform, 'id' | 'created_at_ms'>; label: string; hint: string; placeholder: string; wide?: boolean }[] = [
  { name: 'name', label: 'Name', hint: 'for you: how this page lists it', placeholder: 'e.g. Moodle of ETSE' },
  { name: 'issuer', label: 'Issuer (platform ID)', hint: 'the LMS’s URL as its tokens name it', placeholder: 'https://moodle.example.edu' },
  { name: 'client_id', label: 'Client ID', hint: 'the id the LMS gave the lab', placeholder: 'e.g. Abc123' },
  { name: 'deployment_ids', label: 'Deployment IDs', hint: 'one per line, or separated by commas', placeholder: 'e.g. 1' },
  { name: 'auth_endpoint', label: 'Authorization endpoint (OIDC authentication request URL)', hint: '', placeholder: 'https://moodle.example.edu/mod/lti/auth.php', wide: true },
  { name: 'token_endpoint', label: 'Token endpoint (access token URL)', hint: '', placeholder: 'https://moodle.example.edu/mod/lti/token.php', wide: true },
  { name: 'jwks_url', label: 'Key set URL (the LMS’s public JWKS)', hint: '', placeholder: 'https://moodle.example.edu/mod/lti/certs.php', wide: true },
];
const LABEL: Record<string, string> = Object.fromEntries(FIELDS.map((f) => [f.name, f.label]));

export class Admin {
  private root: HTMLElement;
  private readonly els: {
    list: HTMLElement; listError: HTMLElement; listNote: HTMLElement; form: HTMLFormElement; formError: HTMLElement; formNote: HTMLElement;
    config: HTMLElement; keys: HTMLElement; keyNote: HTMLElement; keyError: HTMLElement; rotate: HTMLButtonElement;
  };
  private newKid = '';
  private stations: StationsAdmin;

  constructor(root: HTMLElement) {
    this.root = root;
    root.innerHTML = `
      <div class="admin">
        <section class="card adm-platforms" aria-labelledby="adm-platforms-h">
          <div class="detail-head"><h2 id="adm-platforms-h">LMS platforms (LTI 1.3)</h2><button type="button" class="refresh">Refresh</button></div>
          <p class="hint">Each LMS whose users start the lab from a course link. Register one once, with the values the LMS shows after the lab is added to it as a tool (docs/lti.md).</p>
          <div class="form-error adm-list-error" role="alert"></div>
          <p class="note ok adm-list-note" role="status"></p>
          <div class="table-wrap"><table class="runs plist" aria-label="Registered platforms"><thead><tr>
            <th scope="col">name</th><th scope="col">issuer</th><th scope="col">client id</th><th scope="col">deployments</th><th scope="col">endpoints</th>
            <th scope="col">registered</th><th scope="col"><span class="sr-only">actions</span></th></tr></thead>
            <tbody><tr><td colspan="7" class="empty">Loading…</td></tr></tbody></table></div>
        </section>
        <section class="card adm-register" aria-labelledby="adm-register-h">
          <h2 id="adm-register-h">Register a platform</h2>
          <form class="lti-form" novalidate aria-labelledby="adm-register-h">
            <div class="grid2 lti-fields">${FIELDS.map((f) => `
              <div class="field${f.wide ? ' wide' : ''}" data-field="${f.name}"><label for="lti-${f.name}">${esc(f.label)}${f.hint ? ` <span class="unit">(${esc(f.hint)})</span>` : ''}</label>
                ${f.name === 'deployment_ids'
                  ? `<textarea id="lti-${f.name}" name="${f.name}" rows="2" spellcheck="false" placeholder="${esc(f.placeholder)}" aria-describedby="lti-${f.name}-err"></textarea>`
                  : `<input id="lti-${f.name}" name="${f.name}" autocomplete="off" spellcheck="false" placeholder="${esc(f.placeholder)}" aria-describedby="lti-${f.name}-err">`}
                <span class="err" id="lti-${f.name}-err"></span></div>`).join('')}
            </div>
            <p class="hint">Every URL must be https (the server's <code>lti_insecure_platform_hosts</code> lists hosts allowed over plain http, for a test LMS).</p>
            <div class="submit-row"><button type="submit" class="primary">Register the platform</button> <span class="note ok adm-form-note" role="status"></span></div>
            <div class="form-error adm-form-error" role="alert"></div>
          </form>
        </section>
        <section class="card adm-config" aria-labelledby="adm-config-h">
          <h2 id="adm-config-h">Values to paste into your LMS</h2>
          <p class="hint">What the LMS asks for when the lab is added to it as an LTI 1.3 tool (signature method RS256, public key type “keyset URL”).</p>
          <div class="config-rows"><p class="hint">Loading…</p></div>
        </section>
        <section class="card adm-keys" aria-labelledby="adm-keys-h">
          <h2 id="adm-keys-h">The lab's signing keys</h2>
          <p class="hint">The lab signs its requests to the LMSs (roster, grades) with these; the LMSs fetch them at the public key set URL. A rotation publishes a new key now and signs with it once the LMSs have had time to fetch it; the old key stays published.</p>
          <div class="key-list"><p class="hint">Loading…</p></div>
          <div class="submit-row"><button type="button" class="rotate-key">Rotate the signing key</button> <span class="note ok key-note" role="status"></span></div>
          <div class="form-error key-error" role="alert"></div>
        </section>
        <div class="adm-stations-slot"></div>
      </div>`;
    this.els = {
      list: find(root, '.plist tbody', HTMLElement), listError: find(root, '.adm-list-error', HTMLElement), listNote: find(root, '.adm-list-note', HTMLElement),
      form: find(root, 'form.lti-form', HTMLFormElement), formError: find(root, '.adm-form-error', HTMLElement), formNote: find(root, '.adm-form-note', HTMLElement),
      config: find(root, '.config-rows', HTMLElement), keys: find(root, '.key-list', HTMLElement), keyNote: find(root, '.key-note', HTMLElement),
      keyError: find(root, '.key-error', HTMLElement), rotate: find(root, '.rotate-key', HTMLButtonElement),
    };
    this.els.form.addEventListener('submit', (e) => { e.preventDefault(); void this.register(); });
    this.els.rotate.addEventListener('click', () => void this.rotateKey());
    find(root, '.adm-platforms .refresh', HTMLElement).addEventListener('click', () => void this.load());
    this.stations = new StationsAdmin(find(root, '.adm-stations-slot', HTMLElement));
  }

  /** The platforms, the configuration and the key set, afresh; what is typed in the form stays. */
  async load(): Promise<void> {
    await Promise.all([this.loadPlatforms(), this.loadConfiguration(), this.loadKeys(), this.stations.load()]);
  }

  // ---------- platforms ----------

  private async loadPlatforms() {
    const tb = this.els.list;
    let platforms: LtiPlatform[];
    try {
      platforms = (await api<{ platforms: LtiPlatform[] }>('GET', '/api/admin/lti/platforms')).platforms ?? [];
    } catch (e) {
      this.els.listError.textContent = `Could not load the platforms: ${(e as Error).message}`;
      return;
    }
    this.els.listError.textContent = '';
    tb.replaceChildren();
    if (!platforms.length) tb.append(Object.assign(el('tr'), { innerHTML: '<td colspan="7" class="empty">No platform registered yet: register one below.</td>' }));
    for (const p of platforms) {
      const tr = el('tr');
      tr.dataset.platformId = String(p.id);
      const deps = p.deployment_ids ?? [];
      tr.innerHTML = `<td><b>${esc(p.name)}</b></td><td class="url">${esc(p.issuer)}</td><td><code>${esc(p.client_id)}</code></td>
        <td class="deps">${deps.map((d) => `<code>${esc(d)}</code>`).join(' ')}</td>
        <td class="endpoints"><dl>
          <dt>authorization</dt><dd class="url">${esc(p.auth_endpoint)}</dd>
          <dt>token</dt><dd class="url">${esc(p.token_endpoint)}</dd>
          <dt>key set</dt><dd class="url">${esc(p.jwks_url)}</dd></dl></td>
        <td>${esc(when(p.created_at_ms))}</td><td class="acts"></td>`;
      const rm = el('button', { type: 'button', class: 'danger' }, 'Remove');
      rm.setAttribute('aria-label', `Remove the platform ${p.name}`);
      rm.addEventListener('click', () => void this.remove(p));
      find(tr, '.acts', HTMLElement).append(rm);
      tb.append(tr);
    }
  }

  private async remove(p: LtiPlatform) {
    if (!confirm(`Remove the platform “${p.name}” (${p.issuer}, client id ${p.client_id})? Its users can no longer start the lab from it until it is registered again.`)) return;
    this.els.listNote.textContent = '';
    try {
      await api('DELETE', `/api/admin/lti/platforms/${p.id}`);
    } catch (e) {
      this.els.listError.textContent = `Could not remove ${p.name}: ${(e as Error).message}`;
      return;
    }
    await this.loadPlatforms();
    this.els.listNote.textContent = `Removed ${p.name}.`;
  }

  private input(name: string): HTMLInputElement | HTMLTextAreaElement {
    const e = this.els.form.querySelector(`[name="${name}"]`);
    if (!(e instanceof HTMLInputElement || e instanceof HTMLTextAreaElement)) throw new Error(`the form has no field ${name}`);
    return e;
  }

  private clearFieldErrors() {
    for (const f of this.els.form.querySelectorAll<HTMLElement>('.field')) {
      f.classList.remove('invalid');
      find(f, '.err', HTMLElement).textContent = '';
      f.querySelector('input, textarea')?.removeAttribute('aria-invalid');
    }
  }

  private async register() {
    const form = this.els.form;
    this.els.formError.textContent = '';
    this.els.formNote.textContent = '';
    this.clearFieldErrors();
    const value = (n: string) => this.input(n).value.trim();
    const body = {
      name: value('name'), issuer: value('issuer'), client_id: value('client_id'),
      auth_endpoint: value('auth_endpoint'), token_endpoint: value('token_endpoint'), jwks_url: value('jwks_url'),
      deployment_ids: this.input('deployment_ids').value.split(/[\n,]+/).map((s) => s.trim()).filter(Boolean),
    };
    const button = find(form, 'button[type=submit]', HTMLButtonElement);
    button.disabled = true;
    let p: LtiPlatform;
    try {
      p = await api<LtiPlatform>('POST', '/api/admin/lti/platforms', body);
    } catch (e) {
      button.disabled = false;
      this.showRefusal(e as Error);
      return;
    }
    button.disabled = false;
    form.reset();
    await this.loadPlatforms();
    this.els.formNote.textContent = `Registered ${p.name} (${p.issuer}, client id ${p.client_id}).`;
  }

  /** The server's reason next to the form, on the field it names ("body.<field>: …"); what was typed stays. */
  private showRefusal(e: Error) {
    const msg = e.message;
    const m = /^body\.([a-z_]+)(?:\[\d*\])?:\s*(.*)$/s.exec(msg);
    const field = m && LABEL[m[1]] ? m[1] : null;
    if (field && m) {
      const box = find(this.els.form, `.field[data-field="${field}"]`, HTMLElement);
      box.classList.add('invalid');
      find(box, '.err', HTMLElement).textContent = m[2];
      const input = this.input(field);
      input.setAttribute('aria-invalid', 'true');
      input.focus();
      this.els.formError.textContent = `Not registered: ${LABEL[field]}: ${m[2]}`;
    } else if (e instanceof ApiError && e.status === 409) {
      this.els.formError.textContent = `Not registered: ${msg} (remove the old registration first to change it).`;
    } else {
      this.els.formError.textContent = `Not registered: ${msg}`;
    }
  }

  // ---------- what to paste into the LMS ----------

  private async loadConfiguration() {
    const box = this.els.config;
    let c: ToolConfiguration;
    try {
      c = await api<ToolConfiguration>('GET', '/api/admin/lti/configuration');
    } catch (e) {
      box.innerHTML = `<p class="form-error" role="alert">Could not load the tool's configuration: ${esc((e as Error).message)}</p>`;
      return;
    }
    const rows: [string, string, string][] = [
      ['tool_url', 'Tool URL (target link URI)', c.tool_url],
      ['initiate_login_url', 'Initiate login URL (OIDC login)', c.initiate_login_url],
      ...(c.redirect_uris ?? []).map((u, i): [string, string, string] => [`redirect_uri_${i + 1}`, c.redirect_uris.length > 1 ? `Redirection URI ${i + 1}` : 'Redirection URI', u]),
      ['public_jwks_url', 'Public keyset URL (JWKS)', c.public_jwks_url],
      ['deep_linking_url', 'Deep linking URL', c.deep_linking_url],
    ];
    box.replaceChildren();
    for (const [key, label, v] of rows) {
      if (v === undefined || v === null) continue;
      const row = el('div', { class: 'config-row' });
      row.dataset.key = key;
      const id = `cfg-${key}`;
      row.innerHTML = `<label for="${id}">${esc(label)}</label><input id="${id}" readonly spellcheck="false" value="${esc(v)}">
        <button type="button" class="copy">Copy</button><span class="copy-msg hint" role="status"></span>`;
      const input = find(row, 'input', HTMLInputElement);
      const b = find(row, '.copy', HTMLButtonElement);
      b.setAttribute('aria-label', `Copy: ${label}`);
      b.addEventListener('click', () => void copy(input, find(row, '.copy-msg', HTMLElement)));
      input.addEventListener('focus', () => input.select());
      box.append(row);
    }
    const sig = el('div', { class: 'config-row' });
    sig.innerHTML = '<span class="label">Signature method</span><code>RS256</code>';
    box.append(sig);
  }

  // ---------- signing keys ----------

  /** The published key set: the one given (the rotation's answer), else GET /lti/jwks past the browser's cache. */
  private async loadKeys(given?: Jwks) {
    const box = this.els.keys;
    let jwks: Jwks;
    try {
      // the server lets the LMSs cache the key set for minutes: the page asks afresh
      jwks = given ?? await fetch('/lti/jwks', { cache: 'no-cache', credentials: 'same-origin' }).then((r) => {
        if (!r.ok) throw new Error(`${r.status} ${r.statusText}`);
        return r.json() as Promise<Jwks>;
      });
    } catch (e) {
      box.innerHTML = `<p class="form-error" role="alert">Could not load the key set: ${esc((e as Error).message)}</p>`;
      return;
    }
    const keys = jwks.keys ?? [];
    box.replaceChildren(el('p', {}, `The key set the LMSs fetch holds ${keys.length} key${keys.length === 1 ? '' : 's'}:`));
    const ul = el('ul', { class: 'kids', 'aria-label': 'Key ids in the published key set' });
    for (const k of keys) {
      const li = el('li');
      li.dataset.kid = k.kid;
      li.innerHTML = `<code>${esc(k.kid)}</code> <span class="hint">${esc([k.kty, k.alg, k.use].filter(Boolean).join(' · '))}</span>${k.kid === this.newKid ? ' <span class="tag">new</span>' : ''}`;
      ul.append(li);
    }
    box.append(ul);
  }

  private async rotateKey() {
    if (!confirm('Rotate the signing key? A new key is published now and signs a little later; the current one stays published.')) return;
    const b = this.els.rotate;
    this.els.keyError.textContent = '';
    this.els.keyNote.textContent = '';
    b.disabled = true;
    let r: KeyRotation;
    try {
      r = await api<KeyRotation>('POST', '/api/admin/lti/keys');
    } catch (e) {
      this.els.keyError.textContent = `The key was not rotated: ${(e as Error).message}`;
      return;
    } finally {
      b.disabled = false;
    }
    this.newKid = r.kid;
    await this.loadKeys(r.jwks?.keys ? r.jwks : undefined);
    const lead = Math.round((r.signs_from_ms - Date.now()) / 1000);
    const inAbout = lead <= 0 ? '' : lead < 120 ? ` (in about ${lead} s)` : lead < 7200 ? ` (in about ${Math.round(lead / 60)} min)` : ` (in about ${Math.round(lead / 3600)} h)`;
    this.els.keyNote.textContent = `New key ${r.kid}: published now, signs from ${when(r.signs_from_ms)}${inAbout}.`;
    this.els.keyNote.dataset.kid = r.kid;
  }
}

/** Copies an input's text; without the Clipboard API (a page over plain http), selects it for Ctrl+C. */
async function copy(input: HTMLInputElement, msg: HTMLElement) {
  try {
    if (!navigator.clipboard?.writeText) throw new Error('no clipboard');
    await navigator.clipboard.writeText(input.value);
    msg.textContent = 'Copied.';
  } catch {
    input.focus();
    input.select();
    msg.textContent = 'Selected: press Ctrl+C (⌘C) to copy.';
  }
  window.setTimeout(() => { msg.textContent = ''; }, 4000);
}
