-- Questionnaire items beyond scales (free text, one or several options):
-- their answer is `text` (the text, the option, or a JSON array of the
-- options), and `value` is 0 for them; a scale's answer is `value` with
-- `text` NULL. A participant who withdrew has `withdrawn_us`.
ALTER TABLE answers ADD COLUMN text TEXT;
ALTER TABLE participants ADD COLUMN withdrawn_us BIGINT;
