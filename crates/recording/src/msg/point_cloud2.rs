//! `sensor_msgs/PointCloud2` into a [`PointCloud`]: x/y/z/intensity plus optional ring and
//! per-point time, whatever the field layout, with a one-copy fast path for the common
//! x,y,z,intensity float32 layout.

use roadtruth_types::{PointCloud, PointXyzi};

use super::DecodeError;
use super::wire::Wire;
use crate::limits::{MAX_POINTS_PER_CLOUD, MAX_STRING_BYTES};

type Result<T> = std::result::Result<T, DecodeError>;

/// `sensor_msgs/PointField` `datatype`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Datatype {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Datatype {
    fn from_ros(v: u8) -> Option<Self> {
        Some(match v {
            1 => Self::I8,
            2 => Self::U8,
            3 => Self::I16,
            4 => Self::U16,
            5 => Self::I32,
            6 => Self::U32,
            7 => Self::F32,
            8 => Self::F64,
            _ => return None,
        })
    }

    const fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    const fn is_float(self) -> bool {
        matches!(self, Self::F32 | Self::F64)
    }
}

/// One field of the point layout.
#[derive(Debug, Clone, Copy)]
struct Field {
    offset: usize,
    datatype: Datatype,
}

impl Field {
    /// Reads the field of the point starting at `point` as f64 (exact for every type but u64,
    /// which `PointCloud2` has not).
    fn read_f64(self, point: &[u8], big_endian: bool) -> f64 {
        let b = &point[self.offset..self.offset + self.datatype.size()];
        macro_rules! num {
            ($t:ty) => {{
                let mut a = [0u8; std::mem::size_of::<$t>()];
                a.copy_from_slice(b);
                if big_endian {
                    <$t>::from_be_bytes(a) as f64
                } else {
                    <$t>::from_le_bytes(a) as f64
                }
            }};
        }
        match self.datatype {
            Datatype::I8 => num!(i8),
            Datatype::U8 => num!(u8),
            Datatype::I16 => num!(i16),
            Datatype::U16 => num!(u16),
            Datatype::I32 => num!(i32),
            Datatype::U32 => num!(u32),
            Datatype::F32 => num!(f32),
            Datatype::F64 => num!(f64),
        }
    }

    /// Reads a float32 field bit-exactly (no trip through f64 and back that could alter NaNs).
    fn read_f32(self, point: &[u8], big_endian: bool) -> f32 {
        if self.datatype == Datatype::F32 {
            let mut a = [0u8; 4];
            a.copy_from_slice(&point[self.offset..self.offset + 4]);
            if big_endian {
                f32::from_be_bytes(a)
            } else {
                f32::from_le_bytes(a)
            }
        } else {
            self.read_f64(point, big_endian) as f32
        }
    }
}

/// How a per-point time field is to be read.
#[derive(Debug, Clone, Copy)]
enum TimeField {
    /// Float seconds, relative to the header stamp, or absolute when over 1e9.
    Seconds(Field),
    /// Integer nanoseconds relative to the header stamp (Ouster `t`, nebula `time_stamp`), or
    /// absolute when over 1e17.
    Nanoseconds(Field),
}

/// Decodes a `sensor_msgs/PointCloud2`.
pub(crate) fn read<'a, W: Wire<'a>>(w: &mut W) -> Result<PointCloud> {
    let header = w.header()?;
    let height = w.u32("height")?;
    let width = w.u32("width")?;
    // A PointField takes at least 4 (name length) + 4 + 1 + 4 bytes.
    let n_fields = w.seq_len("fields", 13)?;
    let mut x = None;
    let mut y = None;
    let mut z = None;
    let mut intensity = None;
    let mut ring = None;
    let mut time = None;
    let mut extent = 0usize;
    for _ in 0..n_fields {
        let name = w.string("fields.name")?;
        let offset = w.u32("fields.offset")? as usize;
        let datatype_raw = w.u8("fields.datatype")?;
        let count = w.u32("fields.count")?;
        let datatype = Datatype::from_ros(datatype_raw).ok_or_else(|| DecodeError::Invalid {
            field: "fields.datatype",
            what: format!("field {name:?} has datatype {datatype_raw}, expected 1..=8"),
        })?;
        let end = (count as usize)
            .max(1)
            .checked_mul(datatype.size())
            .and_then(|n| n.checked_add(offset))
            .filter(|&e| e as u64 <= MAX_STRING_BYTES)
            .ok_or_else(|| DecodeError::Invalid {
                field: "fields",
                what: format!("field {name:?} at offset {offset} with count {count} overflows"),
            })?;
        extent = extent.max(end);
        let f = Field { offset, datatype };
        match name {
            "x" => x = Some(f),
            "y" => y = Some(f),
            "z" => z = Some(f),
            "intensity" | "i" | "reflectance" if intensity.is_none() => intensity = Some(f),
            "ring" if !datatype.is_float() => ring = Some(f),
            "time" | "timestamp" if datatype.is_float() => time = Some(TimeField::Seconds(f)),
            "t" | "time_stamp" | "timestamp" if !datatype.is_float() => {
                time = Some(TimeField::Nanoseconds(f));
            }
            _ => {}
        }
    }
    let is_bigendian = w.bool("is_bigendian")?;
    let point_step = w.u32("point_step")? as usize;
    let row_step = w.u32("row_step")? as usize;
    let data = w.byte_seq("data")?;
    // is_dense says nothing we rely on: NaNs are kept for the pipeline to filter.
    let _is_dense = w.bool("is_dense")?;

    let (Some(x), Some(y), Some(z)) = (x, y, z) else {
        return Err(DecodeError::Invalid {
            field: "fields",
            what: "the cloud lacks one of the x, y, z fields".into(),
        });
    };
    for (name, f) in [("x", x), ("y", y), ("z", z)] {
        if !f.datatype.is_float() {
            return Err(DecodeError::Invalid {
                field: "fields",
                what: format!(
                    "field {name} is {:?}, expected FLOAT32 or FLOAT64",
                    f.datatype
                ),
            });
        }
    }
    let points = u64::from(width) * u64::from(height);
    if points > MAX_POINTS_PER_CLOUD {
        return Err(DecodeError::TooLarge {
            field: "width×height",
            offset: 0,
            declared: points,
            limit: MAX_POINTS_PER_CLOUD,
        });
    }
    if point_step < extent {
        return Err(DecodeError::Invalid {
            field: "point_step",
            what: format!("point_step {point_step} is smaller than the fields' extent {extent}"),
        });
    }
    let width = width as usize;
    let height = height as usize;
    let row_bytes = width * point_step;
    if row_step < row_bytes {
        return Err(DecodeError::Invalid {
            field: "row_step",
            what: format!(
                "row_step {row_step} is smaller than width {width} × point_step {point_step} = {row_bytes}"
            ),
        });
    }
    let needed = row_step
        .checked_mul(height)
        .ok_or_else(|| DecodeError::Invalid {
            field: "row_step",
            what: format!("row_step {row_step} × height {height} overflows"),
        })?;
    // Extra bytes after the last row are tolerated (some drivers pad); fewer are not.
    if data.len() < needed {
        return Err(DecodeError::Invalid {
            field: "data",
            what: format!(
                "data holds {} bytes, fewer than row_step {row_step} × height {height} = {needed}",
                data.len()
            ),
        });
    }
    let n = width * height;
    if n == 0 {
        return Ok(PointCloud {
            stamp: header.stamp,
            frame_id: header.frame_id,
            ..PointCloud::default()
        });
    }

    let fast = cfg!(target_endian = "little")
        && !is_bigendian
        && point_step == 16
        && row_step == row_bytes
        && [x.offset, y.offset, z.offset] == [0, 4, 8]
        && [x.datatype, y.datatype, z.datatype] == [Datatype::F32; 3]
        && intensity.is_some_and(|i| i.offset == 12 && i.datatype == Datatype::F32);
    // Little-endian float32 fields (what every lidar driver writes) are read without asking
    // each point for its field's type and byte order.
    let le_f32 = |f: Field| !is_bigendian && f.datatype == Datatype::F32;
    let points: Vec<PointXyzi> = if fast {
        bytemuck::pod_collect_to_vec(&data[..n * 16])
    } else if [x, y, z].into_iter().all(le_f32) && intensity.is_none_or(le_f32) {
        let mut out = Vec::with_capacity(n);
        let (xo, yo, zo) = (x.offset, y.offset, z.offset);
        let io = intensity.map(|f| f.offset);
        for_each_point(data, height, width, row_step, point_step, |p| {
            out.push(PointXyzi {
                x: le_f32_at(p, xo),
                y: le_f32_at(p, yo),
                z: le_f32_at(p, zo),
                intensity: io.map_or(0.0, |o| le_f32_at(p, o)),
            });
        });
        out
    } else {
        let mut out = Vec::with_capacity(n);
        for_each_point(data, height, width, row_step, point_step, |p| {
            out.push(PointXyzi {
                x: x.read_f32(p, is_bigendian),
                y: y.read_f32(p, is_bigendian),
                z: z.read_f32(p, is_bigendian),
                intensity: intensity.map_or(0.0, |f| f.read_f32(p, is_bigendian)),
            });
        });
        out
    };
    let ring = ring.map(|f| {
        let mut out = Vec::with_capacity(n);
        if !is_bigendian && f.datatype == Datatype::U16 {
            // The clamp below is the identity on u16.
            for_each_point(data, height, width, row_step, point_step, |p| {
                out.push(le_u16_at(p, f.offset));
            });
        } else {
            for_each_point(data, height, width, row_step, point_step, |p| {
                out.push(f.read_f64(p, is_bigendian).clamp(0.0, f64::from(u16::MAX)) as u16);
            });
        }
        out
    });
    let stamp_s = header.stamp.seconds_f64();
    let time_offset_s = time.map(|t| {
        let mut out = Vec::with_capacity(n);
        for_each_point(data, height, width, row_step, point_step, |p| {
            let v = match t {
                TimeField::Seconds(f) => {
                    let s = if le_f32(f) {
                        f64::from(le_f32_at(p, f.offset))
                    } else {
                        f.read_f64(p, is_bigendian)
                    };
                    if s > 1e9 { s - stamp_s } else { s }
                }
                TimeField::Nanoseconds(f) => {
                    let ns = f.read_f64(p, is_bigendian);
                    if ns > 1e17 {
                        (ns - header.stamp.ns() as f64) * 1e-9
                    } else {
                        ns * 1e-9
                    }
                }
            };
            out.push(v as f32);
        });
        out
    });
    Ok(PointCloud {
        stamp: header.stamp,
        frame_id: header.frame_id,
        points,
        ring,
        time_offset_s,
    })
}

/// Calls `f` with the bytes of every point, row by row (rows may carry padding). The caller
/// checked that `data` holds `height` rows of `row_step` ≥ `width` × `point_step` bytes.
fn for_each_point(
    data: &[u8],
    height: usize,
    width: usize,
    row_step: usize,
    point_step: usize,
    mut f: impl FnMut(&[u8]),
) {
    if row_step == width * point_step {
        // Rows without padding: one run of equal-sized points.
        data[..height * row_step]
            .chunks_exact(point_step)
            .for_each(f);
        return;
    }
    for row in data.chunks(row_step).take(height) {
        for p in row.chunks(point_step).take(width) {
            f(p);
        }
    }
}

/// The little-endian float32 at `offset` of a point (inside it: the layout was checked; NaN
/// otherwise). One bounds check, then one 4-byte load.
fn le_f32_at(p: &[u8], offset: usize) -> f32 {
    match p.get(offset..offset + 4) {
        Some(&[a, b, c, d]) => f32::from_le_bytes([a, b, c, d]),
        _ => f32::NAN,
    }
}

/// The little-endian u16 at `offset` of a point (0 outside it, which the layout check rules out).
fn le_u16_at(p: &[u8], offset: usize) -> u16 {
    match p.get(offset..offset + 2) {
        Some(&[a, b]) => u16::from_le_bytes([a, b]),
        _ => 0,
    }
}
