// The dashboard's number formatting (web/src/dom.ts `fmt`, `bytes`) and its CSV export
// (web/src/frames.ts `toCsv`).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import './browser-globals.mjs';

const { fmt, bytes } = await import('../../src/dom.ts');
const { toCsv } = await import('../../src/frames.ts');

test('fmt rounds to its digits with a unit, and shows an en dash for no number', () => {
  assert.equal(fmt(93.456), '93.5');
  assert.equal(fmt(93.456, 2, ' %'), '93.46 %');
  assert.equal(fmt(7, 0), '7');
  assert.equal(fmt(-0.04, 1), '-0.0');
  for (const none of [null, undefined, Number.NaN, Number.POSITIVE_INFINITY, '93.4']) {
    assert.equal(fmt(none), '–', String(none));
  }
});

test('bytes counts in binary units with one decimal past bytes', () => {
  assert.equal(bytes(0), '0 B');
  assert.equal(bytes(1023), '1023 B');
  assert.equal(bytes(1024), '1.0 KiB');
  assert.equal(bytes(1536 * 1024), '1.5 MiB');
  assert.equal(bytes(2 * 1024 ** 3 + 12_345), '2.0 GiB');
  assert.equal(bytes(5 * 1024 ** 5), '5120.0 TiB');
});

test('the CSV export has a header and one row per frame, quoting what needs it', () => {
  const csv = toCsv([
    { frame_index: 0, validation_pct: 93.5, band: 2, unscored_reason: null, position_source: 'gnss' },
    { frame_index: 1, validation_pct: null, band: null, unscored_reason: 'no_truth, "late"', position_source: 'gnss' },
  ]);
  const lines = csv.trim().split('\n');
  assert.equal(lines.length, 3, csv);
  const header = lines[0].split(',');
  for (const field of ['frame_index', 'validation_pct', 'band', 'unscored_reason']) {
    assert.ok(header.includes(field), `header has ${field}: ${lines[0]}`);
  }
  const col = (line, field) => line.split(',')[header.indexOf(field)];
  assert.equal(col(lines[1], 'validation_pct'), '93.5');
  assert.equal(col(lines[1], 'band'), '2');
  assert.equal(col(lines[2], 'validation_pct'), '', 'no score is an empty cell');
  assert.ok(lines[2].includes('"no_truth, ""late"""'), lines[2]);
});

test('frames whose road is wholly in shade have their own condition class', async () => {
  const { byCondition, CONDITION_CLASSES } = await import('../../src/frames.ts');
  const full = CONDITION_CLASSES.find((c) => c.field === 'shadow_class' && c.value === 'full');
  assert.ok(full, 'shadow_class=full is a condition class');
  assert.match(full.label, /wholly in shade/);
  const rows = byCondition([
    { shadow_class: 'full', validation_pct: 20 },
    { shadow_class: 'full', validation_pct: 40 },
    { shadow_class: 'none', validation_pct: 90 },
  ]);
  const at = rows.find((r) => r.label === full.label);
  assert.deepEqual({ frames: at.frames, mean: at.mean }, { frames: 2, mean: 30 });
});
