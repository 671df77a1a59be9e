-- Statistics of the frames inside an area, per evaluation, in one statement: $1 the
-- evaluations (uuid[], in the order of the answer), the area as $2 bbox corners, $3 GeoJSON or
-- $4 a region id (area::area_sql). Quantiles interpolate (percentile_cont); the histogram has
-- 100 bins of 1 %, 100 % in the last (as the offline summary.json).
-- The statement starts `WITH area AS (SELECT <area> AS g),` (added in stats.rs).
inside AS MATERIALIZED (
    SELECT f.evaluation_id, f.validation_pct, f.band, f.unscored_reason
    FROM frames f, area
    WHERE f.evaluation_id = ANY($1::uuid[]) AND ST_Intersects(f.geom, area.g)
),
per AS (
    SELECT evaluation_id, count(*) AS total, count(validation_pct) AS scored,
        count(*) FILTER (WHERE band = 1) AS b1, count(*) FILTER (WHERE band = 2) AS b2,
        count(*) FILTER (WHERE band = 3) AS b3, count(*) FILTER (WHERE band = 4) AS b4,
        avg(validation_pct) AS mean,
        percentile_cont(0.5) WITHIN GROUP (ORDER BY validation_pct) AS median,
        percentile_cont(0.1) WITHIN GROUP (ORDER BY validation_pct) AS p10
    FROM inside
    GROUP BY evaluation_id
),
bins AS (
    SELECT evaluation_id, jsonb_object_agg(bin, n) AS bins
    FROM (SELECT evaluation_id, least(width_bucket(validation_pct, 0, 100, 100), 100) - 1 AS bin,
                 count(*) AS n
          FROM inside WHERE validation_pct IS NOT NULL GROUP BY 1, 2) b
    GROUP BY evaluation_id
),
reasons AS (
    SELECT evaluation_id, jsonb_object_agg(unscored_reason, n) AS reasons
    FROM (SELECT evaluation_id, unscored_reason, count(*) AS n
          FROM inside WHERE unscored_reason IS NOT NULL GROUP BY 1, 2) r
    GROUP BY evaluation_id
)
SELECT e.id, ev.id IS NOT NULL AS found,
    coalesce(per.total, 0) AS total, coalesce(per.scored, 0) AS scored,
    coalesce(per.b1, 0) AS b1, coalesce(per.b2, 0) AS b2,
    coalesce(per.b3, 0) AS b3, coalesce(per.b4, 0) AS b4,
    per.mean, per.median, per.p10,
    coalesce(bins.bins, '{}'::jsonb) AS bins, coalesce(reasons.reasons, '{}'::jsonb) AS reasons
FROM unnest($1::uuid[]) WITH ORDINALITY AS e(id, n)
LEFT JOIN evaluations ev ON ev.id = e.id
LEFT JOIN per ON per.evaluation_id = e.id
LEFT JOIN bins ON bins.evaluation_id = e.id
LEFT JOIN reasons ON reasons.evaluation_id = e.id
ORDER BY e.n
