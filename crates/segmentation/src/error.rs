//! The one error type of the crate: every variant names the file, field or value a user must fix.

use std::path::PathBuf;

/// Why a segmentation source could not be opened or run.
#[derive(Debug, thiserror::Error)]
pub enum SegError {
    /// A file could not be read or written.
    #[error("cannot read {path}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The manifest is not valid TOML or does not have the expected shape.
    #[error("manifest {path}: {message}")]
    ManifestSyntax { path: PathBuf, message: String },
    /// One field of the manifest is wrong, by itself or against the ONNX graph.
    #[error("manifest {path}: `{field}`: {message}")]
    ManifestField {
        path: PathBuf,
        field: String,
        message: String,
    },
    /// A `--model` argument in none of the accepted forms.
    #[error(
        "model `{given}` is not understood; use `onnx:MANIFEST.toml`, `label-topic:TOPIC` or `label-dir:FOLDER`"
    )]
    ModelSpec { given: String },
    /// The ONNX Runtime shared library is missing, unloadable or too old.
    #[error("{0}")]
    Runtime(String),
    /// ONNX Runtime refused the model or failed while running it.
    #[error("ONNX Runtime, {context}: {message}")]
    Ort { context: String, message: String },
    /// A label image cannot be read as class ids.
    #[error("label image {what}: {message}")]
    Label { what: String, message: String },
    /// An input image is unusable (empty, or over the size cap).
    #[error("image: {0}")]
    Image(String),
}

impl SegError {
    /// True when the machine, not the user's input, is at fault (e.g. no ONNX Runtime library):
    /// the binary maps this to its environment exit code.
    #[must_use]
    pub fn is_environment(&self) -> bool {
        match self {
            Self::Runtime(_) | Self::Ort { .. } => true,
            Self::Io { source, .. } => !matches!(
                source.kind(),
                std::io::ErrorKind::NotFound | std::io::ErrorKind::PermissionDenied
            ),
            _ => false,
        }
    }

    pub(crate) fn ort(context: impl Into<String>, e: impl std::fmt::Display) -> Self {
        Self::Ort {
            context: context.into(),
            message: e.to_string(),
        }
    }
}
