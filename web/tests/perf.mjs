// The map at city zoom over a large database, in headless Chromium (Playwright): how long the
// dashboard takes from choosing an evaluation to MapLibre's 'idle' (every tile loaded and
// drawn), and again after a pan to a part of the city it has not seen. Figures, not a test:
// server/tests/dashboard_scale.rs runs it in the test suite and scripts/bench_api.sh against
// its release server, both over 1 M frames in 20 evaluations (server/tests/scale).
//
//   node web/tests/perf.mjs URL TOKEN EVALUATION OUTDIR
//
// Prints one JSON object and writes OUTDIR/perf.json and OUTDIR/perf-city.png.

import { chromium } from 'playwright-core';
import { mkdirSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';

const [url, token, evaluation, outDir] = process.argv.slice(2);
if (!url || !token || !evaluation || !outDir) {
  console.error('usage: node web/tests/perf.mjs URL TOKEN EVALUATION OUTDIR');
  process.exit(2);
}
mkdirSync(outDir, { recursive: true });

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  args: [
    '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
    '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--use-gl=angle', '--use-angle=swiftshader', '--enable-unsafe-swiftshader',
  ],
});
const page = await browser.newPage({ viewport: { width: 1366, height: 800 } });
// Tile requests, counted from the network (MapLibre fetches them in its workers, which the
// page's Performance API does not see).
const tiles = [];
page.on('requestfinished', async (request) => {
  if (!request.url().includes('/tiles/')) return;
  const timing = request.timing();
  const response = await request.response();
  tiles.push({ at: Date.now(), ms: timing.responseEnd, status: response?.status() ?? 0 });
});

await page.goto(url);
await page.fill('#signin-token', token);
await page.press('#signin-token', 'Enter');
await page.locator('#signin').waitFor({ state: 'hidden' });
await page.waitForFunction(() => document.getElementById('map-status')?.dataset.evaluation);

/** Until every tile of the view is in and drawn: MapLibre's own condition for 'idle', polled
 * every frame (waiting for the event itself can miss it), after two frames for the first
 * requests to go out. */
async function settled() {
  await page.evaluate(() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r))));
  await page.waitForFunction(() => {
    const m = window.__roadtruth.map;
    return m.loaded() && m.areTilesLoaded() && !m.isMoving();
  }, null, { polling: 'raf', timeout: 60_000 });
}

/** Moves the camera, then waits until the map has settled; milliseconds by the page's clock. */
async function timed(camera) {
  const before = tiles.length;
  const started = Date.now();
  const t0 = await page.evaluate((camera) => {
    window.__roadtruth.map.jumpTo(camera);
    return performance.now();
  }, camera);
  await settled();
  const ms = (await page.evaluate(() => performance.now())) - t0;
  const fetched = tiles.slice(before);
  return {
    idle_ms: Math.round(ms),
    wall_ms: Date.now() - started,
    tile_requests: fetched.length,
    tile_ms_max: Math.round(Math.max(0, ...fetched.map((t) => t.ms))),
    tile_statuses: [...new Set(fetched.map((t) => t.status))],
    rendered: await page.evaluate(() => window.__roadtruth.renderedFrames().length),
  };
}

// 1. Choose the evaluation: the page fits the map to it (city zoom for a city-sized drive).
const before = tiles.length;
const t0 = Date.now();
// The page's own clock (Performance API) around the choice, as for the camera moves below.
const p0 = await page.evaluate(() => performance.now());
await page.locator(`li[data-evaluation="${evaluation}"] input[type=radio]`).check();
// When its frames are in the page too (polled from now on, so it is not missed).
const framesLoaded = page
  .waitForFunction((id) => document.getElementById('map-status')?.dataset.evaluation === id, evaluation, { timeout: 120_000, polling: 'raf' })
  .then(async () => Math.round((await page.evaluate(() => performance.now())) - p0));
// `shown`: the map has its source (tiles) and camera; `evaluation`: its frames are in the page too.
await page.waitForFunction((id) => document.getElementById('map-status')?.dataset.shown === id, evaluation);
await settled();
const shownIdleMs = Math.round((await page.evaluate(() => performance.now())) - p0);
const shownMs = Date.now() - t0;

const camera = await page.evaluate(() => {
  const m = window.__roadtruth.map;
  return { center: m.getCenter().toArray(), zoom: m.getZoom() };
});
const fetched = tiles.slice(before);
const first = {
  idle_ms: shownIdleMs,
  wall_ms: shownMs,
  frames_in_page_ms: await framesLoaded,
  frames_in_page: await page.evaluate((id) => window.__roadtruth.state.frames.get(id)?.length ?? 0, evaluation),
  zoom: Number(camera.zoom.toFixed(2)),
  tile_requests: fetched.length,
  tile_ms_max: Math.round(Math.max(0, ...fetched.map((t) => t.ms))),
  tile_statuses: [...new Set(fetched.map((t) => t.status))],
  rendered: await page.evaluate(() => window.__roadtruth.renderedFrames().length),
  source: await page.evaluate(() => window.__roadtruth.source()),
};

// 2. City zoom (13) at the centre, then a pan to a part it has not loaded.
const city = await timed({ center: camera.center, zoom: 13 });
// One tile to the right (vector tiles are 512 px): the view's right edge crosses a tile
// boundary, so it needs tiles it has not loaded, and part of the 4 km drive (about a tile
// wide at zoom 13) stays in view. A fixed step in degrees smaller than a tile may stay inside
// the loaded tiles, depending on where the drive lies in its tile.
const away = await page.evaluate(() => {
  const m = window.__roadtruth.map;
  const { width, height } = m.getContainer().getBoundingClientRect();
  return m.unproject([width / 2 + 512, height / 2]).toArray();
});
const panned = await timed({ center: away, zoom: 13 });
await timed({ center: camera.center, zoom: 13 });
await page.screenshot({ path: join(outDir, 'perf-city.png') });
await browser.close();

const result = { evaluation, first_show: first, city_zoom: city, city_zoom_panned: panned };
writeFileSync(join(outDir, 'perf.json'), JSON.stringify(result, null, 2));
console.log(JSON.stringify(result));
