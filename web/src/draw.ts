// Drawing a region on the map: a rectangle (press, drag, release) or a polygon (click the
// corners, double-click or click the first corner to close; Escape cancels). For keyboard
// users, "the current view" is a region too (the page's button).

import type * as maplibregl from 'maplibre-gl';
import type { FrameMap } from './map';
import type { Region } from './frames';

type Mode = 'rectangle' | 'polygon';

export class RegionDrawer {
  private mode: Mode | null = null;
  private start: maplibregl.LngLat | null = null;
  private ring: [number, number][] = [];
  private finishCallback: ((r: Region | null) => void) | null = null;

  constructor(private readonly frameMap: FrameMap) {
    const m = frameMap.map;
    m.on('mousedown', (e) => {
      if (this.mode !== 'rectangle') return;
      e.preventDefault();
      this.start = e.lngLat;
    });
    m.on('mousemove', (e) => {
      if (this.mode === 'rectangle' && this.start) this.frameMap.showRegion(this.rectangle(e.lngLat));
      if (this.mode === 'polygon' && this.ring.length > 0) {
        this.frameMap.showRegion({ kind: 'polygon', ring: [...this.ring, [e.lngLat.lng, e.lngLat.lat]] });
      }
    });
    m.on('mouseup', (e) => {
      if (this.mode !== 'rectangle' || !this.start) return;
      const region = this.rectangle(e.lngLat);
      const [w, s, east, n] = region.bbox;
      this.finish(east > w && n > s ? region : null);
    });
    m.on('click', (e) => {
      if (this.mode !== 'polygon') return;
      const p: [number, number] = [e.lngLat.lng, e.lngLat.lat];
      if (this.ring.length >= 3 && this.nearFirst(e.point)) {
        this.finish({ kind: 'polygon', ring: this.ring });
        return;
      }
      this.ring.push(p);
      this.frameMap.showRegion({ kind: 'polygon', ring: this.ring });
    });
    m.on('dblclick', (e) => {
      if (this.mode !== 'polygon') return;
      e.preventDefault();
      // The double-click's two clicks added the same corner twice.
      this.ring = this.ring.filter((p, i, all) => i === 0 || p[0] !== all[i - 1][0] || p[1] !== all[i - 1][1]);
      this.finish(this.ring.length >= 3 ? { kind: 'polygon', ring: this.ring } : null);
    });
    m.getContainer().addEventListener('keydown', (e) => {
      if (e.key === 'Escape' && this.mode) this.finish(null);
    });
  }

  /** Starts drawing; `done` receives the region, or null when cancelled. */
  begin(mode: Mode, done: (r: Region | null) => void): void {
    this.mode = mode;
    this.start = null;
    this.ring = [];
    this.finishCallback = done;
    const m = this.frameMap.map;
    m.dragPan.disable();
    m.doubleClickZoom.disable();
    m.getCanvas().style.cursor = 'crosshair';
  }

  active(): boolean {
    return this.mode !== null;
  }

  private finish(region: Region | null): void {
    const m = this.frameMap.map;
    this.mode = null;
    this.start = null;
    m.dragPan.enable();
    m.doubleClickZoom.enable();
    m.getCanvas().style.cursor = '';
    const done = this.finishCallback;
    this.finishCallback = null;
    done?.(region);
  }

  private rectangle(end: maplibregl.LngLat): Extract<Region, { kind: 'bbox' }> {
    const a = this.start as maplibregl.LngLat;
    return {
      kind: 'bbox',
      bbox: [Math.min(a.lng, end.lng), Math.min(a.lat, end.lat), Math.max(a.lng, end.lng), Math.max(a.lat, end.lat)],
    };
  }

  private nearFirst(point: maplibregl.Point): boolean {
    const first = this.frameMap.map.project(this.ring[0]);
    return Math.hypot(first.x - point.x, first.y - point.y) < 8;
  }
}
