use bytemuck::{Pod, Zeroable};
use serde::{Deserialize, Serialize};

use crate::Stamp;

/// One lidar return: position in the cloud's frame (metres) and the sensor's intensity value.
///
/// `repr(C)` with four `f32` fields, so a PointCloud2 whose layout is x, y, z, intensity at
/// offsets 0/4/8/12 in little endian copies into a `Vec<PointXyzi>` as one block.
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable, Serialize, Deserialize)]
#[repr(C)]
pub struct PointXyzi {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub intensity: f32,
}

/// One lidar sweep.
///
/// `ring` and `time_offset_s` are parallel to `points` when present. Ring 0 is the lowest beam,
/// whatever the sensor's own numbering. `time_offset_s` is each point's time relative to
/// `stamp`, in seconds (negative before it).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PointCloud {
    pub stamp: Stamp,
    pub frame_id: String,
    pub points: Vec<PointXyzi>,
    pub ring: Option<Vec<u16>>,
    pub time_offset_s: Option<Vec<f32>>,
}

impl PointCloud {
    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when the sweep holds no point.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Number of distinct rings (0 when the cloud carries none).
    #[must_use]
    pub fn ring_count(&self) -> usize {
        self.ring
            .as_ref()
            .and_then(|r| r.iter().max())
            .map_or(0, |&m| usize::from(m) + 1)
    }
}
