// How the page writes a mean with its 95 % interval and effective number of frames, and a
// paired difference with its verdict (the numbers come from the API: roadtruth-stats).

import type { Interval, PairedDifference } from './api';
import { fmt } from './dom';

/** "88.4 % (85.1–91.2, ~12 effective frames)"; the bare mean without an interval. */
export function meanWithInterval(mean: number | null | undefined, ci: Interval | null | undefined, effective: number | null | undefined, digits = 1): string {
  if (typeof mean !== 'number') return '–';
  if (!ci) return `${fmt(mean, digits)} %`;
  const n = typeof effective === 'number' ? `, ~${Math.round(effective)} effective frame${Math.round(effective) === 1 ? '' : 's'}` : '';
  return `${fmt(mean, digits)} % (${fmt(ci.lower, digits)}–${fmt(ci.upper, digits)}${n})`;
}

const VERDICT: Record<PairedDifference['verdict'], string> = {
  better: 'B is better',
  worse: 'B is worse',
  no_detectable_difference: 'no detectable difference',
};

/** "B − A: −3.21 points (−4.10 to −2.30, ~35 effective of 290 frames both scored): B is worse at 95 %". */
export function pairedVerdict(d: PairedDifference): string {
  const signed = (v: number) => `${v > 0 ? '+' : v < 0 ? '−' : ''}${Math.abs(v).toFixed(2)}`;
  const ci = d.ci ? ` (${signed(d.ci.lower)} to ${signed(d.ci.upper)}, ~${Math.round(d.effective_frames)} effective of ${d.frames} frames both scored)` : ` (${d.frames} frame both scored: no interval)`;
  return `B − A: ${signed(d.mean_difference)} points${ci}: ${VERDICT[d.verdict]} at 95 %`;
}
