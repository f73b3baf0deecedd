-- 0003_hardening: token ids for listing and revoking them, the bytes each run stores (the
-- per-user storage quota), and the server's secrets (the key of its device cookies). Applied
-- inside one transaction (docs/storage.md).

-- Tokens get an id (GET /api/tokens, DELETE /api/tokens/{id}) and the time they were made.
-- Tokens made before this migration show created_at_ms 0.
CREATE TABLE tokens_v3 (
  id            INTEGER PRIMARY KEY,
  hash          TEXT    NOT NULL UNIQUE,
  user_id       INTEGER NOT NULL REFERENCES users (id) ON DELETE CASCADE,
  kind          TEXT    NOT NULL,                 -- 'session' | 'api'
  created_at_ms INTEGER NOT NULL,
  expires_at_ms INTEGER NOT NULL
);
INSERT INTO tokens_v3 (hash, user_id, kind, created_at_ms, expires_at_ms)
  SELECT hash, user_id, kind, 0, expires_at_ms FROM tokens;
DROP TABLE tokens;
ALTER TABLE tokens_v3 RENAME TO tokens;
CREATE INDEX tokens_user ON tokens (user_id, kind, expires_at_ms);

-- The bytes a run takes: its document's text and its trace chunks' data, kept up to date by
-- create_run and append_trace_chunk. SUM over a user's runs is what the quota counts.
ALTER TABLE runs ADD COLUMN stored_bytes INTEGER NOT NULL DEFAULT 0;
UPDATE runs SET stored_bytes = length(CAST(document AS BLOB)) +
  coalesce((SELECT sum(length(c.data)) FROM trace_chunks c WHERE c.run_id = runs.id), 0);

-- Secrets the server makes once and keeps across restarts (random bytes, made on first use):
-- "device_cookie" is the key that signs the device cookies of sign-in throttling
-- (docs/security.md). A copy of the database holds them: back it up as carefully as the tokens.
CREATE TABLE server_secrets (
  name  TEXT PRIMARY KEY,
  value BLOB NOT NULL
) WITHOUT ROWID;
