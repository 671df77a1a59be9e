// The dashboard page (SPEC §8): sign-in, uploads, recordings, evaluations with live progress,
// the map of frames by band with filters, regions and a frame's details, charts, comparisons,
// the model × drive table and exports. State lives in `state`; each panel has a render
// function that reads it.

import './style.css';

import {
  ApiError,
  type AreaStats,
  type Comparison,
  type ComparisonTable,
  type Conditions,
  type Evaluation,
  type EvaluationDetails,
  type Model,
  type PageConfig,
  type Recording,
  type RecordingDetails,
  call,
  getAll,
  getJson,
  sendJson,
  urls,
} from './api';
import { BANDS, BAND_LABELS, UNSCORED, onPaletteChange, palette, paletteName, setPalette, type PaletteName } from './bands';
import { comparisonTable, conditionChart, histogramChart, legend } from './charts';
import { meanWithInterval, pairedVerdict } from './intervals';
import { bytes, byId, download, fmt, h, human } from './dom';
import { RegionDrawer } from './draw';
import {
  CONDITION_CLASSES,
  MEMORY_LIMIT,
  type FrameFeature,
  type FrameProps,
  type LocalStats,
  type Region,
  byCondition,
  emptySelection,
  inRegion,
  loadFrames,
  matches,
  regionGeometry,
  statsOf,
} from './frames';
import { exportName, framesCsv, selectCsvLines } from './export';
import { DIFFERENCE_STOPS, FrameMap, ONE_SIDE_ONLY } from './map';
import { onSignOut, signIn, signOut, token } from './session';
import { readEvents } from './sse';
import { startUpload } from './upload';
import { type TimeMode, type Zone, clock, formatOffset, formatStamp, setTimeMode, timeMode, zoneFor, zoneLabel } from './time';

interface State {
  config: PageConfig;
  recordings: Recording[];
  models: Model[];
  evaluations: Evaluation[];
  tracks: Map<string, GeoJSON.LineString>;
  /** The evaluation on the map. */
  current: string | null;
  /** Evaluations drawn in the charts. */
  charted: Set<string>;
  /** frames.geojson per evaluation, once loaded. */
  frames: Map<string, FrameFeature[]>;
  details: Map<string, EvaluationDetails>;
  selection: ReturnType<typeof emptySelection>;
  /** The token's role (`GET /api/v1/session`); what it cannot do is hidden. */
  role: 'viewer' | 'uploader' | 'admin';
  /** The last region statistics shown, and where they came from (tests read it). */
  regionStats: { source: 'api' | 'browser'; evaluations: (AreaStats | (LocalStats & { evaluation: string }))[] } | null;
}

const state: State = {
  config: { basemap_style: null },
  recordings: [],
  models: [],
  evaluations: [],
  tracks: new Map(),
  current: null,
  charted: new Set(),
  frames: new Map(),
  details: new Map(),
  selection: emptySelection(),
  role: 'admin',
  regionStats: null,
};

let mainMap: FrameMap;
let drawer: RegionDrawer;
const watching = new Map<string, AbortController>();

// ---------------------------------------------------------------- start and sign-in

async function start(): Promise<void> {
  try {
    state.config = await (await fetch(urls.config)).json();
  } catch {
    state.config = { basemap_style: null }; // an older server, or the dev server: plain map
  }
  setUpSignIn();
  setUpTabs();
  setUpPalette();
  setUpTimes();
  if (token()) await enter();
  else showSignIn();
}

function setUpSignIn(): void {
  byId<HTMLFormElement>('signin-form').addEventListener('submit', async (e) => {
    e.preventDefault();
    const input = byId<HTMLInputElement>('signin-token');
    signIn(input.value);
    try {
      await getJson(urls.models); // any viewer route tells whether the token is good
      input.value = '';
      await enter();
    } catch (err) {
      signOut();
      showSignIn(err instanceof ApiError && err.status === 401 ? 'That token is not valid.' : String(err));
    }
  });
  byId('signout').addEventListener('click', () => signOut());
  onSignOut((message) => {
    for (const c of watching.values()) c.abort();
    watching.clear();
    showSignIn(message);
  });
}

function showSignIn(message = ''): void {
  byId('signin').hidden = false;
  byId('signin-message').textContent = message;
  byId<HTMLInputElement>('signin-token').focus();
}

let entered = false;

async function enter(): Promise<void> {
  byId('signin').hidden = true;
  if (!entered) {
    entered = true;
    mainMap = new FrameMap(byId('map'), state.config.basemap_style);
    drawer = new RegionDrawer(mainMap);
    mainMap.onFrameClick = (props, feature) => {
      const [lon, lat] = (feature.geometry as GeoJSON.Point).coordinates;
      void showFrame({ lon, lat, ...props });
    };
    setUpUpload();
    setUpEvaluate();
    setUpFilters();
    setUpRegion();
    setUpExport();
    setUpCompare();
    setUpTable();
    renderLegend();
    byId('hist-share').addEventListener('change', () => void renderCharts());
    exposeForTests();
  }
  await applyRole();
  await refreshAll();
}

/** Whether the token may upload, evaluate and edit (uploader and admin). */
function canWrite(): boolean {
  return state.role !== 'viewer';
}

/** Hides what the token's role cannot do: a viewer sees no upload box, no start form, no
 * editing of a recording's conditions and no Cancel. */
async function applyRole(): Promise<void> {
  try {
    state.role = (await getJson<{ role: State['role'] }>(urls.session)).role;
  } catch {
    state.role = 'admin'; // an older server without the route: show everything, it still says 403
  }
  document.body.dataset.role = state.role;
  const hide = !canWrite();
  byId('dropzone').closest('section')!.hidden = hide;
  // The start form: everything of the Evaluations section before its message.
  const start = byId('eval-start');
  for (const el of [...start.parentElement!.children]) {
    if (el.id === 'eval-message') break;
    if (el.tagName !== 'H2') (el as HTMLElement).hidden = hide;
  }
}

// ---------------------------------------------------------------- tabs and palette

function setUpTabs(): void {
  const tabs = [...document.querySelectorAll<HTMLButtonElement>('[role=tab]')];
  const select = (tab: HTMLButtonElement) => {
    for (const t of tabs) {
      const on = t === tab;
      t.setAttribute('aria-selected', String(on));
      t.tabIndex = on ? 0 : -1;
      byId(t.getAttribute('aria-controls') as string).hidden = !on;
    }
    if (tab.id === 'tab-map') mainMap?.map.resize();
    if (tab.id === 'tab-charts') void renderCharts();
    if (tab.id === 'tab-compare') void renderCompare();
  };
  tabs.forEach((tab, i) => {
    tab.addEventListener('click', () => select(tab));
    tab.addEventListener('keydown', (e) => {
      const step = e.key === 'ArrowRight' ? 1 : e.key === 'ArrowLeft' ? -1 : 0;
      if (step) {
        const next = tabs[(i + step + tabs.length) % tabs.length];
        next.focus();
        select(next);
      }
    });
  });
}

/** The UTC/local toggle: re-renders every time shown when it changes. */
function setUpTimes(): void {
  const sel = byId<HTMLSelectElement>('times');
  sel.value = timeMode();
  sel.addEventListener('change', () => {
    setTimeMode(sel.value as TimeMode);
    refreshTimes();
  });
}

/** The zone the chosen mode shows a recording's times in (its `utc_offset` metadata, if any). */
function recordingZone(recordingId: string | undefined): Zone {
  const r = state.recordings.find((x) => x.id === recordingId);
  return zoneFor(timeMode(), (r?.conditions as Record<string, unknown> | undefined)?.utc_offset);
}

/** An element showing the instant `ms` of a recording's time, which the toggle re-renders. */
function timeText(ms: number, recordingId: string | undefined, millis = true): HTMLElement {
  return h('span', { class: 'stamp', 'data-stamp-ms': ms, 'data-recording': recordingId ?? '', 'data-millis': millis ? '1' : '' },
    formatStamp(ms, recordingZone(recordingId), millis));
}

function refreshTimes(): void {
  for (const el of document.querySelectorAll<HTMLElement>('[data-stamp-ms]')) {
    el.textContent = formatStamp(Number(el.dataset.stampMs), recordingZone(el.dataset.recording || undefined), el.dataset.millis === '1');
  }
  setTimeWindow(false);
  if (!byId('view-table').hidden && byId('table').childElementCount > 0) void renderTable();
}

function setUpPalette(): void {
  const sel = byId<HTMLSelectElement>('palette');
  sel.value = paletteName();
  sel.addEventListener('change', () => setPalette(sel.value as PaletteName));
  onPaletteChange(() => {
    renderLegend();
    renderBandFilter();
    if (!byId('view-charts').hidden) void renderCharts();
  });
}

function renderLegend(): void {
  const p = palette();
  const counts = bandCounts();
  byId('legend').replaceChildren(
    h('strong', {}, 'Validation %'),
    ...BANDS.map((b) =>
      h('div', { class: 'legend-row' }, h('span', { class: 'dot', style: `background:${p[b]}` }), `${BAND_LABELS[b]}`, counts ? h('span', { class: 'muted' }, ` ${counts[b] ?? 0}`) : null),
    ),
    h('div', { class: 'legend-row' }, h('span', { class: 'dot', style: `background:${UNSCORED}` }), 'unscored', counts ? h('span', { class: 'muted' }, ` ${counts[0] ?? 0}`) : null),
    h('div', { class: 'legend-row' }, h('span', { class: 'line' }), 'drive track'),
  );
}

function bandCounts(): Record<number, number> | null {
  const features = state.current ? state.frames.get(state.current) : undefined;
  if (!features) return null;
  const counts: Record<number, number> = {};
  for (const f of features) {
    const b = typeof f.properties.band === 'number' ? f.properties.band : 0;
    counts[b] = (counts[b] ?? 0) + 1;
  }
  return counts;
}

// ---------------------------------------------------------------- lists

async function refreshAll(): Promise<void> {
  try {
    const [recordings, models, evaluations] = await Promise.all([
      getAll<Recording>(urls.recordings),
      getAll<Model>(urls.models),
      getAll<Evaluation>(urls.evaluations),
    ]);
    state.recordings = recordings;
    state.models = models;
    state.evaluations = evaluations;
  } catch (err) {
    byId('eval-message').textContent = `Could not load the lists: ${String(err)}`;
    return;
  }
  renderRecordings();
  renderEvaluateForm();
  renderEvaluations();
  renderCompareSelects();
  renderTableModels();
  for (const e of state.evaluations) if (isLive(e)) watch(e.id);
  await loadTracks();
  if (!state.current) {
    const first = state.evaluations.find((e) => e.status === 'succeeded');
    if (first) await showOnMap(first.id);
    else mainMap.fit([...state.tracks.values()]);
  }
}

function isLive(e: Evaluation): boolean {
  return e.status === 'queued' || e.status === 'running';
}

async function loadTracks(): Promise<void> {
  const missing = state.recordings.filter((r) => r.status === 'ready' && !state.tracks.has(r.id));
  await Promise.all(
    missing.map(async (r) => {
      try {
        const d = await getJson<RecordingDetails>(urls.recording(r.id));
        if (d.track) state.tracks.set(r.id, d.track);
      } catch {
        // A recording deleted meanwhile: no track.
      }
    }),
  );
  mainMap.setTracks([...state.tracks.values()]);
}

/** Fills the list `id` with one item per element, or a line saying there are none. */
function renderList<T>(id: string, items: T[], none: string, item: (x: T) => HTMLElement): void {
  const list = byId(id);
  list.replaceChildren(...(items.length > 0 ? items.map(item) : [h('li', { class: 'muted' }, none)]));
}

function renderRecordings(): void {
  renderList('recordings', state.recordings, 'No recordings yet: upload one above.', recordingItem);
}

function recordingItem(r: Recording): HTMLElement {
  const c = r.conditions ?? {};
  const check = (key: 'good_quality' | 'poor_exposure' | 'direct_sunlight', label: string) =>
    h('label', { class: 'inline small' },
      h('input', { type: 'checkbox', checked: c[key] === true, 'data-condition': key }), label);
  const shadow = h('select', { 'aria-label': 'shadow', 'data-condition': 'shadow' },
    ...['', 'none', 'moderate', 'strong'].map((v) => h('option', { value: v, selected: (c.shadow ?? '') === v }, v || 'shadow: –')));
  const tags = h('input', { type: 'text', value: r.tags.join(', '), 'aria-label': `tags of ${r.name}`, class: 'tags' });
  const message = h('span', { class: 'message small' });
  const save = h('button', { type: 'button', class: 'small' }, 'Save');
  const editor = h('div', { class: 'edit' },
    h('div', {}, check('good_quality', 'good quality'), check('poor_exposure', 'poor exposure'), check('direct_sunlight', 'direct sunlight'), shadow),
    h('div', { class: 'row' }, h('span', { class: 'small' }, 'tags'), tags, save), message);
  save.addEventListener('click', async () => {
    // The conditions are a free JSON object: keep the keys this form does not know.
    const conditions: Conditions & Record<string, unknown> = { ...(r.conditions ?? {}) };
    for (const box of editor.querySelectorAll<HTMLInputElement>('input[type=checkbox]')) {
      conditions[box.dataset.condition as string] = box.checked;
    }
    if (shadow.value) conditions.shadow = shadow.value as Conditions['shadow'];
    else delete conditions.shadow;
    const tagList = tags.value.split(',').map((t) => t.trim()).filter(Boolean);
    try {
      const updated = await sendJson<Recording>('PATCH', urls.recording(r.id), { tags: tagList, conditions });
      Object.assign(r, updated);
      message.textContent = 'saved';
    } catch (err) {
      message.textContent = String(err instanceof Error ? err.message : err);
    }
  });
  const show = h('button', { type: 'button', class: 'small link' }, 'track');
  show.addEventListener('click', () => {
    const t = state.tracks.get(r.id);
    if (t) mainMap.fit([t]);
  });
  const status = r.status === 'failed' ? `failed: ${r.error ?? ''}` : r.status;
  return h('li', { 'data-recording': r.id },
    h('div', { class: 'item-head' }, h('strong', { title: r.name }, r.name), show),
    h('div', { class: 'small muted' },
      `${status} · ${r.format ?? 'format ?'} · ${r.duration_s != null ? `${r.duration_s.toFixed(1)} s` : '–'} · ${bytes(r.size_bytes)}`),
    canWrite() ? h('details', {}, h('summary', { class: 'small' }, 'conditions and tags'), editor) : null);
}

// ---------------------------------------------------------------- upload

function setUpUpload(): void {
  const zone = byId('dropzone');
  const input = byId<HTMLInputElement>('file');
  zone.addEventListener('keydown', (e) => {
    if (e.key === 'Enter' || e.key === ' ') {
      e.preventDefault();
      input.click();
    }
  });
  zone.addEventListener('dragover', (e) => {
    e.preventDefault();
    zone.classList.add('over');
  });
  zone.addEventListener('dragleave', () => zone.classList.remove('over'));
  zone.addEventListener('drop', (e) => {
    e.preventDefault();
    zone.classList.remove('over');
    const file = e.dataTransfer?.files[0];
    if (file) upload(file);
  });
  input.addEventListener('change', () => {
    const file = input.files?.[0];
    if (file) upload(file);
    input.value = '';
  });
}

function upload(file: File): void {
  const bar = byId<HTMLProgressElement>('upload-progress');
  const status = byId('upload-status');
  bar.hidden = false;
  bar.value = 0;
  status.textContent = `Uploading ${file.name} (${bytes(file.size)})…`;
  startUpload(file, {
    onProgress: ({ sent, total, speed, resumed }) => {
      const pct = total > 0 ? (sent / total) * 100 : 0;
      bar.value = pct;
      status.textContent = `${file.name}: ${pct.toFixed(0)} % of ${bytes(total)} at ${bytes(speed)}/s${resumed ? ' (resumed)' : ''}`;
    },
    onDone: async (recording) => {
      bar.value = 100;
      status.textContent = `${file.name}: uploaded (100 %)${recording ? `, recording ${recording.slice(0, 8)}` : ''}; indexing…`;
      status.dataset.recording = recording ?? '';
      await refreshAll();
      if (recording) byId<HTMLSelectElement>('eval-recording').value = recording;
      void waitForIndex(recording);
    },
    onError: (message, code) => {
      // Refused for the token (401, 403) or the file (413, 415): choosing it again will not help.
      const refused = code === 401 || code === 403 || code === 413 || code === 415;
      const why = code === 403 ? 'uploads need an uploader or admin token' : '';
      status.textContent = refused
        ? `${file.name}: upload refused (${message})${why ? `; ${why}` : ''}.`
        : `${file.name}: upload failed (${message}); choose the file again to resume.`;
    },
  });
}

/** Polls a fresh recording until its index job is done, then refreshes the lists. */
async function waitForIndex(recording: string | null): Promise<void> {
  if (!recording) return;
  for (let i = 0; i < 120; i += 1) {
    await sleep(1000);
    try {
      const r = await getJson<Recording>(urls.recording(recording));
      if (r.status === 'ready' || r.status === 'failed') {
        byId('upload-status').textContent += ` ${r.status}.`;
        await refreshAll();
        return;
      }
    } catch {
      return;
    }
  }
}

// ---------------------------------------------------------------- evaluations

function renderEvaluateForm(): void {
  const rec = byId<HTMLSelectElement>('eval-recording');
  const model = byId<HTMLSelectElement>('eval-model');
  const keep = [rec.value, model.value];
  rec.replaceChildren(...state.recordings.map((r) => h('option', { value: r.id, disabled: r.status === 'failed' }, `${r.name} (${r.status})`)));
  model.replaceChildren(...state.models.map((m) => h('option', { value: m.id }, m.name)));
  if (keep[0] && state.recordings.some((r) => r.id === keep[0])) rec.value = keep[0];
  if (keep[1] && state.models.some((m) => m.id === keep[1])) model.value = keep[1];
}

/** The start form's frame sampling as the API's `sampling`, `undefined` for every frame, or an error. */
function sampling(): Record<string, number> | undefined | string {
  const rule = byId<HTMLSelectElement>('eval-sample').value;
  if (rule === 'all') return undefined;
  const value = Number(byId<HTMLInputElement>('eval-sample-value').value);
  if (!Number.isFinite(value) || value <= 0 || (rule === 'every' && !Number.isInteger(value))) {
    return rule === 'every' ? 'n must be a whole number ≥ 1.' : 'D or T must be a number > 0.';
  }
  return { [rule]: value };
}

function setUpEvaluate(): void {
  const rule = byId<HTMLSelectElement>('eval-sample');
  rule.addEventListener('change', () => {
    byId<HTMLInputElement>('eval-sample-value').hidden = rule.value === 'all';
  });
  byId('eval-start').addEventListener('click', async () => {
    const recording = byId<HTMLSelectElement>('eval-recording').value;
    const model = byId<HTMLSelectElement>('eval-model').value;
    const message = byId('eval-message');
    if (!recording || !model) {
      message.textContent = 'Choose a drive and a model.';
      return;
    }
    const sample = sampling();
    if (typeof sample === 'string') {
      message.textContent = sample;
      return;
    }
    try {
      const body = sample ? { recording, model, sampling: sample } : { recording, model };
      const e = await sendJson<Evaluation>('POST', urls.evaluations, body);
      message.textContent = `Evaluation ${e.id.slice(0, 8)} ${e.status}.`;
      message.dataset.evaluation = e.id;
      await refreshAll();
      watch(e.id);
    } catch (err) {
      message.textContent = `Could not start: ${err instanceof Error ? err.message : String(err)}`;
    }
  });
}

function names(e: Evaluation): { model: string; recording: string } {
  return {
    model: e.model_name ?? state.models.find((m) => m.id === e.model_id)?.name ?? e.model_id.slice(0, 8),
    recording: e.recording_name ?? state.recordings.find((r) => r.id === e.recording_id)?.name ?? e.recording_id.slice(0, 8),
  };
}

function label(id: string): string {
  const e = state.evaluations.find((x) => x.id === id);
  if (!e) return id.slice(0, 8);
  const n = names(e);
  return `${n.model} · ${n.recording}`;
}

function renderEvaluations(): void {
  renderList('evaluations', state.evaluations, 'No evaluations yet.', evaluationItem);
}

function evaluationItem(e: Evaluation): HTMLElement {
  const n = names(e);
  const fraction = e.progress?.fraction ?? (e.status === 'succeeded' ? 1 : 0);
  const done = e.status === 'succeeded';
  const show = h('input', { type: 'radio', name: 'map-evaluation', checked: state.current === e.id, disabled: !done, 'aria-label': `show ${n.model} on the map` });
  show.addEventListener('change', () => void showOnMap(e.id));
  const chart = h('input', { type: 'checkbox', checked: state.charted.has(e.id), disabled: !done, 'aria-label': `chart ${n.model}` });
  chart.addEventListener('change', () => {
    if (chart.checked) state.charted.add(e.id);
    else state.charted.delete(e.id);
    if (!byId('view-charts').hidden) void renderCharts();
  });
  const progressText = e.progress?.frames_total
    ? `${e.progress.frames_done}/${e.progress.frames_total} frames`
    : `${e.frames_done} frames`;
  const cancel = isLive(e) && canWrite() ? h('button', { type: 'button', class: 'small' }, 'Cancel') : null;
  cancel?.addEventListener('click', async () => {
    try {
      await call(urls.cancel(e.id), { method: 'POST' });
    } catch (err) {
      byId('eval-message').textContent = `Could not cancel: ${String(err)}`;
    }
  });
  return h('li', { 'data-evaluation': e.id, 'data-status': e.status },
    h('div', { class: 'item-head' }, h('label', { class: 'inline' }, show, h('strong', { title: n.model }, n.model)),
      h('label', { class: 'inline small' }, chart, 'chart')),
    h('div', { class: 'small muted', title: n.recording }, n.recording),
    driveStart(e.recording_id),
    h('div', { class: 'row small' },
      h('progress', { max: 1, value: fraction, 'aria-label': `progress of ${n.model}` }),
      h('span', { class: `status status-${e.status}` }, e.status),
      h('span', { class: 'muted' }, progressText), cancel),
    e.error ? h('div', { class: 'small message' }, e.error) : null);
}

/** The drive's start time on its evaluation's card, in the chosen zone (none when unknown). */
function driveStart(recordingId: string): HTMLElement | null {
  const start = state.recordings.find((r) => r.id === recordingId)?.start_time;
  const ms = start ? Date.parse(start) : Number.NaN;
  return Number.isFinite(ms) ? h('div', { class: 'small muted drive-start' }, 'drive from ', timeText(ms, recordingId, false)) : null;
}

/** Follows an evaluation's progress over SSE (fetch), polling when the stream is not there. */
function watch(id: string): void {
  if (watching.has(id)) return;
  const controller = new AbortController();
  watching.set(id, controller);
  const update = (patch: Partial<Evaluation>) => {
    const e = state.evaluations.find((x) => x.id === id);
    if (!e) return;
    Object.assign(e, patch);
    // Only the list's own card: other elements carry `data-evaluation` too (the start
    // message, the map status, region statistics rows) and must not be replaced by a card.
    const li = document.querySelector(`#evaluations > li[data-evaluation="${id}"]`);
    li?.replaceWith(evaluationItem(e));
  };
  const finish = async () => {
    watching.delete(id);
    try {
      const e = await getJson<Evaluation>(urls.evaluation(id));
      update(e);
      if (e.status === 'succeeded' && !state.current) await showOnMap(id);
    } catch {
      // gone meanwhile
    }
  };
  void (async () => {
    try {
      await readEvents(
        urls.events(id),
        (ev) => {
          if (ev.event === 'end') return true;
          try {
            const data = JSON.parse(ev.data);
            const progress = data.progress ?? (typeof data.frames_done === 'number' ? data : undefined);
            update({ ...(data.status ? { status: data.status } : {}), ...(progress ? { progress, frames_done: progress.frames_done } : {}) });
          } catch {
            // a keep-alive or an event this page does not know
          }
          return false;
        },
        controller.signal,
      );
    } catch (err) {
      if (controller.signal.aborted) return;
      // No event stream (an older server, a proxy that buffers): poll.
      while (!controller.signal.aborted) {
        await sleep(1500);
        try {
          const e = await getJson<Evaluation>(urls.evaluation(id));
          update(e);
          if (!isLive(e)) break;
        } catch {
          break;
        }
      }
      void err;
    }
    await finish();
  })();
}

// ---------------------------------------------------------------- the map

async function evaluationDetails(id: string): Promise<EvaluationDetails> {
  let d = state.details.get(id);
  if (!d) {
    d = await getJson<EvaluationDetails>(urls.evaluation(id));
    if (d.status === 'succeeded') state.details.set(id, d);
  }
  return d;
}

async function framesOf(id: string): Promise<FrameFeature[]> {
  let f = state.frames.get(id);
  if (!f) {
    const d = await evaluationDetails(id);
    f = (d.frames_total ?? 0) <= MEMORY_LIMIT ? await loadFrames(id) : [];
    state.frames.set(id, f);
  }
  return f;
}

async function showOnMap(id: string): Promise<void> {
  const status = byId('map-status');
  state.current = id;
  status.textContent = `Loading ${label(id)}…`;
  try {
    const known = state.frames.get(id);
    const first = state.evaluations.find((e) => e.id === id);
    const track = first ? state.tracks.get(first.recording_id) : undefined;
    // The map first: on vector tiles it needs no frames in the page, so an evaluation is on
    // screen before its frames.geojson (tens of MB at 50 000 frames) has arrived for the
    // filters, the legend's counts and the time window.
    await mainMap.showEvaluation(id, known ?? []);
    if (state.current !== id) return;
    const early = !known && mainMap.sourceKind() === 'tiles' && (track !== undefined || mainMap.hasExtent());
    if (early) {
      mainMap.setSelection(state.selection);
      mainMap.fit(track ? [track] : []);
      status.textContent = `${label(id)} · vector tiles · loading its frames for the filters…`;
      status.dataset.shown = id;
    }
    const features = known ?? (await framesOf(id));
    if (state.current !== id) return;
    mainMap.setFeatures(features);
    mainMap.setSelection(state.selection);
    if (!early) mainMap.fit(track ? [track] : []);
    status.textContent = `${label(id)} · ${features.length} frames · ${mainMap.sourceKind() === 'tiles' ? 'vector tiles' : 'GeoJSON'}`;
    status.dataset.source = mainMap.sourceKind();
    status.dataset.shown = id;
    status.dataset.evaluation = id;
  } catch (err) {
    status.textContent = `Could not load the frames: ${String(err)}`;
  }
  for (const r of document.querySelectorAll<HTMLInputElement>('input[name=map-evaluation]')) {
    r.checked = r.closest('li')?.getAttribute('data-evaluation') === id;
  }
  setTimeWindow();
  renderLegend();
  updateFilterCount();
}

/** A frame's every field when the page does not hold the evaluation's frames (a large one on
 * vector tiles, which carry only the band and score): the frames list around its point. */
async function frameFromServer(evaluation: string, index: number, props: Record<string, unknown>): Promise<Partial<FrameProps> | null> {
  const [lon, lat] = [Number(props.lon), Number(props.lat)];
  const point = Number.isFinite(lon) && Number.isFinite(lat) ? [lon, lat] : null;
  const centre = point ?? mainMap.map.getCenter().toArray();
  const d = 0.0005;
  const bbox = [centre[0] - d, centre[1] - d, centre[0] + d, centre[1] + d].map((v) => v.toFixed(7)).join(',');
  try {
    const page = await getJson<{ items: Record<string, unknown>[] }>(`${urls.frames(evaluation)}?bbox=${bbox}&limit=500`);
    const item = page.items.map((i) => (i.properties ?? i) as Partial<FrameProps>).find((i) => i.frame_index === index);
    return item ?? null;
  } catch {
    return null;
  }
}

/** The side panel of one frame: the overlay triptych, metrics, conditions, time, position. */
async function showFrame(props: Record<string, unknown>): Promise<void> {
  if (drawer.active() || !state.current) return;
  const evaluation = state.current;
  const index = Number(props.frame_index);
  const panel = byId('frame-panel');
  // The last frame's state is not this one's (a test or a script waits on it).
  panel.dataset.overlay = 'loading';
  panel.dataset.frame = String(index);
  const known = state.frames.get(evaluation)?.find((f) => f.properties.frame_index === index)?.properties;
  const p: Partial<FrameProps> = known ?? (await frameFromServer(evaluation, index, props)) ?? (props as Partial<FrameProps>);
  const img = h('img', { alt: `overlay of frame ${index}: camera, lidar road truth, model`, class: 'triptych' });
  const imgBox = h('div', { class: 'overlay-box' }, h('span', { class: 'muted small' }, 'loading the overlay…'));
  const close = h('button', { type: 'button', class: 'close', 'aria-label': 'close' }, '×');
  close.addEventListener('click', () => {
    panel.hidden = true;
    // Back to the view the user had before the panel moved it aside.
    if (panelShift !== 0) mainMap.map.panBy([-panelShift, 0], { duration: 0 });
    panelShift = 0;
  });
  const row = (k: string, v: string | HTMLElement) => h('tr', {}, h('th', { scope: 'row' }, k), h('td', {}, v));
  // Precision, IoU and coverage are fractions (crates/pipeline score.rs, frame.rs).
  const pct = (v: unknown) => fmt(typeof v === 'number' ? v * 100 : v, 1, ' %');
  const recordingId = state.evaluations.find((e) => e.id === evaluation)?.recording_id;
  const stamp = typeof p.stamp_ns === 'number' ? timeText(p.stamp_ns / 1e6, recordingId) : '–';
  const band = typeof p.band === 'number' ? p.band : 0;
  panel.replaceChildren(
    h('div', { class: 'item-head' }, h('h2', {}, `Frame ${index}`), close),
    imgBox,
    h('table', { class: 'kv' },
      h('tbody', {},
        row('validation', `${fmt(p.validation_pct, 2, ' %')}${band ? ` (band ${band}: ${BAND_LABELS[band as 1]})` : ''}`),
        p.unscored_reason ? row('unscored', human(p.unscored_reason)) : null,
        row('precision', pct(p.road_precision)),
        row('IoU', pct(p.road_iou)),
        row('truth quality', `${pct(p.lower_half_coverage)} lower-half coverage, ${p.rings_used ?? '–'} rings, ${p.scans_accumulated ?? '–'} scans`),
        row('ego lane', `${pct(p.ego_lane_coverage)} of its ground is lidar road (seeds: ${p.path_source ?? '–'}, forward: ${p.forward_source ?? '–'})`),
        row('exposure', `luma ${fmt(p.mean_luma, 0)}, over ${fmt(p.over_exposed_fraction != null ? p.over_exposed_fraction * 100 : null, 1, ' %')}, under ${fmt(p.under_exposed_fraction != null ? p.under_exposed_fraction * 100 : null, 1, ' %')}`),
        row('shadow', `${p.shadow_class === 'full' ? 'full (road wholly in shade)' : human(p.shadow_class)} (spread ${fmt(p.shadow_spread, 2)})`),
        row('sun', `elevation ${fmt(p.sun_elevation_deg, 1, '°')}, azimuth ${fmt(p.sun_azimuth_deg, 1, '°')}${p.sun_in_view ? ', in view' : ''}`),
        row('condition', human(p.suggested_condition)),
        row('time', stamp),
        row('position', `${fmt(p.lat, 6)}, ${fmt(p.lon, 6)} (${human(p.position_source)})`),
      )),
  );
  panel.hidden = false;
  panel.dataset.frame = String(index);
  panel.dataset.band = String(band);
  panel.focus();
  keepClear(p.lon, p.lat, panel);
  try {
    const blob = await (await call(urls.overlay(evaluation, index))).blob();
    img.src = URL.createObjectURL(blob);
    img.addEventListener('load', () => {
      panel.dataset.overlay = 'loaded';
    }, { once: true });
    img.title = 'click to see it full size';
    img.addEventListener('click', () => enlarge(img.src, img.alt));
    imgBox.replaceChildren(img, h('p', { class: 'muted small' }, 'Click the image to see it full size.'));
  } catch (err) {
    panel.dataset.overlay = 'missing';
    imgBox.replaceChildren(h('span', { class: 'muted small' }, `no overlay (${err instanceof Error ? err.message : String(err)})`));
  }
}

/** How far (px) the map was moved aside for the open frame panel; undone when it closes. */
let panelShift = 0;

/** Moves the map so the clicked point is not under the frame panel (nor at the map's edge). */
function keepClear(lon: unknown, lat: unknown, panel: HTMLElement): void {
  if (typeof lon !== 'number' || typeof lat !== 'number') return;
  const map = mainMap.map;
  const { width } = map.getContainer().getBoundingClientRect();
  const free = width - panel.getBoundingClientRect().width;
  const at = map.project([lon, lat]);
  if (at.x > free - 40 || at.x < 40) {
    // Into the middle of the part of the map left uncovered.
    const by = at.x - free / 2;
    map.panBy([by, 0], { duration: 0 });
    panelShift += by;
  }
}

/** The overlay at its own size, over the page (a click or Escape closes it). */
function enlarge(src: string, alt: string): void {
  const close = () => {
    box.remove();
    document.removeEventListener('keydown', onKey);
  };
  const onKey = (e: KeyboardEvent) => {
    if (e.key === 'Escape') close();
  };
  const box = h('div', { id: 'overlay-full', class: 'overlay-full', role: 'dialog', 'aria-label': 'overlay, full size' },
    h('img', { src, alt }));
  box.addEventListener('click', close);
  document.addEventListener('keydown', onKey);
  document.body.append(box);
}

// ---------------------------------------------------------------- filters

function setUpFilters(): void {
  renderBandFilter();
  const cond = byId<HTMLSelectElement>('condition');
  cond.append(...CONDITION_CLASSES.map((c) => h('option', { value: `${c.field}=${c.value}` }, c.label)));
  cond.addEventListener('change', () => {
    state.selection.condition = cond.value;
    applySelection();
  });
  for (const id of ['time-from', 'time-to']) byId(id).addEventListener('input', () => {
    setTimeWindow(false);
    applySelection();
  });
}

function renderBandFilter(): void {
  const p = palette();
  const box = byId('band-filter');
  const entries: [number, string, string][] = [...BANDS.map((b) => [b, BAND_LABELS[b], p[b]] as [number, string, string]), [0, 'unscored', UNSCORED]];
  box.replaceChildren(h('legend', {}, 'Bands'), ...entries.map(([b, text, colour]) => {
    const input = h('input', { type: 'checkbox', checked: state.selection.bands.has(b), value: b, 'data-band': b });
    input.addEventListener('change', () => {
      if (input.checked) state.selection.bands.add(b);
      else state.selection.bands.delete(b);
      applySelection();
    });
    return h('label', { class: 'inline' }, input, h('span', { class: 'dot', style: `background:${colour}` }), text);
  }));
}

/** Sets the time window from the sliders (`reset`: back to the whole drive). */
function setTimeWindow(reset = true): void {
  const features = state.current ? state.frames.get(state.current) ?? [] : [];
  const from = byId<HTMLInputElement>('time-from');
  const to = byId<HTMLInputElement>('time-to');
  if (reset) {
    from.value = '0';
    to.value = '1000';
  }
  if (features.length === 0) {
    state.selection.time = null;
    byId('time-label').textContent = '';
    return;
  }
  const stamps = features.map((f) => f.properties.stamp_ns);
  const [t0, t1] = [Math.min(...stamps), Math.max(...stamps)];
  const a = t0 + ((t1 - t0) * Number(from.value)) / 1000;
  const b = t0 + ((t1 - t0) * Number(to.value)) / 1000;
  const whole = Number(from.value) === 0 && Number(to.value) === 1000;
  state.selection.time = whole ? null : [Math.min(a, b), Math.max(a, b)];
  const zone = recordingZone(state.evaluations.find((e) => e.id === state.current)?.recording_id);
  const [lo, hi] = [Math.min(a, b) / 1e6, Math.max(a, b) / 1e6];
  byId('time-label').textContent = `${clock(lo, zone)} – ${clock(hi, zone)} ${zoneLabel(zone, lo)} (${((Math.abs(b - a)) / 1e9).toFixed(1)} s)`;
}

function applySelection(): void {
  mainMap.setSelection(state.selection);
  updateFilterCount();
}

function selectedFeatures(): FrameFeature[] {
  const features = state.current ? state.frames.get(state.current) ?? [] : [];
  return features.filter((f) => matches(f, state.selection));
}

function updateFilterCount(): void {
  const all = state.current ? state.frames.get(state.current)?.length ?? 0 : 0;
  byId('filter-count').textContent = all ? `${selectedFeatures().length} of ${all} frames selected` : '';
}

// ---------------------------------------------------------------- regions

function setUpRegion(): void {
  const done = (region: Region | null) => {
    state.selection.region = region;
    applySelection();
    void regionStats();
  };
  byId('draw-rect').addEventListener('click', () => {
    byId('region-stats').textContent = 'Press and drag on the map (Escape cancels).';
    drawer.begin('rectangle', done);
  });
  byId('draw-poly').addEventListener('click', () => {
    byId('region-stats').textContent = 'Click the corners; double-click to close (Escape cancels).';
    drawer.begin('polygon', done);
  });
  byId('region-view').addEventListener('click', () => {
    const b = mainMap.map.getBounds();
    done({ kind: 'bbox', bbox: [b.getWest(), b.getSouth(), b.getEast(), b.getNorth()] });
  });
  byId('region-clear').addEventListener('click', () => done(null));
}

/** The region's statistics per evaluation shown or charted, from the API. */
async function regionStats(): Promise<void> {
  const out = byId('region-stats');
  const region = state.selection.region;
  state.regionStats = null;
  if (!region) {
    out.replaceChildren();
    return;
  }
  const ids = [...new Set([state.current, ...state.charted].filter((x): x is string => !!x))];
  if (ids.length === 0) {
    out.textContent = 'Show an evaluation on the map first.';
    return;
  }
  out.textContent = 'Computing…';
  const body = region.kind === 'bbox' ? { bbox: region.bbox, evaluations: ids } : { polygon: regionGeometry(region), evaluations: ids };
  try {
    const r = await sendJson<{ evaluations: AreaStats[] }>('POST', urls.regionStats, body);
    state.regionStats = { source: 'api', evaluations: r.evaluations };
  } catch (err) {
    out.textContent = `Could not compute the statistics: ${err instanceof Error ? err.message : String(err)}`;
    return;
  }
  const p = palette();
  // Two rows per evaluation (its name, then its numbers and bands): the sidebar is narrow.
  const rows = state.regionStats.evaluations.flatMap((st) => [
    h('tr', { class: 'name' }, h('th', { colspan: 5, scope: 'rowgroup' }, label(st.evaluation))),
    h('tr', { 'data-evaluation': st.evaluation, 'data-frames': st.frames_total },
      h('td', { class: 'num' }, `${st.frames_scored}/${st.frames_total}`),
      h('td', { class: 'num' }, fmt(st.mean_validation_pct, 1)),
      h('td', { class: 'num' }, fmt(st.median_validation_pct, 1)),
      h('td', { class: 'num' }, fmt(st.p10_validation_pct, 1)),
      h('td', { class: 'bands-cell' }, ...BANDS.map((b) => h('span', { class: 'band-count', style: `border-color:${p[b]}`, title: `band ${b}: ${BAND_LABELS[b]}` }, String(st.band_counts[String(b)] ?? 0))))),
    // The mean's 95 % interval and how many independent frames the region's frames are worth.
    h('tr', { class: 'ci', 'data-ci-evaluation': st.evaluation },
      h('td', { colspan: 5 }, `mean ${meanWithInterval(st.mean_validation_pct, st.mean_validation_pct_ci, st.effective_frames)}`)),
  ]);
  out.replaceChildren(h('div', {},
    h('table', { class: 'stats', 'data-source': state.regionStats.source },
      h('thead', {}, h('tr', {}, h('th', { class: 'num' }, 'frames'), h('th', { class: 'num' }, 'mean'), h('th', { class: 'num' }, 'median'), h('th', { class: 'num' }, 'p10'), h('th', {}, 'per band'))),
      h('tbody', {}, ...rows)),
  ));
  if (!byId('view-charts').hidden) void renderCharts();
}

// ---------------------------------------------------------------- export

function setUpExport(): void {
  const message = byId('export-message');
  const name = () => exportName(state.current, state.current ? label(state.current) : '');
  byId('export-geojson').addEventListener('click', async () => {
    if (!state.current) return void (message.textContent = 'Show an evaluation on the map first.');
    const features = selectedFeatures();
    if (features.length > 0 || (state.frames.get(state.current)?.length ?? 0) > 0) {
      const collection = { type: 'FeatureCollection', features };
      download(new Blob([JSON.stringify(collection)], { type: 'application/geo+json' }), `${name()}.geojson`);
      message.textContent = `${features.length} frames exported.`;
    } else {
      // Too many frames for the page's memory: the server's export of the whole evaluation.
      download(await (await call(urls.framesGeojson(state.current))).blob(), `${name()}.geojson`);
      message.textContent = 'all frames exported (the selection applies to maps held in memory only).';
    }
  });
  byId('export-csv').addEventListener('click', async () => {
    if (!state.current) return void (message.textContent = 'Show an evaluation on the map first.');
    const features = selectedFeatures();
    if (features.length > 0 || (state.frames.get(state.current)?.length ?? 0) > 0) {
      download(new Blob([await selectedCsv(state.current, features)], { type: 'text/csv' }), `${name()}.csv`);
      message.textContent = `${features.length} frames exported.`;
    } else {
      download(await (await call(urls.framesCsv(state.current))).blob(), `${name()}.csv`);
      message.textContent = 'all frames exported.';
    }
  });
}

/** The selected frames as `frames.csv` has them (its columns in its order, its number
 * formats): the server's file, its lines kept for the selected frame indices; built in the page
 * only when the server's file cannot be had. */
async function selectedCsv(evaluation: string, features: FrameFeature[]): Promise<string> {
  try {
    const text = await (await call(urls.framesCsv(evaluation))).text();
    return selectCsvLines(text, features.map((f) => f.properties.frame_index));
  } catch {
    return framesCsv(features.map((f) => f.properties));
  }
}

// ---------------------------------------------------------------- charts

async function renderCharts(): Promise<void> {
  const ids = state.charted.size > 0 ? [...state.charted] : state.current ? [state.current] : [];
  const histBox = byId('histogram');
  const condBox = byId('conditions-chart');
  if (ids.length === 0) {
    histBox.textContent = 'Tick “chart” on a finished evaluation.';
    condBox.replaceChildren();
    return;
  }
  const region = state.selection.region;
  const series = await Promise.all(ids.map(async (id) => {
    const inRegionStats = region ? state.regionStats?.evaluations.find((x) => x.evaluation === id) : undefined;
    if (inRegionStats) return { label: label(id), histogram: inRegionStats.histogram };
    const d = await evaluationDetails(id);
    return { label: label(id), histogram: d.summary?.histogram ?? statsOf((await framesOf(id)).map((f) => f.properties)).histogram };
  }));
  const share = byId<HTMLInputElement>('hist-share').checked;
  histBox.replaceChildren(histogramChart(series, undefined, share), legend(series.map((x) => x.label)));
  const perEval = await Promise.all(ids.map(async (id) => {
    // The classes' means with intervals from the API (the region's statistics, else the
    // evaluation's summary); the frames in the page only where neither has them.
    const inRegionStats = region ? state.regionStats?.evaluations.find((x) => x.evaluation === id) : undefined;
    const classes = region ? inRegionStats?.by_condition : (await evaluationDetails(id)).summary?.by_condition;
    if (classes) {
      const at = CONDITION_CLASSES.map((c) => classes[`${String(c.field)}=${c.value}`] ?? null);
      return {
        label: label(id),
        means: at.map((c) => c?.mean_validation_pct ?? null),
        counts: at.map((c) => c?.frames ?? 0),
        cis: at.map((c) => c?.mean_validation_pct_ci ?? null),
        effective: at.map((c) => c?.effective_frames ?? null),
      };
    }
    const frames = (await framesOf(id)).filter((f) => !region || inRegion(f.geometry.coordinates as [number, number], region)).map((f) => f.properties);
    const rows = byCondition(frames);
    return { label: label(id), means: rows.map((r) => r.mean), counts: rows.map((r) => r.frames) };
  }));
  condBox.replaceChildren(conditionChart(CONDITION_CLASSES.map((c) => c.label), perEval), legend(perEval.map((x) => x.label)));
}

// ---------------------------------------------------------------- compare

let compareMaps: [FrameMap, FrameMap] | null = null;
/** The bbox and cell of the last difference map asked for (the browser tests read it). */
let lastCompare: { bbox: number[]; cell: number } | null = null;

function renderCompareSelects(): void {
  const done = state.evaluations.filter((e) => e.status === 'succeeded');
  const pair = defaultPair(done);
  for (const [id, pick] of [['compare-a', 0], ['compare-b', 1]] as const) {
    const sel = byId<HTMLSelectElement>(id);
    const keep = sel.value;
    sel.replaceChildren(...done.map((e) => h('option', { value: e.id, title: label(e.id) }, label(e.id))));
    if (keep && done.some((e) => e.id === keep)) sel.value = keep;
    else if (pair[pick]) sel.value = pair[pick].id;
  }
}

/** What to compare first: the newest two evaluations of one drive with different models (a
 * comparison of models on the same frames), else the newest two. `done` is newest first. */
function defaultPair(done: Evaluation[]): Evaluation[] {
  for (const [i, b] of done.entries()) {
    const a = done.slice(i + 1).find((x) => x.recording_id === b.recording_id && x.model_id !== b.model_id);
    if (a) return [a, b];
  }
  return done.slice(0, 2);
}

function setUpCompare(): void {
  byId('compare-go').addEventListener('click', () => void renderCompare(true));
  byId('compare-mode').addEventListener('change', () => void renderCompare(true));
}

async function renderCompare(force = false): Promise<void> {
  const a = byId<HTMLSelectElement>('compare-a').value;
  const b = byId<HTMLSelectElement>('compare-b').value;
  const mode = byId<HTMLSelectElement>('compare-mode').value;
  const message = byId('compare-message');
  if (!compareMaps) {
    compareMaps = [new FrameMap(byId('map-a'), state.config.basemap_style), new FrameMap(byId('map-b'), state.config.basemap_style)];
    syncMaps(compareMaps[0].map, compareMaps[1].map);
    force = true;
  }
  if (!force) return;
  const [ma, mb] = compareMaps;
  const cell = Number(byId<HTMLInputElement>('compare-cell').value);
  // Bad input clears the last answer: old cells must not pass for the new question's.
  const refuse = (why: string) => {
    message.textContent = why;
    message.dataset.state = 'refused';
    ma.setCells(null);
    differenceLegend(false);
    showVerdict(null);
  };
  if (!a || !b) return refuse('Choose two finished evaluations.');
  if (a === b) return refuse('A and B are the same evaluation: choose two different ones.');
  if (mode === 'difference' && !(Number.isFinite(cell) && cell >= 10 && cell <= 5000)) {
    return refuse(`A cell is 10 to 5000 m wide (got ${byId<HTMLInputElement>('compare-cell').value || 'nothing'}).`);
  }
  const ea = state.evaluations.find((e) => e.id === a);
  const eb = state.evaluations.find((e) => e.id === b);
  const tracks = [ea, eb].map((e) => (e ? state.tracks.get(e.recording_id) : undefined)).filter((t): t is GeoJSON.LineString => !!t);
  message.textContent = ea && eb && ea.recording_id !== eb.recording_id ? 'A and B are different drives: cells compare where both drove.' : '';
  message.dataset.state = 'ok';
  byId('map-b-wrap').hidden = mode === 'difference';
  ma.map.resize();
  mb.map.resize();
  byId('compare-a-label').textContent = mode === 'difference' ? `B − A: ${label(b)} minus ${label(a)}` : `A: ${label(a)}`;
  byId('compare-b-label').textContent = `B: ${label(b)}`;
  await Promise.all([ma.whenReady(), mb.whenReady()]);
  ma.setTracks(tracks);
  mb.setTracks(tracks);
  if (mode === 'side') {
    ma.setCells(null);
    showVerdict(null);
    differenceLegend(false);
    const [fa, fb] = [await framesOf(a), await framesOf(b)];
    await Promise.all([ma.showEvaluation(a, fa), mb.showEvaluation(b, fb)]);
    // Both maps show the same view: fit A's map to both evaluations' frames.
    ma.fit(tracks, fb.map((f) => f.geometry.coordinates));
    return;
  }
  await ma.showEvaluation(null, []);
  const features = [...(await framesOf(a)), ...(await framesOf(b))];
  const coords = features.map((f) => f.geometry.coordinates);
  const bounds = mainMap.map.getBounds();
  const bbox = coords.length
    ? [Math.min(...coords.map((c) => c[0])), Math.min(...coords.map((c) => c[1])), Math.max(...coords.map((c) => c[0])), Math.max(...coords.map((c) => c[1]))]
    : [bounds.getWest(), bounds.getSouth(), bounds.getEast(), bounds.getNorth()];
  try {
    lastCompare = { bbox, cell };
    const c = await getJson<Comparison>(urls.compare(a, b, bbox, cell));
    ma.setCells(c.cells);
    ma.hoverCells();
    differenceLegend(true);
    const cells = c.cells.features.filter((f) => f.properties?.difference != null);
    const [sa, sb] = c.evaluations;
    message.textContent = `${message.textContent ? `${message.textContent} ` : ''}${cells.length} cells with both; mean A ${meanWithInterval(sa?.mean_validation_pct, sa?.mean_validation_pct_ci, sa?.effective_frames)}, B ${meanWithInterval(sb?.mean_validation_pct, sb?.mean_validation_pct_ci, sb?.effective_frames)}`;
    showVerdict(c);
  } catch (err) {
    refuse(`No difference map: ${err instanceof Error ? err.message : String(err)}`);
  }
  ma.fit(tracks, coords);
}

/** The difference view's legend, on map A (which shows the cells). */
function differenceLegend(show: boolean): void {
  const box = byId('map-a').parentElement as HTMLElement;
  box.querySelector('#difference-legend')?.remove();
  if (!show) return;
  const gradient = DIFFERENCE_STOPS.map(([v, colour]) => `${colour} ${((v + 20) / 40) * 100}%`).join(', ');
  box.append(h('div', { id: 'difference-legend', class: 'legend', 'aria-label': 'Legend of the difference' },
    h('strong', {}, 'B − A per cell (points)'),
    h('div', { class: 'ramp', style: `background: linear-gradient(to right, ${gradient})` }),
    h('div', { class: 'ramp-labels small' }, ...DIFFERENCE_STOPS.map(([v]) => h('span', {}, v > 0 ? `+${v}` : String(v)))),
    h('div', { class: 'ramp-labels small muted' }, h('span', {}, '← A better'), h('span', {}, 'B better →')),
    h('div', { class: 'legend-row' }, h('span', { class: 'dot', style: `background:${ONE_SIDE_ONLY};border-radius:2px` }), 'frames of one only'),
    h('div', { class: 'small muted' }, 'Hover a cell for its values.')));
}

/** The paired comparison's verdict with its interval, overall and per condition class. */
function showVerdict(c: Comparison | null): void {
  const verdict = byId('compare-verdict');
  const list = byId('compare-by-condition');
  list.replaceChildren();
  if (!c) return void (verdict.textContent = '');
  if (!c.paired) return void (verdict.textContent = 'A and B evaluate different recordings: no frame-by-frame comparison.');
  const overall = c.paired.overall;
  verdict.textContent = overall ? pairedVerdict(overall) : 'No frame scored by both inside the view.';
  verdict.dataset.verdict = overall?.verdict ?? '';
  list.replaceChildren(...CONDITION_CLASSES.flatMap((cls) => {
    const d = c.paired?.by_condition[`${String(cls.field)}=${cls.value}`];
    return d ? [h('li', { 'data-condition': `${String(cls.field)}=${cls.value}`, 'data-verdict': d.verdict }, `${cls.label}: ${pairedVerdict(d)}`)] : [];
  }));
}

/** Keeps two maps on the same view. */
function syncMaps(a: FrameMap['map'], b: FrameMap['map']): void {
  let moving = false;
  const follow = (from: typeof a, to: typeof a) => () => {
    if (moving) return;
    moving = true;
    to.jumpTo({ center: from.getCenter(), zoom: from.getZoom(), bearing: from.getBearing(), pitch: from.getPitch() });
    moving = false;
  };
  a.on('move', follow(a, b));
  b.on('move', follow(b, a));
}

// ---------------------------------------------------------------- models × drives

function renderTableModels(): void {
  const box = byId('table-models');
  const keep = new Set([...box.querySelectorAll<HTMLInputElement>('input:checked')].map((i) => i.value));
  box.replaceChildren(h('legend', {}, 'Models'), ...state.models.map((m) =>
    h('label', { class: 'inline' }, h('input', { type: 'checkbox', value: m.id, checked: keep.size === 0 || keep.has(m.id) }), m.name)));
}

function setUpTable(): void {
  byId('table-go').addEventListener('click', () => void renderTable());
}

async function renderTable(): Promise<void> {
  const models = [...byId('table-models').querySelectorAll<HTMLInputElement>('input:checked')].map((i) => i.value);
  const tag = byId<HTMLInputElement>('table-tag').value.trim();
  const message = byId('table-message');
  if (models.length === 0) return void (message.textContent = 'Tick at least one model.');
  // The table spans recordings: local here is this browser's zone.
  const offset = timeMode() === 'utc' ? '+00:00' : browserUtcOffset();
  let table: ComparisonTable;
  try {
    table = await getJson<ComparisonTable>(urls.table(models, offset, tag || undefined));
    message.textContent = '';
  } catch (err) {
    message.textContent = `Could not build the table: ${err instanceof Error ? err.message : String(err)}`;
    return;
  }
  byId('table').replaceChildren(comparisonTable(table, offset));
}

// ---------------------------------------------------------------- test hooks

/** What the browser tests read (web/tests/e2e.mjs); nothing in the page depends on it. */
function exposeForTests(): void {
  (window as unknown as Record<string, unknown>).__roadtruth = {
    state,
    map: mainMap.map,
    renderedFrames: () => mainMap.renderedFrames().map((f) => ({ ...f.properties, coordinates: (f.geometry as GeoJSON.Point).coordinates })),
    source: () => mainMap.sourceKind(),
    compareMaps: () => compareMaps?.map((m) => m.map) ?? [],
    lastCompare: () => lastCompare,
    compareCells: () => compareMaps?.[0].cellCount() ?? 0,
    palette: () => palette(),
  };
}

/** This browser's offset from UTC now, as the table route takes it (`+10:00`, `-05:30`). */
function browserUtcOffset(): string {
  return formatOffset(-new Date().getTimezoneOffset());
}

function sleep(ms: number): Promise<void> {
  return new Promise((r) => setTimeout(r, ms));
}

void start();
