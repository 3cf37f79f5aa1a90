#!/usr/bin/env python3
"""OpenCV's fisheye new camera (`cv2.fisheye.estimateNewCameraMatrixForUndistortRectify`) for
a few kb4 cameras, balances, field-of-view scales and output sizes: the reference of
`bacal undistort --balance/--fov-scale` (the e2e test `tests/e2e/undistort.rs` reads the
fixture and needs no OpenCV).

    python3 scripts/opencv_fisheye_new_camera.py [--write-fixture fixtures/undistort/opencv-fisheye-new-camera.json]

Also checks that OpenCV's result is the formula documented in `ba_core::undistort::balance`
evaluated here with an exact (Newton to 1e-15) inverse of the Kannala–Brandt model: prints
the largest difference (pixels); exit 1 when it exceeds 1e-6 px.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

try:
    import cv2
except ImportError:  # pragma: no cover
    sys.exit("error: OpenCV for Python is missing: pip install -r scripts/requirements.txt")

# (width, height, fx, fy, cx, cy, k1..k4): each sees less than 90° at its edge midpoints.
CAMERAS = [
    (640, 480, 300.0, 304.0, 318.3, 242.3, -0.02, 0.01, -0.003, 0.0005),
    (1280, 800, 500.0, 500.0, 641.7, 398.9, 0.03, -0.01, 0.004, -0.0006),
    (752, 480, 340.2, 339.4, 372.8, 238.1, -0.0105, 0.0391, -0.0414, 0.0131),
]
BALANCES = [0.0, 0.35, 1.0]
FOV_SCALES = [1.0, 1.6]
NEW_SIZES = [None, (800, 600)]


def theta_of(thetad: float, k) -> float:
    t = thetad
    for _ in range(100):
        t2 = t * t
        f = t * (1 + k[0] * t2 + k[1] * t2**2 + k[2] * t2**3 + k[3] * t2**4) - thetad
        df = 1 + 3 * k[0] * t2 + 5 * k[1] * t2**2 + 7 * k[2] * t2**3 + 9 * k[3] * t2**4
        step = f / df
        t -= step
        if abs(step) < 1e-16:
            break
    return t


def formula(K, D, size, balance, fov_scale, new_size):
    w, h = size
    mids = []
    for u, v in [(w / 2, 0), (w, h / 2), (w / 2, h), (0, h / 2)]:
        xd = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]])
        td = np.linalg.norm(xd)
        t = theta_of(td, D)
        mids.append(xd * np.tan(t) / td)
    mids = np.array(mids)
    r = K[0, 0] / K[1, 1]
    c = mids.mean(0)
    c[1] *= r
    mids[:, 1] *= r
    fs = [w / 2 / (c[0] - mids[:, 0].min()), w / 2 / (mids[:, 0].max() - c[0]),
          h / 2 * r / (c[1] - mids[:, 1].min()), h / 2 * r / (mids[:, 1].max() - c[1])]
    f = (balance * min(fs) + (1 - balance) * max(fs)) / fov_scale
    rx, ry = (1.0, 1.0) if new_size is None else (new_size[0] / w, new_size[1] / h)
    return np.array([f * rx, f / r * ry, (w / 2 - c[0] * f) * rx, (h * r / 2 - c[1] * f) / r * ry])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write-fixture")
    args = ap.parse_args()
    cases, worst = [], 0.0
    for cam in CAMERAS:
        w, h, fx, fy, cx, cy, *d = cam
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        D = np.array(d, float).reshape(4, 1)
        for b in BALANCES:
            for s in FOV_SCALES:
                for ns in NEW_SIZES:
                    P = cv2.fisheye.estimateNewCameraMatrixForUndistortRectify(
                        K, D, (w, h), np.eye(3), balance=b, new_size=ns or (0, 0), fov_scale=s)
                    p = [P[0, 0], P[1, 1], P[0, 2], P[1, 2]]
                    worst = max(worst, float(np.abs(np.array(p) - formula(K, d, (w, h), b, s, ns)).max()))
                    cases.append({"width": w, "height": h,
                                  "intrinsics": dict(zip(["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"],
                                                         [fx, fy, cx, cy, *d])),
                                  "balance": b, "fov_scale": s, "new_size": list(ns) if ns else None,
                                  "new_camera": dict(zip(["fx", "fy", "cx", "cy"], map(float, p)))})
    print(f"{len(cases)} cases; OpenCV against the documented formula with an exact inverse: "
          f"largest difference {worst:.3e} px")
    if args.write_fixture:
        with open(args.write_fixture, "w") as f:
            json.dump({"format": "bacal.opencv-fisheye-new-camera/1",
                       "source": "cv2.fisheye.estimateNewCameraMatrixForUndistortRectify (OpenCV %s), "
                                 "R = I (scripts/opencv_fisheye_new_camera.py)" % cv2.__version__,
                       "cases": cases}, f, indent=1)
            f.write("\n")
        print(f"wrote {args.write_fixture}")
    return 0 if worst <= 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main())
