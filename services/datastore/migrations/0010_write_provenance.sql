-- Who wrote what (issue 33): the lease epoch of the orchestrator that
-- created each trial, wrote each of its steps and wrote its end, and how
-- many times an end was written. Under the ownership rule (one owner per
-- trial, every write fenced by the owner's epoch) a trial's steps carry its
-- creator's epoch, an end written under another epoch is a takeover's
-- interrupt, and every trial is ended once; `tandem bench faults` checks
-- exactly this after its nemesis. 0: written without a lease (a tool or a
-- test writing the datastore directly).
ALTER TABLE trials ADD COLUMN epoch BIGINT NOT NULL DEFAULT 0;
ALTER TABLE trials ADD COLUMN end_epoch BIGINT;
ALTER TABLE trials ADD COLUMN ends INTEGER NOT NULL DEFAULT 0;
ALTER TABLE steps ADD COLUMN epoch BIGINT NOT NULL DEFAULT 0;
