#!/usr/bin/env python3
"""Writes fixtures/rational/projectpoints.json: OpenCV's own projections for the `rational`
and `rational-prism` models (cv2.projectPoints with CALIB_RATIONAL_MODEL-style and thin prism
coefficient vectors), so that bacal's test (camera::rational) runs without OpenCV.

    python3 scripts/rational_reference.py [--out fixtures/rational/projectpoints.json]

Six cases: four rational (8 coefficients), two with the thin prism terms (12); each with
25 points spread over a 1280x960 image at depths 0.5 to 10. Fixed seed: reproducible.
"""
import argparse
import json

import cv2
import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="fixtures/rational/projectpoints.json")
    args = ap.parse_args()
    rng = np.random.default_rng(20261217)
    cases = []
    for i in range(6):
        fx = rng.uniform(600, 1400)
        k = np.array([fx, fx * rng.uniform(0.97, 1.03), 640 + rng.uniform(-30, 30),
                      480 + rng.uniform(-30, 30)])
        # OpenCV's order: k1 k2 p1 p2 k3 k4 k5 k6 [s1 s2 s3 s4].
        d = [rng.uniform(-0.4, 0.4), rng.uniform(-0.1, 0.1), rng.uniform(-2e-3, 2e-3),
             rng.uniform(-2e-3, 2e-3), rng.uniform(-0.02, 0.02), rng.uniform(-0.4, 0.4),
             rng.uniform(-0.1, 0.1), rng.uniform(-0.02, 0.02)]
        if i >= 4:
            d += [rng.uniform(-2e-3, 2e-3), rng.uniform(-1e-3, 1e-3),
                  rng.uniform(-2e-3, 2e-3), rng.uniform(-1e-3, 1e-3)]
        d = np.array(d)
        z = rng.uniform(0.5, 10.0, 25)
        xn = rng.uniform(-0.6, 0.6, (25, 2))
        pts = np.column_stack([xn * z[:, None], z])
        cam = np.array([[k[0], 0, k[2]], [0, k[1], k[3]], [0, 0, 1.0]])
        uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cam, d)
        cases.append({
            "camera_matrix": [float(v) for v in k],
            "dist_coeffs": [float(v) for v in d],
            "points": [[float(v) for v in p] for p in pts],
            "projections": [[float(v) for v in q] for q in uv.reshape(-1, 2)],
        })
    with open(args.out, "w") as f:
        json.dump(cases, f, indent=1)
        f.write("\n")
    print(f"wrote {len(cases)} cases to {args.out} (OpenCV {cv2.__version__})")


if __name__ == "__main__":
    main()
