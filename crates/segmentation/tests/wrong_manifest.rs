//! A manifest that disagrees with the graph is refused with an error naming the field.

mod support;

use roadtruth_segmentation::manifest::Layout;
use roadtruth_segmentation::{Manifest, OnnxSegmenter, SegError};

fn refused(edit: impl FnOnce(&mut Manifest)) -> Option<String> {
    let (Some(mut m), Some(opts)) = (support::espnet("p2_q8"), support::runtime()) else {
        return None;
    };
    edit(&mut m);
    match OnnxSegmenter::new(&m, &opts) {
        Ok(_) => panic!("the wrong manifest was accepted"),
        Err(e @ SegError::ManifestField { .. }) => Some(e.to_string()),
        Err(e) => panic!("not a field error: {e}"),
    }
}

#[test]
fn a_wrong_input_width_names_input_width_and_the_graphs_size() {
    let Some(msg) = refused(|m| m.input.width = 640) else {
        return;
    };
    assert!(
        msg.contains("`input.width`") && msg.contains("W = 1024"),
        "{msg}"
    );
}

#[test]
fn a_wrong_layout_names_input_layout_and_says_which_layout_the_graph_has() {
    let Some(msg) = refused(|m| m.input.layout = Layout::Nhwc) else {
        return;
    };
    assert!(
        msg.contains("`input.layout`") && msg.contains("which is NCHW"),
        "{msg}"
    );
}

#[test]
fn a_road_id_outside_the_graphs_classes_names_output_road_ids() {
    let Some(msg) = refused(|m| {
        m.output.classes = None;
        m.output.road_ids = vec![25];
    }) else {
        return;
    };
    assert!(
        msg.contains("`output.road_ids`") && msg.contains("20 classes"),
        "{msg}"
    );
}

#[test]
fn a_wrong_class_count_or_input_name_is_named() {
    let Some(msg) = refused(|m| m.output.classes = Some(19)) else {
        return;
    };
    assert!(
        msg.contains("`output.classes`") && msg.contains("has 20 classes"),
        "{msg}"
    );
    let Some(msg) = refused(|m| m.input.name = "image".into()) else {
        return;
    };
    assert!(
        msg.contains("`input.name`") && msg.contains("`input`"),
        "{msg}"
    );
}

#[test]
fn a_missing_relative_onnx_says_it_is_resolved_from_the_manifests_folder_and_names_onnx_flag() {
    let dir = tempfile::tempdir().expect("tempdir");
    let models = dir.path().join("models");
    std::fs::create_dir(&models).expect("mkdir");
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/espnet_p2_q8.toml"),
    )
    .expect("the ESPNet manifest");
    let onnx_line = text
        .lines()
        .find(|l| l.starts_with("onnx = "))
        .expect("an onnx key");
    let path = models.join("m.toml");
    std::fs::write(&path, text.replace(onnx_line, "onnx = \"weights/m.onnx\"")).expect("write");
    let m = Manifest::load(&path).expect("a valid manifest");
    let Err(e) = OnnxSegmenter::new(&m, &roadtruth_segmentation::RuntimeOptions::default()) else {
        panic!("a missing ONNX file was accepted");
    };
    let msg = e.to_string();
    assert!(msg.contains("`onnx`"), "{msg}");
    assert!(
        msg.contains("resolved from the manifest's folder")
            && msg.contains(&models.display().to_string()),
        "{msg}"
    );
    assert!(msg.contains("--onnx"), "{msg}");
}
