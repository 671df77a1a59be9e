//! The semantic classes of the scene, numbered as Cityscapes train ids so label images read
//! like a Cityscapes model's output.
//!
//! | id | class | what in the scene |
//! | --- | --- | --- |
//! | 0 | road | the asphalt of the loop, lane markings included |
//! | 1 | sidewalk | sidewalks, curb faces and curb tops, the car park's concrete floor beside the lane |
//! | 2 | building | buildings, the car park's walls and roof |
//! | 5 | pole | street-light poles |
//! | 8 | vegetation | tree trunks and crowns |
//! | 9 | terrain | grass beyond the sidewalks |
//! | 10 | sky | camera rays that hit nothing |
//! | 13 | car | parked cars and the car driving ahead |
//!
//! The lidar truth (`/lidar/truth`) carries the same ids; for the road walk only three
//! matter: road (0), sidewalk/curb (1), anything else (other).

use serde::Serialize;

/// A surface class (Cityscapes train id as the discriminant).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[repr(u8)]
pub enum Class {
    Road = 0,
    Sidewalk = 1,
    Building = 2,
    Pole = 5,
    Vegetation = 8,
    Terrain = 9,
    Sky = 10,
    Car = 13,
}

impl Class {
    /// The label value written into label images and the lidar truth.
    #[must_use]
    pub const fn id(self) -> u8 {
        self as u8
    }
}
