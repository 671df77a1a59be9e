//! Lidar road extraction and scoring (SPEC §4): a lidar sweep's drivable road, projected into
//! the camera image, is ground truth for a segmentation model's Road class.
//!
//! Pure: it takes typed values from `roadtruth-types` and returns typed values; no files, no
//! network, no database, so it can be fed from a recording, the simulator or a live vehicle.
//!
//! The steps, in order: [`sensor`] (rings), [`scan`] (deskew, [`clean`], [`walk`]), [`frame`]
//! (accumulate, project with [`camera`], occlusion, truth image), [`score`]. [`engine::Engine`]
//! runs them over a time-ordered stream; [`params::Params`] holds every number.

pub mod camera;
pub mod clean;
pub mod conditions;
pub mod engine;
mod font;
pub mod frame;
pub mod geolocate;
pub mod ground;
pub mod jobs;
pub mod overlay;
pub mod params;
pub mod poses;
pub mod scan;
pub mod score;
pub mod sensor;
pub mod shade;
pub mod truth;
pub mod walk;

pub use engine::{Engine, EngineConfig, FrameInput, FrameTruth, Motion};
pub use params::Params;
pub use roadtruth_types::RoadMask;
pub use score::{Scores, Unscored, score};
pub use truth::TruthImage;
