-- The planner's view of how bands and scores depend on the evaluation. Without it the
-- selectivity of `band = ANY(…)` is the whole table's (a quarter of 1 M bench frames in bands
-- 3–4), not the evaluation's (159 of its 50 000): a filtered frames page then ANDs the band
-- index with a GiST scan of 48 000 rows (7 ms) instead of reading 159 (BENCHMARKS.md,
-- "API at 1 M frames"). The statistics are gathered by ANALYZE, as the others are.
CREATE STATISTICS frames_evaluation_band_stats (mcv, dependencies) ON evaluation_id, band FROM frames;
