//! `tf2_msgs/TFMessage` into a list of [`StampedTransform`]s.

use roadtruth_types::StampedTransform;

use super::DecodeError;
use super::geometry::pose;
use super::wire::Wire;

/// Decodes a `tf2_msgs/TFMessage`; `is_static` marks every transform (true on `/tf_static`).
pub(crate) fn read<'a, W: Wire<'a>>(
    w: &mut W,
    is_static: bool,
) -> Result<Vec<StampedTransform>, DecodeError> {
    // A TransformStamped takes at least 8 (stamp) + 4 + 4 (two string lengths) + 56 bytes.
    let n = w.seq_len("transforms", 72)?;
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let header = w.header()?;
        let child_frame = w.string("transforms.child_frame_id")?.to_owned();
        let parent_from_child = pose(w, "transforms.transform")?;
        out.push(StampedTransform {
            stamp: header.stamp,
            parent_frame: header.frame_id,
            child_frame,
            parent_from_child,
            is_static,
        });
    }
    Ok(out)
}
