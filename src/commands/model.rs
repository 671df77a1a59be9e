//! `roadtruth model check`: does the manifest feed the model the way it was trained? Validates
//! the manifest against the graph, compares the golden values step by step, runs one image
//! (writing its road overlay only with `--overlay`) and reports the road fraction and timings.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow};
use image::{Rgb, RgbImage};
use roadtruth_segmentation::golden::{GoldenReport, check_golden, road_fraction_warning};
use roadtruth_segmentation::manifest::Layout;
use roadtruth_segmentation::{Manifest, OnnxSegmenter, RoadMask, RuntimeOptions, SegError};
use serde::Serialize;

use crate::cli::{ModelArgs, ModelCheckArgs, ModelCommand};
use crate::exit::Failure;

/// Runs a `model` subcommand.
pub fn run(args: &ModelArgs) -> Result<(), Failure> {
    match &args.command {
        ModelCommand::Check(a) => check(a),
    }
}

fn seg_failure(e: SegError) -> Failure {
    if e.is_environment() {
        Failure::Environment(e.into())
    } else {
        Failure::BadInput(e.into())
    }
}

#[derive(Debug, Serialize)]
struct Timing {
    session_ms: f64,
    preprocess_ms: f64,
    inference_ms: f64,
    postprocess_ms: f64,
    runs: u32,
}

#[derive(Debug, Serialize)]
struct Report {
    ok: bool,
    manifest: PathBuf,
    name: String,
    onnx: PathBuf,
    onnx_sha256: String,
    model_sha256: String,
    ort_library: PathBuf,
    intra_threads: usize,
    /// Nodes of the graph run on roadtruth's own exact kernels instead of ONNX Runtime's.
    own_kernel_nodes: usize,
    /// The execution provider the checks ran on (`--device`, `auto` resolved).
    device: &'static str,
    input_name: String,
    /// The shape fed to the graph.
    input_shape: Vec<i64>,
    /// The input shape as the graph declares it (-1 = dynamic).
    graph_input_shape: Vec<i64>,
    output_name: String,
    output_shape: Vec<i64>,
    classes: Option<u32>,
    road_ids: Vec<u16>,
    ignore_ids: Vec<u16>,
    image: Option<PathBuf>,
    image_size: [u32; 2],
    road_fraction: f64,
    road_fraction_bottom_half: f64,
    ignored_fraction: f64,
    /// The road overlay PNG (`--overlay`), when one was asked for.
    overlay: Option<PathBuf>,
    ms_per_image: f64,
    timing: Timing,
    golden: Vec<GoldenReport>,
    warnings: Vec<String>,
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn check(args: &ModelCheckArgs) -> Result<(), Failure> {
    let mut manifest = Manifest::load(&args.manifest).map_err(seg_failure)?;
    if let Some(onnx) = &args.onnx {
        manifest.onnx.clone_from(onnx);
    }
    let options = RuntimeOptions {
        intra_threads: args.threads,
        ort_library: args.ort_library.clone(),
        device: args.device,
        batch: 1,
        sessions: 1,
        intra_spinning: RuntimeOptions::spinning_from_env(),
        ort_kernels_only: RuntimeOptions::ort_kernels_only_from_env(),
    };
    let started = Instant::now();
    let mut seg = OnnxSegmenter::new(&manifest, &options).map_err(seg_failure)?;
    let session_ms = ms(started.elapsed());
    let ort_library = roadtruth_segmentation::runtime::runtime(&options)
        .map_err(seg_failure)?
        .library
        .clone();
    let golden = check_golden(&mut seg).map_err(seg_failure)?;

    let mut warnings = Vec::new();
    let (rgb, real_image) = if let Some(path) = &args.image {
        let rgb = image::open(path)
            .with_context(|| format!("reading image {}", path.display()))
            .map_err(Failure::BadInput)?
            .to_rgb8();
        (rgb, true)
    } else {
        let fill = manifest
            .golden
            .first()
            .map_or([128, 128, 128], |g| g.fill_rgb);
        warnings.push(format!(
            "no --image: ran a constant image of RGB {fill:?}, so the road fraction says little; pass a road photo"
        ));
        let rgb = RgbImage::from_pixel(manifest.input.width, manifest.input.height, Rgb(fill));
        (rgb, false)
    };
    let mut totals = Vec::new();
    let mut stages = Vec::new();
    let mut mask = None;
    for _ in 0..args.runs {
        let t = Instant::now();
        mask = Some(seg.segment(&rgb).map_err(seg_failure)?);
        totals.push(ms(t.elapsed()));
        stages.push(seg.last_timings());
    }
    let mask = mask.ok_or_else(|| Failure::Environment(anyhow!("no run was made")))?;
    totals.sort_by(f64::total_cmp);
    let median = totals[totals.len() / 2];
    let mid = |f: fn(&roadtruth_segmentation::Timings) -> Duration| {
        let mut v: Vec<f64> = stages.iter().map(|t| ms(f(t))).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let road_fraction = mask.road_fraction();
    let bottom = bottom_half_fraction(&mask);
    if real_image && let Some(w) = road_fraction_warning(road_fraction) {
        warnings.push(w);
    }
    if manifest.golden.is_empty() {
        warnings.push(
            "the manifest has no [[golden]] cases: a wrong channel order keeps the road fraction plausible \
             and cannot be caught without them (see models/README.md)"
                .into(),
        );
    }
    // The overlay is written only when asked for: a check leaves nothing behind by default.
    if let Some(path) = &args.overlay {
        write_overlay(&rgb, &mask, path).map_err(Failure::BadInput)?;
    }

    let input = &manifest.input;
    let (h, w) = (i64::from(input.height), i64::from(input.width));
    let input_shape = match input.layout {
        Layout::Nchw => vec![1, 3, h, w],
        Layout::Nhwc => vec![1, h, w, 3],
    };
    let golden_ok = golden.iter().all(|g| g.passed);
    let report = Report {
        ok: golden_ok,
        manifest: manifest.path.clone(),
        name: manifest.name.clone(),
        onnx: manifest.onnx.clone(),
        onnx_sha256: manifest.onnx_sha256().map_err(seg_failure)?,
        model_sha256: manifest.sha256(),
        ort_library,
        intra_threads: args.threads,
        own_kernel_nodes: seg.own_kernel_nodes(),
        device: seg.device().name(),
        input_name: input.name.clone(),
        input_shape,
        graph_input_shape: seg.graph().input_shape.clone(),
        output_name: manifest.output.name.clone(),
        output_shape: seg.last_output_shape().to_vec(),
        classes: seg.graph().classes,
        road_ids: manifest.output.road_ids.clone(),
        ignore_ids: manifest.output.ignore_ids.clone(),
        image: args.image.clone(),
        image_size: [rgb.width(), rgb.height()],
        road_fraction,
        road_fraction_bottom_half: bottom,
        ignored_fraction: fraction_of(&mask.data, RoadMask::IGNORED),
        overlay: args.overlay.clone(),
        ms_per_image: median,
        timing: Timing {
            session_ms,
            preprocess_ms: mid(|t| t.preprocess),
            inference_ms: mid(|t| t.inference),
            postprocess_ms: mid(|t| t.postprocess),
            runs: args.runs,
        },
        golden,
        warnings,
    };
    let text = if args.json {
        let mut s = serde_json::to_string_pretty(&report)
            .context("serialising the report")
            .map_err(Failure::Environment)?;
        s.push('\n');
        s
    } else {
        human(&report, &manifest)
    };
    std::io::stdout()
        .lock()
        .write_all(text.as_bytes())
        .context("writing to stdout")
        .map_err(Failure::Environment)?;
    if golden_ok {
        Ok(())
    } else {
        let failed: Vec<&str> = report
            .golden
            .iter()
            .filter(|g| !g.passed)
            .map(|g| g.case.as_str())
            .collect();
        Err(Failure::CheckFailed(anyhow!(
            "the manifest does not reproduce its golden values ({}); see the findings above",
            failed.join("; ")
        )))
    }
}

fn fraction_of(data: &[u8], value: u8) -> f64 {
    if data.is_empty() {
        return 0.0;
    }
    data.iter().filter(|&&b| b == value).count() as f64 / data.len() as f64
}

fn bottom_half_fraction(mask: &RoadMask) -> f64 {
    let start = (mask.height / 2) as usize * mask.width as usize;
    fraction_of(&mask.data[start..], RoadMask::ROAD)
}

/// Road tinted magenta (the Cityscapes road colour), ignored pixels darkened.
fn write_overlay(rgb: &RgbImage, mask: &RoadMask, path: &Path) -> anyhow::Result<()> {
    let mut out = rgb.clone();
    for (px, &m) in out.pixels_mut().zip(&mask.data) {
        let tint = |c: u8, t: u8| u8::midpoint(c, t);
        match m {
            RoadMask::ROAD => *px = Rgb([tint(px[0], 255), tint(px[1], 0), tint(px[2], 255)]),
            RoadMask::IGNORED => *px = Rgb([px[0] / 3, px[1] / 3, px[2] / 3]),
            _ => {}
        }
    }
    out.save(path)
        .with_context(|| format!("writing the overlay {}", path.display()))
}

fn human(r: &Report, m: &Manifest) -> String {
    let mut s = String::new();
    let steps: Vec<String> = m.input.normalize.iter().map(ToString::to_string).collect();
    let shape = |v: &[i64]| {
        let d: Vec<String> = v
            .iter()
            .map(|x| if *x < 0 { "?".into() } else { x.to_string() })
            .collect();
        format!("[{}]", d.join(","))
    };
    let _ = writeln!(s, "model     {} ({})", r.name, r.manifest.display());
    let _ = writeln!(
        s,
        "onnx      {} (sha256 {})",
        r.onnx.display(),
        r.onnx_sha256
    );
    let _ = writeln!(
        s,
        "runtime   {} on {}, {} intra-op thread(s), {} node(s) on roadtruth's kernels",
        r.ort_library.display(),
        r.device,
        r.intra_threads,
        r.own_kernel_nodes
    );
    let _ = writeln!(
        s,
        "input     `{}` {} (graph {}), {} {:?} resize, {}",
        r.input_name,
        shape(&r.input_shape),
        shape(&r.graph_input_shape),
        m.input.channel_order.name(),
        m.input.resize,
        steps.join(", then ")
    );
    let _ = writeln!(
        s,
        "output    `{}` {}, {} classes, road {:?}, ignore {:?}",
        r.output_name,
        shape(&r.output_shape),
        r.classes.map_or_else(|| "?".into(), |c| c.to_string()),
        r.road_ids,
        r.ignore_ids
    );
    let image = r
        .image
        .as_ref()
        .map_or_else(|| "constant image".into(), |p| p.display().to_string());
    let _ = writeln!(
        s,
        "image     {image} ({}×{})",
        r.image_size[0], r.image_size[1]
    );
    let _ = writeln!(
        s,
        "road      {:.2} % of the image, {:.2} % of its bottom half ({:.2} % ignored)",
        100.0 * r.road_fraction,
        100.0 * r.road_fraction_bottom_half,
        100.0 * r.ignored_fraction
    );
    let t = &r.timing;
    let _ = writeln!(
        s,
        "timing    {:.1} ms per image (median of {}): preprocess {:.1}, inference {:.1}, postprocess {:.1}; session {:.0} ms",
        r.ms_per_image, t.runs, t.preprocess_ms, t.inference_ms, t.postprocess_ms, t.session_ms
    );
    if let Some(overlay) = &r.overlay {
        let _ = writeln!(s, "overlay   {}", overlay.display());
    }
    if r.golden.is_empty() {
        let _ = writeln!(s, "golden    none in the manifest");
    }
    for g in &r.golden {
        let verdict = if g.passed { "ok" } else { "FAILED" };
        let diff = g
            .max_logit_diff
            .map_or_else(String::new, |d| format!(" (max logit diff {d:.1e})"));
        let _ = writeln!(s, "golden    {}: {verdict}{diff}", g.case);
        for f in &g.findings {
            let _ = writeln!(s, "            `{}`: {}", f.field, f.message);
        }
    }
    for w in &r.warnings {
        let _ = writeln!(s, "warning:  {w}");
    }
    s
}
