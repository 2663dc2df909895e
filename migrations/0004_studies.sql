-- Studies: many experiments of one base spec (see src/study/). A study's children are ordinary rows of
-- `experiments` linked by `study_id`, with their place in the study (cell, variant index, replicate), whether
-- they keep their trajectory, and their bucket summary (src/study/buckets.rs).
--
-- `status` is `active` (children queued or running), `finalizing` (every child final; representatives and the
-- summary being computed), or final. `expanded` counts the children inserted so far: they are inserted in batches,
-- one transaction each, and a restart resumes the expansion at that index (a child is a function of its index).
CREATE TABLE studies (
    id          TEXT PRIMARY KEY NOT NULL,
    name        TEXT,
    status      TEXT NOT NULL
                CHECK (status IN ('active', 'finalizing', 'succeeded', 'failed', 'cancelled')),
    -- The study spec with its base normalised, as JSON text.
    spec        TEXT NOT NULL,
    total       INTEGER NOT NULL,
    expanded    INTEGER NOT NULL DEFAULT 0,
    -- The StudySummary as JSON text, once final.
    summary     TEXT,
    created_at  TEXT NOT NULL,
    finished_at TEXT
);

CREATE INDEX studies_status ON studies (status, id);

ALTER TABLE experiments ADD COLUMN study_id TEXT REFERENCES studies (id) ON DELETE CASCADE;
ALTER TABLE experiments ADD COLUMN study_cell INTEGER;
ALTER TABLE experiments ADD COLUMN study_variant INTEGER;
ALTER TABLE experiments ADD COLUMN study_replicate INTEGER;
-- Roles of a representative child (`best,median,nominal`…), set when the study is finalised.
ALTER TABLE experiments ADD COLUMN study_roles TEXT;
-- 0: the worker stores metrics and buckets only.
ALTER TABLE experiments ADD COLUMN keep_trajectory INTEGER NOT NULL DEFAULT 1;
ALTER TABLE experiments ADD COLUMN buckets BLOB;

CREATE INDEX experiments_study ON experiments (study_id, status);
CREATE INDEX experiments_study_key ON experiments (study_id, study_cell, study_variant, study_replicate);
