#!/usr/bin/env python3
"""OpenCV's reference corners of OpenCV's stereo sample images, written as bacal fixtures.

This script is only the OpenCV reference for comparisons: it is hard-wired to one data set
and made `fixtures/opencv-stereo/`, against which bacal's own detector is tested. To get
corners from your images use `bacal detect` (or `bacal calibrate --images`), see
docs/calibration.md.

    python3 scripts/detect_corners.py [--data DIR] [--out DIR]

Writes, in `bacal.observations/1` (shared/FORMATS.md):
- `OUT/observations.json`: cameras "left" and "right", 13 frames "01".."14" (no "10"),
  each with one view per camera;
- `OUT/left.json`: the same with the left camera only (single-camera calibration test).

Detection (OpenCV 5, see scripts/requirements.txt): `cv2.findChessboardCorners(img, (9, 6))`
with its default flags (ADAPTIVE_THRESH | NORMALIZE_IMAGE), then
`cv2.cornerSubPix(img, corners, (11, 11), (-1, -1), (EPS + MAX_ITER, 30, 1e-3))`.

Corner order → bacal ids. OpenCV returns the 9×6 corners row by row, 9 per row, and the
matching object points of its samples are `objp[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2)`,
i.e. corner i has object coordinates (i % 9, i // 9, 0). bacal's chessboard target with
`cols = 9`, `rows = 6` gives id `r * cols + c` the coordinates `(c * spacing, r * spacing, 0)`;
so with c = i % 9, r = i // 9 the bacal id is exactly OpenCV's index i, and spacing 1.0 in
units "square" reproduces objp. The script checks that the left and right views of each frame
number the board the same way round (OpenCV may start at either end of the board).

Points are written as the exact double value of OpenCV's float32 corners (no rounding).
Images are named by file name only; they live in the data folder (default
/work/shared/data/opencv-stereo-chessboard), not beside the fixture — see fixtures/README.md.
The output is deterministic for a given OpenCV build.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bacal_json import write_json  # noqa: E402

try:
    import cv2
except ImportError:  # pragma: no cover
    sys.exit("error: OpenCV for Python is missing: pip install -r scripts/requirements.txt")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_DATA = "/work/shared/data/opencv-stereo-chessboard"
DEFAULT_OUT = os.path.join(REPO, "fixtures", "opencv-stereo")

PATTERN = (9, 6)  # (points per row, rows) as OpenCV wants it
COLS, ROWS = PATTERN
FRAMES = ["01", "02", "03", "04", "05", "06", "07", "08", "09", "11", "12", "13", "14"]
CAMERAS = ["left", "right"]
WIDTH, HEIGHT = 640, 480
SUBPIX_WIN = (11, 11)
SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)


def detect(path: str) -> np.ndarray:
    """9·6×2 float32 refined corners of the image at `path`, in OpenCV's order."""
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise RuntimeError(f"cannot read image {path}")
    if img.shape != (HEIGHT, WIDTH):
        raise RuntimeError(f"{path}: size {img.shape[1]}×{img.shape[0]}, expected {WIDTH}×{HEIGHT}")
    found, corners = cv2.findChessboardCorners(img, PATTERN)
    if not found or corners is None or len(corners) != COLS * ROWS:
        raise RuntimeError(f"{path}: chessboard {COLS}×{ROWS} not found")
    corners = cv2.cornerSubPix(img, corners, SUBPIX_WIN, (-1, -1), SUBPIX_CRITERIA)
    return corners.reshape(-1, 2)


def same_orientation(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two views number the board the same way round: the row direction (corner 0 →
    corner COLS-1) and column direction (corner 0 → corner COLS·(ROWS-1)) agree in sign."""
    def dirs(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return c[COLS - 1] - c[0], c[COLS * (ROWS - 1)] - c[0]
    (ar, ac), (br, bc) = dirs(a), dirs(b)
    return float(ar @ br) > 0 and float(ac @ bc) > 0


def view(camera: str, nn: str, corners: np.ndarray) -> dict:
    # float(np.float32) is the exact double value of the float32 corner.
    pts = [[i, float(u), float(v)] for i, (u, v) in enumerate(corners)]
    return {"camera": camera, "target": "board", "image": f"{camera}{nn}.jpg", "points": pts}


def document(cameras: list[str], frames: list[dict]) -> dict:
    return {
        "format": "bacal.observations/1",
        "units": "square",
        "targets": {"board": {"type": "chessboard", "rows": ROWS, "cols": COLS, "spacing": 1.0}},
        "cameras": {c: {"width": WIDTH, "height": HEIGHT} for c in cameras},
        "frames": [{"id": f["id"], "views": [v for v in f["views"] if v["camera"] in cameras]}
                   for f in frames],
        "source": {
            "dataset": "opencv-stereo-chessboard",
            "images": "image names are relative to the data folder "
                      "shared/data/opencv-stereo-chessboard, not to this file",
            "generator": "scripts/detect_corners.py",
            "opencv": cv2.__version__,
            "detector": "findChessboardCorners((9, 6), default flags) + "
                        "cornerSubPix(win (11, 11), zero zone (-1, -1), EPS+MAX_ITER 30 1e-3)",
        },
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA, help=f"image folder (default {DEFAULT_DATA})")
    ap.add_argument("--out", default=DEFAULT_OUT, help="output folder (default fixtures/opencv-stereo)")
    args = ap.parse_args()
    if not os.path.isdir(args.data):
        print(f"error: data folder not found: {args.data}", file=sys.stderr)
        return 2

    frames = []
    try:
        for nn in FRAMES:
            corners = {cam: detect(os.path.join(args.data, f"{cam}{nn}.jpg")) for cam in CAMERAS}
            if not same_orientation(corners["left"], corners["right"]):
                raise RuntimeError(f"frame {nn}: left and right corners are numbered in "
                                   "different orientations; ids would not match")
            frames.append({"id": nn, "views": [view(c, nn, corners[c]) for c in CAMERAS]})
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1

    os.makedirs(args.out, exist_ok=True)
    stereo = os.path.join(args.out, "observations.json")
    left = os.path.join(args.out, "left.json")
    write_json(stereo, document(CAMERAS, frames))
    write_json(left, document(["left"], frames))
    n = sum(len(v["points"]) for f in frames for v in f["views"])
    print(f"wrote {stereo} ({len(frames)} frames, {n} corners) and {left} (OpenCV {cv2.__version__})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
