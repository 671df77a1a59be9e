use serde::{Deserialize, Serialize};

/// A segmentation model's answer for the Road class, one byte per pixel, row-major.
///
/// Each byte is [`RoadMask::ROAD`], [`RoadMask::NOT_ROAD`] or [`RoadMask::IGNORED`]
/// (a class the model's manifest marks as ignore, e.g. Cityscapes void). Ignored pixels
/// count neither for nor against the model when scored.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RoadMask {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RoadMask {
    /// The pixel is predicted road.
    pub const ROAD: u8 = 1;
    /// The pixel is predicted something other than road.
    pub const NOT_ROAD: u8 = 0;
    /// The model abstains at this pixel.
    pub const IGNORED: u8 = 255;

    /// A mask of `width` × `height` pixels, all [`RoadMask::NOT_ROAD`].
    #[must_use]
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![Self::NOT_ROAD; width as usize * height as usize],
        }
    }

    /// The value at pixel (u, v); `None` outside the mask.
    #[must_use]
    pub fn get(&self, u: u32, v: u32) -> Option<u8> {
        (u < self.width && v < self.height)
            .then(|| self.data[v as usize * self.width as usize + u as usize])
    }

    /// Fraction of pixels predicted road (0 for an empty mask).
    #[must_use]
    pub fn road_fraction(&self) -> f64 {
        if self.data.is_empty() {
            return 0.0;
        }
        let road = self.data.iter().filter(|&&b| b == Self::ROAD).count();
        road as f64 / self.data.len() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_mask_is_all_not_road_and_indexes_row_major() {
        let mut m = RoadMask::new(4, 3);
        assert_eq!(m.data.len(), 12);
        m.data[2 * 4 + 1] = RoadMask::ROAD;
        assert_eq!(m.get(1, 2), Some(RoadMask::ROAD));
        assert_eq!(m.get(4, 0), None);
        assert!((m.road_fraction() - 1.0 / 12.0).abs() < 1e-12);
    }
}
