#!/usr/bin/env python3
"""Detect the chessboard corners of BoofCV's fisheye chessboard images with OpenCV and write a
bacal fixture (the reference of bacal's chessboard detector on a > 180° lens).

    python3 scripts/detect_fisheye_corners.py [--data DIR] [--out FILE]

Writes `bacal.observations/1` (shared/FORMATS.md): one camera "fisheye" (640×720), 26 frames
"1".."26" (the image stems), each with one view of the 4×6 board (5×7 squares).

Detection (OpenCV 5, see scripts/requirements.txt), as in scripts/detect_corners.py:
`cv2.findChessboardCorners(img, (4, 6))` with its default flags, then
`cv2.cornerSubPix(img, corners, (11, 11), (-1, -1), (EPS + MAX_ITER, 30, 1e-3))`
(OpenCV's winSize (11, 11) is the half-width: a 23×23 window).

Ids are OpenCV's index i (corner i ↔ (i % 4, i // 4, 0)). The board has cols + rows even, so
it looks the same turned by 180°, and OpenCV starts at either end from one view to the next:
the ids are OpenCV's own, *not* a consistent numbering. Compare with bacal id-wise only after
choosing, per view, the 180° turn that matches (bacal's test does), and see
`"orientation"` in each view: the sign of the u component of the diagonal corner 0 → corner
(3, 3), bacal's rule for boards of even cols + rows (+1: OpenCV agrees with bacal's rule).

Points are the exact double values of OpenCV's float32 corners. Images are named by file name
only; they live in the data folder (default /work/shared/data/boofcv-fisheye-chessboard).
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bacal_json import write_json  # noqa: E402

try:
    import cv2
except ImportError:  # pragma: no cover
    sys.exit("error: OpenCV for Python is missing: pip install -r scripts/requirements.txt")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_DATA = "/work/shared/data/boofcv-fisheye-chessboard"
DEFAULT_OUT = os.path.join(REPO, "fixtures", "boofcv-fisheye", "observations.json")
PATTERN = (4, 6)
COLS, ROWS = PATTERN
WIDTH, HEIGHT = 640, 720
SUBPIX_WIN = (11, 11)
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA, help=f"image folder (default {DEFAULT_DATA})")
    ap.add_argument("--out", default=DEFAULT_OUT, help="output file")
    args = ap.parse_args()
    if not os.path.isdir(args.data):
        print(f"error: data folder not found: {args.data}", file=sys.stderr)
        return 2
    stems = sorted((f[:-4] for f in os.listdir(args.data) if f.endswith(".jpg")), key=int)
    frames = []
    for stem in stems:
        path = os.path.join(args.data, f"{stem}.jpg")
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None or img.shape != (HEIGHT, WIDTH):
            print(f"error: {path}: unreadable or not {WIDTH}×{HEIGHT}", file=sys.stderr)
            return 1
        found, corners = cv2.findChessboardCorners(img, PATTERN)
        if not found or corners is None or len(corners) != COLS * ROWS:
            print(f"error: {path}: chessboard {COLS}×{ROWS} not found", file=sys.stderr)
            return 1
        corners = cv2.cornerSubPix(img, corners, SUBPIX_WIN, (-1, -1), SUBPIX_CRITERIA)
        c = corners.reshape(-1, 2)
        k = min(COLS, ROWS) - 1
        orientation = 1 if float(c[k * COLS + k][0] - c[0][0]) > 0 else -1
        pts = [[i, float(u), float(v)] for i, (u, v) in enumerate(c)]
        frames.append({"id": stem, "views": [{"camera": "fisheye", "target": "board",
                                              "image": f"{stem}.jpg", "orientation": orientation,
                                              "points": pts}]})
    doc = {
        "format": "bacal.observations/1",
        "units": "square",
        "targets": {"board": {"type": "chessboard", "rows": ROWS, "cols": COLS, "spacing": 1.0}},
        "cameras": {"fisheye": {"width": WIDTH, "height": HEIGHT}},
        "frames": frames,
        "source": {
            "dataset": "boofcv-fisheye-chessboard",
            "images": "image names are relative to the data folder "
                      "shared/data/boofcv-fisheye-chessboard, not to this file",
            "generator": "scripts/detect_fisheye_corners.py",
            "opencv": cv2.__version__,
            "detector": "findChessboardCorners((4, 6), default flags) + "
                        "cornerSubPix(win (11, 11), zero zone (-1, -1), EPS+MAX_ITER 30 1e-3)",
            "ids": "OpenCV's index; OpenCV's orientation varies by view (see 'orientation')",
        },
    }
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    write_json(args.out, doc)
    flipped = [f["id"] for f in frames if f["views"][0]["orientation"] < 0]
    print(f"wrote {args.out} ({len(frames)} views, OpenCV {cv2.__version__}); OpenCV's numbering "
          f"is the 180° turn of bacal's rule in views {flipped}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
