//! A plain MCAP file, through the `mcap` crate.

use std::path::Path;

use crate::error::{RecordingError, Result};
use crate::source::{Source, SourceInfo, SourceMessage, WarningSink};

/// An open MCAP file.
#[derive(Debug)]
pub struct McapSource {
    info: SourceInfo,
}

impl McapSource {
    /// Opens and indexes a bag.
    pub fn open(path: &Path, warnings: &WarningSink) -> Result<Self> {
        let _ = warnings;
        Err(RecordingError::UnknownFormat {
            path: path.to_owned(),
            why: "MCAP reader not yet built".into(),
        })
    }
}

impl Source for McapSource {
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
