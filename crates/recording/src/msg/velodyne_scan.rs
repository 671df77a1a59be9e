//! `velodyne_msgs/VelodyneScan` (raw packets) into a [`PointCloud`] through [`crate::velodyne`].
//!
//! Both ROS1 and ROS2 `velodyne_msgs/VelodynePacket` are `time stamp` + `uint8[1206] data`: a
//! fixed array, so there is no length prefix on either wire.

use roadtruth_types::PointCloud;

use super::DecodeError;
use super::wire::Wire;
use crate::velodyne::Calibration;
use crate::velodyne::vlp16::{self, PACKET_BYTES, Vlp16Options};

/// Decodes a `velodyne_msgs/VelodyneScan` of VLP-16 packets.
pub(crate) fn read<'a, W: Wire<'a>>(
    w: &mut W,
    calibration: &Calibration,
    options: &Vlp16Options,
) -> Result<PointCloud, DecodeError> {
    let header = w.header()?;
    let n = w.seq_len("packets", 8 + PACKET_BYTES)?;
    let mut packets = Vec::with_capacity(n);
    for _ in 0..n {
        let stamp = w.time("packets.stamp")?;
        let data = w.bytes("packets.data", PACKET_BYTES)?;
        packets.push((stamp, data));
    }
    vlp16::decode_scan(
        header.stamp,
        header.frame_id,
        &packets,
        calibration,
        options,
    )
}
