-- Trajectory blobs in an object store (`--blob-store`, src/store/blob.rs): a result written by a worker with a blob
-- store keeps its blocks there, as one object, and its `trajectories` row keeps the object's key, size and SHA-256
-- and the byte length of each block (in the order of `trajectory_chunks`: column by column, block by block), so a
-- read can fetch one block by its byte range. `data` is then empty and no `trajectory_chunks` rows are written.
-- Without a blob store the columns stay NULL and the blocks are in the database, as before.

ALTER TABLE trajectories
    ADD COLUMN blob_key         TEXT,
    ADD COLUMN blob_size        BIGINT,
    ADD COLUMN blob_sha256      BYTEA,
    ADD COLUMN blob_chunk_sizes BIGINT[],
    ADD CONSTRAINT trajectories_blob_complete CHECK (
        (blob_key IS NULL AND blob_size IS NULL AND blob_sha256 IS NULL AND blob_chunk_sizes IS NULL)
        OR (blob_key IS NOT NULL AND blob_size >= 0 AND octet_length(blob_sha256) = 32
            AND blob_chunk_sizes IS NOT NULL));

-- The orphan sweep asks which listed keys a row references.
CREATE UNIQUE INDEX trajectories_blob_key ON trajectories (blob_key) WHERE blob_key IS NOT NULL;
