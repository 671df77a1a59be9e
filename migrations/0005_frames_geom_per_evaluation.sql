-- Every statement that filters frames by place also names the evaluation, so the GiST on
-- (evaluation_id, geom) of 0003 serves them all. The whole-table GiST on geom only tempted
-- the planner into ANDing it with the (evaluation_id, band) index: a filtered frames page over
-- 1 M frames scanned 48 000 of its entries to keep 11 rows (BENCHMARKS.md, "API at 1 M
-- frames"). It also cost every frame insert an index update.
DROP INDEX IF EXISTS frames_geom_gist;
