// The dashboard end to end in headless Chromium (Playwright), against a running roadtruth
// (`roadtruth demo`): sign in, see the frames by band, open a frame, draw a region, chart,
// compare, export, upload, evaluate. Run by tests/service.rs
// (`the_dashboard_shows_the_demo_drives_by_band_in_a_real_browser`):
//
//   node web/tests/e2e.mjs URL TOKEN OUTDIR [RECORDING_FILE]
//
// With ROADTRUTH_VIEWER_TOKEN set (a viewer token of the same server) the page is also checked
// as a viewer sees it.
//
// Writes OUTDIR/results.json ({steps: [{name, status: passed|failed|skipped, detail}], perf})
// and screenshots; exits 1 when any step failed. Outside CI, steps that need a route the server
// does not have (read from its OpenAPI document) are skipped with that reason; under CI (`CI`
// set, not `false`/`0`) every step is required, so a missing route fails its step.

import { chromium } from 'playwright-core';
import { mkdirSync, readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';

const [url, token, outDir, recordingFile] = process.argv.slice(2);
if (!url || !token || !outDir) {
  console.error('usage: node web/tests/e2e.mjs URL TOKEN OUTDIR [RECORDING_FILE]');
  process.exit(2);
}
mkdirSync(outDir, { recursive: true });
const origin = new URL(url).origin;

const underCi = !['', '0', 'false'].includes((process.env.CI ?? '').trim().toLowerCase());
const steps = [];
const perf = {};
const started = Date.now();

function log(...args) {
  console.log(`[e2e ${((Date.now() - started) / 1000).toFixed(1)}s]`, ...args);
}

async function step(name, fn, { needs } = {}) {
  if (needs) {
    const missing = needs.filter((p) => !routes.has(p));
    if (missing.length > 0 && underCi) {
      steps.push({ name, status: 'failed', detail: `CI requires this step; the server has no ${missing.join(', ')}` });
      log('FAIL', name, '—', `CI requires this step; the server has no ${missing.join(', ')}`);
      return undefined;
    }
    if (missing.length > 0) {
      steps.push({ name, status: 'skipped', detail: `the server has no ${missing.join(', ')}` });
      log('SKIP', name, '—', `the server has no ${missing.join(', ')}`);
      return undefined;
    }
  }
  try {
    const detail = await fn();
    steps.push({ name, status: 'passed', detail: detail ?? '' });
    log('PASS', name, detail ? `— ${typeof detail === 'string' ? detail : JSON.stringify(detail)}` : '');
    return detail;
  } catch (err) {
    steps.push({ name, status: 'failed', detail: String(err?.stack ?? err) });
    log('FAIL', name, '—', String(err?.stack ?? err));
    await page?.screenshot({ path: join(outDir, `failed-${name.replace(/\W+/g, '-')}.png`) }).catch(() => {});
    return undefined;
  }
}

function assert(cond, message) {
  if (!cond) throw new Error(`assertion failed: ${message}`);
}

async function api(path, init = {}) {
  const response = await fetch(`${origin}${path}`, {
    ...init,
    headers: { Authorization: `Bearer ${token}`, ...(init.headers ?? {}) },
  });
  if (!response.ok) throw new Error(`${path}: ${response.status} ${await response.text()}`);
  return response;
}

// The routes the server has, from its OpenAPI document (the tile route is outside /api/v1).
const openapi = await (await api('/api/v1/openapi.json')).json();
const routes = new Set(Object.keys(openapi.paths ?? {}));
for (const [path, ops] of Object.entries(openapi.paths ?? {})) {
  for (const method of Object.keys(ops)) routes.add(`${method.toUpperCase()} ${path}`);
}
log('routes:', [...routes].filter((r) => r.startsWith('/')).join(' '));

const browser = await chromium.launch({
  executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium',
  args: [
    '--headless',
    '--no-sandbox',
    '--disable-gpu',
    '--use-gl=angle',
    '--use-angle=swiftshader',
    '--enable-unsafe-swiftshader',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
    '--disable-quic',
    '--no-first-run',
  ],
});
const context = await browser.newContext({ viewport: { width: 1366, height: 800 }, acceptDownloads: true });
const page = await context.newPage();
const foreign = [];
// Tile requests as the network sees them (MapLibre fetches tiles in its workers, which the
// page's Performance API does not list).
const tileRequests = [];
page.on('requestfinished', (r) => {
  if (r.url().includes('/tiles/')) tileRequests.push(r.timing().responseEnd);
});
page.on('request', (r) => {
  const u = r.url();
  if (!u.startsWith(origin) && !u.startsWith('blob:') && !u.startsWith('data:')) foreign.push(u);
});
page.on('console', (m) => {
  if (m.type() === 'error' || m.type() === 'warning') log(`console.${m.type()}:`, m.text());
});
page.on('pageerror', (e) => log('pageerror:', e.message));

// The demo's two evaluations run in its workers: wait for them (10 minutes at most).
let listed = [];
for (const deadline = Date.now() + 600_000; Date.now() < deadline; await new Promise((r) => setTimeout(r, 1000))) {
  listed = (await (await api('/api/v1/evaluations')).json()).items;
  if (listed.length >= 2 && listed.every((e) => ['succeeded', 'failed', 'cancelled'].includes(e.status))) break;
}
log('waited for the evaluations:', listed.map((e) => e.status).join(', '));
const evaluations = listed.filter((e) => e.status === 'succeeded');
if (evaluations.length < 2) {
  console.error('the demo did not finish two evaluations');
  process.exit(1);
}
const details = await Promise.all(evaluations.map(async (e) => (await api(`/api/v1/evaluations/${e.id}`)).json()));
const geojsonOf = new Map();
for (const e of evaluations) geojsonOf.set(e.id, await (await api(`/api/v1/evaluations/${e.id}/frames.geojson`)).json());
// The evaluation with the most bands (the one with a failure mode) is the one the map tests use.
const bandsIn = (id) => new Set(geojsonOf.get(id).features.map((f) => f.properties.band ?? 0));
const worst = [...evaluations].sort((a, b) => bandsIn(b.id).size - bandsIn(a.id).size)[0];
log('evaluations:', details.map((d) => `${d.model_name}=${d.summary?.mean_validation_pct?.toFixed(2)}`).join(', '));

async function mapRect() {
  return page.locator('#map').boundingBox();
}

/** Waits until the main map has drawn everything it has (MapLibre's 'idle'). */
async function mapIdle(timeout = 30_000) {
  await page.waitForFunction(() => window.__roadtruth?.map?.loaded() && !window.__roadtruth.map.isMoving(), null, { timeout });
  await page.evaluate(() => new Promise((r) => {
    const m = window.__roadtruth.map;
    if (m.areTilesLoaded() && !m._frameRequest) r();
    m.once('idle', r);
    setTimeout(r, 3000);
  }));
}

async function showOnMap(id) {
  await page.locator(`li[data-evaluation="${id}"] input[type=radio]`).check();
  await page.waitForFunction((id) => document.getElementById('map-status')?.dataset.evaluation === id, id);
  await mapIdle();
}

// ------------------------------------------------------------------ sign in

await step('sign in with the token', async () => {
  await page.goto(url);
  await page.locator('#signin').waitFor({ state: 'visible' });
  const focused = await page.evaluate(() => document.activeElement?.id);
  assert(focused === 'signin-token', `the token field has the focus (got ${focused})`);
  await page.fill('#signin-token', 'rt_not_a_token');
  await page.press('#signin-token', 'Enter');
  await page.waitForFunction(() => document.getElementById('signin-message')?.textContent?.includes('not valid'));
  await page.fill('#signin-token', token);
  await page.press('#signin-token', 'Enter');
  await page.locator('#signin').waitFor({ state: 'hidden' });
  const kept = await page.evaluate(() => sessionStorage.getItem('roadtruth.token'));
  assert(kept === token, 'the token is kept in sessionStorage');
  return 'a wrong token is refused, the right one signs in';
});

/** The legend's four band swatches, as the browser computes their colour (`rgb(r, g, b)`). */
async function legendSwatches() {
  return page.evaluate(() => [...document.querySelectorAll('#legend .legend-row .dot')].slice(0, 4).map((d) => getComputedStyle(d).backgroundColor));
}

/** `#rrggbb` as the browser writes a computed colour. */
function rgb(hex) {
  return `rgb(${[1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16)).join(', ')})`;
}

/** The SPEC's bands (§2) and their colours on the map (§8), written here, not read from the page. */
const SPEC_BANDS = { 1: ['blue', '≥ 95'], 2: ['green', '90–95'], 3: ['yellow', '85–90'], 4: ['red', '< 85'] };

/** The band of a validation percentage by the SPEC's thresholds. */
function specBand(pct) {
  return pct >= 95 ? 1 : pct >= 90 ? 2 : pct >= 85 ? 3 : 4;
}

/** The colour name a `#rrggbb` reads as: blue, green, yellow or red (else `other`). */
function colourName(hex) {
  const [r, g, b] = [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16));
  if (b > 1.5 * r && b > 1.2 * g) return 'blue';
  if (g > 1.5 * r && g > 1.5 * b) return 'green';
  if (r > 150 && g > 150 && b < 0.5 * Math.min(r, g)) return 'yellow';
  if (r > 2 * g && r > 2 * b) return 'red';
  return 'other';
}

await step('the map draws each frame in its band\'s colour and the legend shows all four', async () => {
  await page.waitForFunction(() => document.getElementById('map-status')?.dataset.evaluation);
  await showOnMap(worst.id);
  const t0 = Date.now();
  const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames());
  const expected = geojsonOf.get(worst.id).features;
  const want = new Set(expected.map((f) => f.properties.band ?? 0));
  const got = new Set(rendered.map((f) => f.band ?? 0));
  // The demo's data holds all four bands, each frame's by the SPEC's thresholds.
  for (const b of [1, 2, 3, 4]) assert(want.has(b), `the data has band ${b} (${SPEC_BANDS[b][1]} %) frames (bands in the data: ${[...want].sort()})`);
  const misbanded = expected.filter((f) => typeof f.properties.validation_pct === 'number' && f.properties.band !== specBand(f.properties.validation_pct));
  assert(misbanded.length === 0, `${misbanded.length} frames are in another band than their score's (frame ${misbanded[0]?.properties.frame_index}: ${misbanded[0]?.properties.validation_pct} % in band ${misbanded[0]?.properties.band})`);
  assert(rendered.length > 0, 'frames are rendered');
  for (const b of want) assert(got.has(b), `band ${b} is rendered (rendered: ${[...got]})`);
  assert(new Set(rendered.map((f) => f.frame_index)).size === expected.length, `every frame is rendered (${new Set(rendered.map((f) => f.frame_index)).size} of ${expected.length})`);
  // Each drawn point carries its own frame's band, and the layer colours band b with palette[b].
  const bandOf = new Map(expected.map((f) => [f.properties.frame_index, f.properties.band ?? 0]));
  const wrong = rendered.filter((f) => (f.band ?? 0) !== bandOf.get(f.frame_index));
  assert(wrong.length === 0, `${wrong.length} points carry another frame's band (frame ${wrong[0]?.frame_index})`);
  const expression = await page.evaluate(() => window.__roadtruth.map.getPaintProperty('frames-circles', 'circle-color'));
  const paper = await page.evaluate(() => window.__roadtruth.palette());
  // The default palette is the SPEC's: blue, green, yellow, red.
  for (const b of [1, 2, 3, 4]) {
    const [name, range] = SPEC_BANDS[b];
    assert(colourName(paper[b]) === name, `band ${b} (${range} %) is ${name} (the page draws it ${paper[b]}, which reads as ${colourName(paper[b])})`);
  }
  for (const b of [1, 2, 3, 4]) {
    const at = expression.indexOf(b, 2);
    assert(at > 0 && expression[at + 1] === paper[b], `the layer colours band ${b} ${paper[b]} (${JSON.stringify(expression)})`);
  }
  const swatches = await legendSwatches();
  assert(JSON.stringify(swatches) === JSON.stringify([1, 2, 3, 4].map((b) => rgb(paper[b]))), `the legend shows the four band colours (${swatches})`);
  // The colours on screen: decode the screenshot in the page and count pixels near each band's colour.
  const shot = await page.screenshot({ path: join(outDir, 'map.png'), clip: await mapRect() });
  const palette = await page.evaluate(() => window.__roadtruth.palette());
  const counts = await countColours(shot, palette);
  for (const b of [1, 2, 3, 4]) assert(counts[b] > 0, `band ${b}'s colour ${palette[b]} is on screen (${JSON.stringify(counts)})`);
  perf.query_ms = Date.now() - t0;
  return { bands_in_data: [...want].sort(), bands_rendered: [...got].sort(), pixels_per_band: counts, frames: expected.length, legend: swatches };
});

/** Pixels of a PNG (decoded by the browser) within a small distance of each band colour. */
async function countColours(png, palette) {
  return page.evaluate(async ({ b64, palette }) => {
    const img = new Image();
    img.src = `data:image/png;base64,${b64}`;
    await img.decode();
    const c = document.createElement('canvas');
    c.width = img.width;
    c.height = img.height;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    const { data } = g.getImageData(0, 0, c.width, c.height);
    const targets = Object.entries(palette).map(([band, hex]) => [band, [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16))]);
    const counts = Object.fromEntries(targets.map(([b]) => [b, 0]));
    for (let i = 0; i < data.length; i += 4) {
      for (const [band, [r, gg, bb]] of targets) {
        if (Math.abs(data[i] - r) + Math.abs(data[i + 1] - gg) + Math.abs(data[i + 2] - bb) < 30) counts[band] += 1;
      }
    }
    return counts;
  }, { b64: png.toString('base64'), palette });
}

/** Every frame of `id` on screen: inside the map, and under none of the boxes over it. */
async function framesInView(mapSelector, boxes, id) {
  const coords = geojsonOf.get(id).features.map((f) => f.geometry.coordinates);
  return page.evaluate(({ mapSelector, boxes, coords }) => {
    const el = document.querySelector(mapSelector);
    const m = el.id === 'map' ? window.__roadtruth.map : window.__roadtruth.compareMaps()[el.id === 'map-a' ? 0 : 1];
    const r = el.getBoundingClientRect();
    const covering = boxes.map((sel) => document.querySelector(sel)).filter((b) => b && !b.hidden).map((b) => b.getBoundingClientRect());
    const radius = 5;
    const bad = [];
    for (const c of coords) {
      const p = m.project(c);
      const [x, y] = [r.left + p.x, r.top + p.y];
      const outside = p.x < radius || p.y < radius || p.x > r.width - radius || p.y > r.height - radius;
      const under = covering.find((b) => x >= b.left - radius && x <= b.right + radius && y >= b.top - radius && y <= b.bottom + radius);
      if (outside || under) bad.push({ c, x: Math.round(p.x), y: Math.round(p.y), outside, under: !!under });
    }
    const b = m.getBounds();
    return { frames: coords.length, bad: bad.slice(0, 5), badCount: bad.length, bounds: [b.getWest(), b.getSouth(), b.getEast(), b.getNorth()] };
  }, { mapSelector, boxes, coords });
}

await step('the map fits the evaluation: every frame in view and clear of the legend and status', async () => {
  const seen = await framesInView('#map', ['#legend', '#map-status', '#frame-panel'], worst.id);
  await page.screenshot({ path: join(outDir, 'map-fitted.png'), clip: await mapRect() });
  // The data's bounds inside the map's visible bounds.
  const lons = geojsonOf.get(worst.id).features.map((f) => f.geometry.coordinates[0]);
  const lats = geojsonOf.get(worst.id).features.map((f) => f.geometry.coordinates[1]);
  const [w, s, e, n] = seen.bounds;
  assert(Math.min(...lons) > w && Math.max(...lons) < e && Math.min(...lats) > s && Math.max(...lats) < n, `data bounds inside the map's bounds ${seen.bounds}`);
  assert(seen.badCount === 0, `${seen.badCount} of ${seen.frames} frames are off the map or under a box: ${JSON.stringify(seen.bad)}`);
  return `${seen.frames} frames in view, none under the legend or the status line`;
});

await step('the page loads nothing from outside the server (works offline)', async () => {
  const style = await page.evaluate(() => window.__roadtruth.map.getStyle());
  const sources = Object.keys(style.sources);
  assert(!style.glyphs && !style.sprite, 'no glyphs or sprites');
  assert(foreign.length === 0, `requests left the server: ${foreign.slice(0, 5).join(' ')}`);
  return `sources ${sources.join(', ')}; no request left ${origin}`;
});

await step('clicking a red point opens its panel with the overlay image', async () => {
  const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames());
  const red = rendered.find((f) => f.band === 4);
  assert(red, `a red (band 4) point is on the map (bands drawn: ${[...new Set(rendered.map((f) => f.band))]})`);
  const box = await mapRect();
  const xy = await page.evaluate((c) => window.__roadtruth.map.project(c), red.coordinates);
  await page.mouse.click(box.x + xy.x, box.y + xy.y);
  await page.locator('#frame-panel').waitFor({ state: 'visible' });
  await page.waitForFunction(() => ['loaded', 'missing'].includes(document.getElementById('frame-panel')?.dataset.overlay));
  const panel = await page.evaluate(() => {
    const p = document.getElementById('frame-panel');
    const img = p.querySelector('img');
    return { frame: p.dataset.frame, band: p.dataset.band, overlay: p.dataset.overlay, width: img?.naturalWidth ?? 0, text: p.innerText };
  });
  await page.screenshot({ path: join(outDir, 'frame-panel.png') });
  assert(panel.overlay === 'loaded' && panel.width > 0, `the overlay loaded (${panel.overlay}, ${panel.width} px)`);
  assert(panel.frame === String(red.frame_index) && panel.band === '4', `the panel is the clicked red frame ${red.frame_index}'s (got frame ${panel.frame}, band ${panel.band})`);
  for (const word of ['validation', 'precision', 'IoU', 'truth quality', 'exposure', 'shadow', 'sun', 'time', 'position']) {
    assert(panel.text.includes(word), `the panel shows ${word}`);
  }
  const props = geojsonOf.get(worst.id).features.find((f) => f.properties.frame_index === Number(panel.frame)).properties;
  assert(props.band === 4 && props.validation_pct < 85, `the clicked frame is red in the API's data (band ${props.band}, ${props.validation_pct} %)`);
  assert(panel.text.includes(props.validation_pct.toFixed(2)), `the panel's score is the frame's ${props.validation_pct.toFixed(2)}`);
  for (const raw of ['poor_exposure', 'dead_reckoning', 'good_quality', 'direct_sunlight', 'too_few_lidar_road_pixels']) {
    assert(!panel.text.includes(raw), `no raw identifier ${raw} in the panel`);
  }
  // The panel leaves the clicked point in view.
  const clear = await page.evaluate((c) => {
    const p = window.__roadtruth.map.project(c);
    const map = document.getElementById('map').getBoundingClientRect();
    const panel = document.getElementById('frame-panel').getBoundingClientRect();
    return { x: map.left + p.x, panelLeft: panel.left, mapLeft: map.left };
  }, red.coordinates);
  assert(clear.x < clear.panelLeft && clear.x > clear.mapLeft, `the clicked point (x ${clear.x}) is left of the panel (x ${clear.panelLeft})`);
  await page.click('#frame-panel .close');
  return `frame ${panel.frame} (band ${panel.band}), overlay ${panel.width} px wide`;
});

await step('the overlay enlarges on click to its own size and closes again', async () => {
  const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames());
  const frame = rendered.find((f) => f.band === 4) ?? rendered[0];
  const box = await mapRect();
  const xy = await page.evaluate((c) => window.__roadtruth.map.project(c), frame.coordinates);
  await page.mouse.click(box.x + xy.x, box.y + xy.y);
  await page.waitForFunction(() => document.getElementById('frame-panel')?.dataset.overlay === 'loaded');
  const small = await page.evaluate(() => document.querySelector('#frame-panel img').getBoundingClientRect().width);
  await page.click('#frame-panel img');
  await page.locator('#overlay-full img').waitFor({ state: 'visible' });
  await page.waitForFunction(() => document.querySelector('#overlay-full img')?.complete);
  const big = await page.evaluate(() => {
    const img = document.querySelector('#overlay-full img');
    return { width: img.getBoundingClientRect().width, natural: img.naturalWidth, viewport: window.innerWidth };
  });
  await page.screenshot({ path: join(outDir, 'overlay-enlarged.png') });
  assert(big.width >= Math.min(big.natural, big.viewport) - 2, `shown at its own size or the window's width (${big.width} of ${big.natural} px)`);
  assert(big.width > 1.5 * small, `enlarged: ${big.width} px against ${small} px in the panel`);
  await page.keyboard.press('Escape');
  await page.locator('#overlay-full').waitFor({ state: 'detached' });
  await page.click('#frame-panel .close');
  return `${small.toFixed(0)} px in the panel, ${big.width.toFixed(0)} px enlarged (natural ${big.natural})`;
});

await step('the band filter hides the other bands', async () => {
  for (const b of [1, 2, 3]) await page.locator(`#band-filter input[data-band="${b}"]`).uncheck();
  await mapIdle();
  const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames());
  const bands = new Set(rendered.map((f) => f.band ?? 0));
  const expected = geojsonOf.get(worst.id).features.filter((f) => [0, 4].includes(f.properties.band ?? 0)).length;
  for (const b of [1, 2, 3]) await page.locator(`#band-filter input[data-band="${b}"]`).check();
  await mapIdle();
  assert(![1, 2, 3].some((b) => bands.has(b)), `only red and unscored remain (${[...bands]})`);
  assert(new Set(rendered.map((f) => f.frame_index)).size === expected, `all ${expected} of them`);
  return `${expected} frames of band 4 or unscored`;
});

let region;
await step('a drawn rectangle gets statistics equal to the frames inside it', async () => {
  const box = await mapRect();
  // Across the middle of the drive: from a quarter to three quarters of the rendered points.
  const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames().map((f) => ({ c: f.coordinates, p: window.__roadtruth.map.project(f.coordinates) })));
  const xs = rendered.map((r) => r.p.x).sort((a, b) => a - b);
  const ys = rendered.map((r) => r.p.y).sort((a, b) => a - b);
  const q = (v, f) => v[Math.floor((v.length - 1) * f)];
  const [x0, x1, y0, y1] = [q(xs, 0.2) - 3, q(xs, 0.8) + 3, q(ys, 0.0) - 10, q(ys, 1) + 10];
  await page.click('#draw-rect');
  await page.mouse.move(box.x + x0, box.y + y0);
  await page.mouse.down();
  await page.mouse.move(box.x + (x0 + x1) / 2, box.y + (y0 + y1) / 2, { steps: 4 });
  await page.mouse.move(box.x + x1, box.y + y1, { steps: 4 });
  await page.mouse.up();
  await page.locator('#region-stats table').waitFor();
  const shown = await page.evaluate(() => ({
    region: window.__roadtruth.state.selection.region,
    source: window.__roadtruth.state.regionStats.source,
    rows: [...document.querySelectorAll('#region-stats tr[data-evaluation]')].map((r) => ({ evaluation: r.dataset.evaluation, frames: Number(r.dataset.frames), text: r.innerText })),
  }));
  region = shown.region;
  const [w, s, e, n] = region.bbox;
  const inside = (f) => { const [x, y] = f.geometry.coordinates; return x >= w && x <= e && y >= s && y <= n; };
  const row = shown.rows.find((r) => r.evaluation === worst.id);
  const want = geojsonOf.get(worst.id).features.filter(inside);
  assert(row && row.frames === want.length, `the region holds ${want.length} frames by frames.geojson; the page says ${row?.frames}`);
  assert(want.length > 0 && want.length < geojsonOf.get(worst.id).features.length, 'the region holds some frames, not all');
  const scores = want.map((f) => f.properties.validation_pct).filter((v) => typeof v === 'number');
  const mean = scores.reduce((a, b) => a + b, 0) / scores.length;
  assert(row.text.includes(mean.toFixed(1)), `the mean ${mean.toFixed(1)} is shown (${row.text})`);
  await page.screenshot({ path: join(outDir, 'region.png') });
  return { source: shown.source, frames: want.length, mean: Number(mean.toFixed(3)), bbox: region.bbox };
});

await step('the region statistics equal the API\'s', async () => {
  const body = { bbox: region.bbox, evaluations: [worst.id] };
  const r = await (await api('/api/v1/regions/stats', { method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(body) })).json();
  const source = await page.evaluate(() => window.__roadtruth.state.regionStats.source);
  const shown = await page.evaluate((id) => window.__roadtruth.state.regionStats.evaluations.find((x) => x.evaluation === id), worst.id);
  assert(source === 'api', `the page used the API (${source})`);
  const api0 = r.evaluations[0];
  for (const k of ['frames_total', 'frames_scored', 'mean_validation_pct', 'median_validation_pct', 'p10_validation_pct']) {
    assert(shown[k] === api0[k], `${k}: page ${shown[k]} = API ${api0[k]}`);
  }
  // The mean's interval: around the mean, worth at most the frames scored, and written in the
  // sidebar as "88.4 % (85.1–91.2, ~12 effective frames)" from the API's numbers.
  const ci = api0.mean_validation_pct_ci;
  assert(ci && ci.lower <= api0.mean_validation_pct && api0.mean_validation_pct <= ci.upper, `the interval ${JSON.stringify(ci)} holds the mean ${api0.mean_validation_pct}`);
  assert(api0.effective_frames >= 1 && api0.effective_frames <= api0.frames_scored, `effective frames ${api0.effective_frames} of ${api0.frames_scored}`);
  const want = `${api0.mean_validation_pct.toFixed(1)} % (${ci.lower.toFixed(1)}–${ci.upper.toFixed(1)}, ~${Math.round(api0.effective_frames)} effective frame`;
  const text = await page.evaluate((id) => document.querySelector(`#region-stats tr[data-ci-evaluation="${id}"]`)?.innerText ?? '', worst.id);
  assert(text.includes(want), `the sidebar says "${text}", wanted "${want}…"`);
  const shares = Object.values(api0.band_shares).reduce((a, b) => a + b.share, 0);
  assert(Math.abs(shares - 1) < 1e-9, `band shares sum to 1 (${shares})`);
  return { frames_total: api0.frames_total, mean: api0.mean_validation_pct, shown: text.trim() };
}, { needs: ['/api/v1/regions/stats'] });

await step('exported GeoJSON and CSV are what is selected', async () => {
  const count = await page.evaluate(() => document.getElementById('filter-count').textContent);
  const selected = Number(count.split(' ')[0]);
  const [download] = await Promise.all([page.waitForEvent('download'), page.click('#export-geojson')]);
  const path = join(outDir, 'export.geojson');
  await download.saveAs(path);
  const collection = JSON.parse(readFileSync(path, 'utf8'));
  assert(collection.type === 'FeatureCollection', 'a FeatureCollection');
  assert(collection.features.length === selected, `${collection.features.length} features = ${selected} selected`);
  const [w, s, e, n] = region.bbox;
  assert(collection.features.every((f) => { const [x, y] = f.geometry.coordinates; return x >= w && x <= e && y >= s && y <= n; }), 'all inside the region');
  const [csvDownload] = await Promise.all([page.waitForEvent('download'), page.click('#export-csv')]);
  const csvPath = join(outDir, 'export.csv');
  await csvDownload.saveAs(csvPath);
  const lines = readFileSync(csvPath, 'utf8').trim().split('\n');
  assert(lines.length === selected + 1, `CSV has a header and ${selected} rows (${lines.length - 1})`);
  assert(lines[0].split(',').includes('validation_pct'), 'CSV has validation_pct');
  await page.click('#region-clear');
  return `${selected} frames in both`;
});

await step('a drawn polygon gets the frames inside it', async () => {
  const box = await mapRect();
  const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames().map((f) => ({ c: f.coordinates, p: window.__roadtruth.map.project(f.coordinates) })));
  const xs = rendered.map((r) => r.p.x);
  const ys = rendered.map((r) => r.p.y);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  // A triangle over part of the drive, corners off the points and inside the map.
  const clamp = ([x, y]) => [Math.min(box.width - 60, Math.max(60, x)), Math.min(box.height - 60, Math.max(60, y))];
  const [xm, ym] = [(x0 + x1) / 2, (y0 + y1) / 2];
  const corners = [[x0 - 40, y0 - 40], [x1 + 40, y0 - 40], [xm + 40, ym + 40]].map(clamp);
  await page.click('#draw-poly');
  for (const [x, y] of corners.slice(0, 2)) await page.mouse.click(box.x + x, box.y + y);
  await page.mouse.dblclick(box.x + corners[2][0], box.y + corners[2][1]);
  await page.locator('#region-stats table').waitFor();
  const shown = await page.evaluate(() => ({ region: window.__roadtruth.state.selection.region, frames: Number(document.querySelector('#region-stats tr[data-evaluation]').dataset.frames) }));
  assert(shown.region.kind === 'polygon' && shown.region.ring.length === 3, `a triangle (${JSON.stringify(shown.region)})`);
  // Which frames are inside, by the same projection the page drew with.
  const ring = shown.region.ring;
  const inside = ([x, y]) => {
    let c = false;
    for (let i = 0, j = ring.length - 1; i < ring.length; j = i++) {
      const [xi, yi] = ring[i]; const [xj, yj] = ring[j];
      if (yi > y !== yj > y && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) c = !c;
    }
    return c;
  };
  const want = geojsonOf.get(worst.id).features.filter((f) => inside(f.geometry.coordinates)).length;
  assert(shown.frames === want && want > 0, `the page says ${shown.frames}, frames.geojson has ${want} inside`);
  await page.click('#region-clear');
  return `${want} frames inside`;
});

await step('the histogram shows one series per charted evaluation', async () => {
  for (const e of evaluations) await page.locator(`li[data-evaluation="${e.id}"] input[type=checkbox]`).check();
  await page.click('#tab-charts');
  await page.waitForFunction((n) => document.querySelectorAll('#histogram path[data-series]').length === n, evaluations.length);
  await page.waitForFunction(() => document.querySelectorAll('#conditions-chart rect').length > 0);
  // Error bars on the condition classes, from the summaries' intervals.
  const bars = await page.evaluate(() => [...document.querySelectorAll('#conditions-chart g.error-bar')].map((g) => [Number(g.dataset.lower), Number(g.dataset.upper)]));
  const withCi = details.flatMap((d) => Object.values(d.summary.by_condition ?? {}).filter((c) => c.mean_validation_pct_ci));
  assert(bars.length > 0 && bars.every(([lo, hi]) => lo <= hi), `error bars drawn (${bars.length})`);
  assert(bars.every(([lo, hi]) => withCi.some((c) => c.mean_validation_pct_ci.lower === lo && c.mean_validation_pct_ci.upper === hi)), 'each error bar is a summary\'s interval');
  await page.screenshot({ path: join(outDir, 'histogram.png') });
  // The y axis runs to the tallest bin of the summaries' histograms.
  const top = Math.max(...details.map((d) => Math.max(...d.summary.histogram)));
  const ticks = await page.evaluate(() => [...document.querySelectorAll('#histogram text.tick[text-anchor=end]')].map((t) => Number(t.textContent)));
  assert(Math.max(...ticks) === top, `the y axis tops at ${Math.max(...ticks)}, the tallest bin holds ${top}`);
  const tallest = details.map((d) => d.summary.histogram.indexOf(Math.max(...d.summary.histogram)));
  // Per series: each as the share of its own frames.
  await page.check('#hist-share');
  await page.waitForFunction(() => document.querySelector('#histogram svg')?.dataset.share === 'true');
  const shareTop = Math.max(...details.map((d) => { const t = d.summary.histogram.reduce((a, b) => a + b, 0); return (100 * Math.max(...d.summary.histogram)) / t; }));
  const shareTicks = await page.evaluate(() => [...document.querySelectorAll('#histogram text.tick[text-anchor=end]')].map((t) => Number(t.textContent)));
  assert(Math.abs(Math.max(...shareTicks) - shareTop) < 0.06, `shares: the axis tops at ${Math.max(...shareTicks)} %, the tallest share is ${shareTop.toFixed(1)} %`);
  await page.uncheck('#hist-share');
  // Condition bars start at 0: a bar's length is its mean.
  const firstTick = await page.evaluate(() => {
    const ticks = [...document.querySelectorAll('#conditions-chart text.tick[text-anchor=middle]')].map((t) => t.textContent);
    return ticks[0];
  });
  assert(firstTick === '0', `the condition axis starts at 0 (first tick ${firstTick})`);
  return `series: ${evaluations.length}; modal bins ${tallest.join(', ')}; tallest ${top}; tallest share ${shareTop.toFixed(1)} %; ${bars.length} error bars`;
});

await step('two evaluations side by side on synced maps', async () => {
  await page.click('#tab-compare');
  const [a, b] = evaluations;
  await page.selectOption('#compare-a', a.id);
  await page.selectOption('#compare-b', b?.id ?? a.id);
  await page.selectOption('#compare-mode', 'side');
  await page.click('#compare-go');
  await page.waitForFunction(() => window.__roadtruth.compareMaps().length === 2 && window.__roadtruth.compareMaps().every((m) => m.loaded() && m.getLayer('frames-circles')));
  await page.waitForTimeout(1500);
  const synced = await page.evaluate(() => {
    const [m1, m2] = window.__roadtruth.compareMaps();
    m1.jumpTo({ zoom: m1.getZoom() + 0.5 });
    return Math.abs(m1.getZoom() - m2.getZoom()) < 1e-9 && m1.getCenter().distanceTo(m2.getCenter()) < 0.01;
  });
  await page.waitForTimeout(800);
  await page.screenshot({ path: join(outDir, 'compare.png') });
  assert(synced, 'moving one map moves the other');
  // Fitted to the data (before the zoom step above moved it): refit by comparing again.
  await page.click('#compare-go');
  await page.waitForTimeout(1000);
  for (const [sel, e] of [['#map-a', a], ['#map-b', b ?? a]]) {
    const seen = await framesInView(sel, [], e.id);
    assert(seen.badCount === 0, `${sel}: ${seen.badCount} of ${seen.frames} frames off the map: ${JSON.stringify(seen.bad)}`);
  }
  return 'synced, both fitted to their frames';
});

await step('the difference map has cells', async () => {
  await page.selectOption('#compare-mode', 'difference');
  await page.waitForFunction(() => /cells with both|No difference/.test(document.getElementById('compare-message').textContent));
  const message = await page.evaluate(() => document.getElementById('compare-message').textContent);
  await page.waitForTimeout(800);
  assert(message.includes('cells with both'), message);
  await page.locator('#difference-legend').waitFor({ state: 'visible' });
  const legendText = await page.evaluate(() => document.getElementById('difference-legend').innerText);
  assert(legendText.includes('B − A') && legendText.includes('+20') && legendText.includes('-20'), `the legend names the scale: ${legendText}`);
  const seen = await framesInView('#map-a', ['#difference-legend'], evaluations[0].id);
  assert(seen.badCount === 0, `${seen.badCount} frames off the difference map or under its legend: ${JSON.stringify(seen.bad)}`);
  // Hover a cell with both: its values.
  const target = await page.evaluate(() => {
    const m = window.__roadtruth.compareMaps()[0];
    const f = m.querySourceFeatures('cells').find((c) => typeof c.properties.difference === 'number');
    if (!f) return null;
    const ring = f.geometry.coordinates[0];
    const lon = ring.reduce((a, p) => a + p[0], 0) / ring.length;
    const lat = ring.reduce((a, p) => a + p[1], 0) / ring.length;
    const p = m.project([lon, lat]);
    const r = document.getElementById('map-a').getBoundingClientRect();
    return { x: r.left + p.x, y: r.top + p.y, difference: f.properties.difference };
  });
  assert(target, 'a cell with both to hover');
  await page.mouse.move(target.x, target.y);
  await page.locator('.cell-values').waitFor({ state: 'visible', timeout: 5000 });
  const hover = await page.evaluate(() => document.querySelector('.cell-values').textContent);
  await page.screenshot({ path: join(outDir, 'difference.png') });
  assert(hover.includes('B − A') && hover.includes('frames'), `the hover shows the cell's values: ${hover}`);
  // The verdict of the frame-by-frame comparison, with the API's interval.
  const [a, b] = evaluations;
  const verdict = await page.evaluate(() => ({ text: document.getElementById('compare-verdict').textContent, verdict: document.getElementById('compare-verdict').dataset.verdict, classes: [...document.querySelectorAll('#compare-by-condition li')].map((li) => ({ condition: li.dataset.condition, verdict: li.dataset.verdict })) }));
  if (a.recording_id === b?.recording_id) {
    const asked = await page.evaluate(() => window.__roadtruth.lastCompare());
    const c = asked ? await (await api(`/api/v1/compare?evaluations=${a.id},${b.id}&bbox=${asked.bbox.map((v) => v.toFixed(7)).join(",")}&cell_m=${asked.cell}`)).json() : null;
    const o = c?.paired?.overall;
    assert(o && o.ci && o.ci.lower <= o.mean_difference && o.mean_difference <= o.ci.upper, `the API's paired difference ${JSON.stringify(o)}`);
    const signed = (v) => `${v > 0 ? '+' : v < 0 ? '−' : ''}${Math.abs(v).toFixed(2)}`;
    assert(verdict.verdict === o.verdict && verdict.text.includes(`${signed(o.ci.lower)} to ${signed(o.ci.upper)}`) && verdict.text.includes('at 95 %'), `the page says "${verdict.text}" (${verdict.verdict}); the API ${o.verdict} ${JSON.stringify(o.ci)}`);
    const expected = o.ci.lower > 0 ? 'better' : o.ci.upper < 0 ? 'worse' : 'no_detectable_difference';
    assert(o.verdict === expected, `the verdict ${o.verdict} follows the interval (${expected})`);
    return `${message}; hover: ${hover.replace(/\n/g, ' | ')}; ${verdict.text}; per class: ${verdict.classes.map((x) => `${x.condition} ${x.verdict}`).join(', ')}`;
  }
  assert(/different recordings/.test(verdict.text), `different recordings are not paired (${verdict.text})`);
  return `${message}; hover: ${hover.replace(/\n/g, ' | ')}`;
}, { needs: ['/api/v1/compare'] });

await step('bad compare input clears the old cells and says why', async () => {
  const before = await page.evaluate(() => window.__roadtruth.compareCells());
  assert(before > 0, `cells are shown before (${before})`);
  const a = await page.evaluate(() => document.getElementById('compare-a').value);
  await page.selectOption('#compare-b', a);
  await page.click('#compare-go');
  await page.waitForFunction(() => document.getElementById('compare-message').dataset.state === 'refused');
  const after = await page.evaluate(() => ({ cells: window.__roadtruth.compareCells(), message: document.getElementById('compare-message').textContent, legend: !!document.getElementById('difference-legend'), verdict: document.getElementById('compare-verdict').textContent, classes: document.querySelectorAll('#compare-by-condition li').length }));
  assert(after.cells === 0 && !after.legend, `the old cells are gone (${after.cells})`);
  assert(after.verdict === '' && after.classes === 0, `the old verdict is gone ("${after.verdict}", ${after.classes} classes)`);
  assert(after.message.includes('same evaluation'), after.message);
  await page.fill('#compare-cell', '3');
  await page.selectOption('#compare-b', evaluations.find((e) => e.id !== a).id);
  await page.click('#compare-go');
  await page.waitForFunction(() => /10 to 5000/.test(document.getElementById('compare-message').textContent));
  await page.fill('#compare-cell', '50');
  await page.selectOption('#compare-mode', 'side');
  return after.message;
}, { needs: ['/api/v1/compare'] });

await step('the models × drives table marks the best model per drive', async () => {
  await page.click('#tab-table');
  await page.click('#table-go');
  await page.locator('#table table').waitFor();
  const best = await page.evaluate(() => [...document.querySelectorAll('#table tbody tr')].map((tr) => tr.querySelector('td.best')?.innerText ?? null));
  await page.screenshot({ path: join(outDir, 'table.png') });
  const top = Math.max(...details.map((d) => d.summary.mean_validation_pct));
  assert(best.some((t) => t && t.includes(top.toFixed(2))), `the best cell shows ${top.toFixed(2)} (${best})`);
  // Intervals on every cell, and "worse" only where the interval lies below the best's.
  const cells = await page.evaluate(() => [...document.querySelectorAll('#table tbody tr')].map((tr) => [...tr.querySelectorAll('td[data-lower]')].map((td) => ({
    best: td.classList.contains('best'), worse: td.classList.contains('worse'), lower: Number(td.dataset.lower), upper: Number(td.dataset.upper), bar: !!td.querySelector('svg.error-bar'), text: td.innerText,
  }))));
  assert(cells.flat().length > 0 && cells.flat().every((c) => c.bar && c.lower <= c.upper), `every cell has an error bar (${JSON.stringify(cells)})`);
  for (const row of cells) {
    // A row with one scored model has no best (nothing to compare), so nothing worse.
    if (!row.some((c) => c.best)) {
      assert(row.every((c) => !c.worse), `a row without a best marks nothing worse (${JSON.stringify(row)})`);
      continue;
    }
    const bestLower = Math.min(...row.filter((c) => c.best).map((c) => c.lower));
    for (const c of row.filter((x) => !x.best)) {
      assert(c.worse === (c.upper < bestLower), `a cell ${c.lower}–${c.upper} is marked worse=${c.worse} against the best's lower bound ${bestLower}`);
    }
  }
  await page.click('#tab-map');
  return `best per row: ${best.join(' | ')}; worse: ${cells.flat().filter((c) => c.worse).length} of ${cells.flat().length} cells`;
});

await step('the colour-blind palette recolours the map and the legend', async () => {
  const paperColours = await page.evaluate(() => window.__roadtruth.palette());
  await page.selectOption('#palette', 'colorblind');
  await mapIdle();
  const colour = await page.evaluate(() => JSON.stringify(window.__roadtruth.map.getPaintProperty('frames-circles', 'circle-color')));
  const palette = await page.evaluate(() => window.__roadtruth.palette());
  const shot = await page.screenshot({ path: join(outDir, 'map-colorblind.png'), clip: await mapRect() });
  const counts = await countColours(shot, palette);
  const swatches = await legendSwatches();
  await page.selectOption('#palette', 'paper');
  await page.waitForFunction((want) => [...document.querySelectorAll('#legend .legend-row .dot')].slice(0, 4).map((d) => getComputedStyle(d).backgroundColor).join() === want, [1, 2, 3, 4].map((b) => rgb(paperColours[b])).join());
  assert(colour.includes(palette[4]) && counts[4] > 0, `the red band is ${palette[4]} on screen (${JSON.stringify(counts)})`);
  for (const b of [1, 2, 3, 4]) assert(palette[b] !== paperColours[b], `band ${b} changes colour`);
  assert(JSON.stringify(swatches) === JSON.stringify([1, 2, 3, 4].map((b) => rgb(palette[b]))), `the legend shows the colour-blind colours (${swatches}; palette ${JSON.stringify(palette)})`);
  return { counts, legend: swatches };
});

await step('a recording\'s conditions and tags are edited on the page', async () => {
  const id = evaluations[0].recording_id;
  const item = page.locator(`li[data-recording="${id}"]`);
  await item.locator('summary').click();
  await item.locator('input[data-condition="direct_sunlight"]').check();
  await item.locator('select[data-condition="shadow"]').selectOption('strong');
  await item.locator('input.tags').fill('demo, week:51');
  await item.locator('button', { hasText: 'Save' }).click();
  await item.locator('.message', { hasText: 'saved' }).waitFor();
  const stored = await (await api(`/api/v1/recordings/${id}`)).json();
  assert(stored.conditions.direct_sunlight === true && stored.conditions.shadow === 'strong', `conditions stored: ${JSON.stringify(stored.conditions)}`);
  assert(JSON.stringify(stored.tags) === JSON.stringify(['demo', 'week:51']), `tags stored: ${stored.tags}`);
  return stored.conditions;
}, { needs: ['PATCH /api/v1/recordings/{id}'] });

// ------------------------------------------------------------------ upload and evaluate

let uploaded = null;
await step('a drive uploads through the file input with a progress bar to 100 %', async () => {
  assert(recordingFile, 'a recording file was given');
  await page.setInputFiles('#file', recordingFile);
  await page.waitForFunction(() => document.getElementById('upload-status').textContent.includes('uploaded'), null, { timeout: 60_000 });
  const bar = await page.evaluate(() => document.getElementById('upload-progress').value);
  assert(bar === 100, `the bar is at ${bar}`);
  uploaded = await page.evaluate(() => document.getElementById('upload-status').dataset.recording);
  assert(uploaded, 'the upload named its recording');
  await page.waitForFunction((id) => window.__roadtruth.state.recordings.some((r) => r.id === id && r.status === 'ready'), uploaded, { timeout: 120_000 });
  return `recording ${uploaded}`;
}, { needs: ['/api/v1/uploads'] });

await step('an evaluation starts from the page and its progress reaches the end', async () => {
  const models = (await (await api('/api/v1/models')).json()).items;
  const recording = uploaded ?? evaluations[0].recording_id;
  await page.selectOption('#eval-recording', recording);
  await page.selectOption('#eval-model', models[0].id);
  await page.click('#eval-start');
  // Read through waitForFunction: the evaluations list is rebuilt on every progress event, so
  // an element can be missing for a moment between two renders.
  const id = await (await page.waitForFunction(() => document.getElementById('eval-message')?.dataset.evaluation)).jsonValue();
  // Count its cards on every progress event until it is done: always one, updated in place.
  const counts = await page.evaluate((id) => new Promise((resolve) => {
    const seen = [];
    const look = () => {
      const cards = document.querySelectorAll(`li[data-evaluation="${id}"]`);
      seen.push(cards.length);
      if (cards.length >= 1 && [...cards].every((c) => c.dataset.status === 'succeeded')) return resolve({ seen, message: !!document.getElementById('eval-message') });
      setTimeout(look, 100);
    };
    look();
    setTimeout(() => resolve({ seen, message: !!document.getElementById('eval-message'), timeout: true }), 180_000);
  }), id);
  const cards = await page.evaluate((id) => document.querySelectorAll(`li[data-evaluation="${id}"]`).length, id);
  assert(!counts.timeout, 'the evaluation succeeded on the page');
  assert(cards === 1 && Math.max(...counts.seen) <= 1, `one entry for the evaluation (${cards} at the end, at most ${Math.max(...counts.seen)} meanwhile)`);
  assert(counts.message, 'the start message is still there (not replaced by a card)');
  const bar = await (await page.waitForFunction((id) => document.querySelector(`li[data-evaluation="${id}"] progress`)?.value, id, { timeout: 10_000 })).jsonValue();
  assert(bar === 1, `the bar is full (${bar})`);
  return `${uploaded ? 'fresh' : 'existing (no upload route)'} evaluation ${id} succeeded`;
}, { needs: ['POST /api/v1/evaluations', '/api/v1/evaluations/{id}/events'] });

await step('after a reload, Compare defaults to two evaluations of one drive', async () => {
  const all = (await (await api('/api/v1/evaluations')).json()).items.filter((e) => e.status === 'succeeded');
  const drives = new Set(all.map((e) => e.recording_id));
  assert(drives.size >= 2, `evaluations of two drives exist (${drives.size})`);
  await page.reload();
  await page.waitForFunction(() => document.getElementById('map-status')?.dataset.evaluation);
  await page.click('#tab-compare');
  const [a, b] = await page.evaluate(() => [document.getElementById('compare-a').value, document.getElementById('compare-b').value]);
  const ea = all.find((e) => e.id === a);
  const eb = all.find((e) => e.id === b);
  assert(ea && eb && a !== b, `two evaluations are chosen (${a}, ${b})`);
  assert(ea.recording_id === eb.recording_id && ea.model_id !== eb.model_id, `of one drive with two models (drives ${ea.recording_id.slice(0, 8)}, ${eb.recording_id.slice(0, 8)})`);
  // Whole names: on hover (title) and on the card (wrapped, never cut with an ellipsis).
  const names = await page.evaluate(() => [...document.querySelectorAll('#evaluations li strong')].map((s) => ({ text: s.textContent, title: s.title, nowrap: getComputedStyle(s).whiteSpace === 'nowrap' })));
  assert(names.length > 0 && names.every((n) => n.title === n.text && !n.nowrap), `evaluation names are whole: ${JSON.stringify(names)}`);
  await page.click('#tab-map');
  return `${ea.model_name} vs ${eb.model_name} on ${ea.recording_name}`;
}, { needs: ['POST /api/v1/evaluations'] });

const viewerToken = process.env.ROADTRUTH_VIEWER_TOKEN;
if (!viewerToken) {
  steps.push({ name: 'a viewer sees no upload box or Start button; a refused upload names the role', status: 'skipped', detail: 'ROADTRUTH_VIEWER_TOKEN is not set' });
  log('SKIP viewer step — ROADTRUTH_VIEWER_TOKEN is not set');
} else {
  await step('a viewer sees no upload box or Start button; a refused upload names the role', async () => {
    const viewer = await browser.newContext({ viewport: { width: 1366, height: 800 } });
    const vp = await viewer.newPage();
    try {
      await vp.goto(url);
      await vp.fill('#signin-token', viewerToken);
      await vp.press('#signin-token', 'Enter');
      await vp.locator('#signin').waitFor({ state: 'hidden' });
      await vp.waitForFunction(() => document.body.dataset.role === 'viewer');
      await vp.waitForFunction(() => document.querySelectorAll('#evaluations li[data-evaluation]').length > 0);
      const seen = await vp.evaluate(() => ({
        dropzone: document.getElementById('dropzone').checkVisibility(),
        start: document.getElementById('eval-start').checkVisibility(),
        model: document.getElementById('eval-model').checkVisibility(),
        save: [...document.querySelectorAll('#recordings button')].filter((b) => b.textContent === 'Save').length,
        list: document.querySelectorAll('#evaluations li[data-evaluation]').length,
      }));
      assert(!seen.dropzone && !seen.start && !seen.model && seen.save === 0, `the viewer's page hides what it cannot do: ${JSON.stringify(seen)}`);
      assert(seen.list > 0, 'the viewer still sees the evaluations');
      // An upload tried anyway (the input is still in the page): refused, naming the role.
      if (recordingFile) {
        await vp.setInputFiles('#file', recordingFile);
        await vp.waitForFunction(() => /refused/.test(document.getElementById('upload-status').textContent), null, { timeout: 30_000 });
        const text = await vp.evaluate(() => document.getElementById('upload-status').textContent);
        assert(text.includes('uploader') && !text.includes('choose the file again'), text);
      }
      await vp.screenshot({ path: join(outDir, 'viewer.png') });
      return seen;
    } finally {
      await viewer.close();
    }
  }, { needs: ['/api/v1/session'] });
}

// Starts an evaluation of `recording` with the first model from the start form, every 2 m, and
// waits until its card says succeeded: its id.
async function startEvery2m(recording, timeout) {
  const models = (await (await api('/api/v1/models')).json()).items;
  await page.selectOption('#eval-recording', recording);
  await page.selectOption('#eval-model', models[0].id);
  await page.selectOption('#eval-sample', 'every_m');
  await page.fill('#eval-sample-value', '2');
  const before = await page.evaluate(() => document.getElementById('eval-message')?.dataset.evaluation);
  await page.click('#eval-start');
  const id = await (await page.waitForFunction((before) => {
    const id = document.getElementById('eval-message')?.dataset.evaluation;
    return id && id !== before ? id : undefined;
  }, before)).jsonValue();
  await page.waitForFunction((id) => document.querySelector(`li[data-evaluation="${id}"]`)?.dataset.status === 'succeeded', id, { timeout });
  return id;
}

await step('the start form samples frames every 2 m: rows are the kept frames, one per 2 m travelled', async () => {
  const recording = uploaded ?? evaluations[0].recording_id;
  const id = await startEvery2m(recording, 180_000);
  const e = await (await api(`/api/v1/evaluations/${id}`)).json();
  assert(e.params.sample?.every_m === 2, `params.sample is ${JSON.stringify(e.params.sample)}`);
  const s = e.summary.sampling;
  assert(s.rule === 'every_m' && s.value === 2, `summary.sampling is ${JSON.stringify(s)}`);
  assert(s.frames_kept < s.frames_seen, `sampled out nothing: ${JSON.stringify(s)}`);
  // The rule: the first frame, one per 2 m cell entered, one per stop.
  const expected = 1 + Math.floor(s.distance_m / 2) + s.frames_kept_at_stops;
  assert(s.frames_kept === expected, `kept ${s.frames_kept}, expected ${expected} over ${s.distance_m} m`);
  const rows = (await (await api(`/api/v1/evaluations/${id}/frames?limit=500`)).json()).items;
  assert(rows.length === s.frames_kept, `${rows.length} rows for ${s.frames_kept} kept frames`);
  return `${s.frames_kept} of ${s.frames_seen} frames over ${s.distance_m.toFixed(1)} m`;
}, { needs: ['POST /api/v1/evaluations', '/api/v1/evaluations/{id}/frames'] });

// ------------------------------------------------------------------ times

await step('the UTC/local toggle shifts the frame panel\'s time by the recording\'s offset and is kept', async () => {
  // The recording's UTC offset, as its metadata names it (the conditions' utc_offset).
  const rec = await (await api(`/api/v1/recordings/${worst.recording_id}`)).json();
  const patch = (conditions) => api(`/api/v1/recordings/${worst.recording_id}`, {
    method: 'PATCH', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify({ conditions }),
  });
  await patch({ ...rec.conditions, utc_offset: '+10:00' });
  try {
    await page.click('#tab-map');
    await page.selectOption('#times', 'utc');
    await page.reload();
    await page.waitForFunction(() => document.getElementById('map-status')?.dataset.evaluation);
    await showOnMap(worst.id);
    const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames());
    const frame = rendered.find((f) => f.band === 4) ?? rendered[0];
    const box = await mapRect();
    const xy = await page.evaluate((c) => window.__roadtruth.map.project(c), frame.coordinates);
    await page.mouse.click(box.x + xy.x, box.y + xy.y);
    await page.locator('#frame-panel .stamp').waitFor({ state: 'visible' });
    await page.waitForFunction(() => ['loaded', 'missing'].includes(document.getElementById('frame-panel')?.dataset.overlay));
    const read = () => page.evaluate((id) => ({
      panel: document.querySelector('#frame-panel .stamp').textContent,
      range: document.getElementById('time-label').textContent,
      card: document.querySelector(`#evaluations li[data-evaluation="${id}"] .drive-start .stamp`)?.textContent ?? null,
    }), worst.id);
    const panelBox = await page.locator('#frame-panel').boundingBox();
    const utc = await read();
    await page.screenshot({ path: join(outDir, 'frame-panel-utc.png'), clip: panelBox });
    await page.selectOption('#times', 'local');
    await page.waitForFunction((before) => document.querySelector('#frame-panel .stamp').textContent !== before, utc.panel);
    const local = await read();
    await page.screenshot({ path: join(outDir, 'frame-panel-local.png'), clip: panelBox });
    // `2026-06-14 23:00:00.100 UTC` (or to the second) → Unix ms of the wall-clock digits.
    const wall = (text) => Date.parse(`${/^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d(\.\d{3})?/.exec(text)?.[0].replace(' ', 'T')}Z`);
    assert(utc.panel.endsWith(' UTC'), `UTC mode says UTC: ${utc.panel}`);
    assert(local.panel.endsWith(' UTC+10:00 (recording)'), `local mode names the recording's offset: ${local.panel}`);
    assert(wall(local.panel) - wall(utc.panel) === 10 * 3600_000, `the panel's time moved by +10:00: ${utc.panel} → ${local.panel}`);
    assert(utc.range.includes('UTC') && local.range.includes('UTC+10:00 (recording)') && local.range !== utc.range, `the time range follows: ${utc.range} → ${local.range}`);
    const clockOf = (text) => text.slice(0, 8).split(':').map(Number);
    const [hu, hl] = [clockOf(utc.range)[0], clockOf(local.range)[0]];
    assert((hl - hu + 24) % 24 === 10, `the time range's clock moved by 10 h: ${utc.range} → ${local.range}`);
    assert(utc.card !== null, 'the evaluation card shows its drive start');
    {
      assert(wall(local.card) - wall(utc.card) === 10 * 3600_000, `the evaluation card's drive start moved by +10:00: ${utc.card} → ${local.card}`);
    }
    await page.reload();
    await page.waitForFunction(() => document.getElementById('map-status')?.dataset.evaluation);
    const kept = await page.evaluate(() => [document.getElementById('times').value, localStorage.getItem('roadtruth.times')]);
    assert(kept[0] === 'local' && kept[1] === 'local', `the choice is kept over a reload: ${kept}`);
    await page.selectOption('#times', 'utc');
    return `${utc.panel} → ${local.panel}; card ${utc.card} → ${local.card}`;
  } finally {
    await patch(rec.conditions ?? {});
  }
}, { needs: ['PATCH /api/v1/recordings/{id}'] });

// The issue's case (issue 24): a drive with a 10 s stop, uploaded through the file input and
// evaluated from the start form with every 2 m. Checked against the simulator's exact trajectory
// (ROADTRUTH_STOP_TRUTH, written by tests/service.rs), not against the server's own distance:
// the rows' stamps placed on the lane give their spacing, and the stop's still interval how
// many rows fall inside it.
const stopDrive = process.env.ROADTRUTH_STOP_DRIVE;
const stopTruthFile = process.env.ROADTRUTH_STOP_TRUTH;
const stopStep = 'every 2 m from the start form on a drive with a 10 s stop: frames 2 m apart, one in the stop';
if (!stopDrive || !stopTruthFile) {
  const why = 'ROADTRUTH_STOP_DRIVE and ROADTRUTH_STOP_TRUTH are not set';
  steps.push({ name: stopStep, status: underCi ? 'failed' : 'skipped', detail: why });
  log(underCi ? 'FAIL' : 'SKIP', stopStep, '—', why);
} else {
  await step(stopStep, async () => {
    const truth = JSON.parse(readFileSync(stopTruthFile, 'utf8'));
    await page.setInputFiles('#file', stopDrive);
    const before = await page.evaluate(() => document.getElementById('upload-status').dataset.recording);
    const recording = await (await page.waitForFunction((before) => {
      const el = document.getElementById('upload-status');
      const id = el.dataset.recording;
      return el.textContent.includes('uploaded') && id && id !== before ? id : undefined;
    }, before, { timeout: 300_000 })).jsonValue();
    await page.waitForFunction((id) => window.__roadtruth.state.recordings.some((r) => r.id === id && r.status === 'ready'), recording, { timeout: 300_000 });
    const id = await startEvery2m(recording, 300_000);
    const e = await (await api(`/api/v1/evaluations/${id}`)).json();
    assert(e.recording_id === recording, `the evaluation is of the stop drive (${e.recording_id})`);
    assert(e.params.sample?.every_m === 2, `params.sample is ${JSON.stringify(e.params.sample)}`);
    const s = e.summary.sampling;
    assert(s.rule === 'every_m' && s.value === 2, `summary.sampling is ${JSON.stringify(s)}`);
    const rows = (await (await api(`/api/v1/evaluations/${id}/frames?limit=500`)).json()).items;
    assert(rows.length === s.frames_kept && rows.length > 2, `${rows.length} rows for ${s.frames_kept} kept frames`);
    // Each row on the lane: its drive time and the exact distance travelled by then.
    const t = rows.map((r) => (r.stamp_ns - truth.start_unix_ns) / 1e9).sort((a, b) => a - b);
    const arc = (ts) => truth.arc_m[Math.min(truth.arc_m.length - 1, Math.max(0, Math.round(ts / truth.arc_step_s)))];
    const inStop = t.filter((ts) => ts >= truth.stop_from_s && ts <= truth.stop_to_s);
    assert(inStop.length === 1, `one frame during the stop (${truth.stop_from_s.toFixed(2)}–${truth.stop_to_s.toFixed(2)} s): ${inStop.length} (${inStop.map((x) => x.toFixed(2)).join(', ')})`);
    const moving = t.filter((ts) => ts < truth.stop_from_s || ts > truth.stop_to_s).map(arc);
    const distance = arc(t[t.length - 1]) - arc(t[0]);
    const intervals = moving.length - 1;
    const expected = distance / 2;
    assert(Math.abs(intervals - expected) <= 0.1 * expected, `${intervals} intervals between moving frames over ${distance.toFixed(1)} m (expected ${expected.toFixed(1)} ± 10 %)`);
    const spacing = distance / intervals;
    assert(Math.abs(spacing - 2) <= 0.2, `mean spacing ${spacing.toFixed(3)} m`);
    return `${rows.length} of ${s.frames_seen} frames over ${distance.toFixed(1)} m (exact), mean ${spacing.toFixed(2)} m apart, 1 in the ${(truth.stop_to_s - truth.stop_from_s).toFixed(1)} s stop at ${inStop[0].toFixed(2)} s`;
  }, { needs: ['/api/v1/uploads', 'POST /api/v1/evaluations', '/api/v1/evaluations/{id}/frames'] });
}

// ------------------------------------------------------------------ performance (a figure, not a test)

await step('performance: the map at city zoom', async () => {
  await page.click('#tab-map');
  const before = tileRequests.length;
  const t = await page.evaluate(async () => {
    const m = window.__roadtruth.map;
    const t0 = performance.now();
    const idle = new Promise((r) => m.once('idle', r));
    m.jumpTo({ zoom: 13 });
    await idle;
    return { idle_ms: Math.round(performance.now() - t0), rendered: window.__roadtruth.renderedFrames().length, source: window.__roadtruth.source() };
  });
  const fetched = tileRequests.slice(before);
  Object.assign(t, { tile_requests: fetched.length, tile_ms_max: Math.round(Math.max(0, ...fetched)) });
  Object.assign(perf, { city_zoom: t });
  return t;
});

await browser.close();
const failed = steps.filter((s) => s.status === 'failed');
writeFileSync(join(outDir, 'results.json'), JSON.stringify({ steps, perf, foreign }, null, 2));
log(`${steps.filter((s) => s.status === 'passed').length} passed, ${failed.length} failed, ${steps.filter((s) => s.status === 'skipped').length} skipped`);
process.exit(failed.length > 0 ? 1 : 0);
