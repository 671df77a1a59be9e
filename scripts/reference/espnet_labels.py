#!/usr/bin/env python3
"""Label PNGs for label-dir tests: runs an ONNX manifest (e.g. models/espnet_p2_q8.toml) with
Python onnxruntime on each image and writes the class map at the image's size (nearest
neighbour) as an 8-bit grey PNG of class ids, named after the image (`<NNNNNNNNNN>.png` for KITTI).

  espnet_labels.py MANIFEST OUT_DIR IMAGE...
  espnet_labels.py models/espnet_p2_q8.toml /tmp/labels ../shared/data/kitti/raw/*/image_02/data/*.png
"""
import sys
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).parent))
import espnet_reference as ref  # noqa: E402


def main():
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    m = ref.load_manifest(sys.argv[1])
    out = Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    sess = ref.session(m, 2)
    for path in sys.argv[3:]:
        rgb = np.asarray(Image.open(path).convert("RGB"))
        ids = ref.class_map(ref.run(sess, m, ref.preprocess(rgb, m)), m)
        h, w = rgb.shape[:2]
        oh, ow = ids.shape
        ys = np.minimum(np.floor((np.arange(h) + 0.5) * oh / h).astype(np.int64), oh - 1)
        xs = np.minimum(np.floor((np.arange(w) + 0.5) * ow / w).astype(np.int64), ow - 1)
        Image.fromarray(ids[ys][:, xs].astype(np.uint8), mode="L").save(out / (Path(path).stem + ".png"))
        print(out / (Path(path).stem + ".png"))


if __name__ == "__main__":
    main()
