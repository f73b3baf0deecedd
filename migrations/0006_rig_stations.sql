-- 0006_rig_stations: the rig stations of the lab (docs/rig-station.md): the machines beside the
-- rigs at a lab site that will keep one outbound link to the server. An admin registers each
-- with a name (the first part of its rigs' addresses, station/rig) and gets its token once; only
-- a hash of the token is kept. A revoked station keeps its row (its runs name it) and its token
-- no longer signs it in.
CREATE TABLE rig_stations (
  id              INTEGER PRIMARY KEY AUTOINCREMENT,   -- never reused
  name            TEXT    NOT NULL UNIQUE,
  token_hash      TEXT    NOT NULL UNIQUE,
  created_at_ms   INTEGER NOT NULL,
  revoked_at_ms   INTEGER,
  last_seen_at_ms INTEGER,                            -- its last link (none yet: never connected)
  last_hello      TEXT                                -- what it said it runs (JSON), at that link
);
