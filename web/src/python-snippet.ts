// "Copy as Python" of a stored run: a short script that loads the run's CSV export with the
// user's API token. The page itself signs in with an HttpOnly cookie it cannot read (docs/web.md),
// and that cookie is no token for scripts anyway: the script sends a Bearer token from
// POST /api/tokens (docs/server.md), read from the environment variable MAGLEV_TOKEN, so that no
// secret lands in the clipboard or in the student's code.
import { el } from './format';

/** The Python (standard library; numpy when it is there) that loads run `id`'s CSV from `origin`. */
export function pythonSnippet(origin: string, id: number): string {
  const csv = `${origin}/api/runs/${id}/trace.csv`;
  return `# Run ${id} of maglev-lab (${origin}): its full-rate trace, from the CSV export.
# MAGLEV_TOKEN is an API token of your account (docs/server.md). Make one with your user name
# and password, and keep it out of your code:
#   curl -H 'Content-Type: application/json' -d '{"username": "YOU", "password": "..."}' ${origin}/api/tokens
#   export MAGLEV_TOKEN=...   # the "token" of its answer; tokens expire: make a new one when refused (401)
import csv, io, os, urllib.request

url = "${csv}"
request = urllib.request.Request(url, headers={"Authorization": "Bearer " + os.environ["MAGLEV_TOKEN"]})
with urllib.request.urlopen(request) as response:
    rows = list(csv.reader(io.TextIOWrapper(response, encoding="utf-8")))
columns = rows[0]  # names with their units: t_s, gap_m, coil_current_A, ... (SI)
trace = {name: [float(row[k]) for row in rows[1:]] for k, name in enumerate(columns)}
try:
    import numpy as np  # optional: arrays instead of lists
    trace = {name: np.array(values) for name, values in trace.items()}
except ImportError:
    pass
print(len(rows) - 1, "samples:", ", ".join(columns))
`;
}

/**
 * A "Copy as Python" button with its message (`control`) and, for a browser that refuses the
 * clipboard (a page over plain http, a denied permission), the snippet shown in a <pre> to copy
 * by hand (`fallback`, hidden until then).
 */
export function pythonCopy(snippet: () => string): { control: HTMLElement; fallback: HTMLElement } {
  const control = el('span', { class: 'python-copy' });
  const button = el('button', { type: 'button', class: 'copy-python' }, 'Copy as Python');
  const msg = el('span', { class: 'copy-msg hint', role: 'status' });
  control.append(button, msg);
  const fallback = el('div', { class: 'python-snippet' });
  fallback.hidden = true;
  const note = el('p', { class: 'hint' }, 'The browser did not let the page copy: select the snippet and copy it (Ctrl+C, ⌘C).');
  const pre = el('pre', { tabindex: '0', 'aria-label': 'Python snippet' });
  fallback.append(note, pre);
  button.addEventListener('click', () => void copy(snippet(), msg, fallback, pre));
  return { control, fallback };
}

async function copy(text: string, msg: HTMLElement, fallback: HTMLElement, pre: HTMLPreElement) {
  try {
    if (!navigator.clipboard?.writeText) throw new Error('no clipboard');
    await navigator.clipboard.writeText(text);
    fallback.hidden = true;
    msg.textContent = 'Copied: it reads your API token from MAGLEV_TOKEN (see its first lines).';
  } catch {
    pre.textContent = text;
    fallback.hidden = false;
    msg.textContent = 'Shown below.';
    const range = document.createRange();
    range.selectNodeContents(pre);
    const sel = window.getSelection();
    sel?.removeAllRanges();
    sel?.addRange(range);
    pre.focus();
  }
}
