-- Resumable uploads (tus 1.0, SPEC §7). Bytes arrive in PATCH requests and are stored as parts,
-- each its own object (upload_parts); offset_bytes counts the bytes stored durably, so a client
-- resuming there loses nothing. When offset reaches length the parts are composed into the
-- recording's object, the recording is stored (or found by its sha256), and the parts go.
CREATE TABLE uploads (
    id            uuid PRIMARY KEY,
    length_bytes  bigint NOT NULL CHECK (length_bytes > 0),
    offset_bytes  bigint NOT NULL DEFAULT 0 CHECK (offset_bytes BETWEEN 0 AND length_bytes),
    -- A display name only (sanitised by the server); never a path or an object key.
    filename      text NOT NULL CHECK (length(filename) BETWEEN 1 AND 255),
    -- The running SHA-256 of bytes [0, offset_bytes), serialised (sha2's SerializableState), so
    -- the file's hash needs no second read.
    sha256_state  bytea NOT NULL,
    -- The whole file's, once finished.
    sha256        text CHECK (sha256 ~ '^[0-9a-f]{64}$'),
    status        text NOT NULL DEFAULT 'receiving' CHECK (status IN ('receiving', 'finished')),
    recording_id  uuid REFERENCES recordings (id) ON DELETE SET NULL,
    created_at    timestamptz NOT NULL DEFAULT now(),
    updated_at    timestamptz NOT NULL DEFAULT now(),
    CHECK (status <> 'finished' OR (offset_bytes = length_bytes AND sha256 IS NOT NULL))
);
-- For a sweep of stale uploads (not yet written: uploads idle for a day stay until deleted).
CREATE INDEX uploads_updated ON uploads (updated_at) WHERE status = 'receiving';

-- The stored parts of an upload, in order: part i holds bytes [start_bytes, start_bytes +
-- size_bytes). Keys are generated (uploads/<upload>/part-<index>-<random>), unique per write, so
-- two writers racing for one offset never overwrite each other's object.
CREATE TABLE upload_parts (
    upload_id    uuid NOT NULL REFERENCES uploads (id) ON DELETE CASCADE,
    part_index   integer NOT NULL CHECK (part_index >= 0),
    start_bytes  bigint NOT NULL CHECK (start_bytes >= 0),
    size_bytes   bigint NOT NULL CHECK (size_bytes > 0),
    object_key   text NOT NULL UNIQUE,
    PRIMARY KEY (upload_id, part_index),
    CONSTRAINT upload_parts_contiguous UNIQUE (upload_id, start_bytes)
);
