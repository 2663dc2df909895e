-- Trajectories in blocks of rows (encoding f64le-shuffle-zstd-chunks, see src/store/codec.rs), so that a read
-- streams one block per column at a time instead of loading and decoding the whole result.
--
-- `trajectories` keeps one row per result: for the chunked encoding its `data` is empty and `chunk_rows` says how
-- many rows a block holds; rows stored before (one blob, `chunk_rows` NULL) are still read.
ALTER TABLE trajectories ADD COLUMN chunk_rows INTEGER;

CREATE TABLE trajectory_chunks (
    experiment_id TEXT NOT NULL REFERENCES experiments (id) ON DELETE CASCADE,
    -- Column index in `trajectories.column_names` and block index within the column.
    col           INTEGER NOT NULL,
    chunk         INTEGER NOT NULL,
    data          BLOB NOT NULL,
    PRIMARY KEY (experiment_id, col, chunk)
);
