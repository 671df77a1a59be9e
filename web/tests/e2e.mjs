// The dashboard end to end in headless Chromium (Playwright), against a running roadtruth
// (`roadtruth demo`): sign in, see the frames by band, open a frame, draw a region, chart,
// compare, export, upload, evaluate. Run by tests/dashboard.rs:
//
//   node web/tests/e2e.mjs URL TOKEN OUTDIR [RECORDING_FILE]
//
// Writes OUTDIR/results.json ({steps: [{name, status: passed|failed|skipped, detail}], perf})
// and screenshots; exits 1 when any step failed. Steps that need a route the server does not
// have (read from its OpenAPI document) are skipped with that reason, so the script runs
// before and after those routes land.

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

const steps = [];
const perf = {};
const started = Date.now();

function log(...args) {
  console.log(`[e2e ${((Date.now() - started) / 1000).toFixed(1)}s]`, ...args);
}

async function step(name, fn, { needs } = {}) {
  if (needs) {
    const missing = needs.filter((p) => !routes.has(p));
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

await step('the map shows the frames in the four band colours', async () => {
  await page.waitForFunction(() => document.getElementById('map-status')?.dataset.evaluation);
  await showOnMap(worst.id);
  const t0 = Date.now();
  const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames());
  const expected = geojsonOf.get(worst.id).features;
  const want = new Set(expected.map((f) => f.properties.band ?? 0));
  const got = new Set(rendered.map((f) => f.band ?? 0));
  assert(rendered.length > 0, 'frames are rendered');
  for (const b of want) assert(got.has(b), `band ${b} is rendered (rendered: ${[...got]})`);
  assert(new Set(rendered.map((f) => f.frame_index)).size === expected.length, `every frame is rendered (${new Set(rendered.map((f) => f.frame_index)).size} of ${expected.length})`);
  // The colours on screen: decode the screenshot in the page and count pixels near each band's colour.
  const shot = await page.screenshot({ path: join(outDir, 'map.png'), clip: await mapRect() });
  const palette = await page.evaluate(() => window.__roadtruth.palette());
  const counts = await countColours(shot, palette);
  for (const b of want) if (b >= 1) assert(counts[b] > 0, `band ${b}'s colour ${palette[b]} is on screen (${JSON.stringify(counts)})`);
  perf.query_ms = Date.now() - t0;
  return { bands_in_data: [...want].sort(), bands_rendered: [...got].sort(), pixels_per_band: counts, frames: expected.length };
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

await step('the page loads nothing from outside the server (works offline)', async () => {
  const style = await page.evaluate(() => window.__roadtruth.map.getStyle());
  const sources = Object.keys(style.sources);
  assert(!style.glyphs && !style.sprite, 'no glyphs or sprites');
  assert(foreign.length === 0, `requests left the server: ${foreign.slice(0, 5).join(' ')}`);
  return `sources ${sources.join(', ')}; no request left ${origin}`;
});

await step('clicking a red point opens its panel with the overlay image', async () => {
  const rendered = await page.evaluate(() => window.__roadtruth.renderedFrames());
  const red = rendered.find((f) => f.band === 4) ?? rendered.find((f) => f.band === 3) ?? rendered[0];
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
  assert(panel.band === String(red.band), `the panel is the clicked band-${red.band} frame (got band ${panel.band})`);
  for (const word of ['validation', 'precision', 'IoU', 'truth quality', 'exposure', 'shadow', 'sun', 'time', 'position']) {
    assert(panel.text.includes(word), `the panel shows ${word}`);
  }
  const props = geojsonOf.get(worst.id).features.find((f) => f.properties.frame_index === Number(panel.frame)).properties;
  assert(panel.text.includes(props.validation_pct.toFixed(2)), `the panel's score is the frame's ${props.validation_pct.toFixed(2)}`);
  await page.click('#frame-panel .close');
  return `frame ${panel.frame} (band ${panel.band}), overlay ${panel.width} px wide`;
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
  return { frames_total: api0.frames_total, mean: api0.mean_validation_pct };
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
  await page.screenshot({ path: join(outDir, 'histogram.png') });
  // The y axis runs to the tallest bin of the summaries' histograms.
  const top = Math.max(...details.map((d) => Math.max(...d.summary.histogram)));
  const ticks = await page.evaluate(() => [...document.querySelectorAll('#histogram text.tick[text-anchor=end]')].map((t) => Number(t.textContent)));
  assert(Math.max(...ticks) === top, `the y axis tops at ${Math.max(...ticks)}, the tallest bin holds ${top}`);
  const tallest = details.map((d) => d.summary.histogram.indexOf(Math.max(...d.summary.histogram)));
  return `series: ${evaluations.length}; modal bins ${tallest.join(', ')}; tallest ${top}`;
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
  return 'synced';
});

await step('the difference map has cells', async () => {
  await page.selectOption('#compare-mode', 'difference');
  await page.waitForFunction(() => /cells with both|No difference/.test(document.getElementById('compare-message').textContent));
  const message = await page.evaluate(() => document.getElementById('compare-message').textContent);
  await page.waitForTimeout(800);
  await page.screenshot({ path: join(outDir, 'difference.png') });
  assert(message.includes('cells with both'), message);
  return message;
}, { needs: ['/api/v1/compare'] });

await step('the models × drives table marks the best model per drive', async () => {
  await page.click('#tab-table');
  await page.click('#table-go');
  await page.locator('#table table').waitFor();
  const best = await page.evaluate(() => [...document.querySelectorAll('#table tbody tr')].map((tr) => tr.querySelector('td.best')?.innerText ?? null));
  await page.screenshot({ path: join(outDir, 'table.png') });
  const top = Math.max(...details.map((d) => d.summary.mean_validation_pct));
  assert(best.some((t) => t && t.includes(top.toFixed(2))), `the best cell shows ${top.toFixed(2)} (${best})`);
  await page.click('#tab-map');
  return `best per row: ${best.join(' | ')}`;
});

await step('the colour-blind palette recolours the map and the legend', async () => {
  await page.selectOption('#palette', 'colorblind');
  await mapIdle();
  const colour = await page.evaluate(() => JSON.stringify(window.__roadtruth.map.getPaintProperty('frames-circles', 'circle-color')));
  const palette = await page.evaluate(() => window.__roadtruth.palette());
  const shot = await page.screenshot({ path: join(outDir, 'map-colorblind.png'), clip: await mapRect() });
  const counts = await countColours(shot, palette);
  await page.selectOption('#palette', 'paper');
  assert(colour.includes(palette[4]) && counts[4] > 0, `the red band is ${palette[4]} on screen (${JSON.stringify(counts)})`);
  return counts;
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
  await page.waitForFunction((id) => document.querySelector(`li[data-evaluation="${id}"]`)?.dataset.status === 'succeeded', id, { timeout: 180_000 });
  const bar = await (await page.waitForFunction((id) => document.querySelector(`li[data-evaluation="${id}"] progress`)?.value, id, { timeout: 10_000 })).jsonValue();
  assert(bar === 1, `the bar is full (${bar})`);
  return `${uploaded ? 'fresh' : 'existing (no upload route)'} evaluation ${id} succeeded`;
}, { needs: ['POST /api/v1/evaluations', '/api/v1/evaluations/{id}/events'] });

await step('the start form samples frames every 2 m: rows are the kept frames, one per 2 m travelled', async () => {
  const models = (await (await api('/api/v1/models')).json()).items;
  const recording = uploaded ?? evaluations[0].recording_id;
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
  await page.waitForFunction((id) => document.querySelector(`li[data-evaluation="${id}"]`)?.dataset.status === 'succeeded', id, { timeout: 180_000 });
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
