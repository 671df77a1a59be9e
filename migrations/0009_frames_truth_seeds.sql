-- The truth's provenance and self-check per frame (issue "lidar truth that holds on real
-- drives"): where the walk was seeded from (recorded / extended / heading), where "forward"
-- came from (base_link / camera / lidar_x), and the share of the lane ahead's ground the walk
-- labels road. Frames written before this migration have them null.
ALTER TABLE frames
    ADD COLUMN IF NOT EXISTS path_source       text,
    ADD COLUMN IF NOT EXISTS forward_source    text,
    ADD COLUMN IF NOT EXISTS ego_lane_coverage double precision;
