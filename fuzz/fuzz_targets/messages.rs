#![no_main]
//! Every message decoder in both encodings: the first byte picks the type and encoding, the
//! rest is the payload. Also the image decoders on whatever decodes as an image.
use std::sync::{Arc, LazyLock};

use roadtruth_recording::msg::{self, DecodeOptions};
use roadtruth_recording::velodyne::Calibration;
use roadtruth_recording::{Encoding, Payload};

use roadtruth_recording::fixtures::FUZZ_MESSAGE_TYPES as TYPES;

static OPTIONS: LazyLock<DecodeOptions> = LazyLock::new(|| DecodeOptions {
    velodyne: Arc::new(Calibration::vlp16()),
});

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&selector, payload)) = data.split_first() else { return };
    let message_type = TYPES[usize::from(selector >> 1) % TYPES.len()];
    let encoding = if selector & 1 == 0 { Encoding::Cdr } else { Encoding::Ros1 };
    let _ = msg::header(message_type, encoding, payload);
    if let Ok(Payload::Image(img)) = msg::decode(message_type, encoding, "/fuzz", payload, &OPTIONS) {
        let _ = roadtruth_recording::image_decode::to_rgb8(&img);
    }
});
