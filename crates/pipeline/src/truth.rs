//! The lidar truth image (SPEC §4 step 7): what the lidar says about each pixel.

/// One byte per pixel, row-major: [`TruthImage::UNKNOWN`], [`TruthImage::ROAD`] or
/// [`TruthImage::NOT_ROAD`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TruthImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl TruthImage {
    /// No lidar point landed here.
    pub const UNKNOWN: u8 = 0;
    /// A lidar road point landed here.
    pub const ROAD: u8 = 1;
    /// A lidar non-road point landed here.
    pub const NOT_ROAD: u8 = 2;

    /// An all-unknown image.
    #[must_use]
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![Self::UNKNOWN; width as usize * height as usize],
        }
    }

    /// Number of pixels with the given value.
    #[must_use]
    #[allow(
        clippy::naive_bytecount,
        reason = "blocked into u8 lanes below; not worth a dependency"
    )]
    pub fn count(&self, value: u8) -> usize {
        // Counted in blocks of 255 in u8 lanes, which the compiler turns into wide compares.
        self.data
            .chunks(255)
            .map(|block| {
                let n: u8 = block.iter().map(|&b| u8::from(b == value)).sum();
                usize::from(n)
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn count_is_the_number_of_pixels_of_a_value() {
        let mut t = TruthImage::new(37, 29); // 1,073 pixels: blocks of 255 and a remainder
        let mut x = 7u32;
        for b in &mut t.data {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            *b = (x >> 16) as u8 % 3;
        }
        for v in [
            TruthImage::UNKNOWN,
            TruthImage::ROAD,
            TruthImage::NOT_ROAD,
            9,
        ] {
            let naive = t.data.iter().filter(|&&b| b == v).count();
            assert_eq!(t.count(v), naive, "value {v}");
        }
        t.data.fill(TruthImage::ROAD);
        assert_eq!(t.count(TruthImage::ROAD), 37 * 29);
    }
}
