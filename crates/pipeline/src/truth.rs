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
        reason = "one pass per frame; not worth a dependency"
    )]
    pub fn count(&self, value: u8) -> usize {
        self.data.iter().filter(|&&b| b == value).count()
    }
}
