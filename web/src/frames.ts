// The frames of an evaluation in the page's memory (from frames.geojson), and the selection a
// user makes of them: bands, condition class, time window, region. The same selection drives
// the map's filter, the exports and the statistics computed in the browser.

import { type AreaStats, call, urls } from './api';
import { bandOf, type Band } from './bands';

/** The properties of one frame (every stored column; see migrations/0001 `frames`). */
export interface FrameProps {
  frame_index: number;
  stamp_ns: number;
  lat: number | null;
  lon: number | null;
  position_source: string;
  validation_pct: number | null;
  road_precision: number | null;
  road_iou: number | null;
  fp_rate: number | null;
  band: number | null;
  unscored_reason: string | null;
  lower_half_coverage: number | null;
  rings_used: number | null;
  scans_accumulated: number | null;
  lidar_road_pixels: number | null;
  pose_source: string | null;
  path_source: string | null;
  forward_source: string | null;
  ego_lane_coverage: number | null;
  mean_luma: number | null;
  over_exposed_fraction: number | null;
  under_exposed_fraction: number | null;
  shadow_spread: number | null;
  shadow_class: string | null;
  sun_elevation_deg: number | null;
  sun_azimuth_deg: number | null;
  sun_azimuth_relative_deg: number | null;
  sun_in_view: boolean | null;
  suggested_condition: string | null;
  overlay_key: string | null;
  [key: string]: unknown;
}

export type FrameFeature = GeoJSON.Feature<GeoJSON.Point, FrameProps>;

/** More frames than this (an hour at 10 Hz is 36 000) are not held in memory: the map then
 * relies on vector tiles alone, and exports come from the server. */
export const MEMORY_LIMIT = 50_000;

/** The frames.geojson of an evaluation. */
export async function loadFrames(evaluation: string, signal?: AbortSignal): Promise<FrameFeature[]> {
  const response = await call(urls.framesGeojson(evaluation), { signal });
  const collection = (await response.json()) as GeoJSON.FeatureCollection<GeoJSON.Point, FrameProps>;
  return collection.features;
}

/** The condition classes a frame can be filtered by: `field=value`. */
export const CONDITION_CLASSES: { field: keyof FrameProps; value: string; label: string }[] = [
  { field: 'suggested_condition', value: 'good_quality', label: 'good quality' },
  { field: 'suggested_condition', value: 'poor_exposure', label: 'poor exposure' },
  { field: 'suggested_condition', value: 'direct_sunlight', label: 'direct sunlight' },
  { field: 'shadow_class', value: 'none', label: 'shadow: none' },
  { field: 'shadow_class', value: 'moderate', label: 'shadow: moderate' },
  { field: 'shadow_class', value: 'strong', label: 'shadow: strong' },
  { field: 'shadow_class', value: 'full', label: 'shadow: road wholly in shade' },
];

/** A region drawn on the map: a bbox or a polygon ring (lon, lat). */
export type Region =
  | { kind: 'bbox'; bbox: [number, number, number, number] }
  | { kind: 'polygon'; ring: [number, number][] };

export interface Selection {
  /** Bands shown; 0 stands for unscored frames. */
  bands: Set<number>;
  /** `field=value` of CONDITION_CLASSES, or '' for all. */
  condition: string;
  /** Inclusive stamp window (ns), or null for the whole drive. */
  time: [number, number] | null;
  region: Region | null;
}

export function emptySelection(): Selection {
  return { bands: new Set([0, 1, 2, 3, 4]), condition: '', time: null, region: null };
}

/** Whether a selection narrows anything beyond the bands. */
export function narrowsBeyondBands(s: Selection): boolean {
  return s.condition !== '' || s.time !== null;
}

export function frameBand(p: FrameProps): number {
  return typeof p.band === 'number' && p.band >= 1 && p.band <= 4 ? p.band : 0;
}

export function matches(f: FrameFeature, s: Selection, withRegion = true): boolean {
  const p = f.properties;
  if (!s.bands.has(frameBand(p))) return false;
  if (s.condition) {
    const [field, value] = s.condition.split('=');
    if (String(p[field] ?? '') !== value) return false;
  }
  if (s.time && (p.stamp_ns < s.time[0] || p.stamp_ns > s.time[1])) return false;
  if (withRegion && s.region && !inRegion(f.geometry.coordinates as [number, number], s.region)) {
    return false;
  }
  return true;
}

export function inRegion([lon, lat]: [number, number], region: Region): boolean {
  if (region.kind === 'bbox') {
    const [w, s, e, n] = region.bbox;
    return lon >= w && lon <= e && lat >= s && lat <= n;
  }
  // Even-odd ray casting on the ring (planar in degrees, fine at a drive's scale).
  let inside = false;
  const ring = region.ring;
  for (let i = 0, j = ring.length - 1; i < ring.length; j = i++) {
    const [xi, yi] = ring[i];
    const [xj, yj] = ring[j];
    if (yi > lat !== yj > lat && lon < ((xj - xi) * (lat - yi)) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}

/** The GeoJSON geometry of a region (a closed Polygon). */
export function regionGeometry(region: Region): GeoJSON.Polygon {
  if (region.kind === 'bbox') {
    const [w, s, e, n] = region.bbox;
    return { type: 'Polygon', coordinates: [[[w, s], [e, s], [e, n], [w, n], [w, s]]] };
  }
  const ring = [...region.ring];
  const [first, last] = [ring[0], ring[ring.length - 1]];
  if (first[0] !== last[0] || first[1] !== last[1]) ring.push(first);
  return { type: 'Polygon', coordinates: [ring] };
}

/** The API's intervals (roadtruth-stats), which the browser does not compute. */
type IntervalFields = 'mean_validation_pct_ci' | 'effective_frames' | 'band_shares' | 'by_condition';

/** Statistics of frames, the shape of the API's `AreaStats` (computed in the browser, no intervals). */
export type LocalStats = Omit<AreaStats, 'evaluation' | IntervalFields> & Partial<Pick<AreaStats, IntervalFields>>;

/** The same definitions as the server: 1 % bins with 100 % in the last, interpolated quantiles. */
export function statsOf(frames: FrameProps[]): LocalStats {
  const scores: number[] = [];
  const band_counts: Record<string, number> = {};
  const unscored_by_reason: Record<string, number> = {};
  const histogram = new Array<number>(100).fill(0);
  for (const p of frames) {
    if (typeof p.validation_pct === 'number') {
      scores.push(p.validation_pct);
      const band = String(frameBand(p) || bandOf(p.validation_pct));
      band_counts[band] = (band_counts[band] ?? 0) + 1;
      histogram[Math.min(99, Math.max(0, Math.floor(p.validation_pct)))] += 1;
    } else {
      const reason = p.unscored_reason ?? 'unknown';
      unscored_by_reason[reason] = (unscored_by_reason[reason] ?? 0) + 1;
    }
  }
  scores.sort((a, b) => a - b);
  const mean = scores.length ? scores.reduce((a, b) => a + b, 0) / scores.length : null;
  return {
    frames_total: frames.length,
    frames_scored: scores.length,
    band_counts,
    mean_validation_pct: mean,
    median_validation_pct: quantile(scores, 0.5),
    p10_validation_pct: quantile(scores, 0.1),
    histogram,
    unscored_by_reason,
  };
}

function quantile(sorted: number[], q: number): number | null {
  if (sorted.length === 0) return null;
  const pos = q * (sorted.length - 1);
  const lo = Math.floor(pos);
  const hi = Math.ceil(pos);
  return sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo);
}

/** Mean validation % per condition class (the paper's camera-condition figure). */
export function byCondition(frames: FrameProps[]): { label: string; frames: number; mean: number | null }[] {
  return CONDITION_CLASSES.map(({ field, value, label }) => {
    const scores = frames
      .filter((p) => String(p[field] ?? '') === value && typeof p.validation_pct === 'number')
      .map((p) => p.validation_pct as number);
    return {
      label,
      frames: scores.length,
      mean: scores.length ? scores.reduce((a, b) => a + b, 0) / scores.length : null,
    };
  });
}

/** CSV of frames (RFC 4180 quoting): the columns `only`, in that order, or every property. */
export function toCsv(frames: FrameProps[], only?: readonly string[]): string {
  const columns: string[] = only ? [...only] : [];
  const seen = new Set<string>();
  for (const p of only ? [] : frames) {
    for (const k of Object.keys(p)) {
      if (!seen.has(k)) {
        seen.add(k);
        columns.push(k);
      }
    }
  }
  const cell = (v: unknown): string => {
    if (v === null || v === undefined) return '';
    const s = typeof v === 'object' ? JSON.stringify(v) : String(v);
    return /[",\n\r]/.test(s) ? `"${s.replace(/"/g, '""')}"` : s;
  };
  const lines = [columns.join(',')];
  for (const p of frames) lines.push(columns.map((c) => cell(p[c])).join(','));
  return `${lines.join('\n')}\n`;
}

export type { Band };
