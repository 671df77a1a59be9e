//! Segmentation sources for roadtruth: a model's answer to "which pixels are road?".
//!
//! Three kinds (SPEC §2 `model`, parsed by [`ModelSpec`]): ONNX models run through ONNX Runtime
//! exactly as their [`Manifest`] says they were trained to be fed ([`OnnxSegmenter`]); label
//! images inside a recording ([`label_image_to_mask`]); and folders of label PNGs
//! ([`LabelDir`]). All of them produce a `roadtruth_types::RoadMask` at the image's resolution.
//! Decoding recordings is not this crate's job: callers hand it `image::RgbImage`s.
//!
//! Start reading at [`Manifest`] (the format is documented in `models/README.md`), then
//! [`OnnxSegmenter::new`] and [`golden::check_golden`].

pub mod device;
mod error;
pub mod fixtures;
pub mod golden;
pub mod kernels;
mod label;
pub mod manifest;
mod onnx;
pub mod preprocess;
mod proto;
pub mod runtime;
mod spec;

pub use device::Device;
pub use error::SegError;
pub use label::{LabelDir, LabelRule, label_image_to_mask, label_png_to_mask};
pub use manifest::Manifest;
pub use onnx::{
    ClassMap, GraphInfo, OnnxSegmenter, Probe, SessionPool, SharedSegmenter, Timings,
    class_map_to_mask, shared_segmenter,
};
pub use roadtruth_types::RoadMask;
pub use runtime::RuntimeOptions;
pub use spec::ModelSpec;
