-- One vector tile (Store::tile) as a function, so its statement is planned once per
-- connection, as migration 0006 did for region statistics: as a prepared statement it was
-- planned on every call (0.87 ms of a 12 ms statement under load; a custom plan folds the
-- tile's envelope to a constant and so always looked cheaper; BENCHMARKS.md).
--
-- Layer `frames`: the evaluation's located frames; layer `track`: its recording's GNSS track.
-- Candidates are found in WGS 84 (the (evaluation, geom) GiST index) inside the tile grown by
-- its buffer, and clipped in EPSG:3857. Two layers concatenated are one tile (MVT layers are a
-- repeated field). `p_extent` is the tile's coordinate space, `p_buffer` the margin around it
-- in those units.
CREATE FUNCTION roadtruth_tile(
    p_z integer, p_x integer, p_y integer, p_evaluation uuid, p_extent integer, p_buffer integer
)
RETURNS bytea
LANGUAGE plpgsql STABLE PARALLEL SAFE
SET plan_cache_mode = force_generic_plan
AS $$
DECLARE
    tile geometry := ST_TileEnvelope(p_z, p_x, p_y);
    search geometry := ST_Transform(
        ST_TileEnvelope(p_z, p_x, p_y, margin => p_buffer::float8 / p_extent::float8), 4326);
    frames_layer bytea;
    track_layer bytea;
BEGIN
    SELECT ST_AsMVT(points, 'frames', p_extent, 'geom') INTO frames_layer
    FROM (
        SELECT ST_AsMVTGeom(ST_Transform(f.geom, 3857), tile, p_extent, p_buffer, true) AS geom,
            f.frame_index, coalesce(f.band, 0)::int4 AS band, f.validation_pct,
            f.unscored_reason
        FROM frames f
        WHERE f.evaluation_id = p_evaluation AND f.geom && search
    ) points
    WHERE geom IS NOT NULL;
    SELECT ST_AsMVT(track, 'track', p_extent, 'geom') INTO track_layer
    FROM (
        SELECT ST_AsMVTGeom(ST_Transform(r.track, 3857), tile, p_extent, p_buffer, true) AS geom,
            r.id::text AS recording_id
        FROM evaluations e
        JOIN recordings r ON r.id = e.recording_id
        WHERE e.id = p_evaluation AND r.track && search
    ) track
    WHERE geom IS NOT NULL;
    RETURN coalesce(frames_layer, ''::bytea) || coalesce(track_layer, ''::bytea);
END
$$;
