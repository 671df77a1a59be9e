//! The `--model` argument (SPEC §2 `model`): which segmentation source to score.

use std::path::PathBuf;
use std::str::FromStr;

use crate::SegError;

/// A segmentation source: `onnx:MANIFEST`, `label-topic:NAME` or `label-dir:PATH`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelSpec {
    /// A model run by roadtruth, described by its manifest (TOML).
    Onnx(PathBuf),
    /// Label images (class ids) inside the recording, on this topic.
    LabelTopic(String),
    /// One label PNG per frame in this folder.
    LabelDir(PathBuf),
}

impl FromStr for ModelSpec {
    type Err = SegError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || SegError::ModelSpec {
            given: s.to_string(),
        };
        let (kind, rest) = s.split_once(':').ok_or_else(bad)?;
        if rest.is_empty() {
            return Err(bad());
        }
        match kind {
            "onnx" => Ok(Self::Onnx(PathBuf::from(rest))),
            "label-topic" => Ok(Self::LabelTopic(rest.to_string())),
            "label-dir" => Ok(Self::LabelDir(PathBuf::from(rest))),
            _ => Err(bad()),
        }
    }
}

impl std::fmt::Display for ModelSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Onnx(p) => write!(f, "onnx:{}", p.display()),
            Self::LabelTopic(t) => write!(f, "label-topic:{t}"),
            Self::LabelDir(p) => write!(f, "label-dir:{}", p.display()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_three_forms_parse_and_print_back() {
        for s in [
            "onnx:models/espnet_p2_q8.toml",
            "label-topic:/camera/labels",
            "label-dir:/data/labels",
        ] {
            let spec: ModelSpec = s.parse().expect("valid");
            assert_eq!(spec.to_string(), s);
        }
        assert_eq!(
            "label-topic:/a:b".parse::<ModelSpec>().expect("valid"),
            ModelSpec::LabelTopic("/a:b".into())
        );
    }

    #[test]
    fn an_unknown_form_names_the_accepted_ones() {
        for s in ["espnet.onnx", "onnx:", "torch:model.pt"] {
            let msg = s.parse::<ModelSpec>().expect_err("invalid").to_string();
            assert!(
                msg.contains("onnx:MANIFEST") && msg.contains("label-dir:") && msg.contains(s),
                "{msg}"
            );
        }
    }
}
