-- The frames both $1 (a) and $2 (b) scored, matched by frame index, whose position in a lies
-- inside the bbox $3 (corners, WGS 84): both scores, a's condition classes and a's cell of
-- $4 EPSG:3857 units (the grid of compare_grid.sql), in time order.
SELECT a.frame_index, a.validation_pct AS a, b.validation_pct AS b,
    a.suggested_condition, a.shadow_class,
    floor(ST_X(ST_Transform(a.geom, 3857)) / $4::float8)::bigint AS i,
    floor(ST_Y(ST_Transform(a.geom, 3857)) / $4::float8)::bigint AS j
FROM frames a
JOIN frames b ON b.evaluation_id = $2 AND b.frame_index = a.frame_index
WHERE a.evaluation_id = $1 AND a.validation_pct IS NOT NULL AND b.validation_pct IS NOT NULL
  AND ST_Intersects(a.geom, ST_MakeEnvelope(($3::float8[])[1], ($3::float8[])[2],
                                            ($3::float8[])[3], ($3::float8[])[4], 4326))
ORDER BY a.frame_index
