#!/usr/bin/env python3
"""Encode an image as JPEG with OpenCV, optionally with restart markers, for
tests of the restart-marker band decode (an encoder independent of ours).

Usage: tools/cv2_encode_jpeg.py IN OUT [--quality 90] [--restart-interval MCUS]

IN is any image cv2.imread reads (a PNG keeps the test lossless up to the
JPEG itself). OpenCV's defaults apply otherwise (baseline, 4:2:0 chroma
subsampling). --restart-interval is cv2.IMWRITE_JPEG_RST_INTERVAL, in MCUs
(0: no restart markers; 120 is one per MCU row of a 1920-wide frame).
Exit code 2 with a message on bad input.
"""

import argparse
import sys

import cv2


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--quality", type=int, default=90)
    ap.add_argument("--restart-interval", type=int, default=0)
    a = ap.parse_args()
    img = cv2.imread(a.input, cv2.IMREAD_COLOR)
    if img is None:
        print(f"{a.input}: cv2.imread could not read the file", file=sys.stderr)
        return 2
    params = [cv2.IMWRITE_JPEG_QUALITY, a.quality, cv2.IMWRITE_JPEG_RST_INTERVAL, a.restart_interval]
    ok, buf = cv2.imencode(".jpg", img, params)
    if not ok:
        print("cv2.imencode failed", file=sys.stderr)
        return 2
    with open(a.output, "wb") as f:
        f.write(buf.tobytes())
    return 0


if __name__ == "__main__":
    sys.exit(main())
