//! A finished evaluation's frames held in memory, so that the statistics of an area
//! ([`crate::AreaStats`]) can be made without `roadtruth_area_stats` (issue 25: a moving
//! polygon over 1 M frames). The frames are the ones that statement can see (a position that
//! is not empty), with what it reads of them; [`KeptFrames::area_stats`] picks the frames
//! inside an area with the test PostGIS 3.3 makes for `ST_Intersects(point, polygon)` (below)
//! and hands them to the same code as the statement's rows, so the answer is the same bytes.
//!
//! **The test, as PostGIS 3.3 has it** (`ST_Intersects` in `lwgeom_geos.c`: the bounding-box
//! short circuit, then `pip_short_circuit`, `point_in_multipolygon_rtree` and
//! `point_in_ring_rtree` of `lwgeom_rtree.c`): a point intersects a (multi)polygon when,
//! polygon by polygon, it is on the boundary of the exterior ring, or inside it and on the
//! boundary of a hole, or inside it and inside no hole (a hole checked after one that holds
//! the point is not looked at). A ring's boundary and inside are Dan Sunday's winding number
//! with the same double arithmetic: `side = (x2 − x1)(py − y1) − (px − x1)(y2 − y1)`; a
//! segment shorter than 1e-12 is skipped; `side == 0` and the point within the segment's box
//! is the boundary; a segment rising past the point (`y1 ≤ py < y2`) with `side > 0` adds one,
//! one falling past it (`y2 ≤ py < y1`) with `side < 0` takes one away; inside is a winding
//! number other than 0. Rust's `f64` arithmetic is IEEE double without fused multiply-add, as
//! the C is built for x86-64, so every decision, on the boundary too, is PostGIS's. A bbox is
//! the polygon `ST_MakeEnvelope` builds (edges included; a zero-width one matches only on its
//! line, a point-sized one nothing, as in PostGIS). PostGIS's own bounding-box short circuit
//! only ever refuses points this test refuses too, so it is not repeated; the grid below only
//! narrows which frames are tested, by a box wider than the area's.
//!
//! The one difference: the first row of a statement is tested without the r-tree
//! (`point_in_ring` of `lwgeom_functions_analytic.c`), which skips only segments of length
//! exactly 0 instead of below 1e-12; a polygon with a segment between 0 and 1e-12 degrees
//! long (well under a micrometre) could differ there.

use std::collections::HashMap;

use uuid::Uuid;

use crate::area::{Bbox, Polygon, Shape};
use crate::evaluations::Evaluation;
use crate::stats::{AreaColumns, AreaStats};
use crate::{Result, Store, StoreError};

/// A (multi)polygon's rings as PostGIS holds them (x = longitude, y = latitude; each ring
/// closed: its last position is its first).
#[derive(Debug, Clone, PartialEq)]
pub struct AreaRings {
    /// Polygons, each its exterior ring then its holes.
    polygons: Vec<Polygon>,
    /// The vertices' box: min x, min y, max x, max y (NaN-free: rings hold finite values).
    bounds: [f64; 4],
}

impl AreaRings {
    /// From polygons of rings of positions (as the store's GeoJSON checks leave them, or as a
    /// saved region's geometry gives them).
    #[must_use]
    pub fn new(polygons: Vec<Polygon>) -> Self {
        let mut bounds = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for [x, y] in polygons.iter().flatten().flatten() {
            bounds = [
                bounds[0].min(*x),
                bounds[1].min(*y),
                bounds[2].max(*x),
                bounds[3].max(*y),
            ];
        }
        Self { polygons, bounds }
    }

    /// The polygon `ST_MakeEnvelope(min_lon, min_lat, max_lon, max_lat)` builds.
    #[must_use]
    pub fn of_bbox(b: &Bbox) -> Self {
        let (x1, y1, x2, y2) = (b.min_lon, b.min_lat, b.max_lon, b.max_lat);
        Self::new(vec![vec![vec![
            [x1, y1],
            [x1, y2],
            [x2, y2],
            [x2, y1],
            [x1, y1],
        ]]])
    }

    /// A checked polygon's rings: the values its GeoJSON text was written from, which is
    /// what PostGIS reads back from that text (the shortest text that reads back as the value).
    #[must_use]
    pub fn of_shape(s: &Shape) -> Self {
        Self::new(s.polygons().to_vec())
    }

    /// Whether `ST_Intersects` of the point and this area is true (the module's test).
    #[must_use]
    pub fn intersects(&self, x: f64, y: f64) -> bool {
        point_in_multipolygon(&self.polygons, [x, y]) != -1
    }

    /// Whether the point is on the area's boundary (the test's 0), for tests that want to
    /// know their edge cases were met.
    #[must_use]
    pub fn on_boundary(&self, x: f64, y: f64) -> bool {
        point_in_multipolygon(&self.polygons, [x, y]) == 0
    }
}

/// `determineSide`: > 0 left of the segment, < 0 right, 0 on its line.
fn side(s1: [f64; 2], s2: [f64; 2], p: [f64; 2]) -> f64 {
    (s2[0] - s1[0]) * (p[1] - s1[1]) - (p[0] - s1[0]) * (s2[1] - s1[1])
}

/// `isOnSegment`: the point within the segment's box.
fn on_segment(s1: [f64; 2], s2: [f64; 2], p: [f64; 2]) -> bool {
    let (min_x, max_x) = if s1[0] > s2[0] {
        (s2[0], s1[0])
    } else {
        (s1[0], s2[0])
    };
    let (min_y, max_y) = if s1[1] > s2[1] {
        (s2[1], s1[1])
    } else {
        (s1[1], s2[1])
    };
    !(max_x < p[0] || min_x > p[0] || max_y < p[1] || min_y > p[1])
}

/// `point_in_ring_rtree`: −1 outside, 0 on the ring, 1 inside. (The r-tree only leaves out
/// segments whose y range misses the point's, which count in neither test below.)
fn point_in_ring(ring: &[[f64; 2]], p: [f64; 2]) -> i32 {
    let mut wn = 0i32;
    for w in ring.windows(2) {
        let (s1, s2) = (w[0], w[1]);
        let side = side(s1, s2, p);
        let (dx, dy) = (s2[0] - s1[0], s2[1] - s1[1]);
        if dx * dx + dy * dy < 1e-12 * 1e-12 {
            continue;
        }
        #[allow(clippy::float_cmp, reason = "PostGIS tests side == 0.0 exactly (#852)")]
        if side == 0.0 && on_segment(s1, s2, p) {
            return 0;
        }
        if s1[1] <= p[1] && p[1] < s2[1] && side > 0.0 {
            wn += 1;
        } else if s2[1] <= p[1] && p[1] < s1[1] && side < 0.0 {
            wn -= 1;
        }
    }
    if wn == 0 { -1 } else { 1 }
}

/// `point_in_multipolygon_rtree`: −1 outside, 0 on the boundary, 1 inside.
fn point_in_multipolygon(polygons: &[Vec<Vec<[f64; 2]>>], p: [f64; 2]) -> i32 {
    let mut result = -1;
    for rings in polygons {
        let Some(exterior) = rings.first() else {
            continue;
        };
        match point_in_ring(exterior, p) {
            -1 => {}
            0 => return 0,
            inside => {
                result = inside;
                for hole in &rings[1..] {
                    match point_in_ring(hole, p) {
                        1 => {
                            result = -1;
                            break;
                        }
                        0 => return 0,
                        _ => {}
                    }
                }
                if result != -1 {
                    return result;
                }
            }
        }
    }
    result
}

/// A text column's values as small codes (0: null) into one table of names.
#[derive(Debug, Default)]
struct Names {
    names: Vec<String>,
    codes: HashMap<String, u16>,
}

impl Names {
    fn code(&mut self, value: Option<String>) -> Result<u16> {
        let Some(value) = value else { return Ok(0) };
        if let Some(&c) = self.codes.get(&value) {
            return Ok(c);
        }
        let c = u16::try_from(self.names.len() + 1).map_err(|_| {
            StoreError::Invalid("more than 65,535 distinct condition or reason names".into())
        })?;
        self.names.push(value.clone());
        self.codes.insert(value, c);
        Ok(c)
    }

    fn name(&self, code: u16) -> Option<&str> {
        (code > 0).then(|| self.names[usize::from(code) - 1].as_str())
    }
}

/// One evaluation's frames with a position, as the region statistics read them, ordered by a
/// coarse grid over their box (`cells[c]..cells[c + 1]` are cell c's frames).
#[derive(Debug)]
pub struct KeptFrames {
    /// The evaluation's row as it was when the frames were read (the same snapshot).
    pub evaluation: Evaluation,
    x: Vec<f64>,
    y: Vec<f64>,
    index: Vec<i64>,
    pct: Vec<Option<f64>>,
    band: Vec<Option<i16>>,
    suggested: Vec<u16>,
    shadow: Vec<u16>,
    reason: Vec<u16>,
    names: Names,
    /// The grid: origin (min x, min y), cells per unit in x and y, cells across and down.
    origin: [f64; 2],
    scale: [f64; 2],
    dims: [usize; 2],
    cells: Vec<u32>,
    /// The box of the finite positions: min x, min y, max x, max y.
    extent: [f64; 4],
    /// Frames whose position is not finite, after the grid's (tested whatever the area).
    unplaced: usize,
}

/// One frame's row, before the grid orders them.
type FrameRow = (
    i64,
    f64,
    f64,
    Option<f64>,
    Option<i16>,
    Option<String>,
    Option<String>,
    Option<String>,
);

impl KeptFrames {
    fn build(evaluation: Evaluation, rows: Vec<FrameRow>) -> Result<Self> {
        let n = rows.len();
        if u32::try_from(n).is_err() {
            return Err(StoreError::Invalid(format!(
                "{n} frames are too many to keep in memory"
            )));
        }
        let mut bounds = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for r in rows.iter().filter(|r| r.1.is_finite() && r.2.is_finite()) {
            bounds = [
                bounds[0].min(r.1),
                bounds[1].min(r.2),
                bounds[2].max(r.1),
                bounds[3].max(r.2),
            ];
        }
        // About 8 frames a cell, at most 1024 cells a side.
        let side = ((n as f64 / 8.0).sqrt().ceil() as usize).clamp(1, 1024);
        let dims = [side, side];
        let scale_of = |lo: f64, hi: f64| {
            let w = hi - lo;
            if w > 0.0 && w.is_finite() {
                side as f64 / w
            } else {
                0.0
            }
        };
        let origin = [bounds[0], bounds[1]];
        let scale = [
            scale_of(bounds[0], bounds[2]),
            scale_of(bounds[1], bounds[3]),
        ];
        let mut kept = Self {
            evaluation,
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            index: Vec::with_capacity(n),
            pct: Vec::with_capacity(n),
            band: Vec::with_capacity(n),
            suggested: Vec::with_capacity(n),
            shadow: Vec::with_capacity(n),
            reason: Vec::with_capacity(n),
            names: Names::default(),
            origin,
            scale,
            dims,
            cells: Vec::new(),
            extent: bounds,
            unplaced: 0,
        };
        let cell_of = |x: f64, y: f64| -> usize {
            if x.is_finite() && y.is_finite() {
                let [cx, cy] = kept.cell(x, y);
                cy * dims[0] + cx
            } else {
                dims[0] * dims[1]
            }
        };
        let mut keyed: Vec<(usize, FrameRow)> =
            rows.into_iter().map(|r| (cell_of(r.1, r.2), r)).collect();
        keyed.sort_by_key(|(c, r)| (*c, r.0));
        let cell_count = dims[0] * dims[1];
        let mut cells = vec![0u32; cell_count + 1];
        for (c, _) in &keyed {
            if *c < cell_count {
                cells[*c + 1] += 1;
            }
        }
        for c in 0..cell_count {
            cells[c + 1] += cells[c];
        }
        kept.cells = cells;
        kept.unplaced = keyed.iter().filter(|(c, _)| *c == cell_count).count();
        for (_, (index, x, y, pct, band, suggested, shadow, reason)) in keyed {
            kept.index.push(index);
            kept.x.push(x);
            kept.y.push(y);
            kept.pct.push(pct);
            kept.band.push(band);
            let s = kept.names.code(suggested)?;
            kept.suggested.push(s);
            let s = kept.names.code(shadow)?;
            kept.shadow.push(s);
            let r = kept.names.code(reason)?;
            kept.reason.push(r);
        }
        Ok(kept)
    }

    /// The grid cell of a finite position, clamped to the grid. Monotonic in x and in y (a
    /// difference, a product by a positive constant, a truncation), so every position
    /// between two others lies in a cell between theirs.
    fn cell(&self, x: f64, y: f64) -> [usize; 2] {
        let c = |v: f64, o: f64, s: f64, d: usize| -> usize {
            let t = ((v - o) * s).max(0.0);
            (t as usize).min(d - 1)
        };
        [
            c(x, self.origin[0], self.scale[0], self.dims[0]),
            c(y, self.origin[1], self.scale[1], self.dims[1]),
        ]
    }

    /// Frames held.
    #[must_use]
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether no frame is held.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// About how many bytes this holds.
    #[must_use]
    pub fn bytes(&self) -> usize {
        let per_frame = 8 + 8 + 8 + 16 + 4 + 2 + 2 + 2;
        self.len() * per_frame
            + self.cells.len() * 4
            + self
                .names
                .names
                .iter()
                .map(|n| n.len() * 2 + 48)
                .sum::<usize>()
            + std::mem::size_of::<Self>()
    }

    /// The statistics of the frames inside `area`: what `roadtruth_area_stats` gives for this
    /// evaluation, the same bytes.
    pub fn area_stats(&self, area: &AreaRings) -> Result<AreaStats> {
        let mut columns = AreaColumns::default();
        let mut visit = |i: usize| {
            if !area.intersects(self.x[i], self.y[i]) {
                return;
            }
            columns.total += 1;
            if let Some(b) = self.band[i].and_then(|b| usize::try_from(b - 1).ok())
                && b < 4
            {
                columns.band_counts[b] += 1;
            }
            if let Some(pct) = self.pct[i] {
                columns.idx.push(self.index[i]);
                columns.pcts.push(pct);
                columns.bands.push(self.band[i]);
                columns.suggested.push(self.names.name(self.suggested[i]));
                columns.shadows.push(self.names.name(self.shadow[i]));
            }
            if let Some(reason) = self.names.name(self.reason[i]) {
                columns.reasons.push(reason);
            }
        };
        let [min_x, min_y, max_x, max_y] = area.bounds;
        // Wider than the area's box by a margin far above any rounding of the test, so that
        // the grid never decides a frame the test would take.
        let margin = |v: f64| v.abs().max(1.0) * 1e-9;
        let (lo_x, hi_x) = (min_x - margin(min_x), max_x + margin(max_x));
        let (lo_y, hi_y) = (min_y - margin(min_y), max_y + margin(max_y));
        let n_placed = self.len() - self.unplaced;
        let [gx0, gy0, gx1, gy1] = self.extent;
        if n_placed > 0 && lo_x <= gx1 && hi_x >= gx0 && lo_y <= gy1 && hi_y >= gy0 {
            let [cx0, cy0] = self.cell(lo_x.max(gx0), lo_y.max(gy0));
            let [cx1, cy1] = self.cell(hi_x.min(gx1), hi_y.min(gy1));
            for cy in cy0..=cy1 {
                let row = cy * self.dims[0];
                let start = self.cells[row + cx0] as usize;
                let end = self.cells[row + cx1 + 1] as usize;
                for i in start..end {
                    visit(i);
                }
            }
        }
        for i in n_placed..self.len() {
            visit(i);
        }
        columns.into_stats(self.evaluation.id)
    }
}

impl Store {
    /// An evaluation's row and its frames with a position, read in one snapshot (a re-run
    /// that starts meanwhile is either all in or all out); `None` for an unknown evaluation.
    pub async fn kept_frames(&self, evaluation: Uuid) -> Result<Option<KeptFrames>> {
        let mut tx = self.pool.begin().await?;
        sqlx::query("SET TRANSACTION ISOLATION LEVEL REPEATABLE READ, READ ONLY")
            .execute(&mut *tx)
            .await?;
        let row: Option<Evaluation> = sqlx::query_as(concat!(
            "SELECT ",
            crate::evaluations::columns!(),
            " FROM evaluations WHERE id = $1"
        ))
        .bind(evaluation)
        .fetch_optional(&mut *tx)
        .await?;
        let Some(row) = row else {
            return Ok(None);
        };
        // What roadtruth_area_stats can see: ST_Intersects is false for a null or empty point.
        let rows: Vec<FrameRow> = sqlx::query_as(
            "SELECT frame_index, ST_X(geom), ST_Y(geom), validation_pct, band,
                    suggested_condition, shadow_class, unscored_reason
             FROM frames
             WHERE evaluation_id = $1 AND geom IS NOT NULL AND NOT ST_IsEmpty(geom)",
        )
        .bind(evaluation)
        .fetch_all(&mut *tx)
        .await?;
        tx.commit().await?;
        Ok(Some(crate::cpu::heavy(|| KeptFrames::build(row, rows))?))
    }

    /// A saved region's rings as stored (every vertex's double, in ring order); `NotFound`
    /// for an unknown region.
    pub async fn region_rings(&self, region: Uuid) -> Result<AreaRings> {
        let points: Vec<(i32, i32, f64, f64)> = sqlx::query_as(
            "SELECT (d.path)[1], (d.path)[2], ST_X(d.geom), ST_Y(d.geom)
             FROM regions g, LATERAL ST_DumpPoints(g.geom) d
             WHERE g.id = $1
             ORDER BY (d.path)[1], (d.path)[2], (d.path)[3]",
        )
        .bind(region)
        .fetch_all(&self.pool)
        .await?;
        if points.is_empty() {
            return Err(StoreError::NotFound {
                what: "region",
                id: region.to_string(),
            });
        }
        let mut polygons: Vec<Polygon> = Vec::new();
        let mut at = (i32::MIN, i32::MIN);
        for (p, r, x, y) in points {
            if p != at.0 {
                polygons.push(Vec::new());
            }
            if (p, r) != at {
                polygons.last_mut().expect("pushed above").push(Vec::new());
            }
            at = (p, r);
            polygons
                .last_mut()
                .and_then(|rings| rings.last_mut())
                .expect("pushed above")
                .push([x, y]);
        }
        Ok(AreaRings::new(polygons))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> AreaRings {
        AreaRings::new(vec![vec![vec![
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 2.0],
            [0.0, 2.0],
            [0.0, 0.0],
        ]]])
    }

    #[test]
    fn edges_and_corners_intersect_and_a_hole_takes_its_inside_but_not_its_edge() {
        let s = square();
        for (x, y) in [(1.0, 1.0), (0.0, 1.0), (2.0, 2.0), (0.0, 0.0), (1.0, 2.0)] {
            assert!(s.intersects(x, y), "({x}, {y})");
        }
        for (x, y) in [(-1e-300, 1.0), (2.000_000_000_000_001, 1.0), (1.0, 3.0)] {
            assert!(!s.intersects(x, y), "({x}, {y})");
        }
        let holed = AreaRings::new(vec![vec![
            s.polygons[0][0].clone(),
            vec![[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5], [0.5, 0.5]],
        ]]);
        assert!(!holed.intersects(1.0, 1.0));
        assert!(holed.intersects(0.5, 1.0));
        assert!(holed.intersects(0.25, 1.0));
    }

    #[test]
    fn a_zero_width_bbox_matches_its_line_and_a_point_sized_one_nothing() {
        let line = AreaRings::of_bbox(&Bbox::new(1.0, 5.0, 3.0, 5.0).expect("bbox"));
        assert!(line.intersects(2.0, 5.0));
        assert!(line.intersects(1.0, 5.0));
        assert!(!line.intersects(2.0, 5.000_000_1));
        let point = AreaRings::of_bbox(&Bbox::new(1.0, 5.0, 1.0, 5.0).expect("bbox"));
        assert!(!point.intersects(1.0, 5.0));
    }
}
