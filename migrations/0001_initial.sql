-- roadtruth schema (SPEC §5, §6). #[sqlx::test] creates each test database bare, so the
-- extension is created here, not by the cluster's setup.
CREATE EXTENSION IF NOT EXISTS postgis;

-- One drive. Stored once per content (sha256); the object store holds its bytes under
-- object_key (one object, or a prefix holding a folder recording's files).
CREATE TABLE recordings (
    id          uuid PRIMARY KEY,
    name        text NOT NULL CHECK (length(name) BETWEEN 1 AND 512),
    format      text,
    size_bytes  bigint NOT NULL CHECK (size_bytes >= 0),
    sha256      text NOT NULL UNIQUE CHECK (sha256 ~ '^[0-9a-f]{64}$'),
    object_key  text NOT NULL,
    is_folder   boolean NOT NULL DEFAULT false,
    status      text NOT NULL DEFAULT 'pending'
                CHECK (status IN ('pending', 'indexing', 'ready', 'failed')),
    error       text,
    summary     jsonb,
    track       geometry(LineString, 4326),
    start_time  timestamptz,
    end_time    timestamptz,
    duration_s  double precision,
    tags        text[] NOT NULL DEFAULT '{}',
    -- Manual conditions (SPEC §2): good_quality, poor_exposure, direct_sunlight, shadow.
    conditions  jsonb NOT NULL DEFAULT '{}',
    owner       text,
    created_at  timestamptz NOT NULL DEFAULT now()
);
CREATE INDEX recordings_track_gist ON recordings USING gist (track);
CREATE INDEX recordings_tags_gin ON recordings USING gin (tags);
CREATE INDEX recordings_created ON recordings (created_at DESC, id);

-- A segmentation source. identity is what makes two models the same: the topic name for a
-- label topic, the content hash for a label folder or an ONNX model.
CREATE TABLE models (
    id          uuid PRIMARY KEY,
    name        text NOT NULL CHECK (length(name) BETWEEN 1 AND 256),
    kind        text NOT NULL CHECK (kind IN ('label_topic', 'label_dir', 'onnx')),
    identity    text NOT NULL,
    manifest    jsonb,
    object_key  text,
    sha256      text,
    created_at  timestamptz NOT NULL DEFAULT now(),
    CONSTRAINT models_kind_identity UNIQUE (kind, identity)
);

CREATE TABLE evaluations (
    id             uuid PRIMARY KEY,
    recording_id   uuid NOT NULL REFERENCES recordings (id) ON DELETE CASCADE,
    model_id       uuid NOT NULL REFERENCES models (id) ON DELETE RESTRICT,
    params         jsonb NOT NULL,
    params_hash    text NOT NULL,
    status         text NOT NULL DEFAULT 'queued'
                   CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    frames_total   bigint,
    frames_done    bigint NOT NULL DEFAULT 0,
    frames_scored  bigint NOT NULL DEFAULT 0,
    warnings       bigint NOT NULL DEFAULT 0,
    summary        jsonb,
    provenance     jsonb,
    error          text,
    created_at     timestamptz NOT NULL DEFAULT now(),
    started_at     timestamptz,
    finished_at    timestamptz,
    CONSTRAINT evaluations_once UNIQUE (recording_id, model_id, params_hash)
);
CREATE INDEX evaluations_model ON evaluations (model_id);
CREATE INDEX evaluations_status ON evaluations (status);
CREATE INDEX evaluations_created ON evaluations (created_at DESC, id);

-- The queue (SPEC §6). A job is claimable when queued and due, or running with an expired
-- lease (its worker died). lease_token changes with every claim, so a worker that lost its
-- lease can no longer finish or fail the job.
CREATE TABLE jobs (
    id                bigserial PRIMARY KEY,
    kind              text NOT NULL CHECK (kind IN ('index', 'evaluate')),
    recording_id      uuid REFERENCES recordings (id) ON DELETE CASCADE,
    evaluation_id     uuid REFERENCES evaluations (id) ON DELETE CASCADE,
    status            text NOT NULL DEFAULT 'queued'
                      CHECK (status IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')),
    attempts          integer NOT NULL DEFAULT 0,
    max_attempts      integer NOT NULL DEFAULT 3 CHECK (max_attempts >= 1),
    run_after         timestamptz NOT NULL DEFAULT now(),
    lease_owner       text,
    lease_token       uuid,
    lease_expires_at  timestamptz,
    heartbeat_at      timestamptz,
    cancel_requested  boolean NOT NULL DEFAULT false,
    last_error        text,
    created_at        timestamptz NOT NULL DEFAULT now(),
    started_at        timestamptz,
    finished_at       timestamptz,
    CHECK ((kind = 'index' AND recording_id IS NOT NULL)
        OR (kind = 'evaluate' AND evaluation_id IS NOT NULL))
);
CREATE INDEX jobs_due ON jobs (run_after, id) WHERE status = 'queued';
CREATE INDEX jobs_leased ON jobs (lease_expires_at) WHERE status = 'running';
CREATE INDEX jobs_evaluation ON jobs (evaluation_id);
CREATE INDEX jobs_recording ON jobs (recording_id);

-- Idle workers LISTEN on roadtruth_jobs; a job becoming due wakes them (polling is the fallback).
CREATE FUNCTION roadtruth_notify_job() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    PERFORM pg_notify('roadtruth_jobs', NEW.kind);
    RETURN NULL;
END $$;
CREATE TRIGGER jobs_notify AFTER INSERT OR UPDATE OF status, run_after ON jobs
    FOR EACH ROW WHEN (NEW.status = 'queued') EXECUTE FUNCTION roadtruth_notify_job();

-- One row per (evaluation, frame): every field of frames.csv, the same names.
CREATE TABLE frames (
    evaluation_id             uuid NOT NULL REFERENCES evaluations (id) ON DELETE CASCADE,
    frame_index               bigint NOT NULL CHECK (frame_index >= 0),
    stamp_ns                  bigint NOT NULL,
    geom                      geometry(Point, 4326),
    lat                       double precision,
    lon                       double precision,
    altitude_m                double precision,
    heading_deg               double precision,
    position_source           text NOT NULL,
    validation_pct            double precision,
    road_precision            double precision,
    road_iou                  double precision,
    fp_rate                   double precision,
    band                      smallint CHECK (band BETWEEN 1 AND 4),
    unscored_reason           text,
    true_positive             bigint,
    false_negative            bigint,
    false_positive            bigint,
    true_negative             bigint,
    lidar_road_pixels         bigint,
    lidar_non_road_pixels     bigint,
    rings_used                integer,
    scans_accumulated         integer,
    lower_half_coverage       double precision,
    pose_source               text,
    deskewed                  boolean,
    largest_pose_gap_s        double precision,
    scan_offset_s             double precision,
    occluded_points           bigint,
    mean_luma                 double precision,
    over_exposed_fraction     double precision,
    under_exposed_fraction    double precision,
    shadow_spread             double precision,
    shadow_bimodality         double precision,
    shadow_class              text,
    sun_elevation_deg         double precision,
    sun_azimuth_deg           double precision,
    sun_azimuth_relative_deg  double precision,
    sun_in_view               boolean,
    suggested_condition       text,
    overlay_key               text,
    PRIMARY KEY (evaluation_id, frame_index),
    CHECK ((validation_pct IS NULL) <> (unscored_reason IS NULL))
);
CREATE INDEX frames_geom_gist ON frames USING gist (geom);
CREATE INDEX frames_evaluation_band ON frames (evaluation_id, band);
CREATE INDEX frames_evaluation_score ON frames (evaluation_id, validation_pct);

-- Hashed API tokens (SPEC §7, §11): only the sha256 of a token is stored.
CREATE TABLE api_tokens (
    id            uuid PRIMARY KEY,
    token_sha256  text NOT NULL UNIQUE,
    role          text NOT NULL CHECK (role IN ('viewer', 'uploader', 'admin')),
    name          text NOT NULL DEFAULT '',
    created_at    timestamptz NOT NULL DEFAULT now(),
    last_used_at  timestamptz,
    revoked_at    timestamptz
);

CREATE TABLE regions (
    id          uuid PRIMARY KEY,
    name        text NOT NULL UNIQUE CHECK (length(name) BETWEEN 1 AND 256),
    geom        geometry(MultiPolygon, 4326) NOT NULL,
    created_at  timestamptz NOT NULL DEFAULT now()
);
CREATE INDEX regions_geom_gist ON regions USING gist (geom);
