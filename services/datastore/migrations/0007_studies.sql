-- Studies (tandem.v1.Studies): a definition (its JSON form, `tandem-proto`'s
-- StudyJson), its participants by code, what each did when (events), their
-- questionnaire answers, and which trial played which episode. A recruitment
-- id is kept only as SHA-256 of the study's salt and the id.
CREATE TABLE studies (
    name TEXT PRIMARY KEY,
    definition_json TEXT NOT NULL,
    salt TEXT NOT NULL,
    created_us BIGINT NOT NULL
);

CREATE TABLE participants (
    code TEXT PRIMARY KEY,
    study TEXT NOT NULL REFERENCES studies (name),
    idx INTEGER NOT NULL,
    order_json TEXT NOT NULL,
    recruitment_hash TEXT,
    created_us BIGINT NOT NULL,
    consented_us BIGINT,
    finished_us BIGINT,
    UNIQUE (study, idx)
);

-- A trial row is written by the recorder a moment after the trial starts,
-- so no foreign key to trials here. `block` is the block's index, -1 for
-- the practice.
CREATE TABLE study_trials (
    trial_id TEXT PRIMARY KEY,
    code TEXT NOT NULL REFERENCES participants (code),
    block INTEGER NOT NULL,
    episode INTEGER NOT NULL,
    started_us BIGINT NOT NULL
);

CREATE INDEX study_trials_by_code ON study_trials (code);

CREATE TABLE answers (
    code TEXT NOT NULL REFERENCES participants (code),
    block INTEGER NOT NULL,
    item TEXT NOT NULL,
    value INTEGER NOT NULL,
    answered_us BIGINT NOT NULL,
    PRIMARY KEY (code, block, item)
);

-- enrolled, consented, trial_started, answered, finished; block and
-- episode where the event has them (block -1: the practice).
CREATE TABLE study_events (
    code TEXT NOT NULL REFERENCES participants (code),
    time_us BIGINT NOT NULL,
    event TEXT NOT NULL,
    block INTEGER,
    episode INTEGER,
    trial_id TEXT
);

CREATE INDEX study_events_by_code ON study_events (code, time_us);
