//! Raw VLP-16 packets against tier4/nebula's decoded reference cloud.
#![allow(clippy::print_stderr)] // the largest differences are printed for the team's report

mod common;

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use roadtruth_recording::Encoding;
use roadtruth_recording::msg::wire::{Cdr, Wire};
use roadtruth_recording::msg::{self, DecodeError, DecodeOptions};
use roadtruth_recording::stream::Payload;
use roadtruth_recording::velodyne::Calibration;
use roadtruth_recording::velodyne::vlp16::{
    self, DualAzimuth, PACKET_BYTES, Vlp16Options, Vlp16Return,
};
use roadtruth_types::Stamp;

const BAG: &str = "thirdparty/nebula_vlp16/1673400471837873222/1673400471837873222_0.db3";
const PCD: &str = "thirdparty/nebula_vlp16/1673400472138016708.pcd";
const YAML: &str = "thirdparty/nebula_vlp16/VLP16.yaml";

/// The four `VelodyneScan` payloads, in log-time order.
fn scans(db: &Path) -> Vec<Vec<u8>> {
    let conn =
        rusqlite::Connection::open_with_flags(db, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .expect("open db3");
    let mut stmt = conn
        .prepare("SELECT data FROM messages ORDER BY timestamp")
        .expect("query");
    stmt.query_map([], |r| r.get::<_, Vec<u8>>(0))
        .expect("rows")
        .collect::<Result<_, _>>()
        .expect("blobs")
}

/// (packet stamp, packet bytes) of one CDR `VelodyneScan`, read with the crate's own wire reader.
fn packets(payload: &[u8]) -> Vec<(Stamp, &[u8])> {
    let mut w = Cdr::new(payload).expect("CDR");
    let header = w.header().expect("header");
    assert_eq!(header.frame_id, "velodyne");
    let n = w.seq_len("packets", 8 + PACKET_BYTES).expect("count");
    (0..n)
        .map(|_| {
            let stamp = w.time("stamp").expect("stamp");
            (stamp, w.bytes("data", PACKET_BYTES).expect("data"))
        })
        .collect()
}

/// One point of nebula's PCD (`PointXYZIRCAEDT`).
#[derive(Debug, Clone, Copy)]
struct NebulaPoint {
    xyz: [f32; 3],
    intensity: u8,
    channel: u16,
    azimuth_rad: f32,
    distance_m: f32,
    time_stamp_ns: u32,
}

fn read_pcd(path: &Path) -> Vec<NebulaPoint> {
    let raw = std::fs::read(path).expect("read pcd");
    let marker = b"DATA binary\n";
    let start = raw
        .windows(marker.len())
        .position(|w| w == marker)
        .expect("binary PCD")
        + marker.len();
    let header = std::str::from_utf8(&raw[..start]).expect("ASCII header");
    let line = |key: &str| {
        header
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .map(str::trim)
            .expect("header line")
    };
    assert_eq!(
        line("FIELDS"),
        "x y z intensity return_type channel azimuth elevation distance time_stamp"
    );
    assert_eq!(line("SIZE"), "4 4 4 1 1 2 4 4 4 4");
    let n: usize = line("POINTS").parse().expect("count");
    let body = &raw[start..];
    // PCL writes the padded struct: 32 bytes per point.
    assert_eq!(body.len(), n * 32);
    let f32_at = |p: &[u8], o: usize| f32::from_le_bytes(p[o..o + 4].try_into().expect("4"));
    body.chunks_exact(32)
        .map(|p| NebulaPoint {
            xyz: [f32_at(p, 0), f32_at(p, 4), f32_at(p, 8)],
            intensity: p[12],
            channel: u16::from_le_bytes([p[14], p[15]]),
            azimuth_rad: f32_at(p, 16),
            distance_m: f32_at(p, 24),
            time_stamp_ns: u32::from_le_bytes(p[28..32].try_into().expect("4")),
        })
        .collect()
}

/// nebula's settings of its VLP-16 decoder test; the azimuth window is what its output shows
/// (no point beyond 359.00°).
fn nebula_options() -> Vlp16Options {
    Vlp16Options {
        min_range_m: 0.3,
        max_range_m: 300.0,
        azimuth_window_deg: Some([0.0, 359.0]),
        dual_azimuth: DualAzimuth::Nebula,
    }
}

/// The rotation nebula publishes after the 4th message: it cuts scans where the block azimuth
/// wraps through 0° (scan phase 0), so it starts in the 3rd message's last packets.
fn nebula_scan(
    scans: &[Vec<u8>],
    calibration: &Calibration,
    options: &Vlp16Options,
) -> Vec<Vlp16Return> {
    let mut returns = Vec::new();
    for payload in &scans[2..4] {
        for (index, (_, data)) in packets(payload).iter().enumerate() {
            vlp16::decode_packet(data, index, calibration, options, &mut returns).expect("packet");
        }
    }
    let wraps: Vec<usize> = (1..returns.len())
        .filter(|&i| returns[i].block_azimuth_cdeg < returns[i - 1].block_azimuth_cdeg)
        .collect();
    assert_eq!(
        wraps.len(),
        2,
        "the 3rd and 4th messages cross 0° once each"
    );
    returns[wraps[0]..wraps[1]].to_vec()
}

/// Matches by (channel, azimuth in 0.01°, distance count, intensity) and returns the worst coordinate
/// difference (metres), the worst time difference (ns) and how many points matched.
fn compare(ours: &[Vlp16Return], nebula: &[NebulaPoint]) -> (f64, f64, usize) {
    let mut by_key: HashMap<(u16, i64, i64, u8), Vec<NebulaPoint>> = HashMap::new();
    for p in nebula {
        let az = (f64::from(p.azimuth_rad).to_degrees() * 100.0).round() as i64;
        let d = (f64::from(p.distance_m) / 0.002).round() as i64;
        by_key
            .entry((p.channel, az, d, p.intensity))
            .or_default()
            .push(*p);
    }
    let (mut worst_m, mut worst_ns, mut matched) = (0.0f64, 0.0f64, 0);
    for r in ours {
        let key = (
            r.ring,
            i64::from(r.azimuth_cdeg),
            (f64::from(r.distance_m) / 0.002).round() as i64,
            r.point.intensity as u8,
        );
        // nebula times the blocks of a dual pair one block apart; the manual (and we) give
        // both the pair's firing time.
        let nebula_convention_ns =
            (r.time_in_packet_s + f64::from(r.block - r.block / 2) * 110.592e-6) * 1e9;
        let time_error =
            |p: &NebulaPoint| (nebula_convention_ns - f64::from(p.time_stamp_ns)).abs();
        // Firings of a pair nebula does not interpolate can share every other key: the
        // closest in time is the same firing.
        let Some(candidates) = by_key.get_mut(&key) else {
            continue;
        };
        let Some(best) = (0..candidates.len())
            .min_by(|&a, &b| time_error(&candidates[a]).total_cmp(&time_error(&candidates[b])))
        else {
            continue;
        };
        let p = candidates.swap_remove(best);
        matched += 1;
        for (ours, theirs) in [r.point.x, r.point.y, r.point.z].iter().zip(p.xyz) {
            worst_m = worst_m.max(f64::from((ours - theirs).abs()));
        }
        worst_ns = worst_ns.max(time_error(&p));
    }
    (worst_m, worst_ns, matched)
}

#[test]
fn vlp16_packets_decode_to_nebulas_reference_cloud() {
    let (Some(db), Some(pcd), Some(yaml)) = (
        common::shared_path(BAG),
        common::shared_path(PCD),
        common::shared_path(YAML),
    ) else {
        return;
    };
    let calibration = Calibration::from_yaml_file(&yaml).expect("calibration");
    let scans = scans(&db);
    assert_eq!(scans.len(), 4);
    let nebula = read_pcd(&pcd);
    assert_eq!(nebula.len(), 14831);

    let ours = nebula_scan(&scans, &calibration, &nebula_options());
    let (worst_m, worst_ns, matched) = compare(&ours, &nebula);
    eprintln!(
        "nebula VLP-16 check: {} points (nebula {}), {matched} matched, largest coordinate \
         difference {worst_m:.3e} m, largest time difference {worst_ns:.0} ns",
        ours.len(),
        nebula.len()
    );
    assert_eq!(ours.len(), nebula.len());
    assert_eq!(matched, nebula.len());
    assert!(worst_m < 0.01, "largest coordinate difference {worst_m} m");
    // nebula's times are absolute-time differences in f64 (≈240 ns resolution at 1.67e9 s).
    assert!(worst_ns < 250.0, "largest time difference {worst_ns} ns");

    // The manual's geometry differs only in where the second return of a pair and the last
    // pair of each packet sit: the first returns of all other pairs coincide exactly.
    let manual = nebula_scan(
        &scans,
        &calibration,
        &Vlp16Options {
            dual_azimuth: DualAzimuth::Manual,
            ..nebula_options()
        },
    );
    let first_returns: Vec<Vlp16Return> = manual
        .iter()
        .filter(|r| !r.second_return && r.block < 10)
        .copied()
        .collect();
    let (worst_manual, _, matched_manual) = compare(&first_returns, &nebula);
    eprintln!(
        "manual geometry: {} points, first returns of blocks 0..10: {} of {} at nebula's \
         positions (largest difference {worst_manual:.3e} m)",
        manual.len(),
        matched_manual,
        first_returns.len()
    );
    assert_eq!(matched_manual, first_returns.len());
}

#[test]
fn a_velodyne_scan_message_decodes_through_the_dispatcher() {
    let (Some(db), Some(yaml)) = (common::shared_path(BAG), common::shared_path(YAML)) else {
        return;
    };
    let options = DecodeOptions {
        velodyne: Arc::new(Calibration::from_yaml_file(&yaml).expect("calibration")),
    };
    let scans = scans(&db);
    let payload = msg::decode(
        "velodyne_msgs/msg/VelodyneScan",
        Encoding::Cdr,
        "/velodyne_packets",
        &scans[3],
        &options,
    )
    .expect("decodes");
    let Payload::PointCloud(cloud) = payload else {
        panic!("a VelodyneScan decodes to a cloud");
    };
    assert_eq!(cloud.frame_id, "velodyne");
    assert_eq!(cloud.stamp, Stamp::from_sec_nsec(1_673_400_472, 38_354_158));
    assert_eq!(cloud.ring_count(), 16);
    let times = cloud.time_offset_s.as_ref().expect("times");
    assert_eq!(times.len(), cloud.len());
    // 150 packets of 1.33 ms each after the header stamp (the first packet's).
    let (lo, hi) = times
        .iter()
        .fold((f32::MAX, f32::MIN), |(lo, hi), &t| (lo.min(t), hi.max(t)));
    assert!(lo >= 0.0 && hi < 0.1, "time offsets span {lo}..{hi} s");
    // A full rotation in dual mode: about two points per firing that hit something.
    assert!(cloud.len() > 14_000, "{} points", cloud.len());
    // The 0.3 m minimum range.
    assert!(
        cloud
            .points
            .iter()
            .all(|p| (p.x * p.x + p.y * p.y + p.z * p.z).sqrt() >= 0.29)
    );
}

#[test]
fn a_1205_byte_packet_is_invalid_naming_its_index_and_size() {
    let packet = vec![0u8; 1205];
    let err = vlp16::decode_packet(
        &packet,
        7,
        &Calibration::vlp16(),
        &Vlp16Options::default(),
        &mut Vec::new(),
    )
    .expect_err("wrong size");
    let DecodeError::Invalid { what, .. } = &err else {
        panic!("{err:?}");
    };
    assert!(what.contains("packet 7 has 1205 bytes"), "{what}");
}

#[test]
fn nebulas_calibration_file_gives_the_factory_vlp16_angles() {
    let Some(yaml) = common::shared_path(YAML) else {
        return;
    };
    let c = Calibration::from_yaml_file(&yaml).expect("calibration");
    let factory = Calibration::vlp16();
    assert_eq!(c.lasers.len(), 16);
    assert!((c.distance_resolution_m - 0.002).abs() < 1e-12);
    for (a, b) in c.lasers.iter().zip(&factory.lasers) {
        assert!((a.vert_correction_rad - b.vert_correction_rad).abs() < 1e-12);
    }
    assert_eq!(
        (0..16).map(|l| c.ring(l)).collect::<Vec<_>>(),
        (0..16).map(|l| factory.ring(l)).collect::<Vec<_>>()
    );
}
