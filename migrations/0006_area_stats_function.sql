-- Region statistics (Store::area_stats) as a function, so their statement is planned once per
-- connection. As a prepared statement, PostgreSQL planned it on every call: a custom plan
-- knows how many evaluations are asked (the generic one assumes 10) and so always looked
-- cheaper. That planning was 0.5 of ~3 ms per request (PostGIS reads its column statistics
-- for each plan; BENCHMARKS.md, "Region statistics computed afresh").
--
-- Per evaluation, in the order asked: whether it exists, its frames inside the area (scored
-- or not), scored frames per band, the scores as one array and the unscored frames' reasons
-- as another; stats.rs computes the mean, the quantiles and the histogram from the array
-- (sorting and binning here cost more than the index scan itself). One index scan of
-- (evaluation, area) and one plain aggregate per evaluation: no sort, no grouping.
CREATE FUNCTION roadtruth_area_stats(p_evaluations uuid[], p_area geometry)
RETURNS TABLE (
    id uuid, found boolean, total bigint,
    b1 bigint, b2 bigint, b3 bigint, b4 bigint,
    pcts double precision[], reasons text[]
)
LANGUAGE plpgsql STABLE PARALLEL SAFE
SET plan_cache_mode = force_generic_plan
AS $$
#variable_conflict use_column
BEGIN
    RETURN QUERY
    SELECT e.id, ev.id IS NOT NULL, i.total, i.b1, i.b2, i.b3, i.b4,
        coalesce(i.pcts, '{}'), coalesce(i.reasons, '{}')
    FROM unnest(p_evaluations) WITH ORDINALITY AS e(id, n)
    LEFT JOIN evaluations ev ON ev.id = e.id
    CROSS JOIN LATERAL (
        SELECT count(*) AS total,
            count(*) FILTER (WHERE f.band = 1) AS b1, count(*) FILTER (WHERE f.band = 2) AS b2,
            count(*) FILTER (WHERE f.band = 3) AS b3, count(*) FILTER (WHERE f.band = 4) AS b4,
            array_agg(f.validation_pct) FILTER (WHERE f.validation_pct IS NOT NULL) AS pcts,
            array_agg(f.unscored_reason) FILTER (WHERE f.unscored_reason IS NOT NULL) AS reasons
        FROM frames f
        WHERE f.evaluation_id = e.id AND ST_Intersects(f.geom, p_area)
    ) i
    ORDER BY e.n;
END
$$;
