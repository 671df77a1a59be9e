// The paper's four bands (SPEC §2) and their colours. The paper's colours are the default; a
// colour-blind-safe palette (ColorBrewer RdYlBu, 4 classes) can be chosen instead.

/** Band 1: ≥ 95 %, 2: 90–95 %, 3: 85–90 %, 4: < 85 %. */
export const BANDS = [1, 2, 3, 4] as const;
export type Band = (typeof BANDS)[number];

export const BAND_LABELS: Record<Band, string> = {
  1: '≥ 95 %',
  2: '90–95 %',
  3: '85–90 %',
  4: '< 85 %',
};

export type PaletteName = 'paper' | 'colorblind';

export const PALETTES: Record<PaletteName, Record<Band, string>> = {
  paper: { 1: '#1f4fd8', 2: '#1fa83a', 3: '#f2d40c', 4: '#e0201b' },
  colorblind: { 1: '#2c7bb6', 2: '#abd9e9', 3: '#fdae61', 4: '#d7191c' },
};

/** Frames without a score (no truth, no position fix …). */
export const UNSCORED = '#8a8f98';

const KEY = 'roadtruth.palette';
let current: PaletteName = (localStorage.getItem(KEY) as PaletteName) ?? 'paper';
if (!(current in PALETTES)) current = 'paper';
const listeners: (() => void)[] = [];

export function palette(): Record<Band, string> {
  return PALETTES[current];
}

export function paletteName(): PaletteName {
  return current;
}

export function setPalette(name: PaletteName): void {
  current = name;
  localStorage.setItem(KEY, name);
  for (const l of listeners) l();
}

export function onPaletteChange(listener: () => void): void {
  listeners.push(listener);
}

/** The band of a validation percentage (the same thresholds as the pipeline's Params). */
export function bandOf(pct: number): Band {
  if (pct >= 95) return 1;
  if (pct >= 90) return 2;
  if (pct >= 85) return 3;
  return 4;
}

/** A MapLibre expression colouring a feature by its `band` property (absent/0: unscored). */
export function bandColorExpression(): unknown[] {
  const p = palette();
  return ['match', ['to-number', ['get', 'band'], 0], 1, p[1], 2, p[2], 3, p[3], 4, p[4], UNSCORED];
}
