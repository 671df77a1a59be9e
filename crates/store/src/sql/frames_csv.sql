-- One page of frames.csv: $1 the evaluation, $2 after this frame index (null: from the start),
-- $3 the page size. The columns are the fields of the offline frames.csv, in its order
-- (search::CSV_FIELDS; a test holds the two together).
SELECT frame_index, stamp_ns, lat, lon, altitude_m, heading_deg, position_source,
    validation_pct, road_precision, road_iou, fp_rate, band, unscored_reason, true_positive,
    false_negative, false_positive, true_negative, lidar_road_pixels, lidar_non_road_pixels,
    rings_used, scans_accumulated, lower_half_coverage, pose_source, deskewed,
    largest_pose_gap_s, scan_offset_s, occluded_points, path_source, forward_source,
    ego_lane_coverage, mean_luma, over_exposed_fraction,
    under_exposed_fraction, shadow_spread, shadow_bimodality, shadow_class, sun_elevation_deg,
    sun_azimuth_deg, sun_azimuth_relative_deg, sun_in_view, suggested_condition
FROM frames
WHERE evaluation_id = $1 AND frame_index > coalesce($2::bigint, -1)
ORDER BY frame_index
LIMIT $3
