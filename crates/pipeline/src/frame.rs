//! One reference frame's lidar truth (SPEC §4 steps 5–7 and 9): road and non-road points of
//! the scans around the frame, moved into the frame's lidar pose, de-duplicated in voxels,
//! projected into the camera with an occlusion test, and drawn as the truth image.

use std::collections::HashSet;
use std::hash::{BuildHasherDefault, Hasher};

use nalgebra::{Isometry3, Point3};
use roadtruth_types::Stamp;
use serde::Serialize;

use crate::camera::CameraModel;
use crate::params::Params;
use crate::poses::PoseSource;
use crate::scan::ProcessedScan;
use crate::truth::TruthImage;
use crate::walk::label;

/// How much to trust a frame's lidar truth (step 9).
#[derive(Debug, Clone, PartialEq, Serialize, Default)]
pub struct Quality {
    pub lidar_road_pixels: usize,
    pub lidar_non_road_pixels: usize,
    /// Rings walked in the reference scan.
    pub rings_used: usize,
    pub scans_accumulated: usize,
    /// Fraction of the image's lower half (in 16 px cells) that holds a lidar label.
    pub lower_half_coverage: f64,
    pub pose_source: Option<PoseSource>,
    pub deskewed: bool,
    /// Largest time between odometry samples over the accumulated span (s).
    pub largest_pose_gap_s: Option<f64>,
    /// Time between the image and its reference scan (s).
    pub scan_offset_s: f64,
    /// Labelled points dropped by the occlusion test.
    pub occluded_points: usize,
    /// Where the reference scan's walk was seeded from.
    pub path_source: Option<crate::scan::PathSource>,
    /// Where "forward" came from.
    pub forward_source: Option<crate::scan::ForwardSource>,
    /// The reference scan's ego-lane check ([`crate::scan::ego_lane`]).
    pub ego_lane_coverage: Option<f64>,
    /// How far the lidar moved between the image and the farthest accumulated scan (m): near
    /// zero, the accumulated scans saw the same ground as the reference scan.
    pub accumulated_travel_m: f64,
}

/// The calibration a frame is projected with.
#[derive(Debug, Clone)]
pub struct FrameCalibration {
    pub camera: CameraModel,
    /// Maps lidar-frame points into the camera's optical frame.
    pub camera_from_lidar: Isometry3<f64>,
}

/// Switches for the refinements, so tests can show what each one is worth.
#[derive(Debug, Clone, Copy)]
pub struct Build<'a> {
    pub params: &'a Params,
    pub calibration: &'a FrameCalibration,
    /// Pose of the lidar in the odometry frame at the image's time; `None` scores the frame
    /// from its reference scan alone.
    pub odom_from_lidar_at_frame: Option<Isometry3<f64>>,
}

/// What the lidar says about one point of a frame's truth (the walk's label, with the curb
/// told apart from the rest of the non-road).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointClass {
    /// Walked: road.
    Road,
    /// Non-road beyond a walk that stopped at a height step: the curb and the sidewalk.
    Curb,
    /// Other non-road (beyond a bend: cars, walls, vegetation).
    NotRoad,
    /// Not walked, or removed as an outlier.
    Unknown,
}

impl PointClass {
    fn of(scan: &ProcessedScan, i: usize) -> Self {
        match scan.labels[i] {
            label::ROAD => Self::Road,
            label::NOT_ROAD if scan.beyond_curb.binary_search(&(i as u32)).is_ok() => Self::Curb,
            label::NOT_ROAD => Self::NotRoad,
            _ => Self::Unknown,
        }
    }
}

/// Labelled points, as parallel columns.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelledPoints {
    /// Metres, in the frame the owner names.
    pub xyz: Vec<[f32; 3]>,
    /// The cloud's intensity (0 when the scan did not keep it).
    pub intensity: Vec<f32>,
    pub class: Vec<PointClass>,
}

impl LabelledPoints {
    fn push(&mut self, xyz: [f32; 3], intensity: f32, class: PointClass) {
        self.xyz.push(xyz);
        self.intensity.push(intensity);
        self.class.push(class);
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    /// True without points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.xyz.is_empty()
    }
}

/// The points a frame's truth image was drawn from, for export.
#[derive(Debug, Clone, PartialEq)]
pub struct FramePoints {
    /// Every labelled point of the accumulated scans that was drawn into the truth image (in
    /// view, the first of its voxel, not occluded), in the camera's optical frame at the image's
    /// time (x right, y down, z forward).
    pub camera: LabelledPoints,
    /// The reference scan alone, in the lidar frame at the scan's stamp (deskewed and cleaned
    /// as the walk saw it): every point of the recorded cloud, in its order, so per-point
    /// ground truth lines up by index.
    pub reference: LabelledPoints,
    /// The reference scan's stamp.
    pub reference_stamp: Stamp,
}

impl Default for FramePoints {
    fn default() -> Self {
        Self {
            camera: LabelledPoints::default(),
            reference: LabelledPoints::default(),
            reference_stamp: Stamp(0),
        }
    }
}

/// Steps 5–7: the truth image of one frame from the scans around it. `scans` are in time
/// order and `reference` indexes the one nearest the image.
#[must_use]
pub fn truth_image(
    build: &Build<'_>,
    scans: &[&ProcessedScan],
    reference: usize,
    stamp: Stamp,
) -> (TruthImage, Quality) {
    truth_image_with_points(build, scans, reference, stamp, None)
}

/// [`truth_image`], also filling `points` (when given) with the labelled points it was drawn
/// from and the reference scan: the same labels, a second output.
#[must_use]
pub fn truth_image_with_points(
    build: &Build<'_>,
    scans: &[&ProcessedScan],
    reference: usize,
    stamp: Stamp,
    mut points: Option<&mut FramePoints>,
) -> (TruthImage, Quality) {
    let params = build.params;
    let cam = &build.calibration.camera;
    let camera_from_lidar = build.calibration.camera_from_lidar;
    let mut quality = Quality::default();
    let Some(ref_scan) = scans.get(reference) else {
        return (TruthImage::new(cam.width, cam.height), quality);
    };
    quality.rings_used = ref_scan.walk.rings_walked;
    quality.deskewed = ref_scan.deskewed;
    quality.path_source = Some(ref_scan.path_source);
    quality.forward_source = Some(ref_scan.forward_source);
    quality.ego_lane_coverage = ref_scan.ego_lane_coverage;
    quality.scan_offset_s = stamp.seconds_since(ref_scan.stamp).abs();
    if let Some(out) = points.as_deref_mut() {
        out.reference_stamp = ref_scan.stamp;
        for (i, p) in ref_scan.points.iter().enumerate() {
            let intensity = ref_scan.intensities.get(i).copied().unwrap_or(0.0);
            out.reference
                .push(*p, intensity, PointClass::of(ref_scan, i));
        }
    }

    // Which scans, nearest in time first (a voxel keeps the label seen nearest the frame).
    let frame_from_odom = build.odom_from_lidar_at_frame.map(|p| p.inverse());
    let mut order: Vec<(usize, Isometry3<f64>)> = Vec::new();
    let lo = reference.saturating_sub(params.accumulate.past_scans);
    let hi = (reference + params.accumulate.future_scans).min(scans.len().saturating_sub(1));
    for (j, scan) in scans.iter().enumerate().take(hi + 1).skip(lo) {
        let moved = match (frame_from_odom, scan.odom_from_lidar) {
            (Some(f), Some(s)) => f * s,
            // Without poses only the reference scan can be used, as it is.
            _ if j == reference => Isometry3::identity(),
            _ => continue,
        };
        order.push((j, moved));
    }
    order.sort_by_key(|(j, _)| j.abs_diff(reference));
    quality.scans_accumulated = order.len();
    quality.accumulated_travel_m = order
        .iter()
        .map(|(_, moved)| moved.translation.vector.norm())
        .fold(0.0, f64::max);

    let ref_moved = order.first().map_or(Isometry3::identity(), |o| o.1);
    let depth = params
        .project
        .occlusion
        .then(|| DepthBuffer::from_scan(ref_scan, &(camera_from_lidar * ref_moved), cam, params));

    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut truth = TruthImage::new(cam.width, cam.height);
    let mut nearest = vec![f32::INFINITY; w * h];
    let voxel = params.accumulate.voxel_m;
    let inv_voxel = if voxel > 0.0 { 1.0 / voxel as f32 } else { 0.0 };
    let mut seen: HashSet<u64, BuildHasherDefault<Fx>> =
        HashSet::with_capacity_and_hasher(1 << 16, BuildHasherDefault::default());
    // A cheap test against the pinhole frustum (with room for distortion) before the full
    // projection: most accumulated points lie outside the camera's view.
    let (hfov, vfov) = cam.fov_deg();
    let tan_h = ((hfov / 2.0).min(85.0).to_radians().tan() * 1.3) as f32;
    let tan_v = ((vfov / 2.0).min(85.0).to_radians().tan() * 1.3) as f32;
    let min_depth = params.project.min_depth_m as f32;
    for (j, moved) in &order {
        let scan = scans[*j];
        let to_camera: Isometry3<f32> = nalgebra::convert(camera_from_lidar * moved);
        for &i in &scan.walked {
            let i = i as usize;
            let (p, l) = (scan.points[i], scan.labels[i]);
            let pc = to_camera * Point3::new(p[0], p[1], p[2]);
            if pc.z < min_depth || pc.x.abs() > pc.z * tan_h || pc.y.abs() > pc.z * tan_v {
                continue;
            }
            let Some((u, v)) = cam.project([f64::from(pc.x), f64::from(pc.y), f64::from(pc.z)])
            else {
                continue;
            };
            // Voxels in the camera frame: it moves with the reference frame, so the grid is
            // as fixed as the scene for this frame.
            if voxel > 0.0
                && !seen.insert(voxel_key(
                    pc.x * inv_voxel,
                    pc.y * inv_voxel,
                    pc.z * inv_voxel,
                ))
            {
                continue;
            }
            if let Some(d) = &depth
                && d.hides(u, v, pc.z, params)
            {
                quality.occluded_points += 1;
                continue;
            }
            if let Some(out) = points.as_deref_mut() {
                let intensity = scan.intensities.get(i).copied().unwrap_or(0.0);
                out.camera
                    .push([pc.x, pc.y, pc.z], intensity, PointClass::of(scan, i));
            }
            let k = v as usize * w + u as usize;
            if pc.z < nearest[k] {
                nearest[k] = pc.z;
                truth.data[k] = if l == label::ROAD {
                    TruthImage::ROAD
                } else {
                    TruthImage::NOT_ROAD
                };
            }
        }
    }
    quality.lidar_road_pixels = truth.count(TruthImage::ROAD);
    quality.lidar_non_road_pixels = truth.count(TruthImage::NOT_ROAD);
    quality.lower_half_coverage = lower_half_coverage(&truth);
    (truth, quality)
}

/// Nearest occluding surface per cell of the image, from the reference scan's points that
/// stand above the road (cars, pillars, walls). Ground points are left out: on the ground two
/// depths never share a pixel, but a coarse buffer would make the near road hide the far road.
struct DepthBuffer {
    cell: u32,
    cols: u32,
    rows: u32,
    depth: Vec<f32>,
}

impl DepthBuffer {
    fn from_scan(
        scan: &ProcessedScan,
        camera_from_scan: &Isometry3<f64>,
        cam: &CameraModel,
        params: &Params,
    ) -> Self {
        let cell = params.project.depth_cell_px;
        let cols = cam.width.div_ceil(cell);
        let rows = cam.height.div_ceil(cell);
        let mut depth = vec![f32::INFINITY; (cols * rows) as usize];
        let to_camera: Isometry3<f32> = nalgebra::convert(*camera_from_scan);
        let min_height = params.project.occluder_height_m;
        let size = params.project.occluder_size_m;
        let steps = params.project.occluder_size_steps;
        for (p, &l) in scan.points.iter().zip(&scan.labels) {
            if l == label::REMOVED || l == label::ROAD {
                continue;
            }
            // Without a road plane (nothing walked) every point may occlude.
            let height = scan.height_above_road(*p);
            if height.is_some_and(|h| h < min_height) {
                continue;
            }
            let pc = to_camera * Point3::new(p[0], p[1], p[2]);
            if pc.z <= 0.1 {
                continue;
            }
            let Some((u, v)) = cam.project_f([f64::from(pc.x), f64::from(pc.y), f64::from(pc.z)])
            else {
                continue;
            };
            // A return stands for a patch about `size` across: its footprint in cells.
            let range = f64::from(p[0])
                .hypot(f64::from(p[1]))
                .hypot(f64::from(p[2]));
            let size = size.min(steps * scan.angular_step_rad * range);
            let radius_px = cam.fx() * size / f64::from(pc.z);
            let r = (radius_px / f64::from(cell)).ceil().clamp(0.0, 16.0) as i64;
            let (cu, cv) = (
                (u / f64::from(cell)).floor() as i64,
                (v / f64::from(cell)).floor() as i64,
            );
            // Cars, pillars and walls stand on the road: a low return also hides what is
            // behind the strip between it and the ground, which no ring may have hit.
            let foot_v = height
                .filter(|&h| h <= params.project.occluder_foot_max_m)
                .and_then(|h| {
                    let foot = to_camera * Point3::new(p[0], p[1], p[2] - h as f32);
                    cam.project_f([f64::from(foot.x), f64::from(foot.y), f64::from(foot.z)])
                })
                .map_or(cv, |(_, fv)| {
                    ((fv / f64::from(cell)).floor() as i64).max(cv)
                });
            let (x0, x1) = ((cu - r).max(0), (cu + r).min(i64::from(cols) - 1));
            if x0 > x1 {
                continue;
            }
            for y in (cv - r).max(0)..=(foot_v + r).min(i64::from(rows) - 1) {
                let row = (y * i64::from(cols)) as usize;
                // Branch-free: whether a point is nearer than a cell's surface is a coin toss
                // the branch predictor loses.
                for d in &mut depth[row + x0 as usize..=row + x1 as usize] {
                    *d = d.min(pc.z);
                }
            }
        }
        Self {
            cell,
            cols,
            rows,
            depth,
        }
    }

    fn hides(&self, u: u32, v: u32, z: f32, params: &Params) -> bool {
        let (x, y) = (u / self.cell, v / self.cell);
        if x >= self.cols || y >= self.rows {
            return false;
        }
        let d = self.depth[(y * self.cols + x) as usize];
        let margin = params.project.occlusion_margin_m as f32
            + params.project.occlusion_margin_rel as f32 * z;
        d + margin < z
    }
}

fn lower_half_coverage(truth: &TruthImage) -> f64 {
    const CELL: usize = 16;
    let (w, h) = (truth.width as usize, truth.height as usize);
    let top = h / 2;
    let cols = w.div_ceil(CELL);
    let rows = (h - top).div_ceil(CELL);
    if cols * rows == 0 {
        return 0.0;
    }
    let mut hit = vec![false; cols * rows];
    for v in top..h {
        let row = &truth.data[v * w..(v + 1) * w];
        let cells = &mut hit[(v - top) / CELL * cols..][..cols];
        for (hit, pixels) in cells.iter_mut().zip(row.chunks(CELL)) {
            // A cell once hit needs no more looking at.
            if !*hit {
                *hit = pixels.iter().any(|&b| b != TruthImage::UNKNOWN);
            }
        }
    }
    hit.iter().filter(|&&b| b).count() as f64 / hit.len() as f64
}

fn voxel_key(x: f32, y: f32, z: f32) -> u64 {
    // 21 bits per axis: ±52 km at 5 cm, far beyond any lidar's range.
    let q = |v: f32| (v.floor() as i64 & 0x1F_FFFF) as u64;
    q(x) | q(y) << 21 | q(z) << 42
}

/// A multiply-rotate hasher for voxel keys (the default SipHash costs more than the rest of the
/// accumulation).
#[derive(Default)]
struct Fx(u64);

impl Hasher for Fx {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
}
