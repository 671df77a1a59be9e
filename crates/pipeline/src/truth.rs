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

    /// Calls `f(index, value)` for every pixel that is not [`TruthImage::UNKNOWN`], in index
    /// order. The lidar lights a few percent of the pixels, so 32 unknown pixels at a time are
    /// passed over by one test of their bytes.
    pub fn for_each_known(&self, mut f: impl FnMut(usize, u8)) {
        let (blocks, rest) = self.data.as_chunks::<32>();
        for (b, block) in blocks.iter().enumerate() {
            let (words, _) = block.as_chunks::<8>();
            if words.iter().fold(0, |acc, w| acc | u64::from_ne_bytes(*w)) == 0 {
                continue;
            }
            for (k, &value) in block.iter().enumerate() {
                if value != Self::UNKNOWN {
                    f(b * 32 + k, value);
                }
            }
        }
        let base = blocks.len() * 32;
        for (k, &value) in rest.iter().enumerate() {
            if value != Self::UNKNOWN {
                f(base + k, value);
            }
        }
    }

    /// The (column, row) of every [`TruthImage::ROAD`] pixel, row by row.
    #[must_use]
    pub fn road_pixels(&self) -> Vec<(u32, u32)> {
        let mut out = Vec::new();
        let width = self.width.max(1) as usize;
        self.for_each_known(|k, value| {
            if value == Self::ROAD {
                out.push(((k % width) as u32, (k / width) as u32));
            }
        });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_known_pixels_and_the_road_pixels_are_those_of_a_plain_walk() {
        // 37 × 29: blocks of 32 and a remainder; sparse and dense stretches.
        let mut t = TruthImage::new(37, 29);
        let mut x = 11u32;
        for (i, b) in t.data.iter_mut().enumerate() {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
            let dense = (300..500).contains(&i) || i >= 1_060;
            *b = if dense || (x >> 16).is_multiple_of(40) {
                (x >> 20) as u8 % 3
            } else {
                TruthImage::UNKNOWN
            };
        }
        let mut known = Vec::new();
        t.for_each_known(|k, v| known.push((k, v)));
        let plain: Vec<(usize, u8)> = t
            .data
            .iter()
            .enumerate()
            .filter(|(_, v)| **v != TruthImage::UNKNOWN)
            .map(|(k, v)| (k, *v))
            .collect();
        assert!(plain.len() > 100, "{}", plain.len());
        assert_eq!(known, plain);
        let road: Vec<(u32, u32)> = plain
            .iter()
            .filter(|(_, v)| *v == TruthImage::ROAD)
            .map(|&(k, _)| (k as u32 % 37, k as u32 / 37))
            .collect();
        assert_eq!(t.road_pixels(), road);
    }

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
