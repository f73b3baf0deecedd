-- 0007_cluster: several lab servers on one database (docs/scale-out.md). Each server holds a
-- lease it renews; a server whose lease ran out is dead to the others, which end its live runs
-- as aborted, queue its grading jobs again and forget its sessions. live_sessions says which
-- server holds each live session (a request for it that reaches another server is proxied
-- there) and counts a user's live sessions across the cluster. Applied inside one transaction.

CREATE TABLE lab_servers (
  id               TEXT    PRIMARY KEY,           -- chosen at each start: a restart is a new server
  internal_url     TEXT    NOT NULL,              -- where the other servers reach it (http://lab-1:8080)
  software_version TEXT    NOT NULL,
  started_at_ms    INTEGER NOT NULL,
  lease_until_ms   INTEGER NOT NULL               -- alive while now < lease_until_ms
);

CREATE TABLE live_sessions (
  id            TEXT    PRIMARY KEY,              -- the session's id (/api/sessions/{id})
  server_id     TEXT    NOT NULL REFERENCES lab_servers (id) ON DELETE CASCADE,
  owner_id      INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
  run_id        INTEGER,                          -- its run, once created
  created_at_ms INTEGER NOT NULL,
  ended_at_ms   INTEGER                           -- NULL while live; the row goes when the server forgets the session
);
CREATE INDEX live_sessions_owner ON live_sessions (owner_id);
CREATE INDEX live_sessions_server ON live_sessions (server_id);

-- The server whose session made a run and the session's id (NULL before this migration, and
-- for runs no session made): a dead server's runs are found by it, and a viewer that comes
-- back for an ended session learns how it ended.
ALTER TABLE runs ADD COLUMN server_id TEXT;
ALTER TABLE runs ADD COLUMN session_id TEXT;
CREATE INDEX runs_server_running ON runs (server_id) WHERE outcome = 'running';
CREATE INDEX runs_session ON runs (session_id);

-- The server that holds each rig station's link (docs/rig-station.md): one at a time. A link
-- to another server is refused while the holder's lease runs; the row goes with the link, or
-- with the holder when it is reaped. A station rig's sessions and queue live on the holder.
CREATE TABLE station_links (
  station_id INTEGER PRIMARY KEY REFERENCES rig_stations (id) ON DELETE CASCADE,
  server_id  TEXT NOT NULL REFERENCES lab_servers (id) ON DELETE CASCADE,
  since_ms   INTEGER NOT NULL
);

-- The server grading a running job: a dead server's jobs are queued again by the others.
ALTER TABLE grading_jobs ADD COLUMN server_id TEXT;
