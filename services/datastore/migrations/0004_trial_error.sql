-- Why a trial ended early (a peer failed, its orchestrator stopped); NULL
-- for trials that ended by the rules, or were recorded before it was kept.
ALTER TABLE trials ADD COLUMN error TEXT;
