// The Table II marks (web/src/charts.ts `rowMarks`): "best" compares models.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import './browser-globals.mjs';

const { rowMarks } = await import('../../src/charts.ts');

test('a Table II row with one scored model marks no best, one with two marks the higher', () => {
  const cell = (mean, best, belowBest = false) => ({ mean_validation_pct: mean, best, below_best: belowBest });
  // The API may still say best (an older server): one scored model is no comparison.
  assert.deepEqual(rowMarks([cell(91, true), null]), [{ best: false, worse: false }, { best: false, worse: false }]);
  assert.deepEqual(rowMarks([cell(91, true), cell(null, false)]).map((m) => m.best), [false, false]);
  assert.deepEqual(rowMarks([cell(91, true), cell(80, false, true)]), [{ best: true, worse: false }, { best: false, worse: true }]);
});
