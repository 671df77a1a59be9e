//! An ONNX model run through ONNX Runtime as the manifest says: one session, checked against the
//! graph when it is created, reused for every image of one worker thread.

use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::{Duration, Instant};

use image::RgbImage;
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};
use roadtruth_types::RoadMask;

use crate::SegError;
use crate::device::{self, Device};
use crate::manifest::{Layout, Manifest, OutputKind};
use crate::preprocess::{check_image, fill_input};
use crate::runtime::{RuntimeOptions, runtime};

/// A per-pixel class map at the model's output resolution.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClassMap {
    pub width: u32,
    pub height: u32,
    /// Row-major class ids.
    pub ids: Vec<u16>,
}

impl ClassMap {
    /// Pixels per class id, indexed by id (length = largest id + 1).
    #[must_use]
    pub fn histogram(&self) -> Vec<u64> {
        let mut h = Vec::new();
        for &id in &self.ids {
            let id = id as usize;
            if id >= h.len() {
                h.resize(id + 1, 0);
            }
            h[id] += 1;
        }
        h
    }

    /// Fraction of pixels whose class is one of `road_ids` in the bottom half (rows h/2..h).
    #[must_use]
    pub fn road_fraction_bottom_half(&self, road_ids: &[u16]) -> f64 {
        let start = (self.height / 2) as usize * self.width as usize;
        let half = &self.ids[start..];
        if half.is_empty() {
            return 0.0;
        }
        half.iter().filter(|id| road_ids.contains(id)).count() as f64 / half.len() as f64
    }
}

/// What the graph declares, as checked against the manifest.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GraphInfo {
    /// The input's shape as declared; -1 for a dynamic dimension.
    pub input_shape: Vec<i64>,
    /// The output's shape as declared; -1 for a dynamic dimension.
    pub output_shape: Vec<i64>,
    /// Number of classes (from the graph, else the manifest), when known before running.
    pub classes: Option<u32>,
    /// The batch dimension is dynamic, so several images go in one run.
    pub dynamic_batch: bool,
}

/// Wall time of the last run, split by stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    pub preprocess: Duration,
    pub inference: Duration,
    pub postprocess: Duration,
    pub images: usize,
}

/// Extra values a caller wants from one run besides the class maps (used by golden checks).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Probe {
    /// Output pixels (row, col) of the first image whose per-class scores to return.
    pub pixels: Vec<(u32, u32)>,
}

/// One ONNX Runtime session for one manifest. `Send`; create one per worker thread.
#[derive(Debug)]
pub struct OnnxSegmenter {
    manifest: Manifest,
    session: Session,
    graph: GraphInfo,
    buffer: Vec<f32>,
    last: Timings,
    last_output_shape: Vec<i64>,
    /// The execution provider the session runs on (never `Auto`).
    device: Device,
    /// Images run through the session since it was created.
    images_run: u64,
    /// Nodes of the graph run on roadtruth's own kernels ([`crate::kernels`]).
    own_kernel_nodes: usize,
}

/// The sessions of one model shared by every evaluation of a process ([`shared_segmenter`]).
pub type SharedSegmenter = Arc<SessionPool>;

/// Several sessions of one model, each run by one caller at a time: callers take whichever is
/// free (the longest free first, so frames go round-robin) and wait when none is. On 2 cores a
/// convolutional net runs faster as two sessions of one intra-op thread each, two frames at
/// once, than as one session of two threads (BENCHMARKS.md, issue 24).
#[derive(Debug)]
pub struct SessionPool {
    sessions: Vec<Mutex<OnnxSegmenter>>,
    /// Indices of the sessions no caller holds, longest free first.
    free: Mutex<std::collections::VecDeque<usize>>,
    freed: Condvar,
    device: Device,
    graph: GraphInfo,
    intra_threads: usize,
}

impl SessionPool {
    /// `count` sessions (at least one) of `manifest`, each with `options.intra_threads`.
    pub fn new(
        manifest: &Manifest,
        options: &RuntimeOptions,
        count: usize,
    ) -> Result<Self, SegError> {
        let sessions = (0..count.max(1))
            .map(|_| OnnxSegmenter::new(manifest, options))
            .collect::<Result<Vec<_>, _>>()?;
        let (device, graph) = (sessions[0].device(), sessions[0].graph().clone());
        Ok(Self {
            free: Mutex::new((0..sessions.len()).collect()),
            sessions: sessions.into_iter().map(Mutex::new).collect(),
            freed: Condvar::new(),
            device,
            graph,
            intra_threads: options.intra_threads,
        })
    }

    /// Sessions in the pool.
    #[must_use]
    pub fn len(&self) -> usize {
        self.sessions.len()
    }

    /// Never: a pool has at least one session.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.sessions.is_empty()
    }

    /// Intra-op threads of each session (0: ONNX Runtime's choice).
    #[must_use]
    pub fn intra_threads(&self) -> usize {
        self.intra_threads
    }

    /// The execution provider the sessions run on.
    #[must_use]
    pub fn device(&self) -> Device {
        self.device
    }

    /// The graph's declared shapes, as checked.
    #[must_use]
    pub fn graph(&self) -> &GraphInfo {
        &self.graph
    }

    /// Images run through the pool's sessions since they were created.
    #[must_use]
    pub fn images_run(&self) -> u64 {
        self.sessions.iter().map(|s| lock(s).images_run()).sum()
    }

    /// Images run by each session, in the order they were created.
    #[must_use]
    pub fn images_run_per_session(&self) -> Vec<u64> {
        self.sessions.iter().map(|s| lock(s).images_run()).collect()
    }

    /// Runs `f` on a free session, waiting for one if every session is busy.
    pub fn with<R>(&self, f: impl FnOnce(&mut OnnxSegmenter) -> R) -> R {
        let index = {
            let mut free = lock(&self.free);
            loop {
                if let Some(i) = free.pop_front() {
                    break i;
                }
                free = self
                    .freed
                    .wait(free)
                    .unwrap_or_else(PoisonError::into_inner);
            }
        };
        // Given back also if `f` panics, so the other callers do not wait for it forever.
        let _release = Release(self, index);
        let mut session = lock(&self.sessions[index]);
        f(&mut session)
    }

    /// Runs `f` on every session in turn (each taken when free), e.g. a golden check.
    pub fn each<R>(
        &self,
        mut f: impl FnMut(&mut OnnxSegmenter) -> Result<R, SegError>,
    ) -> Result<Vec<R>, SegError> {
        self.sessions.iter().map(|s| f(&mut lock(s))).collect()
    }
}

/// A session taken from a pool: given back (to the end of the free queue) when dropped.
struct Release<'a>(&'a SessionPool, usize);

impl Drop for Release<'_> {
    fn drop(&mut self) {
        lock(&self.0.free).push_back(self.1);
        self.0.freed.notify_one();
    }
}

/// Opens a session that uses roadtruth's kernels; the process's first such session opens
/// alone. ONNX Runtime adds a custom operator domain to a process-wide table when the first
/// session using it is created, checking and adding in two steps: two first sessions at once
/// could both find it missing, and the second then failed ("the domain is already exist"; 4
/// runs in 40 of `tests/kernels_concurrent.rs` before this lock). Later sessions find it there.
fn first_with_own_kernels<T>(open: impl FnOnce() -> ort::Result<T>) -> ort::Result<T> {
    static REGISTERED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
    static FIRST: Mutex<()> = Mutex::new(());
    if REGISTERED.load(std::sync::atomic::Ordering::Acquire) {
        return open();
    }
    let _alone = lock(&FIRST);
    let opened = open();
    if opened.is_ok() {
        REGISTERED.store(true, std::sync::atomic::Ordering::Release);
    }
    opened
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Sessions kept open between evaluations, most recently used last.
static SHARED: Mutex<Vec<(SessionKey, SharedSegmenter)>> = Mutex::new(Vec::new());

/// Pools [`shared_segmenter`] keeps open (a session of ESPNet holds ~100–300 MB).
pub const SHARED_SESSIONS: usize = 2;

/// What makes two pools interchangeable.
#[derive(Debug, Clone, PartialEq, Eq)]
struct SessionKey {
    /// The manifest's and the weights' sha256.
    model: String,
    device: Device,
    intra_threads: usize,
    sessions: usize,
}

/// The process's sessions of `manifest` on `options.device` ([`RuntimeOptions::sessions`] of
/// them, each with [`RuntimeOptions::intra_threads`], both resolved for the core count when 0):
/// created (and, on a provider other than the CPU, checked against the manifest's golden
/// values) the first time, then reused by every later evaluation, so a worker's jobs find them
/// loaded and warm. Evaluations running at once share them: each run takes a free session.
pub fn shared_segmenter(
    manifest: &Manifest,
    options: &RuntimeOptions,
) -> Result<SharedSegmenter, SegError> {
    let (sessions, intra_threads) = options.resolved();
    let key = SessionKey {
        model: manifest.sha256(),
        device: options.device,
        intra_threads,
        sessions,
    };
    let mut shared = lock(&SHARED);
    if let Some(i) = shared.iter().position(|(k, _)| *k == key) {
        let entry = shared.remove(i);
        let pool = Arc::clone(&entry.1);
        shared.push(entry);
        return Ok(pool);
    }
    let resolved = RuntimeOptions {
        intra_threads,
        sessions,
        ..options.clone()
    };
    let pool = SessionPool::new(manifest, &resolved, sessions)?;
    if pool.device() != Device::Cpu {
        pool.each(OnnxSegmenter::check_golden_on_device)?;
    }
    tracing::debug!(
        sessions,
        intra_threads,
        device = pool.device().name(),
        "ONNX sessions of {} created",
        manifest.onnx.display()
    );
    let pool = Arc::new(pool);
    if shared.len() >= SHARED_SESSIONS {
        shared.remove(0);
    }
    shared.push((key, Arc::clone(&pool)));
    Ok(pool)
}

fn dims(shape: &[i64]) -> String {
    let d: Vec<String> = shape
        .iter()
        .map(|&v| {
            if v < 0 {
                "?".to_string()
            } else {
                v.to_string()
            }
        })
        .collect();
    format!("[{}]", d.join(","))
}

fn describe_outlets(outlets: &[ort::value::Outlet]) -> String {
    outlets
        .iter()
        .map(|o| match o.dtype() {
            ValueType::Tensor { ty, shape, .. } => format!("`{}` {ty} {}", o.name(), dims(shape)),
            other => format!("`{}` {other}", o.name()),
        })
        .collect::<Vec<_>>()
        .join(", ")
}

impl OnnxSegmenter {
    /// Loads ONNX Runtime (once per process), opens the model, and checks the manifest against
    /// the graph's inputs and outputs; a mismatch is an error naming the manifest field.
    pub fn new(manifest: &Manifest, options: &RuntimeOptions) -> Result<Self, SegError> {
        if !manifest.onnx.is_file() {
            return Err(manifest.missing_onnx());
        }
        let rt = runtime(options)?;
        let mut builder =
            Session::builder(&rt.env).map_err(|e| SegError::ort("creating a session", e))?;
        if options.intra_threads > 0 {
            builder = builder
                .with_intra_threads(options.intra_threads)
                .map_err(|e| SegError::ort("setting intra-op threads", e))?;
        }
        // Without the memory pattern (buffers planned once and kept for the largest shape),
        // ESPNet's session peaks ~80 MiB lower (302 → 221 MiB in a Python process running it,
        // BENCHMARKS.md) at no speed seen under load.
        // Spinning off: a thread of ONNX Runtime's pool that waits for work sleeps instead of
        // spinning on a core the pipeline's threads or another session could use.
        builder = builder
            .with_inter_threads(1)
            .map_err(|e| SegError::ort("setting inter-op threads", e))?
            .with_intra_op_spinning(options.intra_spinning)
            .map_err(|e| SegError::ort("setting intra-op spinning", e))?
            .with_memory_pattern(false)
            .map_err(|e| SegError::ort("turning the memory pattern off", e))?;
        let (mut builder, device) = device::register(builder, options.device, &rt.library)?;
        let loading = |e| SegError::ort(format!("loading {}", manifest.onnx.display()), e);
        // roadtruth's own kernels for the nodes ONNX Runtime's CPU provider runs slowly
        // (crate::kernels); the rest of the model's bytes are loaded as they are.
        let rewritten = if !options.ort_kernels_only && device == Device::Cpu {
            let bytes = std::fs::read(&manifest.onnx).map_err(|source| SegError::Io {
                path: manifest.onnx.clone(),
                source,
            })?;
            crate::kernels::rewrite(&bytes)
        } else {
            None
        };
        let own_kernel_nodes = rewritten.as_ref().map_or(0, |(_, moved)| *moved);
        let session = match rewritten {
            Some((bytes, moved)) => {
                tracing::debug!(nodes = moved, "nodes run on roadtruth's kernels");
                builder = builder
                    .with_operators(crate::kernels::domain().map_err(loading)?)
                    .map_err(|e| loading(e.into()))?;
                first_with_own_kernels(|| builder.commit_from_memory(&bytes)).map_err(loading)?
            }
            None => builder.commit_from_file(&manifest.onnx).map_err(loading)?,
        };
        let graph = check_graph(manifest, &session)?;
        Ok(Self {
            manifest: manifest.clone(),
            session,
            graph,
            buffer: Vec::new(),
            last: Timings::default(),
            last_output_shape: Vec::new(),
            device,
            images_run: 0,
            own_kernel_nodes,
        })
    }

    /// The execution provider the session runs on.
    #[must_use]
    pub fn device(&self) -> Device {
        self.device
    }

    /// Images run through the session since it was created.
    #[must_use]
    pub fn images_run(&self) -> u64 {
        self.images_run
    }

    /// Nodes of the graph that run on roadtruth's own kernels ([`crate::kernels`]) rather than
    /// ONNX Runtime's.
    #[must_use]
    pub fn own_kernel_nodes(&self) -> usize {
        self.own_kernel_nodes
    }

    /// Runs the manifest's golden cases on this session's provider; an error names the case,
    /// what differs and the per-provider tolerances that would accept it.
    pub fn check_golden_on_device(&mut self) -> Result<(), SegError> {
        let reports = crate::golden::check_golden(self)?;
        let failed: Vec<String> = reports
            .iter()
            .filter(|r| !r.passed)
            .map(|r| {
                let findings: Vec<String> = r
                    .findings
                    .iter()
                    .map(|f| format!("{}: {}", f.field, f.message))
                    .collect();
                format!("golden case `{}`: {}", r.case, findings.join("; "))
            })
            .collect();
        if failed.is_empty() {
            tracing::info!(
                device = self.device.name(),
                cases = reports.len(),
                "golden values hold on {}",
                self.device.provider_name()
            );
            return Ok(());
        }
        Err(SegError::Runtime(format!(
            "manifest {}: on --device {} ({}) {}; if that provider's precision explains it, give \
             the case tolerances for it ([golden.providers.{}] logit_tolerance = …, see \
             models/README.md)",
            self.manifest.path.display(),
            self.device,
            self.device.provider_name(),
            failed.join(" | "),
            self.device
        )))
    }

    /// Fills `buffer` with the input tensor of `rgbs` as the manifest says (preprocessing only:
    /// no session, so it runs on any thread while a session is busy).
    pub fn fill_batch(
        manifest: &Manifest,
        rgbs: &[&RgbImage],
        buffer: &mut Vec<f32>,
    ) -> Result<(), SegError> {
        let input = &manifest.input;
        let per_image = 3 * input.width as usize * input.height as usize;
        buffer.resize(per_image * rgbs.len(), 0.0);
        for (rgb, chunk) in rgbs.iter().zip(buffer.chunks_exact_mut(per_image)) {
            check_image(rgb)?;
            fill_input(rgb, input, chunk)?;
        }
        Ok(())
    }

    /// Class maps of the `images` whose input tensor [`Self::fill_batch`] made: one run when
    /// the graph's batch axis is dynamic, else one run per image.
    pub fn classify_prepared(
        &mut self,
        tensor: &[f32],
        images: usize,
    ) -> Result<Vec<ClassMap>, SegError> {
        if images == 0 {
            return Ok(Vec::new());
        }
        if self.graph.dynamic_batch || images == 1 {
            return self
                .run_tensor(tensor, images, Duration::ZERO, &Probe::default())
                .map(|(maps, _)| maps);
        }
        let per_image = tensor.len() / images;
        let mut maps = Vec::with_capacity(images);
        for chunk in tensor.chunks_exact(per_image) {
            let (mut m, _) = self.run_tensor(chunk, 1, Duration::ZERO, &Probe::default())?;
            maps.append(&mut m);
        }
        Ok(maps)
    }

    /// The manifest this segmenter runs.
    #[must_use]
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The graph's declared shapes, as checked.
    #[must_use]
    pub fn graph(&self) -> &GraphInfo {
        &self.graph
    }

    /// Timings of the most recent run.
    #[must_use]
    pub fn last_timings(&self) -> Timings {
        self.last
    }

    /// The output tensor's shape in the most recent run (empty before the first).
    #[must_use]
    pub fn last_output_shape(&self) -> &[i64] {
        &self.last_output_shape
    }

    /// Road mask at the image's own resolution (the output mapped back per the manifest).
    pub fn segment(&mut self, rgb: &RgbImage) -> Result<RoadMask, SegError> {
        let mut masks = self.segment_batch(&[rgb])?;
        masks
            .pop()
            .ok_or_else(|| SegError::Image("the model returned no output".into()))
    }

    /// Road masks for several images: one run when the graph's batch dim is dynamic, else a loop.
    pub fn segment_batch(&mut self, rgbs: &[&RgbImage]) -> Result<Vec<RoadMask>, SegError> {
        let maps = self.classify_batch(rgbs)?;
        let started = Instant::now();
        let masks = rgbs
            .iter()
            .zip(&maps)
            .map(|(rgb, map)| self.to_mask(map, rgb.width(), rgb.height()))
            .collect();
        self.last.postprocess += started.elapsed();
        Ok(masks)
    }

    /// Class maps at the output resolution, one per image.
    pub fn classify_batch(&mut self, rgbs: &[&RgbImage]) -> Result<Vec<ClassMap>, SegError> {
        if self.graph.dynamic_batch {
            return self
                .run_images(rgbs, &Probe::default())
                .map(|(maps, _)| maps);
        }
        let mut maps = Vec::with_capacity(rgbs.len());
        let mut total = Timings::default();
        for rgb in rgbs {
            let (mut m, _) = self.run_images(&[rgb], &Probe::default())?;
            maps.append(&mut m);
            total.preprocess += self.last.preprocess;
            total.inference += self.last.inference;
            total.postprocess += self.last.postprocess;
            total.images += 1;
        }
        self.last = total;
        Ok(maps)
    }

    /// Runs one image and returns its class map plus the per-class scores at `probe`'s pixels.
    pub fn classify_probed(
        &mut self,
        rgb: &RgbImage,
        probe: &Probe,
    ) -> Result<(ClassMap, Vec<Vec<f32>>), SegError> {
        let (mut maps, scores) = self.run_images(&[rgb], probe)?;
        let map = maps
            .pop()
            .ok_or_else(|| SegError::Image("the model returned no output".into()))?;
        Ok((map, scores))
    }

    /// The input tensor the manifest produces for `rgb` (3 × width × height values).
    pub fn input_tensor(&self, rgb: &RgbImage) -> Result<Vec<f32>, SegError> {
        let input = &self.manifest.input;
        let mut out = vec![0.0; 3 * input.width as usize * input.height as usize];
        fill_input(rgb, input, &mut out)?;
        Ok(out)
    }

    /// A class map → road mask at `width` × `height` (nearest neighbour, half-pixel centres: the
    /// output covers the whole image, as the input stretch did).
    #[must_use]
    pub fn to_mask(&self, map: &ClassMap, width: u32, height: u32) -> RoadMask {
        class_map_to_mask(
            map,
            width,
            height,
            &self.manifest.output.road_ids,
            &self.manifest.output.ignore_ids,
        )
    }

    fn run_images(
        &mut self,
        rgbs: &[&RgbImage],
        probe: &Probe,
    ) -> Result<(Vec<ClassMap>, Vec<Vec<f32>>), SegError> {
        if rgbs.is_empty() {
            return Ok((Vec::new(), Vec::new()));
        }
        let started = Instant::now();
        let mut buffer = std::mem::take(&mut self.buffer);
        let filled = Self::fill_batch(&self.manifest, rgbs, &mut buffer);
        let preprocess = started.elapsed();
        let result = filled.and_then(|()| self.run_tensor(&buffer, rgbs.len(), preprocess, probe));
        self.buffer = buffer;
        result
    }

    /// One run of the session on a filled input tensor of `images` images.
    fn run_tensor(
        &mut self,
        buffer: &[f32],
        images: usize,
        preprocess: Duration,
        probe: &Probe,
    ) -> Result<(Vec<ClassMap>, Vec<Vec<f32>>), SegError> {
        let input = &self.manifest.input;
        let n = images as i64;
        let (h, w) = (i64::from(input.height), i64::from(input.width));
        let shape = match input.layout {
            Layout::Nchw => [n, 3, h, w],
            Layout::Nhwc => [n, h, w, 3],
        };
        let started = Instant::now();
        let tensor = TensorRef::from_array_view((shape, buffer))
            .map_err(|e| SegError::ort("building the input tensor", e))?;
        let input_name = input.name.clone();
        let output = self.manifest.output.clone();
        let outputs = self
            .session
            .run(ort::inputs![input_name => tensor])
            .map_err(|e| SegError::ort(format!("running {}", self.manifest.onnx.display()), e))?;
        self.images_run += images as u64;
        let inference = started.elapsed();
        let started = Instant::now();
        let value = outputs.get(&output.name).ok_or_else(|| {
            SegError::ort(
                "reading the output",
                format!("no output named `{}`", output.name),
            )
        })?;
        if let Some(shape) = value.dtype().tensor_shape() {
            self.last_output_shape = shape.to_vec();
        }
        let (maps, scores) = match output.kind {
            OutputKind::Logits => {
                let (shape, data) = value
                    .try_extract_tensor::<f32>()
                    .map_err(|e| SegError::ort(format!("reading output `{}`", output.name), e))?;
                let (b, c, oh, ow) = logits_dims(shape, output.layout, &output.name)?;
                if b != images {
                    return Err(SegError::ort(
                        "reading the output",
                        format!("batch of {images} images gave {b} outputs"),
                    ));
                }
                if let Some(bad) = output
                    .road_ids
                    .iter()
                    .chain(&output.ignore_ids)
                    .find(|&&id| id as usize >= c)
                {
                    return Err(self.manifest.field_error(
                        "output.road_ids",
                        format!(
                            "class {bad} is outside the output's {c} classes (0..={})",
                            c - 1
                        ),
                    ));
                }
                let maps = (0..b)
                    .map(|i| {
                        argmax(
                            &data[i * c * oh * ow..(i + 1) * c * oh * ow],
                            c,
                            oh,
                            ow,
                            output.layout,
                        )
                    })
                    .collect::<Vec<_>>();
                let scores = probe
                    .pixels
                    .iter()
                    .map(|&(r, col)| {
                        let (r, col) = (r as usize, col as usize);
                        (0..c)
                            .map(|k| match output.layout {
                                Layout::Nchw => data.get(k * oh * ow + r * ow + col),
                                Layout::Nhwc => data.get((r * ow + col) * c + k),
                            })
                            .map(|v| v.copied().unwrap_or(f32::NAN))
                            .collect()
                    })
                    .collect();
                (maps, scores)
            }
            OutputKind::ClassIds => {
                let maps = extract_ids(value, &output.name, images)?;
                (maps, Vec::new())
            }
        };
        self.last = Timings {
            preprocess,
            inference,
            postprocess: started.elapsed(),
            images,
        };
        Ok((maps, scores))
    }
}

/// A class map → road mask at `width` × `height`, nearest neighbour with half-pixel centres.
#[must_use]
pub fn class_map_to_mask(
    map: &ClassMap,
    width: u32,
    height: u32,
    road_ids: &[u16],
    ignore_ids: &[u16],
) -> RoadMask {
    let mut mask = RoadMask::new(width, height);
    if map.width == 0 || map.height == 0 {
        return mask;
    }
    let value = |id: u16| {
        if road_ids.contains(&id) {
            RoadMask::ROAD
        } else if ignore_ids.contains(&id) {
            RoadMask::IGNORED
        } else {
            RoadMask::NOT_ROAD
        }
    };
    let lut: Vec<u8> = (0..=map.ids.iter().copied().max().unwrap_or(0))
        .map(value)
        .collect();
    let nearest = |i: u32, dst: u32, src: u32| {
        let s = ((f64::from(i) + 0.5) * f64::from(src) / f64::from(dst)).floor() as usize;
        s.min(src as usize - 1)
    };
    let xs: Vec<usize> = (0..width).map(|u| nearest(u, width, map.width)).collect();
    for v in 0..height {
        let sy = nearest(v, height, map.height);
        let src = &map.ids[sy * map.width as usize..(sy + 1) * map.width as usize];
        let dst = &mut mask.data[v as usize * width as usize..(v as usize + 1) * width as usize];
        for (d, &sx) in dst.iter_mut().zip(&xs) {
            *d = lut[src[sx] as usize];
        }
    }
    mask
}

fn logits_dims(
    shape: &[i64],
    layout: Layout,
    name: &str,
) -> Result<(usize, usize, usize, usize), SegError> {
    let bad = || {
        SegError::ort(
            "reading the output",
            format!(
                "output `{name}` has shape {}, expected 4 dimensions",
                dims(shape)
            ),
        )
    };
    let &[b, a1, a2, a3] = shape else {
        return Err(bad());
    };
    let (b, c, h, w) = match layout {
        Layout::Nchw => (b, a1, a2, a3),
        Layout::Nhwc => (b, a3, a1, a2),
    };
    if b < 1 || c < 1 || h < 1 || w < 1 || c > i64::from(u16::MAX) {
        return Err(bad());
    }
    Ok((b as usize, c as usize, h as usize, w as usize))
}

/// Argmax over the class axis; the first maximum wins, as numpy's and PyTorch's do.
fn argmax(data: &[f32], c: usize, h: usize, w: usize, layout: Layout) -> ClassMap {
    let plane = h * w;
    let mut ids = vec![0u16; plane];
    match layout {
        Layout::Nchw => {
            // Plane by plane keeps every read sequential.
            let mut best = data[..plane].to_vec();
            for k in 1..c {
                let p = &data[k * plane..(k + 1) * plane];
                for ((b, id), &v) in best.iter_mut().zip(ids.iter_mut()).zip(p) {
                    if v > *b {
                        *b = v;
                        *id = k as u16;
                    }
                }
            }
        }
        Layout::Nhwc => {
            for (id, px) in ids.iter_mut().zip(data.chunks_exact(c)) {
                let mut best = px[0];
                for (k, &v) in px.iter().enumerate().skip(1) {
                    if v > best {
                        best = v;
                        *id = k as u16;
                    }
                }
            }
        }
    }
    ClassMap {
        width: w as u32,
        height: h as u32,
        ids,
    }
}

fn extract_ids(
    value: &ort::value::DynValue,
    name: &str,
    batch: usize,
) -> Result<Vec<ClassMap>, SegError> {
    let read = |e: ort::Error| SegError::ort(format!("reading output `{name}`"), e);
    let ty = value.dtype().tensor_type();
    let (shape, ids): (Vec<i64>, Vec<u16>) = match ty {
        Some(TensorElementType::Int64) => {
            let (s, d) = value.try_extract_tensor::<i64>().map_err(read)?;
            (
                s.to_vec(),
                d.iter()
                    .map(|&v| v.clamp(0, i64::from(u16::MAX)) as u16)
                    .collect(),
            )
        }
        Some(TensorElementType::Int32) => {
            let (s, d) = value.try_extract_tensor::<i32>().map_err(read)?;
            (
                s.to_vec(),
                d.iter()
                    .map(|&v| v.clamp(0, i32::from(u16::MAX)) as u16)
                    .collect(),
            )
        }
        Some(TensorElementType::Uint8) => {
            let (s, d) = value.try_extract_tensor::<u8>().map_err(read)?;
            (s.to_vec(), d.iter().map(|&v| u16::from(v)).collect())
        }
        Some(TensorElementType::Uint16) => {
            let (s, d) = value.try_extract_tensor::<u16>().map_err(read)?;
            (s.to_vec(), d.to_vec())
        }
        other => {
            return Err(SegError::ort(
                format!("reading output `{name}`"),
                format!(
                    "class ids of type {other:?}; roadtruth reads int64, int32, uint8 or uint16"
                ),
            ));
        }
    };
    let (b, h, w) = match shape.as_slice() {
        &[b, h, w] | &[b, 1, h, w] | &[b, h, w, 1] => (b, h, w),
        s => {
            return Err(SegError::ort(
                "reading the output",
                format!(
                    "class-id output `{name}` has shape {}, expected [N,H,W]",
                    dims(s)
                ),
            ));
        }
    };
    if b as usize != batch || h < 1 || w < 1 {
        return Err(SegError::ort(
            "reading the output",
            format!("class-id output `{name}` has shape {}", dims(&shape)),
        ));
    }
    let plane = (h * w) as usize;
    Ok(ids
        .chunks_exact(plane)
        .map(|c| ClassMap {
            width: w as u32,
            height: h as u32,
            ids: c.to_vec(),
        })
        .collect())
}

/// The manifest against the graph: names, element type, layout, size, classes.
fn check_graph(m: &Manifest, session: &Session) -> Result<GraphInfo, SegError> {
    let input = session
        .inputs()
        .iter()
        .find(|o| o.name() == m.input.name)
        .ok_or_else(|| {
            m.field_error(
                "input.name",
                format!(
                    "the graph has no input `{}`; its inputs: {}",
                    m.input.name,
                    describe_outlets(session.inputs())
                ),
            )
        })?;
    let ValueType::Tensor { ty, shape, .. } = input.dtype() else {
        return Err(m.field_error(
            "input.name",
            format!("input `{}` is not a tensor", m.input.name),
        ));
    };
    if *ty != TensorElementType::Float32 {
        return Err(m.field_error(
            "input.name",
            format!("input `{}` is {ty}; roadtruth feeds float32", m.input.name),
        ));
    }
    let input_shape: Vec<i64> = shape.to_vec();
    let &[batch, a1, a2, a3] = input_shape.as_slice() else {
        return Err(m.field_error(
            "input.layout",
            format!(
                "input `{}` has shape {}; an image input has 4 dimensions",
                m.input.name,
                dims(&input_shape)
            ),
        ));
    };
    let (c, h, w, other_c) = match m.input.layout {
        Layout::Nchw => (a1, a2, a3, a3),
        Layout::Nhwc => (a3, a1, a2, a1),
    };
    if c != 3 && c != -1 {
        let hint = if other_c == 3 {
            format!(
                ", which is {} (3 channels on the other axis)",
                match m.input.layout {
                    Layout::Nchw => "NHWC",
                    Layout::Nhwc => "NCHW",
                }
            )
        } else {
            String::new()
        };
        return Err(m.field_error(
            "input.layout",
            format!(
                "is \"{}\" but the graph's input `{}` has shape {}{hint}",
                m.input.layout.name(),
                m.input.name,
                dims(&input_shape)
            ),
        ));
    }
    for (field, declared, want, axis) in [
        ("input.height", h, m.input.height, "H"),
        ("input.width", w, m.input.width, "W"),
    ] {
        if declared >= 0 && declared != i64::from(want) {
            return Err(m.field_error(
                field,
                format!(
                    "is {want} but the graph's input `{}` has {axis} = {declared} (shape {})",
                    m.input.name,
                    dims(&input_shape)
                ),
            ));
        }
    }
    if batch > 1 {
        return Err(m.field_error(
            "input.name",
            format!(
                "input `{}` has a fixed batch of {batch}; roadtruth needs 1 or dynamic",
                m.input.name
            ),
        ));
    }
    let output = session
        .outputs()
        .iter()
        .find(|o| o.name() == m.output.name)
        .ok_or_else(|| {
            m.field_error(
                "output.name",
                format!(
                    "the graph has no output `{}`; its outputs: {}",
                    m.output.name,
                    describe_outlets(session.outputs())
                ),
            )
        })?;
    let ValueType::Tensor { ty, shape, .. } = output.dtype() else {
        return Err(m.field_error(
            "output.name",
            format!("output `{}` is not a tensor", m.output.name),
        ));
    };
    let output_shape: Vec<i64> = shape.to_vec();
    let mut classes = m.output.classes;
    match m.output.kind {
        OutputKind::Logits => {
            if *ty != TensorElementType::Float32 {
                return Err(m.field_error(
                    "output.kind",
                    format!("is \"logits\" but output `{}` is {ty}; logits must be float32 (class ids: kind = \"class_ids\")", m.output.name),
                ));
            }
            let &[_, o1, _, o3] = output_shape.as_slice() else {
                return Err(m.field_error(
                    "output.kind",
                    format!(
                        "is \"logits\" but output `{}` has shape {}; logits have 4 dimensions",
                        m.output.name,
                        dims(&output_shape)
                    ),
                ));
            };
            let declared = match m.output.layout {
                Layout::Nchw => o1,
                Layout::Nhwc => o3,
            };
            if declared > 0 {
                let declared = declared as u32;
                if let Some(n) = classes.filter(|&n| n != declared) {
                    return Err(m.field_error(
                        "output.classes",
                        format!(
                            "is {n} but output `{}` has {declared} classes (shape {})",
                            m.output.name,
                            dims(&output_shape)
                        ),
                    ));
                }
                classes = Some(declared);
            }
        }
        OutputKind::ClassIds => {
            if *ty == TensorElementType::Float32 {
                return Err(m.field_error(
                    "output.kind",
                    format!("is \"class_ids\" but output `{}` is float32 (scores? use kind = \"logits\")", m.output.name),
                ));
            }
        }
    }
    if let Some(n) = classes {
        for (field, ids) in [
            ("output.road_ids", &m.output.road_ids),
            ("output.ignore_ids", &m.output.ignore_ids),
        ] {
            if let Some(bad) = ids.iter().find(|&&id| u32::from(id) >= n) {
                return Err(m.field_error(
                    field,
                    format!(
                        "class {bad} is outside output `{}`'s {n} classes (0..={})",
                        m.output.name,
                        n - 1
                    ),
                ));
            }
        }
    }
    Ok(GraphInfo {
        input_shape,
        output_shape,
        classes,
        dynamic_batch: batch < 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_takes_the_first_maximum_in_both_layouts() {
        // 2 classes, 1×3 pixels: scores (class0, class1) = (1,2), (3,3), (5,4).
        let nchw = [1.0, 3.0, 5.0, 2.0, 3.0, 4.0];
        assert_eq!(argmax(&nchw, 2, 1, 3, Layout::Nchw).ids, vec![1, 0, 0]);
        let nhwc = [1.0, 2.0, 3.0, 3.0, 5.0, 4.0];
        assert_eq!(argmax(&nhwc, 2, 1, 3, Layout::Nhwc).ids, vec![1, 0, 0]);
    }

    #[test]
    fn a_class_map_maps_back_to_the_image_by_nearest_neighbour() {
        let map = ClassMap {
            width: 2,
            height: 1,
            ids: vec![0, 19],
        };
        let mask = class_map_to_mask(&map, 4, 2, &[0], &[19]);
        assert_eq!(mask.data, vec![1, 1, 255, 255, 1, 1, 255, 255]);
        assert!((map.road_fraction_bottom_half(&[0]) - 0.5).abs() < 1e-12);
    }
}
