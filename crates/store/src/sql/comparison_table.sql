-- The paper's Table II: per recording (with the tag $2, or every one when null) and per model
-- of $1, the latest succeeded evaluation and its frames' mean score, with measures of the
-- conditions from the same frames. One row per (recording, model); recordings in start order.
WITH latest AS (
    SELECT DISTINCT ON (e.recording_id, e.model_id) e.recording_id, e.model_id, e.id
    FROM evaluations e
    JOIN recordings r ON r.id = e.recording_id
    WHERE e.model_id = ANY($1::uuid[]) AND e.status = 'succeeded'
      AND ($2::text IS NULL OR r.tags @> ARRAY[$2::text])
    ORDER BY e.recording_id, e.model_id, e.finished_at DESC NULLS LAST, e.id DESC
)
SELECT r.id AS recording_id, r.name, r.start_time, r.tags, r.conditions,
    l.model_id, l.id AS evaluation_id, s.mean, s.pcts, s.scored, s.total, s.mean_shadow_spread,
    s.strong_shadow_fraction, s.mean_sun_elevation_deg, s.mean_over_exposed_fraction
FROM latest l
JOIN recordings r ON r.id = l.recording_id
CROSS JOIN LATERAL (
    SELECT avg(f.validation_pct) AS mean, count(f.validation_pct) AS scored, count(*) AS total,
        -- In time order, for the mean's interval (stats.rs).
        coalesce(array_agg(f.validation_pct ORDER BY f.frame_index)
            FILTER (WHERE f.validation_pct IS NOT NULL), '{}') AS pcts,
        avg(f.shadow_spread) AS mean_shadow_spread,
        avg((f.shadow_class = 'strong')::int::float8) AS strong_shadow_fraction,
        avg(f.sun_elevation_deg) AS mean_sun_elevation_deg,
        avg(f.over_exposed_fraction) AS mean_over_exposed_fraction
    FROM frames f
    WHERE f.evaluation_id = l.id
) s
ORDER BY r.start_time NULLS LAST, r.created_at, r.id, l.model_id
LIMIT 100000
