//! Writes one camera frame of a drive as PNG files (image, truth, shadow-blind labels), to
//! look at: `cargo run -p roadtruth-simulator --example frame -- OUT_DIR [FRAME] [START] [PARAMS]`,
//! PARAMS a JSON object of `drive::Params` fields over the defaults, e.g.
//! `'{"seconds": 30, "stops": {"at_s": 8}}'` (START `-` keeps the default start).

use roadtruth_simulator::drive::{Params, Simulator};
use roadtruth_simulator::geo::parse_iso8601;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = std::path::PathBuf::from(args.next().ok_or("usage: frame OUT_DIR [FRAME] [START]")?);
    let k: u64 = args.next().map_or(Ok(50), |s| s.parse())?;
    let mut params = Params::default();
    if let Some(start) = args.next().filter(|s| s != "-") {
        params.start_unix_ns = parse_iso8601(&start)?;
    }
    if let Some(json) = args.next() {
        let mut v = serde_json::to_value(&params)?;
        merge(&mut v, serde_json::from_str(&json)?);
        params = serde_json::from_value(v)?;
    }
    let sim = Simulator::new(params)?;
    let f = sim.frame(k, None)?;
    let (w, h) = (sim.rig.camera.width, sim.rig.camera.height);
    std::fs::create_dir_all(&dir)?;
    image::save_buffer(
        dir.join("image.png"),
        &f.rgb,
        w,
        h,
        image::ExtendedColorType::Rgb8,
    )?;
    // Label ids × 18 so the classes are told apart by eye.
    let show = |l: &[u8]| l.iter().map(|&c| c.saturating_mul(18)).collect::<Vec<u8>>();
    image::save_buffer(
        dir.join("truth.png"),
        &show(&f.truth),
        w,
        h,
        image::ExtendedColorType::L8,
    )?;
    image::save_buffer(
        dir.join("shadow_blind.png"),
        &show(&f.shadow_blind),
        w,
        h,
        image::ExtendedColorType::L8,
    )?;
    #[allow(clippy::print_stdout, reason = "an example's output")]
    {
        println!("{:?}", f.stats);
    }
    Ok(())
}

/// Puts `over`'s fields into `base`, objects field by field.
fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    match (base, over) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (k, v) in o {
                merge(b.entry(k).or_insert(serde_json::Value::Null), v);
            }
        }
        (b, o) => *b = o,
    }
}
