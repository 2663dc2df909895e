-- The model registry on PostgreSQL (src/store/pg/models.rs), as migrations/0005_models.sql on SQLite: uploaded URDF
-- models, one row per (sha256, name); `summary` is the derived ModelSummary as JSON text, computed at upload.
CREATE TABLE models (
    id         UUID PRIMARY KEY,
    name       TEXT NOT NULL,
    urdf       TEXT NOT NULL,
    sha256     TEXT NOT NULL,
    summary    TEXT NOT NULL,
    created_at TIMESTAMPTZ NOT NULL
);

CREATE UNIQUE INDEX models_content ON models (sha256, name);
