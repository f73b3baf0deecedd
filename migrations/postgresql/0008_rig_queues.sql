-- PostgreSQL's migration 0008: the schema of migrations/0008_rig_queues.sql in PostgreSQL's types
-- (BIGINT, TEXT COLLATE "C" for SQLite's byte order). Keep the two files of a number equivalent:
-- tests/server/schema_test.cpp compares the schemas.
-- 0008_rig_queues: the physical rigs' queues as state the lab servers share (docs/rig.md,
-- docs/scale-out.md). Each change of a rig's queue is one write transaction that reads the
-- rig's row, changes it and writes it back, under the database's write lock (an advisory lock
-- every write transaction takes). Applied inside one transaction.

CREATE TABLE rig_queues (
  rig           TEXT COLLATE "C" PRIMARY KEY,    -- the rig's id: its own (--rigs) or rig@station
  state         TEXT COLLATE "C" NOT NULL,       -- JSON: in_service and the queue (RigQueue::snapshot)
  updated_at_ms BIGINT NOT NULL
);

-- The rigs of a server's own rig file (--rigs) while it runs: a request for one that reaches
-- another server of the cluster is proxied to it.
CREATE TABLE server_rigs (
  rig       TEXT COLLATE "C" PRIMARY KEY,
  server_id TEXT COLLATE "C" NOT NULL REFERENCES lab_servers (id) ON DELETE CASCADE
);
CREATE INDEX server_rigs_server ON server_rigs (server_id);
