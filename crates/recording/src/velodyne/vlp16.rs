//! VLP-16 data packets (1206 bytes) into points.
//!
//! A packet holds 12 blocks of 100 bytes (flag `0xFFEE`, azimuth in 0.01°, 32 channels of a
//! 2 mm distance count and a reflectivity byte: two firing sequences of the 16 lasers), then a
//! `u32` timestamp (µs past the hour), the return mode (0x37 strongest, 0x38 last, 0x39 dual)
//! and the product id (0x22). Timing follows the VLP-16 manual (§9, "Precision azimuth
//! calculation" and the firing timing table): a firing sequence lasts 55.296 µs, lasers fire
//! 2.304 µs apart, and in dual-return mode a pair of blocks reports the same firings.

use roadtruth_types::{PointCloud, PointXyzi, Stamp};

use super::Calibration;
use crate::msg::DecodeError;

/// Bytes of one VLP-16 data packet.
pub const PACKET_BYTES: usize = 1206;
const BLOCKS: usize = 12;
const BLOCK_BYTES: usize = 100;
const LASERS: usize = 16;
const BLOCK_FLAG: [u8; 2] = [0xFF, 0xEE];
/// µs of one firing sequence (16 lasers plus recharge).
const FIRING_SEQUENCE_US: f64 = 55.296;
/// µs between two lasers of a sequence.
const LASER_US: f64 = 2.304;

/// Which returns a packet carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReturnMode {
    Strongest,
    Last,
    /// Blocks come in pairs (last, strongest) of the same firings.
    Dual,
}

/// How the second block of a dual-return pair (and the last pair of a packet) is placed in
/// azimuth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DualAzimuth {
    /// Both blocks of a pair share the first block's interpolated azimuths, and the last pair
    /// extrapolates with the previous pair's rotation (the VLP-16 manual).
    #[default]
    Manual,
    /// What tier4/nebula's VLP-16 decoder outputs (measured against its reference cloud): the
    /// second block of a pair takes the next pair's azimuth without interpolation, and the last
    /// pair of a packet is not interpolated at all.
    Nebula,
}

/// Filters and conventions of the packet decoder.
#[derive(Debug, Clone, PartialEq)]
pub struct Vlp16Options {
    /// Returns closer than this are dropped (metres).
    pub min_range_m: f64,
    /// Returns farther than this are dropped (metres).
    pub max_range_m: f64,
    /// Keep only firings whose azimuth (degrees, clockwise seen from above, 0 = sensor x)
    /// lies in `[from, to]`; `from > to` wraps through 0°. A firing interpolated past 360° is
    /// judged by its unwrapped angle. `None` keeps every azimuth.
    pub azimuth_window_deg: Option<[f64; 2]>,
    pub dual_azimuth: DualAzimuth,
}

impl Default for Vlp16Options {
    /// nebula's range defaults (0.3–300 m), every azimuth, the manual's dual-return geometry.
    fn default() -> Self {
        Self {
            min_range_m: 0.3,
            max_range_m: 300.0,
            azimuth_window_deg: None,
            dual_azimuth: DualAzimuth::Manual,
        }
    }
}

/// One decoded return with the packet-level detail a cross-check needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vlp16Return {
    /// Position in the ROS sensor frame (x forward, y left, z up) and reflectivity.
    pub point: PointXyzi,
    /// 0 = lowest beam.
    pub ring: u16,
    pub laser_id: u8,
    /// Block 0..12 inside the packet.
    pub block: u8,
    /// Azimuth of the return, 0.01° (0..36000).
    pub azimuth_cdeg: u16,
    /// Raw azimuth of the block, 0.01°.
    pub block_azimuth_cdeg: u16,
    pub distance_m: f32,
    /// Firing time after the packet's first firing (seconds).
    pub time_in_packet_s: f64,
    /// The strongest return of a dual pair that differs from the last return.
    pub second_return: bool,
}

/// What a packet's trailer says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacketInfo {
    /// µs past the top of the hour of the first firing.
    pub timestamp_us: u32,
    pub mode: ReturnMode,
}

/// Decodes one packet (`index` only names it in errors), appending its returns to `out`.
pub fn decode_packet(
    packet: &[u8],
    index: usize,
    calibration: &Calibration,
    options: &Vlp16Options,
    out: &mut Vec<Vlp16Return>,
) -> Result<PacketInfo, DecodeError> {
    let invalid = |what: String| DecodeError::Invalid {
        field: "packets.data",
        what,
    };
    if packet.len() != PACKET_BYTES {
        return Err(invalid(format!(
            "packet {index} has {} bytes, a VLP-16 data packet has {PACKET_BYTES}",
            packet.len()
        )));
    }
    if calibration.lasers.len() < LASERS {
        return Err(invalid(format!(
            "the calibration lists {} lasers, a VLP-16 needs {LASERS}",
            calibration.lasers.len()
        )));
    }
    let timestamp_us = u32::from_le_bytes([packet[1200], packet[1201], packet[1202], packet[1203]]);
    let mode = match packet[1204] {
        0x37 => ReturnMode::Strongest,
        0x38 => ReturnMode::Last,
        0x39 => ReturnMode::Dual,
        other => {
            return Err(invalid(format!(
                "packet {index} has return mode 0x{other:02x}, expected 0x37, 0x38 or 0x39"
            )));
        }
    };
    let mut azimuth = [0u16; BLOCKS];
    for (b, az) in azimuth.iter_mut().enumerate() {
        let block = &packet[b * BLOCK_BYTES..(b + 1) * BLOCK_BYTES];
        if block[..2] != BLOCK_FLAG {
            return Err(invalid(format!(
                "packet {index} block {b} starts with {:02x}{:02x}, expected the ffee flag",
                block[0], block[1]
            )));
        }
        *az = u16::from_le_bytes([block[2], block[3]]);
        if *az >= 36000 {
            return Err(invalid(format!(
                "packet {index} block {b} has azimuth {} (0.01°), over 35999",
                *az
            )));
        }
    }
    let dual = mode == ReturnMode::Dual;
    let pair = if dual { 2 } else { 1 };
    let rotation = |from: usize, to: usize| {
        f64::from((36000 + u32::from(azimuth[to]) - u32::from(azimuth[from])) % 36000)
    };
    let mut last_rotation = 0.0;
    for b in 0..BLOCKS {
        // Rotation (0.01°) over one block's firing time, used to interpolate each firing.
        let step = if b + pair < BLOCKS {
            let r = rotation(b - b % pair, b - b % pair + pair);
            last_rotation = r;
            r
        } else {
            last_rotation
        };
        let block = &packet[b * BLOCK_BYTES + 4..(b + 1) * BLOCK_BYTES];
        let second = dual && !b.is_multiple_of(2);
        // Dual pairs fire together: the manual gives both blocks the first block's timing.
        let firing_block = b / pair;
        for channel in 0..2 * LASERS {
            let raw = &block[channel * 3..channel * 3 + 3];
            let count = u16::from_le_bytes([raw[0], raw[1]]);
            if count == 0 {
                continue; // no return
            }
            if second {
                let first = &packet[(b - 1) * BLOCK_BYTES + 4 + channel * 3..][..2];
                if first == &raw[..2] {
                    continue; // the strongest return is the last return
                }
            }
            let firing = channel / LASERS;
            let laser = channel % LASERS;
            let offset_us = firing as f64 * FIRING_SEQUENCE_US + laser as f64 * LASER_US;
            let base = f64::from(azimuth[b]);
            let unwrapped = match (options.dual_azimuth, dual) {
                (DualAzimuth::Nebula, true) if b == BLOCKS - 1 => base,
                (DualAzimuth::Nebula, true) if b == BLOCKS - 2 => base,
                (DualAzimuth::Nebula, true) if second => f64::from(azimuth[b + 1]),
                _ => base + step * offset_us / (2.0 * FIRING_SEQUENCE_US),
            };
            let unwrapped = unwrapped.round();
            if let Some([from, to]) = options.azimuth_window_deg {
                let (from, to) = (from * 100.0, to * 100.0);
                let inside = if from <= to {
                    (from..=to).contains(&unwrapped)
                } else {
                    unwrapped >= from || unwrapped % 36000.0 <= to
                };
                if !inside {
                    continue;
                }
            }
            let correction = &calibration.lasers[laser];
            let distance =
                f64::from(count) * calibration.distance_resolution_m + correction.dist_correction_m;
            if distance < options.min_range_m || distance > options.max_range_m {
                continue;
            }
            let azimuth_cdeg = (unwrapped as u32 % 36000) as u16;
            let rot = (f64::from(azimuth_cdeg) * 0.01).to_radians() - correction.rot_correction_rad;
            let (sin_rot, cos_rot) = rot.sin_cos();
            let (sin_vert, cos_vert) = correction.vert_correction_rad.sin_cos();
            let horiz = correction.horiz_offset_correction_m;
            let vert = correction.vert_offset_correction_m;
            let xy = distance * cos_vert - vert * sin_vert;
            // Sensor frame (y forward at azimuth 0, azimuth clockwise), then the ROS frame
            // rotation of velodyne_pointcloud and nebula: x_ros = y, y_ros = −x.
            let x_sensor = xy * sin_rot - horiz * cos_rot;
            let y_sensor = xy * cos_rot + horiz * sin_rot;
            let z = distance * sin_vert + vert * cos_vert;
            out.push(Vlp16Return {
                point: PointXyzi {
                    x: y_sensor as f32,
                    y: -x_sensor as f32,
                    z: z as f32,
                    intensity: f32::from(raw[2]),
                },
                ring: calibration.ring(laser).unwrap_or(0),
                laser_id: laser as u8,
                block: b as u8,
                azimuth_cdeg,
                block_azimuth_cdeg: azimuth[b],
                distance_m: distance as f32,
                time_in_packet_s: (firing_block as f64 * 2.0 * FIRING_SEQUENCE_US + offset_us)
                    * 1e-6,
                second_return: second,
            });
        }
    }
    Ok(PacketInfo { timestamp_us, mode })
}

/// Decodes the packets of one scan into a cloud stamped `stamp`; each point's time offset is
/// its packet's stamp plus its firing time, relative to `stamp`.
pub fn decode_scan(
    stamp: Stamp,
    frame_id: String,
    packets: &[(Stamp, &[u8])],
    calibration: &Calibration,
    options: &Vlp16Options,
) -> Result<PointCloud, DecodeError> {
    let mut returns = Vec::with_capacity(packets.len() * BLOCKS * 2 * LASERS);
    let mut points = Vec::with_capacity(returns.capacity());
    let mut ring = Vec::with_capacity(returns.capacity());
    let mut time_offset_s = Vec::with_capacity(returns.capacity());
    for (index, (packet_stamp, data)) in packets.iter().enumerate() {
        returns.clear();
        decode_packet(data, index, calibration, options, &mut returns)?;
        let packet_offset_s = packet_stamp.seconds_since(stamp);
        for r in &returns {
            points.push(r.point);
            ring.push(r.ring);
            time_offset_s.push((packet_offset_s + r.time_in_packet_s) as f32);
        }
    }
    Ok(PointCloud {
        stamp,
        frame_id,
        points,
        ring: Some(ring),
        time_offset_s: Some(time_offset_s),
    })
}
