-- Trials and their steps. Portable SQL: the same file migrates SQLite and
-- PostgreSQL. Times are microseconds since the Unix epoch; small arrays are
-- JSON text; booleans are 0/1 integers (sqlx's Any driver decodes no SQLite BOOLEAN).
CREATE TABLE trials (
    id TEXT PRIMARY KEY,
    kind TEXT NOT NULL,
    human TEXT NOT NULL,
    agent_version TEXT NOT NULL,
    spec_json TEXT NOT NULL,
    layout_json TEXT NOT NULL,
    started_us BIGINT NOT NULL,
    ended_us BIGINT,
    outcome TEXT,
    metrics_json TEXT
);

CREATE INDEX trials_by_start ON trials (started_us);

CREATE TABLE steps (
    trial_id TEXT NOT NULL REFERENCES trials (id),
    step INTEGER NOT NULL,
    state_json TEXT NOT NULL,
    trees_json TEXT NOT NULL,
    human_action INTEGER NOT NULL,
    agent_action INTEGER,
    executed_action INTEGER NOT NULL,
    overridden INTEGER NOT NULL,
    z1_json TEXT NOT NULL,
    r1 INTEGER NOT NULL,
    r2 DOUBLE PRECISION NOT NULL,
    reward DOUBLE PRECISION NOT NULL,
    event TEXT NOT NULL,
    terminated INTEGER NOT NULL,
    truncated INTEGER NOT NULL,
    time_us BIGINT NOT NULL,
    PRIMARY KEY (trial_id, step)
);
