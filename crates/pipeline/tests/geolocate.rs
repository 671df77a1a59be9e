//! Geolocation (SPEC §4 step 11) on a synthetic drive with exact truth: 1 Hz GNSS, 50 Hz
//! odometry in a frame rotated 37° and offset from ENU, with 0.5 % scale error and yaw drift.

#[path = "../../../tests/support/skip.rs"]
mod skip;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use roadtruth_pipeline::geolocate::{
    GeolocateParams, Geolocator, Located, PositionSource, TangentPlane,
};
use roadtruth_types::{FixStatus, GnssFix, Stamp};

const T0_S: i64 = 1_700_000_000;
const SPEED_M_S: f64 = 10.0;
const DRIVE_S: f64 = 120.0;
/// No fixes strictly between these times.
const OUTAGE_S: (f64, f64) = (40.0, 60.0);
const ODOM_ROTATION_DEG: f64 = 37.0;
const ODOM_SCALE_ERROR: f64 = 0.005;
const ODOM_YAW_DRIFT_DEG_S: f64 = 0.005;

fn origin() -> TangentPlane {
    TangentPlane::new(-33.888, 151.187, 40.0)
}

fn stamp(t_s: f64) -> Stamp {
    Stamp::from_ns(T0_S * 1_000_000_000 + (t_s * 1e9).round() as i64)
}

/// Truth: ENU position and yaw (radians from east, counter-clockwise) at `t_s`: straight, a
/// left turn of radius 83 m, straight, a right turn of radius 100 m, straight.
fn truth(t_s: f64) -> (Vector3<f64>, f64) {
    let segments = [
        (0.0, 30.0, 0.0_f64),
        (30.0, 50.0, 0.12),
        (50.0, 70.0, 0.0),
        (70.0, 85.0, -0.1),
        (85.0, f64::INFINITY, 0.0),
    ];
    let (mut x, mut y, mut yaw) = (-300.0, 50.0, 20_f64.to_radians());
    for (start, end, omega) in segments {
        let dt = (t_s.min(end) - start).max(0.0);
        if omega.abs() < 1e-12 {
            x += SPEED_M_S * dt * yaw.cos();
            y += SPEED_M_S * dt * yaw.sin();
        } else {
            let r = SPEED_M_S / omega;
            x += r * ((yaw + omega * dt).sin() - yaw.sin());
            y += r * (-(yaw + omega * dt).cos() + yaw.cos());
            yaw += omega * dt;
        }
        if t_s < end {
            break;
        }
    }
    (Vector3::new(x, y, 5.0 + 0.02 * t_s), yaw)
}

fn heading_deg(yaw: f64) -> f64 {
    (90.0 - yaw.to_degrees()).rem_euclid(360.0)
}

fn fix_at(t_s: f64, status: FixStatus) -> GnssFix {
    let (lat, lon, alt) = origin().to_geodetic(&truth(t_s).0);
    GnssFix {
        stamp: stamp(t_s),
        frame_id: "gps".into(),
        status,
        latitude_deg: lat,
        longitude_deg: lon,
        altitude_m: alt,
        position_covariance: [0.0; 9],
        covariance_type: 0,
    }
}

/// The odometry's pose track at 50 Hz: truth displacements scaled and rotated by a drifting
/// yaw, in a frame rotated 37° from ENU and offset.
fn odometry() -> Vec<(Stamp, Isometry3<f64>)> {
    let frame = UnitQuaternion::from_euler_angles(0.0, 0.0, -ODOM_ROTATION_DEG.to_radians());
    let offset = Vector3::new(12.0, -4.0, 1.0);
    let drift = |t: f64| (ODOM_YAW_DRIFT_DEG_S * t).to_radians();
    let mut o = Vector3::zeros();
    let mut out = Vec::new();
    let steps = (DRIVE_S * 50.0) as usize;
    for k in 0..=steps {
        let t = k as f64 / 50.0;
        if k > 0 {
            let prev = (k - 1) as f64 / 50.0;
            let step = truth(t).0 - truth(prev).0;
            let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, drift(t - 0.01));
            o += turn * step * (1.0 + ODOM_SCALE_ERROR);
        }
        let yaw = truth(t).1 + drift(t);
        let pose = Isometry3::from_parts(
            Translation3::from(frame * o + offset),
            frame * UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        );
        out.push((stamp(t), pose));
    }
    out
}

fn in_outage(t_s: f64) -> bool {
    t_s > OUTAGE_S.0 && t_s < OUTAGE_S.1
}

/// Fixes at 1 Hz except inside the outage, interleaved with the odometry in time order.
fn geolocator(params: GeolocateParams, with_odometry: bool) -> Geolocator {
    let mut g = Geolocator::new(params);
    let odom = odometry();
    for (k, (t, pose)) in odom.iter().enumerate() {
        if k % 50 == 0 {
            let t_s = k as f64 / 50.0;
            if !in_outage(t_s) {
                g.push_fix(&fix_at(t_s, FixStatus::Fix));
            }
        }
        if with_odometry {
            g.push_odometry_sample(*t, pose);
        }
    }
    g
}

/// Horizontal error (m) and heading error (degrees) of a result against the truth.
fn errors(l: &Located, t_s: f64) -> (f64, Option<f64>) {
    let (p, yaw) = truth(t_s);
    let got = origin().to_enu(l.latitude_deg, l.longitude_deg, l.altitude_m);
    let heading = l.heading_deg.map(|h| {
        let d = (h - heading_deg(yaw)).rem_euclid(360.0);
        d.min(360.0 - d)
    });
    ((got - p).xy().norm(), heading)
}

/// Frame times at 10 Hz, off the fix times.
fn frame_times() -> impl Iterator<Item = f64> {
    (0..1200).map(|k| k as f64 * 0.1 + 0.033)
}

#[test]
fn gnss_interpolation_follows_a_curved_drive_to_5_cm_with_heading_within_1_degree() {
    let g = geolocator(GeolocateParams::default(), true);
    let (mut worst, mut worst_heading, mut n) = (0.0_f64, 0.0_f64, 0);
    for t in frame_times().filter(|&t| !(OUTAGE_S.0..=OUTAGE_S.1).contains(&t)) {
        let l = g.locate(stamp(t));
        assert_eq!(l.source, PositionSource::Gnss, "at {t}");
        let (e, h) = errors(&l, t);
        worst = worst.max(e);
        worst_heading = worst_heading.max(h.expect("heading from odometry"));
        n += 1;
    }
    assert!(n > 900);
    assert!(worst < 0.05, "worst horizontal error {worst:.4} m");
    assert!(
        worst_heading < 1.0,
        "worst heading error {worst_heading:.3}°"
    );
    // Altitude follows too.
    let l = g.locate(stamp(20.5));
    let (lat, lon, alt) = l.position().expect("located");
    assert!((origin().to_enu(lat, lon, alt).z - truth(20.5).0.z).abs() < 0.05);
}

#[test]
fn a_20_s_outage_is_dead_reckoned_to_within_1_m() {
    let g = geolocator(GeolocateParams::default(), true);
    let (mut worst, mut worst_heading, mut n) = (0.0_f64, 0.0_f64, 0);
    for t in frame_times().filter(|&t| in_outage(t)) {
        let l = g.locate(stamp(t));
        assert_eq!(l.source, PositionSource::DeadReckoning, "at {t}");
        let (e, h) = errors(&l, t);
        worst = worst.max(e);
        worst_heading = worst_heading.max(h.expect("heading from odometry"));
        n += 1;
    }
    assert_eq!(n, 200);
    assert!(worst < 1.0, "worst dead-reckoning error {worst:.3} m");
    assert!(
        worst_heading < 1.0,
        "worst heading error {worst_heading:.3}°"
    );
}

#[test]
fn before_the_fix_after_an_outage_arrives_it_is_dead_reckoned_forward() {
    // Everything up to 59.9 s pushed: the outage's end is not known yet.
    let mut g = Geolocator::new(GeolocateParams::default());
    for (k, (t, pose)) in odometry().iter().enumerate().take(59 * 50 + 46) {
        if k % 50 == 0 && !in_outage(k as f64 / 50.0) {
            g.push_fix(&fix_at(k as f64 / 50.0, FixStatus::Fix));
        }
        g.push_odometry_sample(*t, pose);
    }
    let l = g.locate(stamp(59.8));
    assert_eq!(l.source, PositionSource::DeadReckoning);
    // 198 m driven on odometry alone with 0.5 % scale error: about a metre.
    let (e, _) = errors(&l, 59.8);
    assert!(e < 2.0, "forward-only error after 19.8 s: {e:.3} m");
    // Past the end of the odometry there is nothing to reckon with.
    assert_eq!(g.locate(stamp(65.0)).source, PositionSource::None);
}

#[test]
fn nofix_fixes_are_ignored() {
    let clean = geolocator(GeolocateParams::default(), true);
    let mut noisy = geolocator(GeolocateParams::default(), true);
    for k in 0..120 {
        let mut junk = fix_at(f64::from(k) + 0.5, FixStatus::NoFix);
        junk.latitude_deg = 0.0;
        junk.longitude_deg = 0.0;
        noisy.push_fix(&junk);
        let mut unknown = fix_at(f64::from(k) + 0.25, FixStatus::Unknown(7));
        unknown.longitude_deg = 10.0;
        noisy.push_fix(&unknown);
        let mut nan = fix_at(f64::from(k) + 0.75, FixStatus::Fix);
        nan.latitude_deg = f64::NAN;
        noisy.push_fix(&nan);
    }
    assert_eq!(noisy.retained(), clean.retained());
    for t in frame_times().step_by(7) {
        assert_eq!(noisy.locate(stamp(t)), clean.locate(stamp(t)), "at {t}");
    }
}

#[test]
fn without_any_fix_there_is_no_position() {
    let mut g = Geolocator::new(GeolocateParams::default());
    for (t, pose) in odometry().iter().take(500) {
        g.push_odometry_sample(*t, pose);
    }
    g.push_fix(&fix_at(3.0, FixStatus::NoFix));
    let l = g.locate(stamp(5.0));
    assert_eq!(l.source, PositionSource::None);
    assert_eq!(l.position(), None);
    assert!(l.latitude_deg.is_nan());
    assert_eq!(l.heading_deg, None);
}

#[test]
fn an_outage_longer_than_the_dead_reckoning_limit_has_no_position_in_its_middle() {
    let params = GeolocateParams {
        max_dead_reckoning_s: 5.0,
        ..GeolocateParams::default()
    };
    let g = geolocator(params, true);
    assert_eq!(g.locate(stamp(43.0)).source, PositionSource::DeadReckoning);
    assert_eq!(g.locate(stamp(50.0)).source, PositionSource::None);
    assert_eq!(g.locate(stamp(57.0)).source, PositionSource::DeadReckoning);
}

#[test]
fn without_odometry_fixes_are_interpolated_linearly_and_heading_comes_from_the_track() {
    let g = geolocator(GeolocateParams::default(), false);
    // On the first straight the chord is the path.
    let l = g.locate(stamp(12.4));
    assert_eq!(l.source, PositionSource::Gnss);
    let (e, h) = errors(&l, 12.4);
    assert!(e < 0.01, "{e}");
    assert!(h.expect("track heading") < 0.01, "{h:?}");
    // On the turn the 1 Hz chord cuts inside by about L²/8R = 0.15 m.
    let (e, _) = errors(&g.locate(stamp(35.5)), 35.5);
    assert!(e > 0.1 && e < 0.2, "{e}");
    assert_eq!(g.locate(stamp(50.0)).source, PositionSource::None);
}

#[test]
fn memory_stays_bounded_over_an_hour_with_or_without_pruning() {
    let params = GeolocateParams::default();
    let mut pruned = Geolocator::new(params.clone());
    let mut unpruned = Geolocator::new(params.clone());
    let pose = Isometry3::identity();
    let mut most = (0, 0);
    for k in 0..36_000 {
        let t = stamp(f64::from(k) * 0.1);
        for g in [&mut pruned, &mut unpruned] {
            if k % 10 == 0 {
                let mut f = fix_at(0.0, FixStatus::Fix);
                f.stamp = t;
                g.push_fix(&f);
            }
            g.push_odometry_sample(t, &pose);
        }
        pruned.prune_before(stamp(f64::from(k) * 0.1 - 1.0));
        let r = unpruned.retained();
        most = (most.0.max(r.0), most.1.max(r.1));
    }
    let reach = params.max_dead_reckoning_s + params.alignment_window_s + 1.0;
    let (fixes, odom) = pruned.retained();
    assert!(fixes as f64 <= reach + 1.0, "{fixes}");
    assert!(odom as f64 <= reach * 10.0 + 1.0, "{odom}");
    let history = params.max_history_s + reach;
    assert!(most.0 as f64 <= history + 1.0, "{most:?}");
    assert!(most.1 as f64 <= history * 10.0 + 1.0, "{most:?}");
}

#[test]
fn params_and_sources_serialise_as_documented() {
    #[derive(serde::Serialize)]
    struct Row {
        a: PositionSource,
        b: PositionSource,
        c: PositionSource,
    }
    let p = GeolocateParams::default();
    let text = toml::to_string(&p).expect("serialisable");
    assert_eq!(toml::from_str::<GeolocateParams>(&text).expect("parses"), p);
    let e = toml::from_str::<GeolocateParams>("max_gap = 1.0").expect_err("unknown field");
    assert!(e.to_string().contains("unknown field `max_gap`"), "{e}");

    let row = Row {
        a: PositionSource::Gnss,
        b: PositionSource::DeadReckoning,
        c: PositionSource::None,
    };
    let text = toml::to_string(&row).expect("serialisable");
    assert_eq!(text, "a = \"gnss\"\nb = \"dead_reckoning\"\nc = \"none\"\n");
}

fn shared_data() -> Option<std::path::PathBuf> {
    let dir = std::env::var_os("ROADTRUTH_SHARED_DATA").map_or_else(
        || std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"),
        std::path::PathBuf::from,
    );
    dir.join("README.md").is_file().then_some(dir)
}

/// The KITTI raw excerpt read through `roadtruth-recording`: `/kitti/oxts/gps/fix` and the
/// devkit's `/odom` (relative to frame 0's pose, so rotated about 90° from ENU: the car drives
/// south), 9 frames at 10 Hz over 2 m.
#[test]
fn the_real_kitti_oxts_track_is_reproduced_through_a_held_out_fix() {
    use roadtruth_recording::{Payload, Recording};
    let Some(data) = shared_data() else {
        skip::skip_or_fail("../shared/data not found (set ROADTRUTH_SHARED_DATA)");
        return;
    };
    let drive = data.join("kitti/raw/2011_09_26_drive_0052_sync");
    let rec = Recording::open(&drive).expect("the KITTI drive opens");
    let select = rec.select(&["/kitti/oxts/gps/fix", "/odom"]);
    let (mut fixes, mut odometry) = (Vec::new(), Vec::new());
    for m in rec.messages(&select) {
        match m.expect("decodes").payload {
            Payload::Gnss(f) => fixes.push(f),
            Payload::Odometry(o) => odometry.push((o.stamp, o.pose)),
            other => panic!("unexpected {other:?}"),
        }
    }
    assert_eq!((fixes.len(), odometry.len()), (9, 9));
    // Heading truth: the oxts yaw (field 6, radians from east, counter-clockwise).
    let yaw: Vec<f64> = (0..9)
        .map(|i| {
            let text = std::fs::read_to_string(drive.join(format!("oxts/data/{i:010}.txt")))
                .expect("oxts packet");
            text.split_whitespace()
                .nth(5)
                .and_then(|s| s.parse().ok())
                .expect("a yaw field")
        })
        .collect();

    // Fix 4 held out; 0.2 s around it counts as an outage, bridged by the odometry, with
    // each side's alignment fitted over its 4 fixes.
    let params = GeolocateParams {
        max_interpolation_gap_s: 0.15,
        min_fixes_for_alignment: 4,
        min_alignment_spread_m: 0.2,
        ..GeolocateParams::default()
    };
    let mut g = Geolocator::new(params);
    for (i, (f, (t, pose))) in fixes.iter().zip(&odometry).enumerate() {
        if i != 4 {
            g.push_fix(f);
        }
        g.push_odometry_sample(*t, pose);
    }
    let held_out = &fixes[4];
    let l = g.locate(held_out.stamp);
    assert_eq!(l.source, PositionSource::DeadReckoning);
    let plane = TangentPlane::new(held_out.latitude_deg, held_out.longitude_deg, 0.0);
    let e = plane
        .to_enu(l.latitude_deg, l.longitude_deg, 0.0)
        .xy()
        .norm();
    assert!(e < 0.02, "held-out fix missed by {e:.4} m");
    for (i, f) in fixes.iter().enumerate() {
        let h = g
            .locate(f.stamp)
            .heading_deg
            .expect("heading from odometry");
        let d = (h - heading_deg(yaw[i])).rem_euclid(360.0);
        assert!(
            d.min(360.0 - d) < 0.2,
            "frame {i}: {h:.3}° vs oxts yaw {:.4}",
            yaw[i]
        );
    }

    // With the defaults 2 m of track is too short to align, so heading comes from the fixes.
    let mut g = Geolocator::new(GeolocateParams::default());
    for (f, (t, pose)) in fixes.iter().zip(&odometry) {
        g.push_fix(f);
        g.push_odometry_sample(*t, pose);
    }
    let mid = Stamp::from_ns(i64::midpoint(fixes[2].stamp.ns(), fixes[3].stamp.ns()));
    let l = g.locate(mid);
    assert_eq!(l.source, PositionSource::Gnss);
    let track = l.heading_deg.expect("heading from the GNSS track");
    let d = (track - heading_deg(f64::midpoint(yaw[2], yaw[3]))).rem_euclid(360.0);
    // Course over ground, not body yaw: here they differ by 0.9°.
    assert!(d.min(360.0 - d) < 1.5, "track heading {track:.3}°");
}
