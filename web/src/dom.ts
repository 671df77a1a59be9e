// Building DOM nodes without a framework. Text always goes in as text nodes (never innerHTML),
// so names and tags from the server cannot inject markup.

type Attrs = Record<string, string | number | boolean | null | undefined | EventListener>;
type Child = Node | string | number | null | undefined | false;

export function h<K extends keyof HTMLElementTagNameMap>(
  tag: K,
  attrs: Attrs = {},
  ...children: Child[]
): HTMLElementTagNameMap[K] {
  const el = document.createElement(tag);
  apply(el, attrs);
  append(el, children);
  return el;
}

const SVG_NS = 'http://www.w3.org/2000/svg';

export function s(tag: string, attrs: Attrs = {}, ...children: Child[]): SVGElement {
  const el = document.createElementNS(SVG_NS, tag);
  apply(el, attrs);
  append(el, children);
  return el;
}

function apply(el: Element, attrs: Attrs): void {
  for (const [k, v] of Object.entries(attrs)) {
    if (v === null || v === undefined || v === false) continue;
    if (typeof v === 'function') el.addEventListener(k.replace(/^on/, ''), v);
    else if (v === true) el.setAttribute(k, '');
    else el.setAttribute(k, String(v));
  }
}

function append(el: Element, children: Child[]): void {
  // null, undefined and false are left out, so `cond ? node : null` reads as a child.
  for (const c of children) {
    if (c === null || c === undefined || c === false) continue;
    el.append(typeof c === 'number' ? String(c) : c);
  }
}

export function byId<T extends HTMLElement = HTMLElement>(id: string): T {
  const el = document.getElementById(id);
  if (!el) throw new Error(`the page has no #${id}`);
  return el as T;
}

/** A number with `digits` decimals, or an en dash for none. */
export function fmt(v: unknown, digits = 1, unit = ''): string {
  return typeof v === 'number' && Number.isFinite(v) ? `${v.toFixed(digits)}${unit}` : '–';
}

export function bytes(n: number): string {
  const units = ['B', 'KiB', 'MiB', 'GiB', 'TiB'];
  let i = 0;
  while (n >= 1024 && i < units.length - 1) {
    n /= 1024;
    i += 1;
  }
  return `${n.toFixed(i === 0 ? 0 : 1)} ${units[i]}`;
}

/** Saves `blob` as a download named `name`. */
/** Words for the identifiers the data carries (`poor_exposure`, `dead_reckoning`, …); others
 * get their underscores turned into spaces. */
const HUMAN: Record<string, string> = {
  gnss: 'GNSS',
  dead_reckoning: 'dead reckoning (odometry through a GNSS gap)',
  none: 'none',
  good_quality: 'good quality',
  poor_exposure: 'poor exposure',
  direct_sunlight: 'direct sunlight',
  too_few_lidar_road_pixels: 'too few lidar road pixels',
  no_prediction: 'no prediction from the model',
  no_pose: 'no pose',
  no_scan: 'no lidar scan',
  no_image: 'no camera image',
  no_camera_info: 'no camera calibration (CameraInfo)',
  no_calibration: 'no lidar–camera transform',
  no_rings: 'no lidar rings',
  odometry: 'odometry',
};

/** A human label for a raw identifier of the data; `–` when there is none. */
export function human(value: unknown): string {
  if (value === null || value === undefined || value === '') return '–';
  const s = String(value);
  return HUMAN[s] ?? s.replace(/_/g, ' ');
}

/** A file name part from free text: letters, digits, `-` and `.` only. */
export function slug(text: string): string {
  return text.normalize('NFKD').replace(/[^A-Za-z0-9.]+/g, '-').replace(/^-+|-+$/g, '').slice(0, 80) || 'evaluation';
}

export function download(blob: Blob, name: string): void {
  const url = URL.createObjectURL(blob);
  const a = h('a', { href: url, download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
}
