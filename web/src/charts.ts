// Hand-written SVG charts: the histogram of validation % in 1 % bins (the paper's score
// distribution), mean score by condition class (the camera-condition figure), and the model ×
// recording table (Table II) with the best model of each row marked.

import type { ComparisonTable, Interval } from './api';
import { palette } from './bands';
import { fmt, h, s } from './dom';

/** Colours of the series (evaluations), distinct from the band colours. */
export const SERIES = ['#111827', '#c026d3', '#0d9488', '#ea580c', '#4f46e5'];

export interface Series {
  label: string;
  /** 100 bins: histogram[i] counts i ≤ pct < i + 1 (100 % in the last). */
  histogram: number[];
}

const W = 640;
const H = 260;
const M = { top: 16, right: 16, bottom: 44, left: 48 };

/**
 * The histogram of each series, as outlined steps over the bands' colour strip. With `share`
 * each series is drawn as the share of its own frames per bin (%), so a long drive does not
 * flatten a short one.
 */
export function histogramChart(input: Series[], title = 'Validation % per frame', share = false): SVGElement {
  const svg = s('svg', { viewBox: `0 0 ${W} ${H}`, role: 'img', 'aria-label': title, class: 'chart', 'data-share': String(share) });
  svg.append(s('title', {}, title));
  const series = share
    ? input.map((x) => {
        const total = x.histogram.reduce((a, b) => a + b, 0);
        return { ...x, histogram: x.histogram.map((n) => (total > 0 ? (100 * n) / total : 0)) };
      })
    : input;
  const all = series.flatMap((x) => x.histogram);
  const firstBin = series
    .map((x) => x.histogram.findIndex((n) => n > 0))
    .filter((i) => i >= 0)
    .reduce((a, b) => Math.min(a, b), 100);
  // Show from a round number below the lowest score: most drives live in 80–100 %.
  const x0 = Math.max(0, Math.min(80, Math.floor(firstBin / 5) * 5));
  const max = share ? Math.max(1e-9, ...all) : Math.max(1, ...all);
  const x = (pct: number) => M.left + ((pct - x0) / (100 - x0)) * (W - M.left - M.right);
  const y = (n: number) => H - M.bottom - (n / max) * (H - M.top - M.bottom);

  // The bands as a strip under the axis (their colours, their thresholds).
  const p = palette();
  const strips: [number, number, string][] = [[x0, 85, p[4]], [85, 90, p[3]], [90, 95, p[2]], [95, 100, p[1]]];
  for (const [a, b, colour] of strips) {
    if (b <= x0) continue;
    const from = Math.max(a, x0);
    svg.append(s('rect', { x: x(from), y: H - M.bottom + 2, width: x(b) - x(from), height: 6, fill: colour }));
  }
  // Axes and ticks.
  svg.append(s('line', { x1: M.left, x2: W - M.right, y1: H - M.bottom, y2: H - M.bottom, class: 'axis' }));
  svg.append(s('line', { x1: M.left, x2: M.left, y1: M.top, y2: H - M.bottom, class: 'axis' }));
  const step = 100 - x0 > 40 ? 10 : 5;
  for (let t = x0; t <= 100; t += step) {
    svg.append(s('text', { x: x(t), y: H - M.bottom + 22, 'text-anchor': 'middle', class: 'tick' }, `${t}`));
  }
  svg.append(s('text', { x: (M.left + W - M.right) / 2, y: H - 6, 'text-anchor': 'middle', class: 'label' }, 'validation % (1 % bins)'));
  for (const frac of [0, 0.5, 1]) {
    const n = share ? max * frac : Math.round(max * frac);
    svg.append(s('text', { x: M.left - 6, y: y(n) + 4, 'text-anchor': 'end', class: 'tick' }, share ? `${n.toFixed(1)}` : `${n}`));
  }
  svg.append(s('text', { x: 12, y: (M.top + H - M.bottom) / 2, transform: `rotate(-90 12 ${(M.top + H - M.bottom) / 2})`, 'text-anchor': 'middle', class: 'label' }, share ? '% of its frames' : 'frames'));

  series.forEach((ser, k) => {
    const colour = SERIES[k % SERIES.length];
    let d = `M ${x(x0)} ${y(0)}`;
    for (let i = x0; i < 100; i += 1) {
      const n = ser.histogram[i] ?? 0;
      d += ` L ${x(i)} ${y(n)} L ${x(i + 1)} ${y(n)}`;
    }
    d += ` L ${x(100)} ${y(0)}`;
    svg.append(s('path', { d, fill: colour, 'fill-opacity': 0.12, stroke: colour, 'stroke-width': 1.6, 'data-series': ser.label }));
  });
  return svg;
}

export function legend(labels: string[]): HTMLElement {
  return h(
    'ul',
    { class: 'series-legend' },
    ...labels.map((label, k) =>
      h('li', {}, h('span', { class: 'swatch', style: `background:${SERIES[k % SERIES.length]}` }), label),
    ),
  );
}

/**
 * Mean validation % per condition class, one bar per series in each group, with the 95 %
 * interval as an error bar where the API gave one (`cis`).
 */
export function conditionChart(
  groups: string[],
  series: { label: string; means: (number | null)[]; counts: number[]; cis?: (Interval | null)[]; effective?: (number | null)[] }[],
): SVGElement {
  const rowH = 14 * Math.max(1, series.length) + 10;
  const height = M.top + groups.length * rowH + 30;
  const left = 130;
  const svg = s('svg', { viewBox: `0 0 ${W} ${height}`, role: 'img', 'aria-label': 'Mean validation % by condition class', class: 'chart' });
  svg.append(s('title', {}, 'Mean validation % by condition class'));
  // From 0 %: a bar's length is its mean, so two bars compare by their lengths.
  const x0 = 0;
  const x = (pct: number) => left + ((Math.max(x0, pct) - x0) / (100 - x0)) * (W - left - 120);
  groups.forEach((g, gi) => {
    const top = M.top + gi * rowH;
    svg.append(s('text', { x: left - 8, y: top + rowH / 2 + 2, 'text-anchor': 'end', class: 'tick' }, g));
    series.forEach((ser, k) => {
      const mean = ser.means[gi];
      const yy = top + k * 14;
      if (mean === null) {
        svg.append(s('text', { x: left + 4, y: yy + 10, class: 'tick muted' }, 'no frames'));
        return;
      }
      svg.append(s('rect', { x: left, y: yy, width: x(mean) - left, height: 11, fill: SERIES[k % SERIES.length] }));
      const ci = ser.cis?.[gi] ?? null;
      let labelX = x(mean) + 4;
      if (ci) {
        // The error bar: the interval as a line with caps, over the bar's end.
        const [x1, x2, ym] = [x(ci.lower), x(ci.upper), yy + 5.5];
        svg.append(s('g', { class: 'error-bar', 'data-lower': ci.lower, 'data-upper': ci.upper },
          s('title', {}, `95 % interval ${ci.lower.toFixed(1)}–${ci.upper.toFixed(1)} %, ~${Math.round(ser.effective?.[gi] ?? 0)} effective frames`),
          s('line', { x1, x2, y1: ym, y2: ym, stroke: '#111827', 'stroke-width': 1.2 }),
          s('line', { x1, x2: x1, y1: yy + 1, y2: yy + 10, stroke: '#111827', 'stroke-width': 1.2 }),
          s('line', { x1: x2, x2, y1: yy + 1, y2: yy + 10, stroke: '#111827', 'stroke-width': 1.2 })));
        labelX = Math.max(labelX, x2 + 4);
      }
      // The interval in the label; frames and effective frames in its tooltip (the row is narrow).
      const eff = typeof ser.effective?.[gi] === 'number' ? `, ~${Math.round(ser.effective[gi] as number)} effective` : '';
      svg.append(s('text', { x: labelX, y: yy + 10, class: 'tick' },
        s('title', {}, `${ser.counts[gi]} frames${eff}`),
        ci ? `${mean.toFixed(1)} % (${ci.lower.toFixed(1)}–${ci.upper.toFixed(1)})` : `${mean.toFixed(1)} % (${ser.counts[gi]})`));
    });
  });
  const axisY = M.top + groups.length * rowH + 4;
  svg.append(s('line', { x1: left, x2: W - 120, y1: axisY, y2: axisY, class: 'axis' }));
  for (let t = x0; t <= 100; t += 10) {
    svg.append(s('text', { x: x(t), y: axisY + 16, 'text-anchor': 'middle', class: 'tick' }, `${t}`));
  }
  return svg;
}

/**
 * Table II: rows = recordings (date, start, conditions), columns = models, best marked. Dates
 * and start times are at `utcOffset` (the browser's), which the header says.
 */
export function comparisonTable(t: ComparisonTable, utcOffset: string): HTMLTableElement {
  const zone = `UTC${utcOffset}`;
  const head = h('tr', {}, h('th', { scope: 'col' }, 'recording'), h('th', { scope: 'col' }, `date (${zone})`), h('th', { scope: 'col' }, `start (${zone})`), h('th', { scope: 'col' }, 'conditions'),
    ...t.models.map((m) => h('th', { scope: 'col', class: 'num' }, m.name)));
  const rows = t.rows.map((r) => {
    const conditions = Object.entries(r.conditions ?? {})
      .filter(([k]) => k !== 'utc_offset') // metadata, not a condition (web/src/time.ts)
      .filter(([, v]) => v !== false && v !== null)
      .map(([k, v]) => (v === true ? k : `${k}: ${v}`))
      .join(', ');
    const marks = rowMarks(r.cells);
    const scored = r.cells.filter((c) => c && c.mean_validation_pct !== null).length;
    return h('tr', {},
      h('th', { scope: 'row' }, r.name),
      h('td', {}, r.date ?? '–'),
      h('td', {}, r.start_time ?? '–'),
      h('td', {}, conditions || '–'),
      ...r.cells.map((c, i) => {
        const { best, worse } = marks[i];
        return c && c.mean_validation_pct !== null
          ? h('td', {
              class: best ? 'num best' : worse ? 'num worse' : 'num',
              title: best ? 'best of this row' : worse ? 'below the best of this row beyond both 95 % intervals' : scored >= 2 ? 'within the uncertainty of the best of this row' : '',
              'data-lower': c.mean_validation_pct_ci?.lower ?? '', 'data-upper': c.mean_validation_pct_ci?.upper ?? '',
            },
              `${fmt(c.mean_validation_pct, 2)} %`, best ? h('span', { 'aria-label': 'best' }, ' ★') : null,
              c.mean_validation_pct_ci ? h('div', { class: 'ci small' }, `${fmt(c.mean_validation_pct_ci.lower, 2)}–${fmt(c.mean_validation_pct_ci.upper, 2)}, ~${Math.round(c.effective_frames ?? 0)} eff.`) : null,
              c.mean_validation_pct_ci ? errorBar(c.mean_validation_pct, c.mean_validation_pct_ci, rowRange(r.cells)) : null)
          : h('td', { class: 'num muted' }, '–');
      }));
  });
  return h('table', { class: 'table2' }, h('thead', {}, head), h('tbody', {}, ...rows));
}

/** How each cell of a Table II row is marked: "best" (★) and "below the best" compare models,
 * so a row with fewer than two scored models marks none (the API marks none either). */
export function rowMarks(cells: ComparisonTable['rows'][number]['cells']): { best: boolean; worse: boolean }[] {
  const scored = cells.filter((c) => c && c.mean_validation_pct !== null).length;
  return cells.map((c) => ({
    best: c?.best === true && c.mean_validation_pct !== null && scored >= 2,
    worse: c?.below_best === true && scored >= 2,
  }));
}

/** The span of a row's intervals (and means), so its cells' error bars share one scale. */
function rowRange(cells: ComparisonTable['rows'][number]['cells']): [number, number] {
  const v = cells.flatMap((c) => (c ? [c.mean_validation_pct, c.mean_validation_pct_ci?.lower, c.mean_validation_pct_ci?.upper] : []))
    .filter((x): x is number => typeof x === 'number');
  const [lo, hi] = [Math.min(...v), Math.max(...v)];
  return hi > lo ? [lo, hi] : [lo - 0.5, hi + 0.5];
}

/** A small error bar: the interval as a line with caps and the mean as a dot, on `range`. */
function errorBar(mean: number, ci: Interval, range: [number, number]): SVGElement {
  const [w, pad] = [80, 4];
  const x = (v: number) => pad + ((v - range[0]) / (range[1] - range[0])) * (w - 2 * pad);
  return s('svg', { viewBox: `0 0 ${w} 10`, width: w, height: 10, class: 'error-bar', role: 'img', 'aria-label': `95 % interval ${ci.lower.toFixed(2)}–${ci.upper.toFixed(2)} %` },
    s('line', { x1: x(ci.lower), x2: x(ci.upper), y1: 5, y2: 5, stroke: 'currentColor', 'stroke-width': 1.2 }),
    s('line', { x1: x(ci.lower), x2: x(ci.lower), y1: 1, y2: 9, stroke: 'currentColor', 'stroke-width': 1.2 }),
    s('line', { x1: x(ci.upper), x2: x(ci.upper), y1: 1, y2: 9, stroke: 'currentColor', 'stroke-width': 1.2 }),
    s('circle', { cx: x(mean), cy: 5, r: 2.2, fill: 'currentColor' }));
}
