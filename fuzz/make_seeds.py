#!/usr/bin/env python3
"""Writes the fuzz targets' seed corpora (fuzz/corpus/NAME, committed) and the inputs of the
hardening issue's crashes as regression inputs (fuzz/regressions/NAME). Run by hand from the
repository when routes or documents change:   python3 fuzz/make_seeds.py
The rig decoder's seeds are hardware/fuzz/corpus (hardware/fuzz/make_corpus.c)."""
import glob
import json
import os
import shutil

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def w(path, data):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with open(path, 'wb' if isinstance(data, bytes) else 'w') as f:
        f.write(data)


def corpus(target, name):
    return os.path.join(root, 'fuzz', 'corpus', target, name)


def regression(target, name):
    return os.path.join(root, 'fuzz', 'regressions', target, name)


# documents: every example, every design example
for f in sorted(glob.glob(root + '/examples/*.json')):
    os.makedirs(os.path.dirname(corpus('experiment_fuzz', 'x')), exist_ok=True)
    shutil.copy(f, corpus('experiment_fuzz', os.path.basename(f)))
for f in sorted(glob.glob(root + '/examples/design/*.json')):
    os.makedirs(os.path.dirname(corpus('design_fuzz', 'x')), exist_ok=True)
    shutil.copy(f, corpus('design_fuzz', os.path.basename(f)))

specs = {
    'levitate.json': {
        "name": "levitate from the floor", "preset": "cauca-lowcost",
        "plant": {"initial_state": {"gap_m": 0.008}},
        "reference": {"type": "constant", "value_m": 0.005}, "duration_s": 3,
        "allowed_controller_types": ["pd", "pid"],
        "rubric": [{"metric": "settling_time_s", "comparison": "at_most", "bound": 1.0, "points": 30},
                   {"metric": "overshoot_pct", "comparison": "at_most", "bound": 10, "points": 20},
                   {"metric": "steady_state_error_m", "comparison": "abs_at_most", "bound": 1e-4, "points": 50}],
        "hidden_plants": [{"name": "coil-L", "seed": 1, "variations": {"inductance_L1_H": 0.3}},
                          {"name": "noisy", "seed": 3, "parameters": {"noise_std_m": 3e-5}}]},
    'quanser.json': {
        "name": "track steps", "preset": "quanser-maglev",
        "reference": {"type": "steps", "steps": [{"t_s": 0, "value_m": 0.009}, {"t_s": 1, "value_m": 0.01}]},
        "duration_s": 2, "allowed_controller_types": ["lqr-integral-observer", "state-feedback"],
        "rubric": [{"metric": "iae", "comparison": "at_most", "bound": 0.01, "points": 1}]},
}
for n, s in specs.items():
    w(corpus('assignment_fuzz', n), json.dumps(s, indent=1))

rigs = {
    'one.json': {"rigs": [{"id": "cauca-1", "device": "/dev/ttyUSB0", "baud": 500000, "preset": "cauca-lowcost",
                           "description": "bench 1", "slot_s": 600, "gating": True}]},
    'two.json': {"rigs": [{"id": "cauca-1", "device": "/dev/ttyUSB0", "preset": "cauca-lowcost"},
                          {"id": "quanser-1", "device": "/dev/ttyACM0", "preset": "quanser-maglev",
                           "calibration": {"gain": 1.5e-7, "offset": 0.001}}]},
}
for n, s in rigs.items():
    w(corpus('rig_file_fuzz', n), json.dumps(s, indent=1))

configs = {
    'small.json': {"port": 8080, "address": "0.0.0.0", "trusted_proxies": "127.0.0.1", "max_sessions_per_user": 4},
    'limits.json': {"max_samples_per_run": 2000000, "max_live_trace_bytes": 8589934592,
                    "frame_ancestors": "'self' https://moodle.example.edu", "login_max_delay_s": 600.5,
                    "demo_accounts": False, "password_cost": "moderate"},
}
for n, s in configs.items():
    w(corpus('server_config_fuzz', n), json.dumps(s, indent=1))


def req(method, target, body=None, headers=()):
    h = [f"{method} {target} HTTP/1.1", "Host: 127.0.0.1:8080"] + list(headers)
    if body is not None:
        b = body if isinstance(body, bytes) else (body if isinstance(body, str) else json.dumps(body)).encode()
        if not any(x.lower().startswith('content-type') for x in headers):
            h.append("Content-Type: application/json")
        h.append(f"Content-Length: {len(b)}")
        return ("\r\n".join(h) + "\r\n\r\n").encode() + b
    return ("\r\n".join(h) + "\r\n\r\n").encode()


# the tokens http_fuzz.cpp makes
S = ["Authorization: Bearer student-token"]
T = ["Authorization: Bearer teacher-token"]
A = ["Authorization: Bearer admin-token"]
C = ["Cookie: maglev_session=student-cookie", "Origin: http://127.0.0.1:8080"]
doc = json.load(open(root + '/examples/cauca_pd_table4.json'))
doc["duration_s"] = 0.5
q = json.load(open(root + '/examples/quanser_cori_steps.json'))
q["duration_s"] = 0.5
sid = "0123456789abcdef01234567"
http = {
    'healthz': req("GET", "/healthz"), 'metrics': req("GET", "/metrics"), 'openapi': req("GET", "/api/openapi.json"),
    'static': req("GET", "/assets/app.js"), 'index': req("GET", "/"),
    'me': req("GET", "/api/me", headers=S), 'me_cookie': req("GET", "/api/me", headers=C),
    'login': req("POST", "/api/login", {"username": "ana", "password": "fuzz-password"}),
    'login_bad': req("POST", "/api/login", {"username": "ana", "password": "nope"}),
    'token': req("POST", "/api/tokens", {"username": "prof", "password": "fuzz-password"}),
    'tokens_list': req("GET", "/api/tokens", headers=S), 'token_delete': req("DELETE", "/api/tokens/3", headers=S),
    'logout': req("POST", "/api/logout", "", headers=C),
    'presets': req("GET", "/api/presets", headers=S),
    'preview': req("POST", "/api/controllers/preview",
                   {"plant": {"preset": "quanser-maglev"},
                    "controller": {"type": "lqr-integral-observer", "from_paper": "cori"}, "sample_time_s": 0.001},
                   headers=S),
    'preview_fl': req("POST", "/api/controllers/preview",
                      {"plant": {"preset": "ecp-730"},
                       "controller": {"type": "feedback-linearization",
                                      "parameters": {"k1": 100, "k2": 20, "h1": 50, "h2": 600}}}, headers=S),
    'users': req("GET", "/api/users", headers=A),
    'user_create': req("POST", "/api/users", {"username": "eve", "password": "12345678", "role": "student"}, headers=A),
    'session': req("POST", "/api/sessions", {"experiment": doc, "start": False}, headers=S),
    'session_start': req("POST", "/api/sessions", {"experiment": q, "start": True}, headers=C),
    'sessions': req("GET", "/api/sessions", headers=S),
    'session_stop': req("POST", f"/api/sessions/{sid}/stop", "", headers=S),
    'session_change': req("POST", f"/api/sessions/{sid}/changes",
                          {"reference": {"type": "constant", "value_m": 0.006}}, headers=S),
    'runs': req("GET", "/api/runs?sort=iae&order=asc&limit=5&preset=cauca-lowcost", headers=S),
    'runs_owner': req("GET", "/api/runs?owner=ana", headers=T),
    'run': req("GET", "/api/runs/1", headers=S), 'run_csv': req("GET", "/api/runs/1/trace.csv", headers=S),
    'run_json': req("GET", "/api/runs/1/trace.json", headers=T),
    'run_mat': req("GET", "/api/runs/1/trace.mat", headers=S),
    'run_replay': req("POST", "/api/runs/1/replay", "", headers=S),
    'run_delete': req("DELETE", "/api/runs/1", headers=S),
    'rigs': req("GET", "/api/rigs", headers=S), 'rig_queue': req("POST", "/api/rigs/cauca-1/queue", "", headers=S),
    'courses': req("GET", "/api/courses", headers=T),
    'course_create': req("POST", "/api/courses", {"name": "control 2"}, headers=T),
    'course_create_cookie': req("POST", "/api/courses", {"name": "control 3"}, headers=C),
    'course': req("GET", "/api/courses/1", headers=T),
    'course_rename': req("PATCH", "/api/courses/1", {"name": "control 1b"}, headers=T),
    'join': req("POST", "/api/courses/join", {"join_code": "FUZZJOIN"}, headers=S),
    'enrol': req("POST", "/api/courses/1/students", {"usernames": ["ana", "nobody"]}, headers=T),
    'assignments': req("GET", "/api/courses/1/assignments", headers=S),
    'assignment': req("GET", "/api/assignments/1", headers=T),
    'submit': req("POST", "/api/assignments/1/submissions", {"controller": doc["controller"]}, headers=S),
    'submissions': req("GET", "/api/assignments/1/submissions", headers=T),
    'grades': req("GET", "/api/assignments/1/grades.csv?format=canvas", headers=T),
    'regrade': req("POST", "/api/assignments/1/regrade", "", headers=T),
    'job': req("GET", "/api/jobs/1", headers=T),
    'stream': req("GET", f"/api/sessions/{sid}/stream",
                  headers=S + ["Connection: Upgrade", "Upgrade: websocket", "Sec-WebSocket-Version: 13",
                               "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ=="]),
    'chunked': b"POST /api/sessions HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer student-token\r\n"
               b"Content-Type: application/json\r\nTransfer-Encoding: chunked\r\n\r\n4\r\n{\"a\"\r\n3\r\n:1}\r\n0\r\n\r\n",
}
for n, b in http.items():
    w(corpus('http_fuzz', n), b)

# The crashes and refusals, as they were found: each is run first, every time.
reg = {
    'get_percent_ff': b"GET /%FF HTTP/1.1\r\nHost: x\r\n\r\n",
    'body_invalid_utf8': req("POST", "/api/sessions", b'{"plant": {"preset": "\xff\xfe"}}', headers=S),
    'body_deep_nesting': req("POST", "/api/sessions", b"[" * 100000 + b"]" * 100000, headers=S),
    'number_out_of_range': req("POST", "/api/sessions", b'{"duration_s": 1e999999}', headers=S),
    'long_path': ("GET /" + "a" * 20000 + " HTTP/1.1\r\nHost: x\r\n\r\n").encode(),
    'long_login_name': req("POST", "/api/login", {"username": "x" * 60000, "password": "guess-guess"}),
    'odd_method': b"BREW /api/coffee HTTP/1.1\r\nHost: x\r\n\r\n",
    'many_samples': req("POST", "/api/sessions", dict(doc, duration_s=600, sample_time_s=1e-5), headers=S),
    'text_plain_post': req("POST", "/api/sessions", json.dumps(doc), headers=C + ["Content-Type: text/plain"]),
}
# found by experiment_fuzz: an accepted document whose simulation diverges at once (a session
# of it used to end the scheduler thread, and the server with it)
diverging = json.load(open(root + '/examples/cauca_pd_table2.json'))
diverging["plant"]["initial_state"]["coil_current_A"] = 5
reg['session_diverging'] = req("POST", "/api/sessions", {"experiment": diverging, "start": True}, headers=S)
for n, b in reg.items():
    w(regression('http_fuzz', n), b)
docs = {'deep': b"[" * 100000 + b"]" * 100000, 'invalid_utf8': b'{"plant": {"preset": "\xff\xfe"}}',
        'out_of_range': b'{"duration_s": 1e999999}'}
for t in ['experiment_fuzz', 'design_fuzz', 'assignment_fuzz', 'rig_file_fuzz', 'server_config_fuzz']:
    for n, b in docs.items():
        w(regression(t, n), b)
