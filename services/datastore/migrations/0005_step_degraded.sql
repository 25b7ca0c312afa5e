-- Steps at which the agent or the encoder could not be reached (the trial's
-- fallback stood in, or the agent saw z1 = 0); 0 in steps recorded before.
ALTER TABLE steps ADD COLUMN degraded INTEGER NOT NULL DEFAULT 0;
