//! Draws where a frame's lidar truth and a label topic disagree (green: both road, red: lidar
//! road the label calls non-road, yellow: lidar non-road the label calls road, magenta: both
//! non-road), for looking at the pipeline's mistakes on simulated drives.
//!
//! `cargo run -p roadtruth-evaluate --example fn_dump -- drive.mcap FRAME out.png [label topic]`

use roadtruth_evaluate::{EvalOptions, Event, evaluate};
use roadtruth_pipeline::TruthImage;
use roadtruth_types::RoadMask;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(drive), Some(frame), Some(out)) = (args.get(1), args.get(2), args.get(3)) else {
        return Err("usage: fn_dump DRIVE FRAME OUT.png [TOPIC]".into());
    };
    let frame: u64 = frame.parse()?;
    let topic = args.get(4).map_or("/segmentation/truth", String::as_str);
    let options = EvalOptions::new(format!("label-topic:{topic}").parse()?);
    let mut result = Ok(());
    evaluate(drive.as_ref(), &options, &mut |e| {
        if let Event::Frame {
            truth,
            prediction: Some(m),
            ..
        } = e
            && truth.index == frame
            && let Some(t) = &truth.truth
        {
            let mut img = image::RgbImage::new(t.width, t.height);
            for (i, (a, b)) in t.data.iter().zip(&m.data).enumerate() {
                let px = match (*a, *b) {
                    (TruthImage::ROAD, RoadMask::ROAD) => [0, 255, 0],
                    (TruthImage::ROAD, _) => [255, 0, 0],
                    (TruthImage::NOT_ROAD, RoadMask::ROAD) => [255, 255, 0],
                    (TruthImage::NOT_ROAD, _) => [255, 0, 255],
                    (_, RoadMask::ROAD) => [40, 40, 80],
                    _ => [0, 0, 0],
                };
                img.put_pixel(i as u32 % t.width, i as u32 / t.width, image::Rgb(px));
            }
            result = img.save(out);
        }
    })?;
    Ok(result?)
}
