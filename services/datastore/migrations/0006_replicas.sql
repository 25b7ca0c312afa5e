-- The orchestrators sharing this datastore: where each is reached and until
-- when its lease holds (renewed while it runs). A trial's id begins with its
-- orchestrator's name; the trials of one whose lease ran out are marked
-- interrupted by the others.
CREATE TABLE replicas (
    name TEXT PRIMARY KEY,
    address TEXT NOT NULL,
    lease_until_us BIGINT NOT NULL
);
