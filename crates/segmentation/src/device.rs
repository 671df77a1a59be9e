//! Where a model runs: ONNX Runtime's execution providers (CPU, CUDA, TensorRT, OpenVINO).
//!
//! A provider is only there when the loaded `libonnxruntime.so` was built with it (the PyPI
//! `onnxruntime` wheel has the CPU only; `onnxruntime-gpu` adds CUDA and TensorRT;
//! `onnxruntime-openvino` adds OpenVINO) and its own libraries load. An explicitly requested
//! provider that is missing is an error naming what to install, never a silent CPU run; `auto`
//! takes the best that registers and says which.

use std::fmt;
use std::str::FromStr;

use ort::ep::{self, ExecutionProvider as _};
use ort::session::builder::SessionBuilder;

use crate::SegError;

/// Environment variable of the CLI's `--device`.
pub const DEVICE_ENV: &str = "ROADTRUTH_DEVICE";

/// An execution provider, or `Auto` to take the best available.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Device {
    /// ONNX Runtime's own CPU kernels (MLAS).
    #[default]
    Cpu,
    /// NVIDIA CUDA with cuDNN.
    Cuda,
    /// NVIDIA TensorRT (builds an engine per model and input shape on first use).
    TensorRt,
    /// Intel OpenVINO.
    OpenVino,
    /// CUDA, else OpenVINO, else the CPU (with a warning). TensorRT is never picked by `auto`:
    /// its engine build takes minutes, so it is asked for by name.
    Auto,
}

/// The names `--device` accepts, in its help's order.
pub const DEVICE_NAMES: &[&str] = &["cpu", "cuda", "tensorrt", "openvino", "auto"];

impl Device {
    /// The name `--device` takes and results report.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Cpu => "cpu",
            Self::Cuda => "cuda",
            Self::TensorRt => "tensorrt",
            Self::OpenVino => "openvino",
            Self::Auto => "auto",
        }
    }

    /// ONNX Runtime's name of the provider.
    #[must_use]
    pub const fn provider_name(self) -> &'static str {
        match self {
            Self::Cpu | Self::Auto => "CPUExecutionProvider",
            Self::Cuda => "CUDAExecutionProvider",
            Self::TensorRt => "TensorrtExecutionProvider",
            Self::OpenVino => "OpenVINOExecutionProvider",
        }
    }

    /// What to install to get the provider.
    #[must_use]
    pub const fn install_hint(self) -> &'static str {
        match self {
            Self::Cpu | Self::Auto => "the onnxruntime wheel (`make setup`)",
            Self::Cuda => {
                "the GPU build of ONNX Runtime: `pip install onnxruntime-gpu==1.31.1` (it needs the \
                 NVIDIA driver, CUDA 12 and cuDNN 9 on the loader path), then point \
                 ROADTRUTH_ORT_LIBRARY at its onnxruntime/capi/libonnxruntime.so.1.31.1 (see \
                 README, \"GPU\")"
            }
            Self::TensorRt => {
                "the GPU build of ONNX Runtime: `pip install onnxruntime-gpu==1.31.1` plus TensorRT 10 \
                 (`pip install tensorrt-cu12` or NVIDIA's packages) on the loader path, then point \
                 ROADTRUTH_ORT_LIBRARY at its onnxruntime/capi/libonnxruntime.so.1.31.1 (see \
                 README, \"GPU\")"
            }
            Self::OpenVino => {
                "the OpenVINO build of ONNX Runtime: `pip install onnxruntime-openvino` (with \
                 OpenVINO's libraries), then point ROADTRUTH_ORT_LIBRARY at its \
                 onnxruntime/capi/libonnxruntime.so"
            }
        }
    }

    /// Whether the loaded library was built with the provider (not yet whether it loads).
    pub fn compiled_in(self) -> Result<bool, SegError> {
        let available = match self {
            Self::Cpu | Self::Auto => Ok(true),
            Self::Cuda => ep::CUDA::is_available(),
            Self::TensorRt => ep::TensorRT::is_available(),
            Self::OpenVino => ep::OpenVINO::is_available(),
        };
        available.map_err(|e| SegError::ort("listing the execution providers", e))
    }

    /// The providers of the loaded library, by `--device` name.
    pub fn compiled_in_list() -> Result<Vec<&'static str>, SegError> {
        let mut names = Vec::new();
        for d in [Self::Cpu, Self::Cuda, Self::TensorRt, Self::OpenVino] {
            if d.compiled_in()? {
                names.push(d.name());
            }
        }
        Ok(names)
    }
}

impl fmt::Display for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A `--device` value that is none of [`DEVICE_NAMES`].
#[derive(Debug, Clone, thiserror::Error)]
#[error("device `{0}` is not one of cpu, cuda, tensorrt, openvino, auto")]
pub struct UnknownDevice(pub String);

impl FromStr for Device {
    type Err = UnknownDevice;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s.trim().to_ascii_lowercase().as_str() {
            "cpu" => Self::Cpu,
            "cuda" | "gpu" => Self::Cuda,
            "tensorrt" | "trt" => Self::TensorRt,
            "openvino" => Self::OpenVino,
            "auto" => Self::Auto,
            _ => return Err(UnknownDevice(s.to_owned())),
        })
    }
}

/// Registers `device`'s provider on `builder`; returns the builder and the provider chosen
/// (for `Auto`, the first of CUDA, OpenVINO that registers, else the CPU with a warning).
pub(crate) fn register(
    builder: SessionBuilder,
    device: Device,
    library: &std::path::Path,
) -> Result<(SessionBuilder, Device), SegError> {
    if device == Device::Auto {
        let mut builder = builder;
        let mut tried = Vec::new();
        for candidate in [Device::Cuda, Device::OpenVino] {
            if !candidate.compiled_in()? {
                continue;
            }
            match try_register(builder, candidate) {
                Ok(b) => {
                    tracing::info!(device = candidate.name(), "--device auto chose {candidate}");
                    return Ok((b, candidate));
                }
                Err((b, e)) => {
                    tried.push(format!("{candidate}: {e}"));
                    builder = b;
                }
            }
        }
        let why = if tried.is_empty() {
            format!(
                "{} has no GPU execution provider (it has: {})",
                library.display(),
                Device::compiled_in_list()?.join(", ")
            )
        } else {
            format!(
                "no GPU execution provider registered ({})",
                tried.join("; ")
            )
        };
        tracing::warn!(
            "--device auto: {why}; running on the CPU. For CUDA install {}",
            Device::Cuda.install_hint()
        );
        return register(builder, Device::Cpu, library);
    }
    if device == Device::Cpu {
        return Ok((builder, Device::Cpu));
    }
    if !device.compiled_in()? {
        return Err(SegError::Runtime(format!(
            "--device {device}: the ONNX Runtime library {} has no {} (it has: {}); install {}",
            library.display(),
            device.provider_name(),
            Device::compiled_in_list()?.join(", "),
            device.install_hint()
        )));
    }
    try_register(builder, device)
        .map_err(|(_, e)| {
            SegError::Runtime(format!(
                "--device {device}: {} is in {} but could not start: {e}; install {}",
                device.provider_name(),
                library.display(),
                device.install_hint()
            ))
        })
        .map(|b| (b, device))
}

/// Registers one provider, failing (with the builder back) instead of falling back.
fn try_register(
    builder: SessionBuilder,
    device: Device,
) -> Result<SessionBuilder, (SessionBuilder, String)> {
    let dispatch = match device {
        Device::Cuda => ep::CUDA::default().build(),
        Device::TensorRt => ep::TensorRT::default().build(),
        Device::OpenVino => ep::OpenVINO::default().build(),
        Device::Cpu | Device::Auto => return Ok(builder),
    };
    builder
        .with_execution_providers([dispatch.error_on_failure()])
        .map_err(|e| {
            let message = e.to_string();
            (e.recover(), message)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_names_parse_back_and_an_unknown_one_is_named() {
        for name in DEVICE_NAMES {
            let d: Device = name.parse().expect("known");
            assert_eq!(d.name(), *name);
        }
        let e = "tpu".parse::<Device>().expect_err("unknown");
        assert!(e.to_string().contains("`tpu`") && e.to_string().contains("openvino"));
    }
}
