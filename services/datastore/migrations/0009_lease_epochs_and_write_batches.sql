-- Fencing (issue 33). Every orchestrator on a datastore holds a lease row,
-- the sole orchestrator of a datastore too (under the empty name, which no
-- replica can take). A lease is taken with a new epoch from the one counter
-- below, and every write of the holder's trials first checks that its row
-- still has that epoch: once another orchestrator has taken the lease over
-- (its holder stalled past its lease), the stale holder's writes are
-- refused by the database itself. `host` and `pid` say who holds it, so a
-- holder on this machine whose process is gone is known dead at once.
ALTER TABLE replicas ADD COLUMN epoch BIGINT NOT NULL DEFAULT 0;
ALTER TABLE replicas ADD COLUMN host TEXT NOT NULL DEFAULT '';
ALTER TABLE replicas ADD COLUMN pid BIGINT NOT NULL DEFAULT 0;
CREATE TABLE lease_epochs (
    id INTEGER PRIMARY KEY,
    epoch BIGINT NOT NULL
);
INSERT INTO lease_epochs (id, epoch) VALUES (1, 0);

-- Every recording transaction inserts its batch's id here with its rows:
-- a retry of a batch whose commit went through but whose answer was lost
-- finds its id and is done, instead of writing twice or reporting a
-- conflict. Ids older than an hour are pruned by the lease holders.
CREATE TABLE write_batches (
    id TEXT PRIMARY KEY,
    written_us BIGINT NOT NULL
);
