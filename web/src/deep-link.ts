// The deep linking picker (LTI Deep Linking 2.0, docs/lti.md): an instructor who chose "add an
// activity" in the LMS lands here (/#/deep-link/TOKEN) and picks one of the course's lab
// assignments, or makes a new one first. The choice is a real form post to the lab
// (/lti/deep-links/TOKEN), whose answer is a page that posts the signed answer back to the LMS:
// this page's own policy lets forms go to the lab only.
import { api, ApiError, type PresetsResponse } from './api';
import { AssignmentEditor } from './assignment-editor';
import { find } from './dom';
import { el, esc, fmt } from './format';
import { when, type Assignment, type Course } from './grades';

interface DeepLinkRequest {
  course: Course; assignments: Assignment[]; platform: string; return_origin: string;
  title: string | null; accept_lineitem: boolean; expires_at_ms: number;
}

export class DeepLinkPicker {
  constructor(private root: HTMLElement, private presets: PresetsResponse) {}

  async open(token: string) {
    this.root.replaceChildren(el('p', { class: 'status' }, 'Loading the request of your LMS…'));
    let r: DeepLinkRequest;
    try {
      r = await api<DeepLinkRequest>('GET', `/api/lti/deep-links/${encodeURIComponent(token)}`);
    } catch (e) {
      const gone = e instanceof ApiError && e.status === 404;
      this.root.innerHTML = `<div class="card"><h2>Add a lab activity</h2><p class="form-error" role="alert">${esc((e as Error).message)}</p>
        ${gone ? '<p class="hint">Go back to your LMS and choose the lab again from “add an activity”.</p>' : ''}</div>`;
      return;
    }
    this.render(token, r);
  }

  private render(token: string, r: DeepLinkRequest) {
    const action = `/lti/deep-links/${encodeURIComponent(token)}`;
    this.root.innerHTML = `
      <div class="card deep-link">
        <h2 tabindex="-1">Add a lab activity to ${esc(r.platform || 'your LMS')}</h2>
        <p class="hint">Course <b>${esc(r.course.name)}</b>${r.course.lms ? ` (LMS course ${esc(r.course.lms.title)})` : ''}.
          Pick the lab assignment the new activity opens. ${r.accept_lineitem ? 'The LMS gets a grade column for it, and the lab sends every grade there.' : ''}
          This choice can be made until ${esc(when(r.expires_at_ms))}.</p>
        <form class="dl-form" method="post" action="${esc(action)}" aria-label="Choose a lab assignment">
          <fieldset><legend>Lab assignments of ${esc(r.course.name)}</legend><div class="dl-list"></div></fieldset>
          <div class="submit-row">
            <button type="submit" class="primary dl-add">Add to the LMS</button>
            <button type="submit" name="cancel" value="1" class="dl-cancel" formnovalidate>Cancel: add nothing</button>
          </div>
          <div class="form-error dl-error" role="alert"></div>
        </form>
        <details class="dl-new"><summary>Make a new assignment first</summary><div class="dl-editor"></div></details>
      </div>`;
    const list = find(this.root, '.dl-list', HTMLElement);
    if (!r.assignments.length) list.append(el('p', { class: 'hint' }, 'This course has no assignments yet: make one below.'));
    r.assignments.forEach((a, i) => {
      const id = `dl-a-${a.id}`;
      const row = el('div', { class: 'choice-row' });
      row.innerHTML = `<input type="radio" name="assignment_id" id="${id}" value="${a.id}"${i === 0 ? ' checked' : ''}>
        <label for="${id}"><b>${esc(a.title)}</b> · ${fmt(a.max_points)} points${a.deadline_ms ? ` · deadline ${esc(when(a.deadline_ms))}` : ''}</label>`;
      list.append(row);
    });
    const form = find(this.root, 'form.dl-form', HTMLFormElement);
    find(this.root, '.dl-add', HTMLButtonElement).disabled = !r.assignments.length;
    form.addEventListener('submit', (e) => {
      const cancel = (e as SubmitEvent).submitter?.getAttribute('name') === 'cancel';
      if (!cancel && !form.querySelector('input[name="assignment_id"]:checked')) {
        e.preventDefault();
        find(this.root, '.dl-error', HTMLElement).textContent = 'Pick a lab assignment (or cancel).';
      }
      // otherwise the browser posts the form: the lab's answer page goes back to the LMS
    });
    const ed = new AssignmentEditor(find(this.root, '.dl-editor', HTMLElement), this.presets, r.course.id, null);
    ed.onCancel = () => { find(this.root, 'details.dl-new', HTMLDetailsElement).open = false; };
    ed.onSaved = async (saved) => {
      await this.open(token);
      const radio = this.root.querySelector<HTMLInputElement>(`input[name="assignment_id"][value="${saved.id}"]`);
      if (radio) { radio.checked = true; radio.focus(); }
    };
    find(this.root, 'h2', HTMLElement).focus();
  }
}
