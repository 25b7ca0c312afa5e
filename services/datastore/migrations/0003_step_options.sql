-- Each step as the hierarchy's options, timed by the crane (JSON); NULL in
-- steps recorded before options existed.
ALTER TABLE steps ADD COLUMN options_json TEXT;
