-- 0008_rig_queues: the physical rigs' queues as state the lab servers share (docs/rig.md,
-- docs/scale-out.md). Each change of a rig's queue (a join, a leave, a slot granted, ended or run
-- out, the rig taken out of service) is one write transaction that reads the rig's row, changes
-- it and writes it back; every write transaction holds the database's write lock (SQLite's one
-- writer, PostgreSQL's advisory lock), so two servers never change one queue at once and a
-- queue outlives the server that last changed it. Applied inside one transaction.

CREATE TABLE rig_queues (
  rig           TEXT    PRIMARY KEY,             -- the rig's id: its own (--rigs) or rig@station
  state         TEXT    NOT NULL,                -- JSON: in_service and the queue (RigQueue::snapshot)
  updated_at_ms INTEGER NOT NULL
);

-- The rigs of a server's own rig file (--rigs) while it runs: a request for one that reaches
-- another server of the cluster is proxied to it. The row goes with its server when that is
-- reaped; a server that starts with a rig another one serves takes it over.
CREATE TABLE server_rigs (
  rig       TEXT PRIMARY KEY,
  server_id TEXT NOT NULL REFERENCES lab_servers (id) ON DELETE CASCADE
);
CREATE INDEX server_rigs_server ON server_rigs (server_id);
