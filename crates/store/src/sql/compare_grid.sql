-- The grid of a comparison: scored frames of $1 (a) and $2 (b) inside the bbox $3 (corners,
-- WGS 84), in squares of $4 units of EPSG:3857 aligned on its origin (cell (i, j) spans
-- [i·s, (i+1)·s) × [j·s, (j+1)·s)); per cell the frames and mean of each, and the cell as a
-- GeoJSON Polygon in WGS 84.
WITH located AS (
    SELECT f.evaluation_id, f.validation_pct, ST_Transform(f.geom, 3857) AS p
    FROM frames f
    WHERE f.evaluation_id IN ($1, $2) AND f.validation_pct IS NOT NULL
      -- ST_Intersects, not a bare &&: the index's boxes are single precision, so && alone
      -- lets in points just outside the bbox.
      AND ST_Intersects(f.geom, ST_MakeEnvelope(($3::float8[])[1], ($3::float8[])[2],
                                                ($3::float8[])[3], ($3::float8[])[4], 4326))
),
cells AS (
    SELECT floor(ST_X(p) / $4::float8)::bigint AS i, floor(ST_Y(p) / $4::float8)::bigint AS j,
        count(*) FILTER (WHERE evaluation_id = $1) AS frames_a,
        avg(validation_pct) FILTER (WHERE evaluation_id = $1) AS mean_a,
        count(*) FILTER (WHERE evaluation_id = $2) AS frames_b,
        avg(validation_pct) FILTER (WHERE evaluation_id = $2) AS mean_b
    FROM located
    GROUP BY 1, 2
)
SELECT i, j, frames_a, mean_a, frames_b, mean_b,
    ST_AsGeoJSON(ST_Transform(ST_MakeEnvelope(i * $4::float8, j * $4::float8, (i + 1) * $4::float8,
                                              (j + 1) * $4::float8, 3857), 4326), 9) AS cell
FROM cells
ORDER BY j, i
