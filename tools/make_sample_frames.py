#!/usr/bin/env python3
"""Write deterministic, realistic-looking 1920x1208 road camera frames for tests.

Procedural (numpy + cv2, fixed seeds): sky gradient, tree line at the
horizon, grass texture, asphalt with perspective lane markings (solid edge
lines, dashed centre line) on a straight road, a left curve, a right curve
and a straight road with tree shadows, sensor noise, vignetting and a dark
car hood at the bottom. The road fills the model crop (rows 520..864,
columns 300..1620). They are synthetic pictures, not camera recordings.

Output (default tests/data/frames/): straight.jpg, left_curve.jpg,
right_curve.jpg, shadows.jpg as JPEG quality 90 with 4:2:0 chroma
subsampling (like the camera's JPEG), and straight.png: the pixels of
straight.jpg as decoded by cv2.imdecode (OpenCV's libjpeg-turbo), stored
losslessly at full size. A PNG decoder must reproduce them exactly, so a test
can compare pre-processing with no JPEG-decoder difference in between, and
can compare its own JPEG decoder against OpenCV's. (Written at half size as
straight_960x604.png only if the full-size PNG would exceed 2 MB.)

Usage: tools/make_sample_frames.py [--out tests/data/frames]
"""

import argparse
import os
import sys

import cv2
import numpy as np

W, H = 1920, 1208
HORIZON = 545          # image row of the horizon
HOOD_TOP = 990         # hood edge at the image centre
ROAD_HALF_BOTTOM = 1050  # road half width (px) at the hood edge row
PNG_LIMIT = 2_000_000


def value_noise(rng: np.random.Generator, h: int, w: int, cell: int) -> np.ndarray:
    """Smooth noise in [0,1]: random grid upsampled bilinearly."""
    g = rng.uniform(0, 1, (h // cell + 2, w // cell + 2)).astype(np.float32)
    return cv2.resize(g, (w + 2 * cell, h + 2 * cell), interpolation=cv2.INTER_LINEAR)[cell:cell + h, cell:cell + w]


def render(kind: str, seed: int) -> np.ndarray:
    """Return an RGB uint8 frame [H,W,3]."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    img = np.zeros((H, W, 3), np.float32)

    # sky: blue at the top to pale near the horizon, with soft clouds
    t = np.clip(yy / HORIZON, 0, 1)[..., None]
    sky = (1 - t) * np.array([70, 120, 200]) + t * np.array([200, 215, 230])
    clouds = value_noise(rng, H, W, 160) * 0.6 + value_noise(rng, H, W, 40) * 0.4
    sky = sky + (np.clip(clouds - 0.55, 0, 1) * 160)[..., None]
    img[:] = sky

    # ground: grass with two scales of texture
    g1, g2 = value_noise(rng, H, W, 24), value_noise(rng, H, W, 5)
    grass = np.array([70, 105, 45]) * (0.75 + 0.35 * g1[..., None] + 0.2 * g2[..., None])
    ground = yy > HORIZON
    img[ground] = grass[ground]

    # tree line along the horizon (irregular crown heights)
    crowns = HORIZON - (25 + 70 * value_noise(rng, 1, W, 37)[0] + 25 * value_noise(rng, 1, W, 9)[0])
    trees = (yy < HORIZON + 8) & (yy > crowns[None, :])
    leaf = value_noise(rng, H, W, 7)
    tree_col = np.array([35, 60, 30]) * (0.6 + 0.8 * leaf[..., None])
    img[trees] = tree_col[trees]

    # road geometry: depth factor d = 0 at the horizon, 1 at the hood edge
    curve = {"straight": 0.0, "left_curve": -1.0, "right_curve": 1.0, "shadows": 0.25}[kind]
    d = np.clip((yy - HORIZON) / (HOOD_TOP - HORIZON), 1e-4, None)
    centre = W / 2 + 30 * (rng.uniform() - 0.5) + curve * 520 * (1 - np.clip(d, 0, 1)) ** 2.2
    half = ROAD_HALF_BOTTOM * d
    u = (xx - centre) / half  # -1..1 across the road
    on_road = ground & (np.abs(u) < 1.0)
    a1, a2 = value_noise(rng, H, W, 3), value_noise(rng, H, W, 60)
    asphalt = np.array([95, 95, 98]) * (0.85 + 0.15 * a1[..., None] + 0.15 * a2[..., None])
    img[on_road] = asphalt[on_road]
    # shoulder gravel band
    shoulder = ground & (np.abs(u) >= 1.0) & (np.abs(u) < 1.08)
    img[shoulder] = (np.array([140, 130, 115]) * (0.8 + 0.3 * a1[..., None]))[shoulder]

    # markings: solid edge lines at |u| ~ 0.92, dashed centre line
    line_w = 0.025
    z = 1.0 / d  # proportional to distance along the road
    edge = on_road & (np.abs(np.abs(u) - 0.92) < line_w)
    dash = on_road & (np.abs(u) < line_w * 0.8) & (np.mod(z * 2.2, 1.0) < 0.45)
    paint = np.array([228, 228, 220])
    img[edge | dash] = paint

    if kind == "shadows":
        sh = value_noise(rng, H, W, 90)
        shade = ground & (sh > 0.55) & (yy > HORIZON + 20)
        img[shade] *= 0.55

    # car hood: dark body with a curved edge and a soft reflection
    hood_edge = HOOD_TOP + 0.00009 * (xx - W / 2) ** 2
    hood = yy > hood_edge
    refl = np.exp(-((yy - hood_edge - 40) / 30) ** 2) * 40
    hood_col = np.array([28, 30, 34]) + refl[..., None] * np.array([1.0, 1.0, 1.1])
    img[hood] = hood_col[hood]

    # lens vignetting and sensor noise
    r2 = ((xx - W / 2) / (W / 2)) ** 2 + ((yy - H / 2) / (H / 2)) ** 2
    img *= (1 - 0.18 * r2)[..., None]
    img += rng.normal(0, 2.0, (H // 2, W // 2, 3)).astype(np.float32).repeat(2, 0).repeat(2, 1)
    img = cv2.GaussianBlur(img, (3, 3), 0.7)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "data", "frames"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    jpeg = [cv2.IMWRITE_JPEG_QUALITY, 90]
    if hasattr(cv2, "IMWRITE_JPEG_SAMPLING_FACTOR"):
        jpeg += [cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420]
    for i, kind in enumerate(["straight", "left_curve", "right_curve", "shadows"]):
        rgb = render(kind, 500 + i)
        bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        ok, buf = cv2.imencode(".jpg", bgr, jpeg)
        if not ok:
            print(f"JPEG encoding of {kind} failed", file=sys.stderr)
            return 1
        buf.tofile(os.path.join(a.out, f"{kind}.jpg"))
        print(f"{kind}.jpg {buf.size} bytes")
        if kind == "straight":
            dec = cv2.imdecode(buf, cv2.IMREAD_COLOR)  # what the reference decoder sees
            ok, png = cv2.imencode(".png", dec, [cv2.IMWRITE_PNG_COMPRESSION, 9])
            name = "straight.png"
            if png.size > PNG_LIMIT:
                small = cv2.resize(dec, (W // 2, H // 2), interpolation=cv2.INTER_AREA)
                ok, png = cv2.imencode(".png", small, [cv2.IMWRITE_PNG_COMPRESSION, 9])
                name = f"straight_{W // 2}x{H // 2}.png"
            png.tofile(os.path.join(a.out, name))
            print(f"{name} {png.size} bytes")
    return 0


if __name__ == "__main__":
    sys.exit(main())
