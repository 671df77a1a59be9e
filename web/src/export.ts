// What the export buttons write: the file names, and the selected frames as frames.csv has them.

import { slug } from './dom';
import type { FrameProps } from './frames';
import { toCsv } from './frames';

/** The columns of `frames.csv`, in its order (the server's header, `CSV_FIELDS`, and
 * crates/store/src/sql/frames_csv.sql; a unit test holds them together). */
export const FRAMES_CSV_COLUMNS = [
  'frame_index', 'stamp_ns', 'lat', 'lon', 'altitude_m', 'heading_deg', 'position_source',
  'validation_pct', 'road_precision', 'road_iou', 'fp_rate', 'band', 'unscored_reason', 'true_positive',
  'false_negative', 'false_positive', 'true_negative', 'lidar_road_pixels', 'lidar_non_road_pixels',
  'rings_used', 'scans_accumulated', 'lower_half_coverage', 'pose_source', 'deskewed',
  'largest_pose_gap_s', 'scan_offset_s', 'occluded_points', 'path_source', 'forward_source',
  'ego_lane_coverage', 'mean_luma', 'over_exposed_fraction',
  'under_exposed_fraction', 'shadow_spread', 'shadow_bimodality', 'shadow_class', 'sun_elevation_deg',
  'sun_azimuth_deg', 'sun_azimuth_relative_deg', 'sun_in_view', 'suggested_condition',
] as const;

/** An export's file name without extension: the evaluation's name (`model · drive`) and the
 * random tail of its id (the last 12 hex digits: a UUIDv7 starts with its creation time, so two
 * evaluations made in the same minute share their first digits). */
export function exportName(id: string | null, label: string): string {
  if (!id) return 'roadtruth-frames';
  const tail = id.replace(/-/g, '').slice(-12);
  return `${slug(label.replace(' · ', '-'))}-${tail}`;
}

/** The lines of the server's frames.csv (`text`) whose `frame_index` is in `indices`, header
 * first: its columns, order and number formats kept. */
export function selectCsvLines(text: string, indices: Iterable<number | string>): string {
  const keep = new Set([...indices].map(String));
  const lines = text.split('\n');
  const header = lines[0].split(',');
  const at = header.indexOf('frame_index');
  if (at < 0) throw new Error('frames.csv has no frame_index');
  const rows = lines.slice(1).filter((l) => l !== '' && keep.has(l.split(',')[at]));
  return `${[lines[0], ...rows].join('\n')}\n`;
}

/** Frames held in the page as frames.csv's columns in its order (when the server's file
 * cannot be had); properties that are not columns (`overlay_key`) are left out. */
export function framesCsv(frames: FrameProps[]): string {
  return toCsv(frames, FRAMES_CSV_COLUMNS);
}
