// The one place that knows the server's URLs (SPEC §7) and how to call them: a change of a
// route is one edit here. Every call carries the bearer token; errors arrive as RFC 9457
// problem+json and are thrown as ApiError with the server's own message.

import { token, signOut } from './session';

/** The server's routes. Paths only: the page is served by the same origin as the API. */
export const urls = {
  config: '/config.json',
  openapi: '/api/v1/openapi.json',
  session: '/api/v1/session',
  recordings: '/api/v1/recordings',
  recording: (id: string) => `/api/v1/recordings/${enc(id)}`,
  uploads: '/api/v1/uploads',
  upload: (id: string) => `/api/v1/uploads/${enc(id)}`,
  models: '/api/v1/models',
  evaluations: '/api/v1/evaluations',
  evaluation: (id: string) => `/api/v1/evaluations/${enc(id)}`,
  events: (id: string) => `/api/v1/evaluations/${enc(id)}/events`,
  cancel: (id: string) => `/api/v1/evaluations/${enc(id)}/cancel`,
  framesGeojson: (id: string) => `/api/v1/evaluations/${enc(id)}/frames.geojson`,
  framesCsv: (id: string) => `/api/v1/evaluations/${enc(id)}/frames.csv`,
  frames: (id: string) => `/api/v1/evaluations/${enc(id)}/frames`,
  overlay: (id: string, index: number) =>
    `/api/v1/evaluations/${enc(id)}/frames/${index}/overlay.jpg`,
  tileJson: (id: string) => `/api/v1/evaluations/${enc(id)}/tiles.json`,
  /** The template MapLibre fills in; `{z}/{x}/{y}` stay literal. */
  tiles: (id: string) => `${location.origin}/tiles/{z}/{x}/{y}.mvt?evaluation=${enc(id)}`,
  regionStats: '/api/v1/regions/stats',
  compare: (a: string, b: string, bbox: number[], cellM: number) =>
    `/api/v1/compare?evaluations=${enc(a)},${enc(b)}&bbox=${bbox.map((v) => v.toFixed(7)).join(',')}&cell_m=${cellM}`,
  table: (models: string[], utcOffset: string, tag?: string) =>
    `/api/v1/comparisons/table?models=${models.map(enc).join(',')}&utc_offset=${enc(utcOffset)}${tag ? `&tag=${enc(tag)}` : ''}`,
};

function enc(s: string): string {
  return encodeURIComponent(s);
}

/** A failed call: the HTTP status and the server's problem detail. */
export class ApiError extends Error {
  constructor(
    readonly status: number,
    message: string,
    readonly type?: string,
  ) {
    super(message);
  }
}

/** The headers every API call carries. */
export function authHeaders(extra: Record<string, string> = {}): Record<string, string> {
  const t = token();
  return t ? { Authorization: `Bearer ${t}`, ...extra } : extra;
}

/** Whether `url` goes to this page's origin: only those requests may carry the token. */
export function sameOrigin(url: string): boolean {
  try {
    return new URL(url, location.href).origin === location.origin;
  } catch {
    return false;
  }
}

/** A fetch with the token; a non-2xx answer becomes an ApiError, a 401 also signs out. */
export async function call(url: string, init: RequestInit = {}): Promise<Response> {
  const headers = { ...authHeaders(), ...((init.headers as Record<string, string>) ?? {}) };
  const response = await fetch(url, { ...init, headers });
  if (response.ok) return response;
  let message = `${response.status} ${response.statusText}`;
  let type: string | undefined;
  try {
    const problem = await response.json();
    message = problem.detail ?? problem.title ?? message;
    type = problem.type;
  } catch {
    // Not problem+json (a proxy's page, say): the status line is all there is.
  }
  if (response.status === 401) signOut(`signed out: ${message}`);
  throw new ApiError(response.status, message, type);
}

/** GET and parse JSON. */
export async function getJson<T>(url: string, init: RequestInit = {}): Promise<T> {
  return (await call(url, init)).json() as Promise<T>;
}

/** Send JSON with `method` and parse the JSON answer. */
export async function sendJson<T>(method: string, url: string, body: unknown): Promise<T> {
  const response = await call(url, {
    method,
    headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify(body),
  });
  return response.json() as Promise<T>;
}

/** Every item of a paged list (`{items, next}`), following `next` up to `max` items. */
export async function getAll<T>(url: string, max = 5000): Promise<T[]> {
  const items: T[] = [];
  let next: string | null = null;
  do {
    const sep = url.includes('?') ? '&' : '?';
    const page: Page<T> = await getJson(
      next ? `${url}${sep}limit=100&after=${enc(next)}` : `${url}${sep}limit=100`,
    );
    items.push(...page.items);
    next = page.next;
  } while (next && items.length < max);
  return items;
}

// The shapes the dashboard reads (a subset of the OpenAPI document's schemas).

export interface Page<T> {
  items: T[];
  next: string | null;
}

export interface Recording {
  id: string;
  name: string;
  format: string | null;
  size_bytes: number;
  status: string;
  error: string | null;
  start_time: string | null;
  end_time: string | null;
  duration_s: number | null;
  tags: string[];
  conditions: Conditions;
  created_at: string;
}

export interface RecordingDetails extends Recording {
  summary: unknown;
  track: GeoJSON.LineString | null;
}

/** The manual conditions of a recording (SPEC §2). */
export interface Conditions {
  good_quality?: boolean;
  poor_exposure?: boolean;
  direct_sunlight?: boolean;
  shadow?: 'none' | 'moderate' | 'strong';
}

export interface Model {
  id: string;
  name: string;
  kind: string;
}

export interface Progress {
  frames_done: number;
  frames_total: number | null;
  fraction: number | null;
}

export interface Evaluation {
  id: string;
  recording_id: string;
  model_id: string;
  status: string;
  frames_total: number | null;
  frames_done: number;
  frames_scored: number;
  error: string | null;
  created_at: string;
  finished_at: string | null;
  progress: Progress;
  /** The names the list carries (absent on an older server, and in progress events). */
  recording_name?: string | null;
  model_name?: string | null;
}

export interface EvaluationDetails extends Evaluation {
  recording_name: string | null;
  model_name: string | null;
  summary: Summary | null;
}

export interface Summary {
  frames_total: number;
  frames_scored: number;
  mean_validation_pct: number | null;
  median_validation_pct: number | null;
  p10_validation_pct: number | null;
  band_counts: Record<string, number>;
  histogram: number[];
  unscored_by_reason: Record<string, number>;
}

/** `POST /regions/stats`, per evaluation. */
export interface AreaStats {
  evaluation: string;
  frames_total: number;
  frames_scored: number;
  band_counts: Record<string, number>;
  mean_validation_pct: number | null;
  median_validation_pct: number | null;
  p10_validation_pct: number | null;
  histogram: number[];
  unscored_by_reason: Record<string, number>;
}

export interface ComparisonTable {
  models: { id: string; name: string }[];
  rows: {
    recording: string;
    name: string;
    date: string | null;
    start_time: string | null;
    tags: string[];
    conditions: Conditions;
    cells: ({ model: string; evaluation: string; mean_validation_pct: number | null; best: boolean } | null)[];
  }[];
}

export interface Comparison {
  evaluations: AreaStats[];
  cell_m: number;
  cells: GeoJSON.FeatureCollection;
}

/** The page's configuration from the server (public). */
export interface PageConfig {
  basemap_style: string | null;
  version?: string;
}
