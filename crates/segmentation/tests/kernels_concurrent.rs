//! Sessions with roadtruth's kernels opened at the same moment, in a process where none was
//! opened before (this binary holds this one test): ONNX Runtime registers a custom operator
//! domain in a process-wide table on the first session that uses it, checking and adding in
//! two steps, so two first sessions at once failed with "the domain is already exist"
//! (seen once in six runs of `tests/golden.rs`). The segmenter opens its first one alone.

mod support;

use std::sync::{Arc, Barrier};

use roadtruth_segmentation::fixtures::write_tiny_upsample_model;
use roadtruth_segmentation::{Manifest, OnnxSegmenter};

#[test]
fn first_sessions_with_roadtruths_kernels_open_at_once_without_an_error() {
    let Some(options) = support::runtime() else {
        return;
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let manifest =
        Manifest::load(&write_tiny_upsample_model(dir.path()).expect("model")).expect("manifest");
    let threads = 8;
    let barrier = Arc::new(Barrier::new(threads));
    let opened: Vec<_> = (0..threads)
        .map(|_| {
            let (barrier, manifest, options) = (barrier.clone(), manifest.clone(), options.clone());
            std::thread::spawn(move || {
                barrier.wait();
                OnnxSegmenter::new(&manifest, &options).map(|s| s.own_kernel_nodes())
            })
        })
        .collect();
    for (i, handle) in opened.into_iter().enumerate() {
        let result = handle.join().expect("thread");
        assert_eq!(result.as_ref().ok(), Some(&1), "session {i}: {result:?}");
    }
}
