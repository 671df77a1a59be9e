-- Region statistics with intervals (issue 25). The moving-block bootstrap of stats.rs needs
-- the scores in time order, the band shares the bands of the same frames, and the condition
-- classes' means the classes of the same frames. The function of 0006 with the scored frames'
-- index, score, band, suggested condition and shadow class as five aligned arrays (the
-- aggregates of one scan see its rows in one order, and all five have the same FILTER);
-- stats.rs puts them in time order by the index (a sort in Rust of a few hundred keys, not
-- one per array in the statement). A new result row type, so the function is dropped first.
DROP FUNCTION roadtruth_area_stats(uuid[], geometry);
CREATE FUNCTION roadtruth_area_stats(p_evaluations uuid[], p_area geometry)
RETURNS TABLE (
    id uuid, found boolean, total bigint,
    b1 bigint, b2 bigint, b3 bigint, b4 bigint,
    idx bigint[], pcts double precision[], bands smallint[], suggested text[], shadows text[],
    reasons text[]
)
LANGUAGE plpgsql STABLE PARALLEL SAFE
SET plan_cache_mode = force_generic_plan
AS $$
#variable_conflict use_column
BEGIN
    RETURN QUERY
    SELECT e.id, ev.id IS NOT NULL, i.total, i.b1, i.b2, i.b3, i.b4,
        coalesce(i.idx, '{}'), coalesce(i.pcts, '{}'), coalesce(i.bands, '{}'),
        coalesce(i.suggested, '{}'), coalesce(i.shadows, '{}'), coalesce(i.reasons, '{}')
    FROM unnest(p_evaluations) WITH ORDINALITY AS e(id, n)
    LEFT JOIN evaluations ev ON ev.id = e.id
    CROSS JOIN LATERAL (
        SELECT count(*) AS total,
            count(*) FILTER (WHERE f.band = 1) AS b1, count(*) FILTER (WHERE f.band = 2) AS b2,
            count(*) FILTER (WHERE f.band = 3) AS b3, count(*) FILTER (WHERE f.band = 4) AS b4,
            array_agg(f.frame_index) FILTER (WHERE f.validation_pct IS NOT NULL) AS idx,
            array_agg(f.validation_pct) FILTER (WHERE f.validation_pct IS NOT NULL) AS pcts,
            array_agg(f.band) FILTER (WHERE f.validation_pct IS NOT NULL) AS bands,
            array_agg(f.suggested_condition) FILTER (WHERE f.validation_pct IS NOT NULL)
                AS suggested,
            array_agg(f.shadow_class) FILTER (WHERE f.validation_pct IS NOT NULL) AS shadows,
            array_agg(f.unscored_reason) FILTER (WHERE f.unscored_reason IS NOT NULL) AS reasons
        FROM frames f
        WHERE f.evaluation_id = e.id AND ST_Intersects(f.geom, p_area)
    ) i
    ORDER BY e.n;
END
$$;
