//! ROS1 bag v2.0.

use std::path::Path;

use crate::error::{RecordingError, Result};
use crate::source::{Source, SourceInfo, SourceMessage, WarningSink};

/// An open ROS1 bag.
#[derive(Debug)]
pub struct Ros1Bag {
    info: SourceInfo,
}

impl Ros1Bag {
    /// Opens and indexes a bag.
    pub fn open(path: &Path, warnings: &WarningSink) -> Result<Self> {
        let _ = warnings;
        Err(RecordingError::UnknownFormat {
            path: path.to_owned(),
            why: "ROS1 reader not yet built".into(),
        })
    }
}

impl Source for Ros1Bag {
    fn info(&self) -> &SourceInfo {
        &self.info
    }
    fn messages<'s>(
        &'s self,
        _selected: &[bool],
        _warnings: &WarningSink,
    ) -> Box<dyn Iterator<Item = Result<SourceMessage<'s>>> + Send + 's> {
        Box::new(std::iter::empty())
    }
}
