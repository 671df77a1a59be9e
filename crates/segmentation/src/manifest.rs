//! The model manifest: a TOML file beside the `.onnx` saying how the model was trained to be fed
//! and how to read its answer. `models/README.md` documents every key.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::SegError;

/// Largest input side a manifest may ask for; bigger is a typo, not a model.
pub const MAX_INPUT_SIDE: u32 = 8192;

/// Axis order of a 4-D image tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Layout {
    /// Batch, channel, height, width (PyTorch's order).
    #[serde(rename = "NCHW")]
    Nchw,
    /// Batch, height, width, channel (TensorFlow's order).
    #[serde(rename = "NHWC")]
    Nhwc,
}

impl Layout {
    /// The manifest spelling.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Nchw => "NCHW",
            Self::Nhwc => "NHWC",
        }
    }
}

/// Order of the three colour channels in the input tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ChannelOrder {
    #[serde(rename = "RGB")]
    Rgb,
    /// Channel 0 is blue (OpenCV's `imread` order).
    #[serde(rename = "BGR")]
    Bgr,
}

impl ChannelOrder {
    /// For tensor channel `c`, the index into an RGB pixel.
    #[must_use]
    pub fn source_channel(self, c: usize) -> usize {
        match self {
            Self::Rgb => c,
            Self::Bgr => 2 - c,
        }
    }

    /// The manifest spelling.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgb => "RGB",
            Self::Bgr => "BGR",
        }
    }

    /// The other order.
    #[must_use]
    pub fn swapped(self) -> Self {
        match self {
            Self::Rgb => Self::Bgr,
            Self::Bgr => Self::Rgb,
        }
    }
}

/// How the image is brought to the model's input size. Both stretch the whole image (no crop, no
/// padding), so the output maps back onto the whole image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ResizeMethod {
    /// Bilinear with half-pixel centres and no antialiasing: OpenCV's `INTER_LINEAR`.
    Bilinear,
    /// Nearest neighbour with half-pixel centres.
    Nearest,
}

/// What the output tensor holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputKind {
    /// One score per class (the class axis set by `output.layout`); the class is the argmax.
    Logits,
    /// The class id per pixel (integer tensor, `[N,H,W]` or with a size-1 class axis).
    ClassIds,
}

/// One value-scaling step, applied per channel in tensor channel order.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub enum Step {
    Subtract([f32; 3]),
    Divide([f32; 3]),
    Multiply([f32; 3]),
    Add([f32; 3]),
}

impl Step {
    /// Applies the step to one value of tensor channel `c`.
    #[must_use]
    pub fn apply(self, c: usize, v: f32) -> f32 {
        match self {
            Self::Subtract(k) => v - k[c],
            Self::Divide(k) => v / k[c],
            Self::Multiply(k) => v * k[c],
            Self::Add(k) => v + k[c],
        }
    }

    /// The step's manifest keyword.
    #[must_use]
    pub fn keyword(self) -> &'static str {
        match self {
            Self::Subtract(_) => "subtract",
            Self::Divide(_) => "divide",
            Self::Multiply(_) => "multiply",
            Self::Add(_) => "add",
        }
    }

    /// The same step with its per-channel values in reverse order.
    #[must_use]
    pub fn reversed(self) -> Self {
        let r = |k: [f32; 3]| [k[2], k[1], k[0]];
        match self {
            Self::Subtract(k) => Self::Subtract(r(k)),
            Self::Divide(k) => Self::Divide(r(k)),
            Self::Multiply(k) => Self::Multiply(r(k)),
            Self::Add(k) => Self::Add(r(k)),
        }
    }

    fn values(self) -> [f32; 3] {
        match self {
            Self::Subtract(k) | Self::Divide(k) | Self::Multiply(k) | Self::Add(k) => k,
        }
    }
}

impl std::fmt::Display for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let k = self.values();
        if k[0].to_bits() == k[1].to_bits() && k[1].to_bits() == k[2].to_bits() {
            write!(f, "{} = {}", self.keyword(), k[0])
        } else {
            write!(f, "{} = [{}, {}, {}]", self.keyword(), k[0], k[1], k[2])
        }
    }
}

/// Applies `steps` in order to a value of tensor channel `c` (0..255 input).
#[must_use]
pub fn apply_steps(steps: &[Step], c: usize, v: f32) -> f32 {
    steps.iter().fold(v, |v, s| s.apply(c, v))
}

/// The model's input: name, size, layout and how pixels become tensor values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InputSpec {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub layout: Layout,
    pub channel_order: ChannelOrder,
    pub resize: ResizeMethod,
    /// Ordered value steps applied to 0..255 pixel values, in tensor channel order.
    pub normalize: Vec<Step>,
}

/// The model's output and which classes mean road.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutputSpec {
    pub name: String,
    pub kind: OutputKind,
    /// Where the class axis is for `logits` (NCHW: axis 1, NHWC: axis 3).
    pub layout: Layout,
    /// Number of classes, when the manifest states it (else taken from the graph).
    pub classes: Option<u32>,
    pub road_ids: Vec<u16>,
    pub ignore_ids: Vec<u16>,
}

/// Expected logits at one output pixel of a golden case.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoldenLogits {
    pub row: u32,
    pub col: u32,
    pub values: Vec<f32>,
}

/// Reference results for a constant-colour image at exactly the input size (no resize), from
/// an independent run of the model; `model check` compares against them step by step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoldenCase {
    /// What the case is and where its numbers come from.
    pub name: String,
    /// The colour of every pixel, as R, G, B (0..255).
    pub fill_rgb: [u8; 3],
    /// Expected input tensor value per tensor channel.
    pub input_values: Option<[f32; 3]>,
    /// Absolute tolerance on input values (default 1e-6).
    #[serde(default = "default_input_tolerance")]
    pub input_tolerance: f32,
    /// Absolute tolerance on logits (default 1e-3).
    #[serde(default = "default_logit_tolerance")]
    pub logit_tolerance: f32,
    #[serde(default)]
    pub logits: Vec<GoldenLogits>,
    /// `[class, pixels]` pairs of the argmax map over the whole output; absent classes are 0.
    #[serde(default)]
    pub argmax_histogram: Vec<[u64; 2]>,
    /// Allowed difference per class, as a fraction of all output pixels (default 0.001).
    #[serde(default = "default_histogram_tolerance")]
    pub histogram_tolerance: f64,
    /// Fraction of road pixels in the bottom half of the output.
    pub road_fraction_bottom_half: Option<f64>,
    /// Allowed difference of that fraction (default 1e-3).
    #[serde(default = "default_fraction_tolerance")]
    pub road_fraction_tolerance: f64,
    /// Tolerances on other execution providers, by `--device` name (`[golden.providers.cuda]`),
    /// where their arithmetic differs (fp16, fused kernels); unset keys keep the ones above.
    #[serde(default)]
    pub providers: std::collections::BTreeMap<String, ProviderTolerances>,
}

/// A golden case's tolerances on one execution provider.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProviderTolerances {
    pub input_tolerance: Option<f32>,
    pub logit_tolerance: Option<f32>,
    pub histogram_tolerance: Option<f64>,
    pub road_fraction_tolerance: Option<f64>,
}

/// A golden case's tolerances as they apply on one provider.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    pub input: f32,
    pub logit: f32,
    pub histogram: f64,
    pub road_fraction: f64,
}

impl GoldenCase {
    /// The tolerances on `device` (its `providers` entry over the case's own).
    #[must_use]
    pub fn tolerances(&self, device: crate::Device) -> Tolerances {
        let p = self
            .providers
            .get(device.name())
            .cloned()
            .unwrap_or_default();
        Tolerances {
            input: p.input_tolerance.unwrap_or(self.input_tolerance),
            logit: p.logit_tolerance.unwrap_or(self.logit_tolerance),
            histogram: p.histogram_tolerance.unwrap_or(self.histogram_tolerance),
            road_fraction: p
                .road_fraction_tolerance
                .unwrap_or(self.road_fraction_tolerance),
        }
    }
}

fn default_input_tolerance() -> f32 {
    1e-6
}
fn default_logit_tolerance() -> f32 {
    1e-3
}
fn default_histogram_tolerance() -> f64 {
    1e-3
}
fn default_fraction_tolerance() -> f64 {
    1e-3
}

/// A validated model manifest; paths are resolved against the manifest's folder.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Manifest {
    /// The manifest file itself.
    pub path: PathBuf,
    /// A human name (defaults to the manifest's file stem).
    pub name: String,
    /// The ONNX file, resolved.
    pub onnx: PathBuf,
    /// The `onnx` key as written: a relative path is resolved against the manifest's folder.
    #[serde(skip)]
    pub onnx_as_written: PathBuf,
    pub input: InputSpec,
    pub output: OutputSpec,
    pub golden: Vec<GoldenCase>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawManifest {
    name: Option<String>,
    onnx: PathBuf,
    input: RawInput,
    output: RawOutput,
    #[serde(default)]
    golden: Vec<GoldenCase>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInput {
    name: String,
    width: u32,
    height: u32,
    layout: Layout,
    channel_order: ChannelOrder,
    resize: ResizeMethod,
    #[serde(default)]
    normalize: Vec<toml::Table>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOutput {
    name: String,
    kind: OutputKind,
    #[serde(default = "default_output_layout")]
    layout: Layout,
    classes: Option<u32>,
    road_ids: Vec<u16>,
    #[serde(default)]
    ignore_ids: Vec<u16>,
}

fn default_output_layout() -> Layout {
    Layout::Nchw
}

impl Manifest {
    /// Reads and validates a manifest; the ONNX path is resolved against the manifest's folder.
    pub fn load(path: &Path) -> Result<Self, SegError> {
        let text = std::fs::read_to_string(path).map_err(|source| SegError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses manifest text as if it were read from `path` (used for relative paths and errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self, SegError> {
        let raw: RawManifest = toml::from_str(text).map_err(|e| SegError::ManifestSyntax {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let field = |field: &str, message: String| SegError::ManifestField {
            path: path.to_path_buf(),
            field: field.to_string(),
            message,
        };
        let RawInput {
            name: input_name,
            width,
            height,
            layout,
            channel_order,
            resize,
            normalize,
        } = raw.input;
        for (key, v) in [("input.width", width), ("input.height", height)] {
            if v == 0 || v > MAX_INPUT_SIDE {
                return Err(field(key, format!("{v} is outside 1..={MAX_INPUT_SIDE}")));
            }
        }
        let normalize = normalize
            .iter()
            .enumerate()
            .map(|(i, t)| parse_step(t).map_err(|m| field(&format!("input.normalize[{i}]"), m)))
            .collect::<Result<Vec<_>, _>>()?;
        let RawOutput {
            name: output_name,
            kind,
            layout: output_layout,
            classes,
            road_ids,
            ignore_ids,
        } = raw.output;
        if road_ids.is_empty() {
            return Err(field(
                "output.road_ids",
                "is empty; list the class id(s) that mean road".into(),
            ));
        }
        if let Some(n) = classes {
            if n == 0 || n > u32::from(u16::MAX) {
                return Err(field("output.classes", format!("{n} is outside 1..=65535")));
            }
            for (key, ids) in [
                ("output.road_ids", &road_ids),
                ("output.ignore_ids", &ignore_ids),
            ] {
                if let Some(bad) = ids.iter().find(|&&id| u32::from(id) >= n) {
                    return Err(field(
                        key,
                        format!(
                            "class {bad} is outside the output's {n} classes (0..={})",
                            n - 1
                        ),
                    ));
                }
            }
        }
        if let Some(both) = road_ids.iter().find(|id| ignore_ids.contains(id)) {
            return Err(field(
                "output.ignore_ids",
                format!("class {both} is also in output.road_ids"),
            ));
        }
        let folder = path.parent().unwrap_or_else(|| Path::new("."));
        let onnx_as_written = raw.onnx;
        let onnx = if onnx_as_written.is_absolute() {
            onnx_as_written.clone()
        } else {
            folder.join(&onnx_as_written)
        };
        for (i, g) in raw.golden.iter().enumerate() {
            if let Some(bad) = g
                .providers
                .keys()
                .find(|k| k.parse::<crate::Device>().is_err() || *k == "auto")
            {
                return Err(field(
                    &format!("golden[{i}].providers.{bad}"),
                    "is not a device: use cpu, cuda, tensorrt or openvino".to_owned(),
                ));
            }
            if let Some(l) = g.logits.iter().find(|l| l.row >= height || l.col >= width) {
                return Err(field(
                    &format!("golden[{i}].logits"),
                    format!(
                        "pixel (row {}, col {}) is outside the {width}×{height} output",
                        l.row, l.col
                    ),
                ));
            }
        }
        let name = raw.name.unwrap_or_else(|| {
            path.file_stem()
                .map_or_else(|| "model".to_string(), |s| s.to_string_lossy().into_owned())
        });
        Ok(Self {
            path: path.to_path_buf(),
            name,
            onnx,
            onnx_as_written,
            input: InputSpec {
                name: input_name,
                width,
                height,
                layout,
                channel_order,
                resize,
                normalize,
            },
            output: OutputSpec {
                name: output_name,
                kind,
                layout: output_layout,
                classes,
                road_ids,
                ignore_ids,
            },
            golden: raw.golden,
        })
    }

    /// SHA-256 (hex) of the manifest bytes followed by the ONNX bytes: the model's provenance.
    /// Unreadable files hash as empty, so the value still differs from a readable model's.
    #[must_use]
    pub fn sha256(&self) -> String {
        let mut h = Sha256::new();
        for p in [&self.path, &self.onnx] {
            h.update(std::fs::read(p).unwrap_or_default());
        }
        hex(&h.finalize())
    }

    /// SHA-256 (hex) of the ONNX file alone.
    pub fn onnx_sha256(&self) -> Result<String, SegError> {
        let bytes = std::fs::read(&self.onnx).map_err(|source| SegError::Io {
            path: self.onnx.clone(),
            source,
        })?;
        Ok(hex(&Sha256::digest(&bytes)))
    }

    /// The error for an `onnx` file that does not exist; for a relative path it says which
    /// folder the path was resolved from and how to point at another file.
    pub(crate) fn missing_onnx(&self) -> SegError {
        let folder = self.path.parent().unwrap_or_else(|| Path::new("."));
        let relative =
            self.onnx_as_written.is_relative() && self.onnx == folder.join(&self.onnx_as_written);
        let message = if relative {
            let shown = if folder.as_os_str().is_empty() {
                Path::new(".")
            } else {
                folder
            };
            format!(
                "{} does not exist: the relative path `{}` is resolved from the manifest's folder \
                 {}, not the working folder (write it relative to the manifest or absolute, or \
                 try another file with `roadtruth model check MANIFEST --onnx FILE`)",
                self.onnx.display(),
                self.onnx_as_written.display(),
                shown.display()
            )
        } else {
            format!("{} does not exist", self.onnx.display())
        };
        self.field_error("onnx", message)
    }

    pub(crate) fn field_error(&self, field: &str, message: impl Into<String>) -> SegError {
        SegError::ManifestField {
            path: self.path.clone(),
            field: field.to_string(),
            message: message.into(),
        }
    }
}

fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes.iter().fold(String::new(), |mut s, b| {
        let _ = write!(s, "{b:02x}");
        s
    })
}

/// `{ subtract = [a, b, c] }` or `{ divide = 255 }`: exactly one keyword, a number or three.
fn parse_step(t: &toml::Table) -> Result<Step, String> {
    let mut entries = t.iter();
    let (Some((key, value)), None) = (entries.next(), entries.next()) else {
        return Err(
            "each step is one key: `{ subtract = [..] }`, `{ divide = .. }`, `{ multiply = .. }` or `{ add = .. }`"
                .into(),
        );
    };
    let number = |v: &toml::Value| match v {
        toml::Value::Float(f) => Some(*f as f32),
        toml::Value::Integer(i) => Some(*i as f32),
        _ => None,
    };
    let k = match value {
        toml::Value::Array(a) if a.len() == 3 => {
            let mut k = [0.0f32; 3];
            for (slot, v) in k.iter_mut().zip(a) {
                *slot = number(v).ok_or_else(|| format!("`{key}` values must be numbers"))?;
            }
            k
        }
        v => {
            let x = number(v).ok_or_else(|| {
                format!("`{key}` takes a number or a list of 3 numbers (one per channel)")
            })?;
            [x; 3]
        }
    };
    if !k.iter().all(|x| x.is_finite()) {
        return Err(format!("`{key}` values must be finite"));
    }
    match key.as_str() {
        "subtract" => Ok(Step::Subtract(k)),
        "add" => Ok(Step::Add(k)),
        "multiply" => Ok(Step::Multiply(k)),
        "divide" if k.contains(&0.0) => Err("`divide` by 0".into()),
        "divide" => Ok(Step::Divide(k)),
        other => Err(format!(
            "unknown step `{other}`; use subtract, divide, multiply or add"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = r#"
onnx = "m.onnx"
[input]
name = "input"
width = 8
height = 4
layout = "NCHW"
channel_order = "BGR"
resize = "bilinear"
normalize = [{ subtract = [1, 2, 3] }, { divide = 255 }]
[output]
name = "logits"
kind = "logits"
classes = 3
road_ids = [0]
"#;

    #[test]
    fn a_manifest_resolves_the_onnx_path_against_its_folder_and_keeps_step_order() {
        let m = Manifest::parse(BASE, Path::new("/models/a.toml")).expect("valid");
        assert_eq!(m.onnx, Path::new("/models/m.onnx"));
        assert_eq!(m.name, "a");
        assert_eq!(
            m.input.normalize,
            vec![Step::Subtract([1.0, 2.0, 3.0]), Step::Divide([255.0; 3])]
        );
        assert!((apply_steps(&m.input.normalize, 2, 258.0) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn a_road_id_outside_the_classes_names_the_field() {
        let text = BASE.replace("road_ids = [0]", "road_ids = [3]");
        let e = Manifest::parse(&text, Path::new("a.toml")).expect_err("invalid");
        let msg = e.to_string();
        assert!(
            msg.contains("`output.road_ids`") && msg.contains("class 3"),
            "{msg}"
        );
    }

    #[test]
    fn an_unknown_step_or_key_is_an_error_naming_it() {
        let text = BASE.replace("{ divide = 255 }", "{ scale = 255 }");
        let msg = Manifest::parse(&text, Path::new("a.toml"))
            .expect_err("invalid")
            .to_string();
        assert!(
            msg.contains("input.normalize[1]") && msg.contains("scale"),
            "{msg}"
        );
        let text = BASE.replace("resize = \"bilinear\"", "resize = \"bilinear\"\nmean = 3");
        let msg = Manifest::parse(&text, Path::new("a.toml"))
            .expect_err("invalid")
            .to_string();
        assert!(msg.contains("mean"), "{msg}");
    }
}
