//! `geometry_msgs` building blocks (Point, Vector3, Quaternion, Pose, Transform) shared by the
//! message decoders.

use roadtruth_types::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::DecodeError;
use super::wire::Wire;

type Result<T> = std::result::Result<T, DecodeError>;

/// A `geometry_msgs/Vector3` or Point (three float64).
pub(crate) fn vector3<'a, W: Wire<'a>>(w: &mut W, field: &'static str) -> Result<Vector3<f64>> {
    Ok(Vector3::new(w.f64(field)?, w.f64(field)?, w.f64(field)?))
}

/// The four float64 of a `geometry_msgs/Quaternion`, x y z w.
pub(crate) fn quaternion_xyzw<'a, W: Wire<'a>>(w: &mut W, field: &'static str) -> Result<[f64; 4]> {
    Ok([w.f64(field)?, w.f64(field)?, w.f64(field)?, w.f64(field)?])
}

/// A rotation from x y z w; refused when it cannot be normalised (zero, NaN, infinite).
pub(crate) fn unit_quaternion(
    field: &'static str,
    [x, y, z, w]: [f64; 4],
) -> Result<UnitQuaternion<f64>> {
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if !norm.is_finite() || norm < 1e-6 {
        return Err(DecodeError::Invalid {
            field,
            what: format!(
                "quaternion (x {x}, y {y}, z {z}, w {w}) has norm {norm} and cannot be normalised"
            ),
        });
    }
    // Keep what the recorder wrote, bit for bit, when it is already a unit quaternion up to
    // rounding; renormalising would change the last digits of every stored rotation.
    if (norm - 1.0).abs() < 1e-9 {
        return Ok(UnitQuaternion::new_unchecked(q));
    }
    Ok(UnitQuaternion::from_quaternion(q))
}

/// A `geometry_msgs/Pose` or Transform (translation then rotation) as an isometry.
pub(crate) fn pose<'a, W: Wire<'a>>(w: &mut W, field: &'static str) -> Result<Isometry3<f64>> {
    let t = vector3(w, field)?;
    let q = unit_quaternion(field, quaternion_xyzw(w, field)?)?;
    Ok(Isometry3::from_parts(Translation3::from(t), q))
}
