-- A one-row table that `GET /readyz` writes in a transaction it rolls back: proof that a write can start and that
-- the file is writable, without storing anything.
CREATE TABLE readiness_probe (
    id         INTEGER PRIMARY KEY NOT NULL,
    checked_at TEXT NOT NULL
);
