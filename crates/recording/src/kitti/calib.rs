//! KITTI calibration text files (`key: numbers` per line) and the rigid transforms built from
//! them, in the conventions the bags in `shared/data/bags` were written with.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Matrix4, Quaternion, Translation3, UnitQuaternion, Vector3};

use super::{bad_line, read_text};
use crate::error::{RecordingError, Result};

/// One calibration file: each `key: value…` line kept as text with its line number, parsed into
/// numbers only when a key is asked for (so `calib_time: 09-Jan-2012 13:57:47` is no error).
#[derive(Debug, Clone)]
pub(crate) struct Calib {
    path: PathBuf,
    entries: BTreeMap<String, (usize, String)>,
    line_count: usize,
}

impl Calib {
    /// Reads and splits `path`; a non-blank line without `key:` is an error naming its line.
    pub(crate) fn read(path: &Path) -> Result<Self> {
        let text = read_text(path)?;
        let mut entries = BTreeMap::new();
        let mut line_count = 0;
        for (i, line) in text.lines().enumerate() {
            line_count = i + 1;
            if line.trim().is_empty() {
                continue;
            }
            let Some((key, value)) = line.split_once(':') else {
                return Err(bad_line(
                    path,
                    i + 1,
                    format!("expected `key: values`, found {:?}", clip(line)),
                ));
            };
            entries
                .entry(key.trim().to_owned())
                .or_insert((i + 1, value.to_owned()));
        }
        Ok(Self {
            path: path.to_owned(),
            entries,
            line_count,
        })
    }

    /// The file this came from.
    pub(crate) fn path(&self) -> &Path {
        &self.path
    }

    /// Exactly `N` numbers under `key`; a missing key is reported at the end of the file.
    pub(crate) fn numbers<const N: usize>(&self, key: &str) -> Result<[f64; N]> {
        let Some((line, value)) = self.entries.get(key) else {
            return Err(bad_line(
                &self.path,
                self.line_count,
                format!("the file ends without a `{key}:` entry ({N} numbers)"),
            ));
        };
        parse_numbers::<N>(&self.path, *line, key, value)
    }

    /// The line of `key` (0 when absent).
    pub(crate) fn line_of(&self, key: &str) -> usize {
        self.entries.get(key).map_or(0, |(line, _)| *line)
    }

    /// A 3×3 row-major matrix under `key`.
    pub(crate) fn matrix3(&self, key: &str) -> Result<Matrix3<f64>> {
        Ok(Matrix3::from_row_slice(&self.numbers::<9>(key)?))
    }

    /// A 3×4 row-major matrix under `key`, extended to 4×4 with a `0 0 0 1` row.
    pub(crate) fn matrix3x4(&self, key: &str) -> Result<Matrix4<f64>> {
        Ok(extend_3x4(&self.numbers::<12>(key)?))
    }

    /// `[R|T]` from separate `R` (9 numbers) and `T` (3 numbers) keys, as 4×4.
    pub(crate) fn rt(&self, r_key: &str, t_key: &str) -> Result<Matrix4<f64>> {
        let r = self.matrix3(r_key)?;
        let t = Vector3::from(self.numbers::<3>(t_key)?);
        Ok(homogeneous(&r, &t))
    }
}

/// Parses `N` whitespace-separated numbers of `key` at `line` of `path`.
pub(crate) fn parse_numbers<const N: usize>(
    path: &Path,
    line: usize,
    key: &str,
    value: &str,
) -> Result<[f64; N]> {
    let mut out = [0.0; N];
    let mut count = 0;
    for word in value.split_whitespace() {
        let Some(v) = word.parse::<f64>().ok().filter(|v| v.is_finite()) else {
            return Err(bad_line(
                path,
                line,
                format!(
                    "`{key}`: value {} {:?} is not a finite number",
                    count + 1,
                    clip(word)
                ),
            ));
        };
        if let Some(slot) = out.get_mut(count) {
            *slot = v;
        }
        count += 1;
    }
    if count != N {
        return Err(bad_line(
            path,
            line,
            format!("`{key}`: expected {N} numbers, found {count}"),
        ));
    }
    Ok(out)
}

/// A row-major 3×4 matrix with a `0 0 0 1` row below.
pub(crate) fn extend_3x4(v: &[f64; 12]) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    for r in 0..3 {
        for c in 0..4 {
            m[(r, c)] = v[r * 4 + c];
        }
    }
    m
}

/// `[R|t]` as a 4×4 matrix.
pub(crate) fn homogeneous(r: &Matrix3<f64>, t: &Vector3<f64>) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(t);
    m
}

/// The general inverse of a calibration matrix (calibrations are not exactly orthonormal, and
/// the bags invert them with `numpy.linalg.inv`); a singular matrix is an error naming the file.
pub(crate) fn inverse(m: &Matrix4<f64>, path: &Path, what: &str) -> Result<Matrix4<f64>> {
    m.try_inverse().ok_or_else(|| RecordingError::BadTextFile {
        path: path.to_owned(),
        line: 0,
        what: format!("{what} is singular and cannot be inverted"),
    })
}

/// A 4×4 rigid(-ish) matrix as an isometry: its translation column and the normalised
/// quaternion of its 3×3 block by Shepperd's method with `w ≥ 0` — the same arithmetic as the
/// bags' writer, so nearly orthonormal calibration rotations give the same quaternion.
pub(crate) fn isometry(m: &Matrix4<f64>) -> Isometry3<f64> {
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        quaternion_of(&r),
    )
}

/// Shepperd's rotation-matrix → quaternion conversion, normalised, with `w ≥ 0`.
pub(crate) fn quaternion_of(r: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let tr = r[(0, 0)] + r[(1, 1)] + r[(2, 2)];
    let (w, x, y, z) = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        (
            0.25 * s,
            (r[(2, 1)] - r[(1, 2)]) / s,
            (r[(0, 2)] - r[(2, 0)]) / s,
            (r[(1, 0)] - r[(0, 1)]) / s,
        )
    } else if r[(0, 0)] > r[(1, 1)] && r[(0, 0)] > r[(2, 2)] {
        let s = (1.0 + r[(0, 0)] - r[(1, 1)] - r[(2, 2)]).sqrt() * 2.0;
        (
            (r[(2, 1)] - r[(1, 2)]) / s,
            0.25 * s,
            (r[(0, 1)] + r[(1, 0)]) / s,
            (r[(0, 2)] + r[(2, 0)]) / s,
        )
    } else if r[(1, 1)] > r[(2, 2)] {
        let s = (1.0 + r[(1, 1)] - r[(0, 0)] - r[(2, 2)]).sqrt() * 2.0;
        (
            (r[(0, 2)] - r[(2, 0)]) / s,
            (r[(0, 1)] + r[(1, 0)]) / s,
            0.25 * s,
            (r[(1, 2)] + r[(2, 1)]) / s,
        )
    } else {
        let s = (1.0 + r[(2, 2)] - r[(0, 0)] - r[(1, 1)]).sqrt() * 2.0;
        (
            (r[(1, 0)] - r[(0, 1)]) / s,
            (r[(0, 2)] + r[(2, 0)]) / s,
            (r[(1, 2)] + r[(2, 1)]) / s,
            0.25 * s,
        )
    };
    canonical(UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)))
}

/// The same rotation with `w ≥ 0` (the sign the bags write).
pub(crate) fn canonical(q: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    if q.w < 0.0 {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        q
    }
}

/// At most 40 characters of a bad line, for error messages.
pub(crate) fn clip(s: &str) -> &str {
    match s.char_indices().nth(40) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn calib(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("calib.txt");
        std::fs::write(&path, text).expect("write");
        (dir, path)
    }

    #[test]
    fn numbers_are_read_and_text_values_ignored_until_asked_for() {
        let (_d, p) = calib("calib_time: 09-Jan-2012 13:57:47\nT: 1 2 3e-1\n");
        let c = Calib::read(&p).expect("reads");
        let t = c.numbers::<3>("T").expect("T");
        assert!(
            t.iter()
                .zip([1.0, 2.0, 0.3])
                .all(|(a, b)| (a - b).abs() < 1e-15)
        );
        let err = c.numbers::<3>("calib_time").expect_err("not numbers");
        assert!(err.to_string().contains("line 1"), "{err}");
    }

    #[test]
    fn a_missing_key_is_reported_at_the_end_of_the_file() {
        let (_d, p) = calib("P0: 1 2 3 4 5 6 7 8 9 10 11 12\nTr: 1\n");
        let err = Calib::read(&p)
            .expect("reads")
            .numbers::<12>("P2")
            .expect_err("missing");
        assert!(
            matches!(&err, RecordingError::BadTextFile { line: 2, what, .. } if what.contains("`P2:`")),
            "{err}"
        );
    }

    #[test]
    fn a_wrong_count_names_the_line() {
        let (_d, p) = calib("\nR: 1 0 0 0 1 0 0 0\n");
        let err = Calib::read(&p)
            .expect("reads")
            .matrix3("R")
            .expect_err("8 numbers");
        assert!(
            matches!(&err, RecordingError::BadTextFile { line: 2, what, .. } if what.contains("found 8")),
            "{err}"
        );
    }

    #[test]
    fn a_line_without_a_key_is_an_error() {
        let (_d, p) = calib("R: 1\ngarbage here\n");
        let err = Calib::read(&p).expect_err("garbage");
        assert!(
            matches!(err, RecordingError::BadTextFile { line: 2, .. }),
            "{err}"
        );
    }

    #[test]
    fn shepperd_quaternions_match_nalgebra_for_every_branch() {
        for (axis, angle) in [
            (Vector3::x_axis(), 0.3),
            (Vector3::x_axis(), 3.0),
            (Vector3::y_axis(), 3.0),
            (Vector3::z_axis(), -3.0),
        ] {
            let q = UnitQuaternion::from_axis_angle(&axis, angle);
            let r = q.to_rotation_matrix().into_inner();
            let ours = quaternion_of(&r);
            assert!(ours.angle_to(&q) < 1e-12, "{axis:?} {angle}");
            assert!(ours.w >= 0.0);
        }
    }
}
