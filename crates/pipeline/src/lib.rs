//! Lidar road extraction and scoring (SPEC §4): a lidar sweep's drivable road, projected into
//! the camera image, is ground truth for a segmentation model's Road class.
//!
//! Pure: it takes typed values from `roadtruth-types` and returns typed values; no files, no
//! network, no database, so it can be fed from a recording, the simulator or a live vehicle.

pub mod conditions;
mod font;
pub mod geolocate;
pub mod overlay;
pub mod truth;

pub use truth::TruthImage;
