// The dashboard's time formatting and its UTC/local choice (web/src/time.ts).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import './browser-globals.mjs';

// A zone with daylight saving, so "this browser" is seen to follow the instant's offset.
process.env.TZ = 'Europe/Berlin';
const { clock, formatOffset, formatStamp, parseOffset, setTimeMode, timeMode, zoneFor, zoneLabel } = await import('../../src/time.ts');

// 2026-06-14T23:00:00.100Z: 09:00 in Sydney (+10:00), 01:00 in Berlin (summer, +02:00).
const MS = Date.UTC(2026, 5, 14, 23, 0, 0, 100);

test('offsets parse from ±HH:MM within ±14:00 and print back the same', () => {
  assert.equal(parseOffset('+10:00'), 600);
  assert.equal(parseOffset('-05:30'), -330);
  assert.equal(parseOffset(' +00:00 '), 0);
  for (const bad of ['10:00', '+1000', '+10:60', '+15:00', 'Z', '', null, 600, undefined]) {
    assert.equal(parseOffset(bad), null, String(bad));
  }
  for (const m of [600, -330, 0, 345, -720]) assert.equal(parseOffset(formatOffset(m)), m);
  assert.equal(formatOffset(-330), '-05:30');
});

test('UTC shows the stamp as it is, labelled UTC', () => {
  const z = zoneFor('utc', '+10:00');
  assert.equal(formatStamp(MS, z), '2026-06-14 23:00:00.100 UTC');
  assert.equal(formatStamp(MS, z, false), '2026-06-14 23:00:00 UTC');
  assert.equal(clock(MS, z), '23:00:00');
});

test("local is the recording's offset where its metadata names one: shifted by exactly that", () => {
  const z = zoneFor('local', '+10:00');
  assert.equal(formatStamp(MS, z), '2026-06-15 09:00:00.100 UTC+10:00 (recording)');
  assert.equal(clock(MS, z), '09:00:00');
  const west = zoneFor('local', '-05:30');
  assert.equal(formatStamp(MS, west, false), '2026-06-14 17:30:00 UTC-05:30 (recording)');
});

test("without a known offset, local is this browser's zone at the instant, and says so", () => {
  for (const none of [undefined, null, 'Australia/Sydney', '']) {
    const z = zoneFor('local', none);
    assert.equal(z.source, 'browser');
    assert.equal(formatStamp(MS, z), '2026-06-15 01:00:00.100 UTC+02:00 (this browser)');
  }
  // In winter Berlin is at +01:00: the label follows the instant, not today.
  const winter = Date.UTC(2026, 0, 15, 12, 0, 0);
  assert.equal(zoneLabel(zoneFor('local', null), winter), 'UTC+01:00 (this browser)');
  assert.equal(clock(winter, zoneFor('local', null)), '13:00:00');
});

test('the choice is kept, UTC until one is made', () => {
  localStorage.clear();
  assert.equal(timeMode(), 'utc');
  setTimeMode('local');
  assert.equal(timeMode(), 'local');
  setTimeMode('utc');
  assert.equal(timeMode(), 'utc');
});

test('no number, no time', () => {
  assert.equal(formatStamp(Number.NaN, zoneFor('utc')), '–');
  assert.equal(clock(Number.POSITIVE_INFINITY, zoneFor('utc')), '–');
});
