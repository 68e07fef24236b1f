#!/usr/bin/env python3
"""The reference pre-processing with OpenCV (as on the car), for tests.

Usage:
  tools/cv2_preprocess.py [--crop-top 520 --crop-bottom 864 --crop-left 300
      --crop-right 1620 --width 264 --height 68] IMAGE_OR_RAW ... --out OUT_F32

Each input is either an encoded image file (JPEG/PNG: cv2.imdecode gives BGR)
or `raw:WIDTHxHEIGHT:PATH`, PATH holding HEIGHT*WIDTH*3 bytes of RGB8 (row
major). Per image: BGR -> RGB (cv2.cvtColor), crop rows top..bottom and
columns left..right (half-open), cv2.resize(crop, (width, height),
interpolation=cv2.INTER_LINEAR), float32 / 255, HWC -> NCHW. All tensors
([1,3,height,width] each) are concatenated into OUT_F32 as raw little-endian
float32. Exit code 2 with a message on bad input.
"""

import argparse
import re
import sys

import cv2
import numpy as np


def load_rgb(spec: str) -> np.ndarray:
    m = re.fullmatch(r"raw:(\d+)x(\d+):(.+)", spec)
    if m:
        w, h, path = int(m.group(1)), int(m.group(2)), m.group(3)
        data = np.fromfile(path, dtype=np.uint8)
        if data.size != w * h * 3:
            raise ValueError(f"{path}: expected {w}x{h}x3 = {w * h * 3} bytes, got {data.size}")
        return data.reshape(h, w, 3)
    buf = np.fromfile(spec, dtype=np.uint8)
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"{spec}: cv2.imdecode could not decode the file")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def preprocess(rgb: np.ndarray, top: int, bottom: int, left: int, right: int, width: int, height: int) -> np.ndarray:
    h, w = rgb.shape[:2]
    if not (0 <= top < bottom <= h and 0 <= left < right <= w):
        raise ValueError(f"crop rows {top}..{bottom} cols {left}..{right} outside a {w}x{h} image")
    crop = np.ascontiguousarray(rgb[top:bottom, left:right])
    small = cv2.resize(crop, (width, height), interpolation=cv2.INTER_LINEAR)
    x = small.astype(np.float32) / 255.0
    return np.ascontiguousarray(x.transpose(2, 0, 1)[None])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--crop-top", type=int, default=520)
    ap.add_argument("--crop-bottom", type=int, default=864)
    ap.add_argument("--crop-left", type=int, default=300)
    ap.add_argument("--crop-right", type=int, default=1620)
    ap.add_argument("--width", type=int, default=264)
    ap.add_argument("--height", type=int, default=68)
    ap.add_argument("--out", required=True)
    ap.add_argument("inputs", nargs="+")
    a = ap.parse_args()
    try:
        xs = [preprocess(load_rgb(s), a.crop_top, a.crop_bottom, a.crop_left, a.crop_right, a.width, a.height)
              for s in a.inputs]
    except (ValueError, OSError) as e:
        print(f"cv2_preprocess: {e}", file=sys.stderr)
        return 2
    np.concatenate(xs).astype("<f4").tofile(a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
