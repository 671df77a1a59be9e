// How the dashboard shows times: in UTC, or in local time. "Local" is the recording's own UTC
// offset where its metadata names one (the `utc_offset` key of its conditions, `+10:00`, set
// with `PATCH /api/v1/recordings/{id}`); a drive's GNSS position alone does not give its zone
// offline (that needs a time-zone database), so without that key "local" is this browser's
// zone at each instant, and the label says so. The choice is kept in localStorage.

export type TimeMode = 'utc' | 'local';

const KEY = 'roadtruth.times';

/** The mode the user chose last (UTC until they choose). */
export function timeMode(): TimeMode {
  return localStorage.getItem(KEY) === 'local' ? 'local' : 'utc';
}

export function setTimeMode(mode: TimeMode): void {
  localStorage.setItem(KEY, mode);
}

/** Minutes east of UTC of an offset written `+10:00` or `-05:30` (±14:00 at most); null otherwise. */
export function parseOffset(text: unknown): number | null {
  if (typeof text !== 'string') return null;
  const m = /^([+-])(\d{2}):(\d{2})$/.exec(text.trim());
  if (!m) return null;
  const [hours, minutes] = [Number(m[2]), Number(m[3])];
  const total = hours * 60 + minutes;
  if (minutes >= 60 || total > 14 * 60) return null;
  return m[1] === '-' ? -total : total;
}

/** An offset in minutes east of UTC as `+10:00`, `-05:30`. */
export function formatOffset(minutes: number): string {
  const abs = Math.abs(minutes);
  const pad = (n: number) => String(n).padStart(2, '0');
  return `${minutes < 0 ? '-' : '+'}${pad(Math.floor(abs / 60))}:${pad(abs % 60)}`;
}

/**
 * Where times are shown: `offset` minutes east of UTC, or `null` for this browser's zone
 * (its offset at each instant, daylight saving included).
 */
export interface Zone {
  offset: number | null;
  source: 'utc' | 'recording' | 'browser';
}

/** The zone of a mode for a recording whose metadata names `recordingOffset` (or nothing). */
export function zoneFor(mode: TimeMode, recordingOffset: unknown): Zone {
  if (mode === 'utc') return { offset: 0, source: 'utc' };
  const offset = parseOffset(recordingOffset);
  return offset === null ? { offset: null, source: 'browser' } : { offset, source: 'recording' };
}

/** The zone's offset (minutes east of UTC) at the instant `ms` (Unix milliseconds). */
export function offsetAt(zone: Zone, ms: number): number {
  return zone.offset ?? -new Date(ms).getTimezoneOffset();
}

/** The zone's name at `ms`: `UTC`, `UTC+10:00 (recording)`, `UTC+01:00 (this browser)`. */
export function zoneLabel(zone: Zone, ms: number): string {
  if (zone.source === 'utc') return 'UTC';
  const offset = `UTC${formatOffset(offsetAt(zone, ms))}`;
  return zone.source === 'recording' ? `${offset} (recording)` : `${offset} (this browser)`;
}

/** `2026-06-15 09:00:00.100 UTC+10:00 (recording)`; without `millis` to the second. */
export function formatStamp(ms: number, zone: Zone, millis = true): string {
  if (!Number.isFinite(ms)) return '–';
  const shifted = new Date(ms + offsetAt(zone, ms) * 60_000).toISOString();
  const text = shifted.slice(0, millis ? 23 : 19).replace('T', ' ');
  return `${text} ${zoneLabel(zone, ms)}`;
}

/** The clock time `09:00:00` in the zone. */
export function clock(ms: number, zone: Zone): string {
  if (!Number.isFinite(ms)) return '–';
  return new Date(ms + offsetAt(zone, ms) * 60_000).toISOString().slice(11, 19);
}
