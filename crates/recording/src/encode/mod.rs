//! Serializers of the typed values back into ROS1 or CDR payloads: the inverse of `msg`.
//!
//! Used by the fixture writers in tests, by the benchmarks' data generator, by fuzz seeds and
//! later by the simulator, so every recording roadtruth writes uses the same code. Each message
//! is written once over [`WireWriter`].

mod wire;

pub use wire::{CdrWriter, Ros1Writer, WireWriter};

use roadtruth_types::{
    CameraInfo, CompressedFormat, CompressedImage, DistortionModel, GnssFix, Image, Imu, Odometry,
    PixelEncoding, PointCloud, Stamp, StampedTransform, UnitQuaternion, Vector3,
};

use crate::source::Encoding;

/// Serializes `value` with `encode` into a fresh payload of the given encoding.
///
/// # Panics
/// On [`Encoding::Native`], which has no wire form.
#[must_use]
pub fn to_bytes(encoding: Encoding, encode: impl FnOnce(&mut dyn WireWriter)) -> Vec<u8> {
    match encoding {
        Encoding::Ros1 => {
            let mut w = Ros1Writer::default();
            encode(&mut w);
            w.finish()
        }
        Encoding::Cdr => {
            let mut w = CdrWriter::little_endian();
            encode(&mut w);
            w.finish()
        }
        Encoding::Native => panic!("Encoding::Native has no wire form"),
    }
}

fn header(w: &mut dyn WireWriter, stamp: Stamp, frame_id: &str) {
    w.header(stamp, frame_id);
}

/// sensor_msgs/PointCloud2 with fields x, y, z, intensity (f32), plus `ring` (u16) and `time`
/// (f32 seconds relative to the stamp) when the cloud has them.
pub fn point_cloud2(w: &mut dyn WireWriter, cloud: &PointCloud) {
    header(w, cloud.stamp, &cloud.frame_id);
    let mut fields: Vec<(&str, u32, u8)> =
        vec![("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("intensity", 12, 7)];
    let mut step = 16u32;
    if cloud.ring.is_some() {
        fields.push(("ring", step, 4));
        step += 2;
    }
    if cloud.time_offset_s.is_some() {
        step = step.next_multiple_of(4);
        fields.push(("time", step, 7));
        step += 4;
    }
    let n = cloud.points.len() as u32;
    w.u32(1);
    w.u32(n);
    w.seq_len(fields.len() as u32);
    for (name, offset, datatype) in &fields {
        w.string(name);
        w.u32(*offset);
        w.u8(*datatype);
        w.u32(1);
    }
    w.bool(false);
    w.u32(step);
    w.u32(step * n);
    let mut data = Vec::with_capacity(step as usize * n as usize);
    if step == 16 {
        data.extend_from_slice(bytemuck::cast_slice(&cloud.points));
    } else {
        let ring_at = fields.iter().find(|f| f.0 == "ring").map(|f| f.1 as usize);
        let time_at = fields.iter().find(|f| f.0 == "time").map(|f| f.1 as usize);
        for (i, p) in cloud.points.iter().enumerate() {
            let start = data.len();
            data.resize(start + step as usize, 0);
            let rec = &mut data[start..];
            rec[..16].copy_from_slice(bytemuck::bytes_of(p));
            if let (Some(at), Some(ring)) = (ring_at, &cloud.ring) {
                rec[at..at + 2].copy_from_slice(&ring[i].to_le_bytes());
            }
            if let (Some(at), Some(t)) = (time_at, &cloud.time_offset_s) {
                rec[at..at + 4].copy_from_slice(&t[i].to_le_bytes());
            }
        }
    }
    w.bytes_seq(&data);
    w.bool(true);
}

/// The ROS name of a pixel encoding.
#[must_use]
pub fn pixel_encoding_name(e: PixelEncoding) -> &'static str {
    use roadtruth_types::BayerPattern::{Bggr, Gbrg, Grbg, Rggb};
    match e {
        PixelEncoding::Rgb8 => "rgb8",
        PixelEncoding::Bgr8 => "bgr8",
        PixelEncoding::Rgba8 => "rgba8",
        PixelEncoding::Bgra8 => "bgra8",
        PixelEncoding::Mono8 => "mono8",
        PixelEncoding::Mono16 => "mono16",
        PixelEncoding::Bayer8(Rggb) => "bayer_rggb8",
        PixelEncoding::Bayer8(Bggr) => "bayer_bggr8",
        PixelEncoding::Bayer8(Gbrg) => "bayer_gbrg8",
        PixelEncoding::Bayer8(Grbg) => "bayer_grbg8",
        PixelEncoding::Bayer16(Rggb) => "bayer_rggb16",
        PixelEncoding::Bayer16(Bggr) => "bayer_bggr16",
        PixelEncoding::Bayer16(Gbrg) => "bayer_gbrg16",
        PixelEncoding::Bayer16(Grbg) => "bayer_grbg16",
    }
}

/// sensor_msgs/Image.
pub fn image(w: &mut dyn WireWriter, img: &Image) {
    header(w, img.stamp, &img.frame_id);
    w.u32(img.height);
    w.u32(img.width);
    w.string(pixel_encoding_name(img.encoding));
    w.u8(u8::from(img.is_bigendian));
    w.u32(img.step);
    w.bytes_seq(&img.data);
}

/// sensor_msgs/CompressedImage.
pub fn compressed_image(w: &mut dyn WireWriter, img: &CompressedImage) {
    header(w, img.stamp, &img.frame_id);
    w.string(match &img.format {
        CompressedFormat::Jpeg => "jpeg",
        CompressedFormat::Png => "png",
        CompressedFormat::Other(s) => s,
    });
    w.bytes_seq(&img.data);
}

/// sensor_msgs/CameraInfo (binning 0, empty ROI).
pub fn camera_info(w: &mut dyn WireWriter, c: &CameraInfo) {
    header(w, c.stamp, &c.frame_id);
    w.u32(c.height);
    w.u32(c.width);
    w.string(match &c.distortion_model {
        DistortionModel::PlumbBob => "plumb_bob",
        DistortionModel::RationalPolynomial => "rational_polynomial",
        DistortionModel::Equidistant => "equidistant",
        DistortionModel::None => "",
        DistortionModel::Other(s) => s,
    });
    w.seq_len(c.d.len() as u32);
    w.f64s(&c.d);
    w.f64s(&c.k);
    w.f64s(&c.r);
    w.f64s(&c.p);
    w.u32(0);
    w.u32(0);
    for _ in 0..4 {
        w.u32(0);
    }
    w.bool(false);
}

/// sensor_msgs/NavSatFix (service GPS).
pub fn nav_sat_fix(w: &mut dyn WireWriter, g: &GnssFix) {
    header(w, g.stamp, &g.frame_id);
    let status: i8 = match g.status {
        roadtruth_types::FixStatus::NoFix => -1,
        roadtruth_types::FixStatus::Fix => 0,
        roadtruth_types::FixStatus::SbasFix => 1,
        roadtruth_types::FixStatus::GbasFix => 2,
        roadtruth_types::FixStatus::Unknown(v) => v,
    };
    w.u8(status as u8);
    w.u16(1);
    w.f64(g.latitude_deg);
    w.f64(g.longitude_deg);
    w.f64(g.altitude_m);
    w.f64s(&g.position_covariance);
    w.u8(g.covariance_type);
}

fn quaternion(w: &mut dyn WireWriter, q: &UnitQuaternion<f64>) {
    w.f64(q.i);
    w.f64(q.j);
    w.f64(q.k);
    w.f64(q.w);
}

fn vector3(w: &mut dyn WireWriter, v: &Vector3<f64>) {
    w.f64(v.x);
    w.f64(v.y);
    w.f64(v.z);
}

/// sensor_msgs/Imu (zero covariances; orientation covariance −1 when orientation is unknown).
pub fn imu(w: &mut dyn WireWriter, m: &Imu) {
    header(w, m.stamp, &m.frame_id);
    let mut cov = [0.0; 9];
    if let Some(q) = &m.orientation {
        quaternion(w, q);
    } else {
        quaternion(w, &UnitQuaternion::identity());
        cov[0] = -1.0;
    }
    w.f64s(&cov);
    vector3(w, &m.angular_velocity_rad_s);
    w.f64s(&[0.0; 9]);
    vector3(w, &m.linear_acceleration_m_s2);
    w.f64s(&[0.0; 9]);
}

/// nav_msgs/Odometry (zero covariances).
pub fn odometry(w: &mut dyn WireWriter, o: &Odometry) {
    header(w, o.stamp, &o.frame_id);
    w.string(&o.child_frame_id);
    vector3(w, &o.pose.translation.vector);
    quaternion(w, &o.pose.rotation);
    w.f64s(&[0.0; 36]);
    vector3(w, &o.linear_velocity_m_s);
    vector3(w, &o.angular_velocity_rad_s);
    w.f64s(&[0.0; 36]);
}

/// tf2_msgs/TFMessage.
pub fn tf_message(w: &mut dyn WireWriter, transforms: &[StampedTransform]) {
    w.seq_len(transforms.len() as u32);
    for t in transforms {
        header(w, t.stamp, &t.parent_frame);
        w.string(&t.child_frame);
        vector3(w, &t.parent_from_child.translation.vector);
        quaternion(w, &t.parent_from_child.rotation);
    }
}
