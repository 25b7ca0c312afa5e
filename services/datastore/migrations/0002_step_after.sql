-- The state after each step (JSON, like state_json); NULL in steps recorded
-- before it was kept.
ALTER TABLE steps ADD COLUMN after_json TEXT;
