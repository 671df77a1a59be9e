// The band colours (web/src/bands.ts): the paper's thresholds, its four colours and the
// colour-blind palette, and the MapLibre expression the map colours its points with.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import './browser-globals.mjs';

const bands = await import('../../src/bands.ts');

test('a validation percentage falls in the paper band of its threshold', () => {
  const cases = [
    [100, 1], [95, 1], [94.999, 2], [90, 2], [89.999, 3], [85, 3], [84.999, 4], [0, 4],
  ];
  for (const [pct, band] of cases) assert.equal(bands.bandOf(pct), band, `${pct} %`);
});

test('the default palette is the paper\'s, and its four colours differ', () => {
  assert.equal(bands.paletteName(), 'paper');
  assert.deepEqual(bands.palette(), { 1: '#1f4fd8', 2: '#1fa83a', 3: '#f2d40c', 4: '#e0201b' });
  for (const name of ['paper', 'colorblind']) {
    const colours = bands.BANDS.map((b) => bands.PALETTES[name][b]);
    assert.equal(new Set([...colours, bands.UNSCORED]).size, 5, `${name}: ${colours}`);
  }
});

test('the map expression gives each band its colour and unscored frames the grey', () => {
  const p = bands.palette();
  assert.deepEqual(bands.bandColorExpression(), [
    'match', ['to-number', ['get', 'band'], 0], 1, p[1], 2, p[2], 3, p[3], 4, p[4], bands.UNSCORED,
  ]);
});

test('choosing the colour-blind palette recolours the expression, tells listeners and is kept', () => {
  let told = 0;
  bands.onPaletteChange(() => { told += 1; });
  bands.setPalette('colorblind');
  try {
    assert.equal(told, 1);
    assert.equal(bands.paletteName(), 'colorblind');
    assert.equal(localStorage.getItem('roadtruth.palette'), 'colorblind');
    const expression = bands.bandColorExpression();
    for (const b of bands.BANDS) {
      assert.equal(expression[2 * b + 1], bands.PALETTES.colorblind[b], `band ${b}`);
      assert.notEqual(expression[2 * b + 1], bands.PALETTES.paper[b], `band ${b} changed colour`);
    }
  } finally {
    bands.setPalette('paper');
  }
});

test('a stored palette name is used on load, an unknown one falls back to the paper\'s', async () => {
  localStorage.setItem('roadtruth.palette', 'colorblind');
  assert.equal((await import('../../src/bands.ts?stored')).paletteName(), 'colorblind');
  localStorage.setItem('roadtruth.palette', 'sepia');
  assert.equal((await import('../../src/bands.ts?unknown')).paletteName(), 'paper');
  localStorage.removeItem('roadtruth.palette');
});
