-- 0001_initial: users, login tokens, runs with their live changes and full-rate trace chunks.
-- Applied by open_sqlite_store inside one transaction, which then sets PRAGMA user_version = 1
-- (docs/storage.md). No BEGIN/COMMIT and no PRAGMAs that cannot run in a transaction here.

CREATE TABLE users (
  id            INTEGER PRIMARY KEY,
  username      TEXT    NOT NULL UNIQUE,          -- exact (case-sensitive) match
  role          TEXT    NOT NULL CHECK (role IN ('student', 'instructor', 'admin')),
  password_hash TEXT    NOT NULL,                 -- argon2id string
  created_at_ms INTEGER NOT NULL
);

-- Only a hash of each token is stored. A token is valid while now < expires_at_ms.
CREATE TABLE tokens (
  hash          TEXT    PRIMARY KEY,
  user_id       INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
  kind          TEXT    NOT NULL,                 -- 'session' | 'api'
  expires_at_ms INTEGER NOT NULL
) WITHOUT ROWID;
CREATE INDEX tokens_user ON tokens (user_id);

CREATE TABLE runs (
  id               INTEGER PRIMARY KEY,
  owner_id         INTEGER NOT NULL REFERENCES users (id),
  document         TEXT    NOT NULL,              -- expanded experiment document (JSON)
  preset           TEXT    NOT NULL,
  controller_type  TEXT    NOT NULL,
  rig              TEXT    NOT NULL,
  sample_time_s    REAL    NOT NULL,
  samples_planned  INTEGER NOT NULL,
  samples_done     INTEGER NOT NULL DEFAULT 0,
  late_ticks       INTEGER NOT NULL DEFAULT 0,
  columns          TEXT    NOT NULL,              -- JSON array of trace column names
  column_count     INTEGER NOT NULL CHECK (column_count > 0),
  outcome          TEXT    NOT NULL DEFAULT 'running'
                   CHECK (outcome IN ('running', 'completed', 'stopped', 'aborted', 'fault')),
  reason           TEXT    NOT NULL DEFAULT '',
  metrics          TEXT,                          -- JSON object; NULL while running
  started_at_ms    INTEGER NOT NULL,
  ended_at_ms      INTEGER,                       -- NULL while running
  software_version TEXT    NOT NULL,
  -- Sort keys: copies of the numeric metrics of `metrics`, written by finish_run (NULL when
  -- the metric is null or absent). The JSON in `metrics` stays the source of truth.
  metric_mae_m                  REAL,
  metric_rmse_m                 REAL,
  metric_error_std_m            REAL,
  metric_command_rms            REAL,
  metric_iae                    REAL,
  metric_ise                    REAL,
  metric_itae                   REAL,
  metric_overshoot_pct          REAL,
  metric_rise_time_s            REAL,
  metric_settling_time_s        REAL,
  metric_steady_state_error_m   REAL,
  metric_saturation_fraction    REAL,
  metric_contact_events         REAL,
  metric_slip_events            REAL,
  metric_current_estimate_mae_A REAL
);

-- Every sort key of list_runs has an index alone (every owner) and one behind owner_id (one
-- owner), so that "ORDER BY key LIMIT n" is an index walk that stops after n rows. The rowid
-- (id) ends every index, which gives the id tie-break for free.
CREATE INDEX runs_owner                 ON runs (owner_id);
CREATE INDEX runs_started               ON runs (started_at_ms);
CREATE INDEX runs_owner_started         ON runs (owner_id, started_at_ms);
CREATE INDEX runs_preset                ON runs (preset);
CREATE INDEX runs_owner_preset          ON runs (owner_id, preset);
CREATE INDEX runs_controller            ON runs (controller_type);
CREATE INDEX runs_owner_controller      ON runs (owner_id, controller_type);
CREATE INDEX runs_outcome               ON runs (outcome);
CREATE INDEX runs_owner_outcome         ON runs (owner_id, outcome);
CREATE INDEX runs_mae                   ON runs (metric_mae_m);
CREATE INDEX runs_owner_mae             ON runs (owner_id, metric_mae_m);
CREATE INDEX runs_rmse                  ON runs (metric_rmse_m);
CREATE INDEX runs_owner_rmse            ON runs (owner_id, metric_rmse_m);
CREATE INDEX runs_error_std             ON runs (metric_error_std_m);
CREATE INDEX runs_owner_error_std       ON runs (owner_id, metric_error_std_m);
CREATE INDEX runs_command_rms           ON runs (metric_command_rms);
CREATE INDEX runs_owner_command_rms     ON runs (owner_id, metric_command_rms);
CREATE INDEX runs_iae                   ON runs (metric_iae);
CREATE INDEX runs_owner_iae             ON runs (owner_id, metric_iae);
CREATE INDEX runs_ise                   ON runs (metric_ise);
CREATE INDEX runs_owner_ise             ON runs (owner_id, metric_ise);
CREATE INDEX runs_itae                  ON runs (metric_itae);
CREATE INDEX runs_owner_itae            ON runs (owner_id, metric_itae);
CREATE INDEX runs_overshoot             ON runs (metric_overshoot_pct);
CREATE INDEX runs_owner_overshoot       ON runs (owner_id, metric_overshoot_pct);
CREATE INDEX runs_rise_time             ON runs (metric_rise_time_s);
CREATE INDEX runs_owner_rise_time       ON runs (owner_id, metric_rise_time_s);
CREATE INDEX runs_settling_time         ON runs (metric_settling_time_s);
CREATE INDEX runs_owner_settling_time   ON runs (owner_id, metric_settling_time_s);
CREATE INDEX runs_sse                   ON runs (metric_steady_state_error_m);
CREATE INDEX runs_owner_sse             ON runs (owner_id, metric_steady_state_error_m);
CREATE INDEX runs_saturation            ON runs (metric_saturation_fraction);
CREATE INDEX runs_owner_saturation      ON runs (owner_id, metric_saturation_fraction);
CREATE INDEX runs_contacts              ON runs (metric_contact_events);
CREATE INDEX runs_owner_contacts        ON runs (owner_id, metric_contact_events);
CREATE INDEX runs_slips                 ON runs (metric_slip_events);
CREATE INDEX runs_owner_slips           ON runs (owner_id, metric_slip_events);
CREATE INDEX runs_current_mae           ON runs (metric_current_estimate_mae_A);
CREATE INDEX runs_owner_current_mae     ON runs (owner_id, metric_current_estimate_mae_A);

-- Live changes, each recorded at the sample from which it took effect.
CREATE TABLE run_changes (
  id     INTEGER PRIMARY KEY,
  run_id INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  sample INTEGER NOT NULL,
  at_ms  INTEGER NOT NULL,
  change TEXT    NOT NULL                         -- JSON object as applied
);
CREATE INDEX run_changes_run ON run_changes (run_id, sample);

-- Full-rate trace: chunk n of a run holds sample_count rows starting at first_sample, as
-- sample_count x column_count float64 values, row-major, little-endian (docs/storage.md).
-- A rowid table (not WITHOUT ROWID) because the rows are large blobs.
CREATE TABLE trace_chunks (
  id           INTEGER PRIMARY KEY,
  run_id       INTEGER NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  chunk_index  INTEGER NOT NULL CHECK (chunk_index >= 0),
  first_sample INTEGER NOT NULL CHECK (first_sample >= 0),
  sample_count INTEGER NOT NULL CHECK (sample_count > 0),
  data         BLOB    NOT NULL,
  UNIQUE (run_id, chunk_index)
);
