// A MapLibre map of one evaluation's frames: circles coloured by band, the drive tracks, a
// drawn region. Frames come from vector tiles when the server has them for the evaluation
// (`tiles.json`), else from frames.geojson as a GeoJSON source — the fallback that also keeps
// the map working when tiles fail. Only circle, line and fill layers: no glyphs, no sprites,
// so the map needs nothing from the network but this server.

import * as maplibregl from 'maplibre-gl';
import {
  type FilterSpecification,
  type GeoJSONSource,
  type LngLatBoundsLike,
  type MapGeoJSONFeature,
  type PaddingOptions,
  type StyleSpecification,
} from 'maplibre-gl';
import workerUrl from 'maplibre-gl/dist/maplibre-gl-worker.mjs?url';
import 'maplibre-gl/dist/maplibre-gl.css';

import { authHeaders, getJson, sameOrigin, urls } from './api';
import { bandColorExpression, onPaletteChange } from './bands';
import { type FrameFeature, type Region, type Selection, matches, narrowsBeyondBands, regionGeometry } from './frames';

maplibregl.setWorkerUrl(workerUrl);

const FRAMES = 'frames';
const FRAMES_LAYER = 'frames-circles';
const TRACKS = 'tracks';
const REGION = 'region';
const CELLS = 'cells';

/** The style without a basemap: a plain background (works offline). */
export function plainStyle(): StyleSpecification {
  return {
    version: 8,
    sources: {},
    layers: [{ id: 'background', type: 'background', paint: { 'background-color': '#e9ecef' } }],
  };
}

export type FramesSource = 'tiles' | 'geojson' | 'none';

/** The difference view's colours: B − A in percentage points, red where B is worse. */
export const DIFFERENCE_STOPS: [number, string][] = [[-20, '#b2182b'], [-5, '#ef8a62'], [0, '#f7f7f7'], [5, '#67a9cf'], [20, '#2166ac']];
/** A cell with frames of only one of the two evaluations. */
export const ONE_SIDE_ONLY = '#9ca3af';

export class FrameMap {
  readonly map: maplibregl.Map;
  private ready: Promise<void>;
  private source: FramesSource = 'none';
  private evaluation: string | null = null;
  private features: FrameFeature[] = [];
  /** The evaluation's frames' extent from its TileJSON (w, s, e, n), for a fit without them. */
  private extent: [number, number, number, number] | null = null;
  onFrameClick: ((props: Record<string, unknown>, feature: MapGeoJSONFeature) => void) | null = null;
  private cellPopup: maplibregl.Popup | null = null;
  private cells = 0;

  constructor(container: HTMLElement, style: string | null) {
    this.map = new maplibregl.Map({
      container,
      style: style ?? plainStyle(),
      center: [151.19, -33.89],
      zoom: 2,
      attributionControl: style ? undefined : false,
      // Needed to read pixels back (the tests' screenshots and colour checks).
      canvasContextAttributes: { preserveDrawingBuffer: true },
      // Only this origin gets the token: a basemap on another host must not see it.
      transformRequest: (url) => (sameOrigin(url) ? { url, headers: authHeaders() } : { url }),
    });
    this.map.addControl(new maplibregl.NavigationControl({ showCompass: false }), 'top-right');
    this.map.addControl(new maplibregl.ScaleControl({}), 'bottom-left');
    this.ready = new Promise((resolve) => {
      const setUp = () => {
        this.addOwnLayers();
        resolve();
      };
      if (this.map.isStyleLoaded()) setUp();
      else this.map.once('load', setUp);
    });
    this.map.on('error', (e) => {
      // A failed tile must not leave the map empty: fall back to the GeoJSON source.
      const err = e as unknown as { sourceId?: string; error?: Error };
      if (err.sourceId === FRAMES && this.source === 'tiles' && this.evaluation) {
        console.warn('vector tiles failed, falling back to frames.geojson', err.error);
        void this.useGeojson();
      }
    });
    onPaletteChange(() => this.recolour());
  }

  whenReady(): Promise<void> {
    return this.ready;
  }

  sourceKind(): FramesSource {
    return this.source;
  }

  private addOwnLayers(): void {
    const m = this.map;
    m.addSource(TRACKS, { type: 'geojson', data: empty() });
    m.addLayer({
      id: 'tracks-line',
      type: 'line',
      source: TRACKS,
      paint: { 'line-color': '#3b3f46', 'line-width': 2, 'line-opacity': 0.55 },
    });
    m.addSource(CELLS, { type: 'geojson', data: empty() });
    m.addLayer({
      id: 'cells-fill',
      type: 'fill',
      source: CELLS,
      paint: {
        // A cell with frames of only one evaluation has no difference: grey, not "equal".
        'fill-color': [
          'case', ['==', ['typeof', ['get', 'difference']], 'number'],
          ['interpolate', ['linear'], ['get', 'difference'], ...DIFFERENCE_STOPS.flat()],
          ONE_SIDE_ONLY,
        ] as never,
        'fill-opacity': 0.8,
      },
    });
    m.addSource(REGION, { type: 'geojson', data: empty() });
    m.addLayer({
      id: 'region-fill',
      type: 'fill',
      source: REGION,
      paint: { 'fill-color': '#6b21a8', 'fill-opacity': 0.08 },
    });
    m.addLayer({
      id: 'region-line',
      type: 'line',
      source: REGION,
      paint: { 'line-color': '#6b21a8', 'line-width': 2, 'line-dasharray': [2, 1] },
    });
    m.on('click', FRAMES_LAYER, (e) => {
      const f = e.features?.[0];
      if (f && this.onFrameClick) this.onFrameClick(f.properties as Record<string, unknown>, f);
    });
    m.on('mouseenter', FRAMES_LAYER, () => (m.getCanvas().style.cursor = 'pointer'));
    m.on('mouseleave', FRAMES_LAYER, () => (m.getCanvas().style.cursor = ''));
  }

  /** Shows the frames of `evaluation` (tiles if the server offers them), `features` in memory. */
  async showEvaluation(evaluation: string | null, features: FrameFeature[]): Promise<void> {
    await this.ready;
    this.evaluation = evaluation;
    this.features = features;
    this.removeFrames();
    if (!evaluation) return;
    let tiles = false;
    this.extent = null;
    try {
      const tilejson = await getJson<{ bounds?: number[] }>(urls.tileJson(evaluation));
      tiles = true;
      const b = tilejson.bounds;
      // The whole world stands for "no frames with a position".
      if (b?.length === 4 && b.every(Number.isFinite) && b[2] - b[0] < 359) this.extent = [b[0], b[1], b[2], b[3]];
    } catch {
      tiles = false; // no tile route (yet), or not for this evaluation: GeoJSON it is
    }
    if (tiles) this.addFrames('tiles');
    else await this.useGeojson();
  }

  /** The evaluation's frames in memory, once they are loaded (the GeoJSON source shows them). */
  setFeatures(features: FrameFeature[]): void {
    this.features = features;
    if (this.source === 'geojson') {
      (this.map.getSource(FRAMES) as GeoJSONSource | undefined)?.setData({ type: 'FeatureCollection', features });
    }
  }

  private async useGeojson(): Promise<void> {
    this.removeFrames();
    this.addFrames('geojson');
  }

  private removeFrames(): void {
    const m = this.map;
    if (m.getLayer(FRAMES_LAYER)) m.removeLayer(FRAMES_LAYER);
    if (m.getSource(FRAMES)) m.removeSource(FRAMES);
    this.source = 'none';
  }

  private addFrames(kind: 'tiles' | 'geojson'): void {
    const m = this.map;
    if (!this.evaluation) return;
    if (kind === 'tiles') {
      m.addSource(FRAMES, { type: 'vector', tiles: [urls.tiles(this.evaluation)], minzoom: 0, maxzoom: 16 });
    } else {
      m.addSource(FRAMES, {
        type: 'geojson',
        data: { type: 'FeatureCollection', features: this.features },
      });
    }
    m.addLayer(
      {
        id: FRAMES_LAYER,
        type: 'circle',
        source: FRAMES,
        ...(kind === 'tiles' ? { 'source-layer': 'frames' } : {}),
        paint: {
          'circle-color': bandColorExpression() as never,
          'circle-radius': ['interpolate', ['linear'], ['zoom'], 10, 2.5, 16, 4.5, 19, 6, 22, 9],
          'circle-stroke-color': '#ffffff',
          'circle-stroke-width': ['interpolate', ['linear'], ['zoom'], 12, 0, 16, 1],
        },
      },
      m.getLayer('region-fill') ? 'region-fill' : undefined,
    );
    this.source = kind;
  }

  private recolour(): void {
    if (this.map.getLayer(FRAMES_LAYER)) {
      this.map.setPaintProperty(FRAMES_LAYER, 'circle-color', bandColorExpression() as never);
    }
  }

  /** Applies the selection's bands, condition and time window to the circles. */
  setSelection(s: Selection): void {
    if (!this.map.getLayer(FRAMES_LAYER)) return;
    const parts: unknown[] = [['in', ['to-number', ['coalesce', ['get', 'band'], 0]], ['literal', [...s.bands]]]];
    if (narrowsBeyondBands(s)) {
      const keep = this.features.filter((f) => matches(f, s, false)).map((f) => f.properties.frame_index);
      parts.push(['in', ['to-number', ['get', 'frame_index']], ['literal', keep]]);
    }
    this.map.setFilter(FRAMES_LAYER, ['all', ...parts] as FilterSpecification);
    this.showRegion(s.region);
  }

  showRegion(region: Region | null): void {
    const src = this.map.getSource(REGION) as GeoJSONSource | undefined;
    src?.setData(region ? { type: 'Feature', properties: {}, geometry: regionGeometry(region) } : empty());
  }

  setTracks(tracks: GeoJSON.LineString[]): void {
    const src = this.map.getSource(TRACKS) as GeoJSONSource | undefined;
    src?.setData({
      type: 'FeatureCollection',
      features: tracks.map((geometry) => ({ type: 'Feature', properties: {}, geometry })),
    });
  }

  setCells(cells: GeoJSON.FeatureCollection | null): void {
    const src = this.map.getSource(CELLS) as GeoJSONSource | undefined;
    src?.setData(cells ?? empty());
    this.cells = cells?.features.length ?? 0;
  }

  /** How many difference cells are shown (tests read it). */
  cellCount(): number {
    return this.cells;
  }

  /** Whether the evaluation's extent is known without its frames (from its TileJSON). */
  hasExtent(): boolean {
    return this.extent !== null;
  }

  /** Zooms to the frames in memory and the tracks (and `more` points), else to the extent of
   * the TileJSON, with padding that keeps the data clear of what floats over the map. */
  fit(tracks: GeoJSON.LineString[] = [], more: number[][] = []): void {
    const coords: number[][] = this.features.map((f) => f.geometry.coordinates);
    for (const t of tracks) coords.push(...t.coordinates);
    coords.push(...more);
    if (coords.length === 0 && this.extent) {
      const [w, s, e, n] = this.extent;
      this.map.fitBounds([[w, s], [e, n]] as LngLatBoundsLike, { padding: this.clearance(), duration: 0, maxZoom: 19.5 });
      return;
    }
    if (coords.length === 0) return;
    let [w, s, e, n] = [Infinity, Infinity, -Infinity, -Infinity];
    for (const [x, y] of coords) {
      w = Math.min(w, x);
      e = Math.max(e, x);
      s = Math.min(s, y);
      n = Math.max(n, y);
    }
    this.map.fitBounds([[w, s], [e, n]] as LngLatBoundsLike, { padding: this.clearance(), duration: 0, maxZoom: 19.5 });
  }

  /**
   * Padding that clears every box floating over the map (legend, status line, frame panel,
   * the map's own controls): each box costs the side it takes the least from — a tall panel
   * its side, a corner box the narrower of its two edges — plus a margin for the circles.
   */
  clearance(): PaddingOptions {
    const container = this.map.getContainer();
    const c = container.getBoundingClientRect();
    const pad = { top: 0, right: 0, bottom: 0, left: 0 };
    const floating = [
      ...container.querySelectorAll<HTMLElement>('.maplibregl-ctrl'),
      ...(container.parentElement?.querySelectorAll<HTMLElement>(':scope > .legend, :scope > .map-status, :scope > .frame-panel') ?? []),
    ];
    for (const el of floating) {
      if (el.hidden || el.offsetParent === null) continue;
      const r = el.getBoundingClientRect();
      if (r.width === 0 || r.height === 0 || r.right <= c.left || r.left >= c.right || r.bottom <= c.top || r.top >= c.bottom) continue;
      const fromLeft = r.right - c.left;
      const fromRight = c.right - r.left;
      const fromTop = r.bottom - c.top;
      const fromBottom = c.bottom - r.top;
      const horizontal = Math.min(fromLeft, fromRight) / c.width;
      const vertical = Math.min(fromTop, fromBottom) / c.height;
      if (horizontal <= vertical) {
        if (fromLeft <= fromRight) pad.left = Math.max(pad.left, fromLeft);
        else pad.right = Math.max(pad.right, fromRight);
      } else if (fromTop <= fromBottom) pad.top = Math.max(pad.top, fromTop);
      else pad.bottom = Math.max(pad.bottom, fromBottom);
    }
    const margin = 16;
    const out = { top: pad.top + margin, right: pad.right + margin, bottom: pad.bottom + margin, left: pad.left + margin };
    // A map too small for its boxes: shrink the padding rather than fail the fit.
    const sx = Math.min(1, (c.width * 0.8) / (out.left + out.right));
    const sy = Math.min(1, (c.height * 0.8) / (out.top + out.bottom));
    return { top: out.top * sy, bottom: out.bottom * sy, left: out.left * sx, right: out.right * sx };
  }

  /** Shows each cell's numbers in a popup while the pointer is over it (difference view). */
  hoverCells(): void {
    if (this.cellPopup) return;
    const popup = new maplibregl.Popup({ closeButton: false, closeOnClick: false, className: 'cell-popup' });
    this.cellPopup = popup;
    const pct = (v: unknown) => (typeof v === 'number' ? `${v.toFixed(1)} %` : '–');
    this.map.on('mousemove', 'cells-fill', (e) => {
      const p = e.features?.[0]?.properties as Record<string, unknown> | undefined;
      if (!p) return;
      const d = typeof p.difference === 'number' ? `${p.difference >= 0 ? '+' : ''}${p.difference.toFixed(1)} points` : 'only one of A and B has frames here';
      const text = `B − A: ${d}\nA: ${pct(p.mean_a)} (${p.frames_a ?? 0} frames)\nB: ${pct(p.mean_b)} (${p.frames_b ?? 0} frames)`;
      const node = document.createElement('div');
      node.className = 'cell-values';
      node.textContent = text;
      popup.setLngLat(e.lngLat).setDOMContent(node).addTo(this.map);
    });
    this.map.on('mouseleave', 'cells-fill', () => popup.remove());
  }

  /** The rendered frame features (tests read them through window.__roadtruth). */
  renderedFrames(): MapGeoJSONFeature[] {
    if (!this.map.getLayer(FRAMES_LAYER)) return [];
    return this.map.queryRenderedFeatures({ layers: [FRAMES_LAYER] });
  }
}

function empty(): GeoJSON.FeatureCollection {
  return { type: 'FeatureCollection', features: [] };
}
