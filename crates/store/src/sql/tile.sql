-- One vector tile: $1 z, $2 x, $3 y, $4 the evaluation, $5 the extent, $6 the buffer (tile
-- units). Layer `frames`: the evaluation's located frames; layer `track`: its recording's GNSS
-- track. Candidates are found in WGS 84 (the frames' GiST index) inside the tile grown by its
-- buffer, and clipped in EPSG:3857. Two layers concatenated are one tile (MVT layers are a
-- repeated field).
WITH bounds AS (
    SELECT ST_TileEnvelope($1, $2, $3) AS tile,
        ST_Transform(ST_TileEnvelope($1, $2, $3, margin => $6::float8 / $5::float8), 4326)
            AS search
),
points AS (
    SELECT ST_AsMVTGeom(ST_Transform(f.geom, 3857), b.tile, $5, $6, true) AS geom,
        f.frame_index, coalesce(f.band, 0)::int4 AS band, f.validation_pct, f.unscored_reason
    FROM frames f, bounds b
    WHERE f.evaluation_id = $4 AND f.geom && b.search
),
track AS (
    SELECT ST_AsMVTGeom(ST_Transform(r.track, 3857), b.tile, $5, $6, true) AS geom,
        r.id::text AS recording_id
    FROM evaluations e
    JOIN recordings r ON r.id = e.recording_id
    CROSS JOIN bounds b
    WHERE e.id = $4 AND r.track && b.search
)
SELECT coalesce((SELECT ST_AsMVT(points, 'frames', $5, 'geom') FROM points WHERE geom IS NOT NULL),
                ''::bytea)
    || coalesce((SELECT ST_AsMVT(track, 'track', $5, 'geom') FROM track WHERE geom IS NOT NULL),
                ''::bytea)
