// The export buttons' file names and CSV (web/src/export.ts).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFile } from 'node:fs/promises';
import './browser-globals.mjs';

const { exportName, framesCsv, selectCsvLines, FRAMES_CSV_COLUMNS } = await import('../../src/export.ts');

test('two evaluations created in the same minute export under different names that carry their own', () => {
  // UUIDv7: the first 12 hex digits are the creation time in ms, the tail is random.
  const a = '01950c4e-8f3a-7000-8000-3f1a2b3c4d5e';
  const b = '01950c4e-8f3a-7abc-9123-a0b1c2d3e4f5';
  const label = 'espnet p2_q8 · drive 2026-05-01';
  assert.equal(exportName(a, label), 'espnet-p2-q8-drive-2026-05-01-3f1a2b3c4d5e');
  assert.notEqual(exportName(a, label), exportName(b, label));
  assert.ok(exportName(b, label).endsWith('a0b1c2d3e4f5'), exportName(b, label));
  assert.equal(exportName(null, ''), 'roadtruth-frames');
});

/** The server's frames.csv header: the SELECT list of its SQL (crates/store). */
async function serverColumns() {
  const sql = await readFile(new URL('../../../crates/store/src/sql/frames_csv.sql', import.meta.url), 'utf8');
  const select = sql.split('\n').filter((l) => !l.startsWith('--')).join(' ');
  const list = select.slice(select.indexOf('SELECT') + 6, select.indexOf('FROM'));
  return list.split(',').map((c) => c.trim());
}

test('the CSV export built in the page has frames.csv\'s columns in its order and no overlay_key', async () => {
  assert.deepEqual([...FRAMES_CSV_COLUMNS], await serverColumns());
  const csv = framesCsv([
    { overlay_key: 'evaluations/x/overlays/000001.jpg', validation_pct: 93.5, frame_index: 1, stamp_ns: 7, band: 2 },
  ]);
  const [header, row] = csv.trim().split('\n');
  assert.deepEqual(header.split(','), [...FRAMES_CSV_COLUMNS]);
  assert.ok(!csv.includes('overlay'), csv);
  const cells = row.split(',');
  assert.equal(cells.length, FRAMES_CSV_COLUMNS.length);
  assert.equal(cells[0], '1');
  assert.equal(cells[1], '7');
  assert.equal(cells[FRAMES_CSV_COLUMNS.indexOf('validation_pct')], '93.5');
});

test('the CSV export from the server\'s file keeps its header and the selected frames\' lines', () => {
  const text = 'frame_index,stamp_ns,validation_pct\n0,10,90.0\n1,20,\n2,30,80.5\n';
  assert.equal(selectCsvLines(text, [2, 0]), 'frame_index,stamp_ns,validation_pct\n0,10,90.0\n2,30,80.5\n');
  assert.equal(selectCsvLines(text, []), 'frame_index,stamp_ns,validation_pct\n');
  assert.throws(() => selectCsvLines('a,b\n1,2\n', [1]), /frame_index/);
});
