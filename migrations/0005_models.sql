-- The model registry (src/store/models.rs): uploaded URDF models. Built-in models (crates/urdf's `BUILTIN`) are
-- compiled in and never stored. A spec names its model by id, so a study of 10⁵ runs stores the URDF once.
--
-- `sha256` is the hex SHA-256 of the URDF text; uploading the same text with the same name again returns the row
-- already stored (one row per (sha256, name)). `summary` is the derived ModelSummary as JSON text (joints with their
-- types and limits, masses, link count), computed once at upload.
CREATE TABLE models (
    id         TEXT PRIMARY KEY NOT NULL,
    name       TEXT NOT NULL,
    urdf       TEXT NOT NULL,
    sha256     TEXT NOT NULL,
    summary    TEXT NOT NULL,
    created_at TEXT NOT NULL
);

CREATE UNIQUE INDEX models_content ON models (sha256, name);
