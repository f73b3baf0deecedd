// The lab server for the LTI tests: a fresh database with one admin, maglev-lab serve on
// 127.0.0.1 port 0, platform URLs over plain http allowed to 127.0.0.2 (the test LMS).
import { execFileSync, spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

export const ADMIN = { username: 'ltiadmin', password: 'lti-admin-password-1' };

/**
 * Resolves {url, stop, kill, dir, log()}; webRoot is optional (the page's tests need it). `dir` given:
 * the database of an earlier lab there (a restart; `port` keeps its address), else a new one.
 */
export async function startLab({ bin, migrations, webRoot, dir: reuse, port = 0 }) {
  const dir = reuse ?? fs.mkdtempSync(path.join(os.tmpdir(), 'maglev-lti-'));
  const db = path.join(dir, 'lab.sqlite');
  if (!reuse)
    execFileSync(bin, ['users', 'create', ADMIN.username, 'admin', '--database', db, '--migrations', migrations, '--password-cost', 'minimal'],
      { env: { ...process.env, MAGLEV_PASSWORD: ADMIN.password }, stdio: ['ignore', 'pipe', 'pipe'] });
  const args = ['serve', '--port', String(port), '--address', '127.0.0.1', '--database', db, '--migrations', migrations,
    '--password-cost', 'minimal', '--lti-insecure-platform-hosts', '127.0.0.2', '--demo-accounts', 'false'];
  if (webRoot) args.push('--web-root', webRoot);
  const child = spawn(bin, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  let log = '';
  const url = await new Promise((resolve, reject) => {
    const timer = setTimeout(() => reject(new Error(`no address within 15 s:\n${log}`)), 15000);
    const onData = (d) => {
      log += d.toString();
      const m = log.match(/serving (http:\/\/[0-9.]+:\d+)/);
      if (m) { clearTimeout(timer); resolve(m[1]); }
    };
    child.stdout.on('data', onData);
    child.stderr.on('data', onData);
    child.on('exit', (code) => { clearTimeout(timer); reject(new Error(`the server exited (${code}):\n${log}`)); });
  });
  const exited = new Promise((r) => child.on('exit', r));
  const stop = async () => {
    if (child.exitCode === null && child.signalCode === null) {
      child.kill('SIGTERM');
      const t = setTimeout(() => child.kill('SIGKILL'), 5000);
      await exited;
      clearTimeout(t);
    }
    fs.rmSync(dir, { recursive: true, force: true });
  };
  // The server killed at once (a crash): the database stays for a restart.
  const kill = async () => {
    child.kill('SIGKILL');
    await exited;
  };
  return { url, stop, kill, dir, port: Number(new URL(url).port), log: () => log };
}

/** An admin's Bearer token on the lab. */
export async function adminToken(url) {
  const r = await fetch(url + '/api/tokens', { method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify(ADMIN) });
  return (await r.json()).token;
}

/** The platform's registration as the admin API takes it. */
export const registrationOf = (platform) => ({
  name: 'Test LMS', issuer: platform.issuer, client_id: platform.clientId, auth_endpoint: platform.authUrl,
  token_endpoint: platform.tokenUrl, jwks_url: platform.jwksUrl, deployment_ids: [platform.deploymentId],
});

/** The grading spec of the LTI tests: the paper's PD design (examples/cauca_pd_table4.json) earns 100 of 100 on it. */
export const LAB1_SPEC = Object.freeze({
  name: 'levitate from the floor', preset: 'cauca-lowcost', plant: { initial_state: { gap_m: 0.008 } },
  reference: { type: 'constant', value_m: 0.005 }, duration_s: 3, allowed_controller_types: ['pd', 'pid'],
  rubric: [
    { metric: 'settling_time_s', comparison: 'at_most', bound: 1.0, points: 30 },
    { metric: 'overshoot_pct', comparison: 'at_most', bound: 10, points: 20 },
    { metric: 'steady_state_error_m', comparison: 'abs_at_most', bound: 1e-4, points: 50 },
  ],
  hidden_plants: [],
});

/** The value of pred() once it is truthy (polled every 200 ms), or throws after timeoutMs. */
export async function until(what, pred, timeoutMs = 90000) {
  const end = Date.now() + timeoutMs;
  for (;;) {
    const v = await pred();
    if (v) return v;
    if (Date.now() > end) throw new Error(`timed out waiting for ${what}`);
    await new Promise((r) => setTimeout(r, 200));
  }
}

/** A browser's cookie jar for one site, enough for the LTI flows over plain HTTP. */
export class Jar {
  constructor() { this.cookies = new Map(); }
  take(res) {
    for (const line of res.headers.getSetCookie()) {
      const [pair, ...attrs] = line.split(';');
      const eq = pair.indexOf('=');
      const name = pair.slice(0, eq).trim();
      const value = pair.slice(eq + 1).trim();
      const maxAge = attrs.find((a) => /max-age/i.test(a));
      if (value === '' || (maxAge && /=\s*0\s*$/.test(maxAge))) this.cookies.delete(name);
      else this.cookies.set(name, value);
    }
  }
  header() { return [...this.cookies].map(([k, v]) => `${k}=${v}`).join('; '); }
  has(name) { return this.cookies.has(name); }
}

/** The text of an HTML attribute value. */
export const unescapeHtml = (s) => s.replace(/&(amp|lt|gt|quot|#39);/g, (_, e) => ({ amp: '&', lt: '<', gt: '>', quot: '"', '#39': "'" })[e]);
