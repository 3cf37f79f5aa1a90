#!/usr/bin/env python3
"""`bacal calibrate --model kb4` against `cv2.fisheye.calibrate` on the real > 180° BoofCV set.

    python3 scripts/compare_opencv_fisheye.py [OBS.json] [--bacal target/release/bacal]
        [--write-fixture fixtures/boofcv-fisheye/opencv-fisheye-optimum.json]

OBS defaults to fixtures/boofcv-fisheye/observations.json (OpenCV's corners of the 26 views).
1. bacal on all views, from its own (equidistant) start: its RMS, and each view's largest
   angle off the axis (from bacal's poses).
2. cv::fisheye computes θ = atan(r) of X/Z, so it cannot image a corner beyond 90°: the views
   whose corners all lie within 90° are the set both can calibrate.
3. OpenCV on that set, with the careful start the data's README describes (it fails from its
   default start): f = 190 px, principal point at the image centre, the half of the views
   whose corners reach least first with k3 k4 fixed, then one view at a time (kept if the
   RMS stays below 1.5×), then all kept views with k1…k4 free and strict criteria.
4. bacal on the same views, from its own start. Pass: |ΔRMS| ≤ 1e-4 px and every intrinsic
   within 0.1 σ (bacal's σ). Exit 0 on pass, 1 on fail.
--write-fixture stores OpenCV's optimum (views, K, D, RMS) for the e2e test, which runs
without OpenCV.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bacal_json import Observations, quat_to_matrix  # noqa: E402
from opencv_common import camera_points, cv2  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NAMES = ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"]


def bacal_kb4(bacal: str, doc: dict, workdir: str, tag: str) -> dict:
    obs_path = os.path.join(workdir, f"{tag}.json")
    cal_path = os.path.join(workdir, f"{tag}.cal.json")
    with open(obs_path, "w") as f:
        json.dump(doc, f)
    proc = subprocess.run([bacal, "calibrate", obs_path, "--model", "kb4", "-o", cal_path, "-q"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"error: bacal calibrate --model kb4 ({tag}) failed: {proc.stderr.strip()}")
    with open(cal_path) as f:
        return json.load(f)


def opencv_rms(objs, imgs, k, d, rvecs, tvecs) -> float:
    sq, n = 0.0, 0
    for o, i, r, t in zip(objs, imgs, rvecs, tvecs):
        uv, _ = cv2.fisheye.projectPoints(o, r, t, k, d)
        e = uv.reshape(-1, 2) - i.reshape(-1, 2)
        sq += float((e * e).sum())
        n += len(e)
    return math.sqrt(sq / n)


def opencv_careful(objs, imgs, size, width, height):
    F = cv2.fisheye
    base = F.CALIB_USE_INTRINSIC_GUESS | F.CALIB_RECOMPUTE_EXTRINSIC | F.CALIB_FIX_SKEW
    loose = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    strict = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 1000, 1e-15)
    c = np.array([(width - 1) / 2, (height - 1) / 2])
    reach = [np.max(np.linalg.norm(i.reshape(-1, 2) - c, axis=1)) for i in imgs]
    order = list(np.argsort(reach))
    k = np.array([[190.0, 0, c[0]], [0, 190.0, c[1]], [0, 0, 1]])
    d = np.zeros((4, 1))
    kept = order[: len(order) // 2]
    rms, k, d, _, _ = F.calibrate([objs[j] for j in kept], [imgs[j] for j in kept], size, k, d,
                                  flags=base | F.CALIB_FIX_K3 | F.CALIB_FIX_K4, criteria=loose)
    for i in order[len(order) // 2:]:
        try:
            r, k2, d2, _, _ = F.calibrate([objs[j] for j in kept + [i]], [imgs[j] for j in kept + [i]],
                                          size, k.copy(), d.copy(), flags=base, criteria=loose)
        except cv2.error:
            continue
        if r < 1.5 * rms:
            kept, rms, k, d = kept + [i], r, k2, d2
    _, k, d, rv, tv = F.calibrate([objs[j] for j in kept], [imgs[j] for j in kept], size, k, d,
                                  flags=base, criteria=strict)
    return kept, k, d, rv, tv


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("obs", nargs="?", default=os.path.join(REPO, "fixtures/boofcv-fisheye/observations.json"))
    ap.add_argument("--bacal", default=os.path.join(REPO, "target/release/bacal"))
    ap.add_argument("--write-fixture")
    args = ap.parse_args()
    with open(args.obs) as f:
        doc = json.load(f)
    obs = Observations(args.obs)
    camera = next(iter(obs.cameras))
    width, height = obs.cameras[camera]
    fids, objs, imgs = camera_points(obs, camera)
    objs = [o.reshape(-1, 1, 3).astype(np.float64) for o in objs]
    imgs = [i.reshape(-1, 1, 2).astype(np.float64) for i in imgs]
    with tempfile.TemporaryDirectory() as tmp:
        full = bacal_kb4(args.bacal, doc, tmp, "all")
        poses = {fr["id"]: fr["rig_from_target"] for fr in full["frames"]}
        max_angle = {}
        for fid, o in zip(fids, objs):
            r = quat_to_matrix(poses[fid]["rotation"])
            x = o.reshape(-1, 3) @ r.T + np.array(poses[fid]["translation"])
            max_angle[fid] = float(np.degrees(np.arctan2(np.hypot(x[:, 0], x[:, 1]), x[:, 2])).max())
        print(f"bacal kb4, all {len(fids)} views, own start: RMS {full['rms_px']:.6f} px")
        beyond = [f for f in fids if max_angle[f] >= 90.0]
        print("views with corners beyond 90° (cv::fisheye cannot image them): "
              + ", ".join(f"{f} ({max_angle[f]:.1f}°)" for f in beyond))
        inside = [i for i, f in enumerate(fids) if max_angle[f] < 90.0]
        kept, k, d, rv, tv = opencv_careful([objs[i] for i in inside], [imgs[i] for i in inside],
                                            (width, height), width, height)
        views = [fids[inside[j]] for j in kept]  # in the order OpenCV was given them
        cv_rms = opencv_rms([objs[inside[j]] for j in kept], [imgs[inside[j]] for j in kept], k, d, rv, tv)
        cv_params = dict(zip(NAMES, [k[0, 0], k[1, 1], k[0, 2], k[1, 2], *d.ravel()]))
        sub = dict(doc)
        sub["frames"] = [fr for fr in doc["frames"] if fr["id"] in views]
        ours = bacal_kb4(args.bacal, sub, tmp, "same")
    cam = ours["cameras"][camera]
    print(f"same {len(views)} views: OpenCV RMS {cv_rms:.6f} px, bacal RMS {ours['rms_px']:.6f} px "
          f"(Δ {ours['rms_px'] - cv_rms:+.2e})")
    print(f"  {'':4} {'bacal':>14} {'OpenCV':>14} {'σ (bacal)':>11} {'Δ/σ':>8}")
    ok = abs(ours["rms_px"] - cv_rms) <= 1e-4
    for n in NAMES:
        b, o, s = cam["intrinsics"][n], float(cv_params[n]), cam["std"][n]
        z = (b - o) / s
        ok &= abs(z) <= 0.1
        print(f"  {n:4} {b:14.8f} {o:14.8f} {s:11.3e} {z:+8.4f}")
    print("PASS" if ok else "FAIL")
    if args.write_fixture:
        fixture = {
            "format": "bacal.opencv-fisheye-optimum/1",
            "source": "cv2.fisheye.calibrate (OpenCV %s) on the views of "
                      "fixtures/boofcv-fisheye/observations.json whose corners lie within 90°, "
                      "careful start (scripts/compare_opencv_fisheye.py)" % cv2.__version__,
            "views": views,
            "rms_px": cv_rms,
            "intrinsics": {n: float(v) for n, v in cv_params.items()},
        }
        with open(args.write_fixture, "w") as f:
            json.dump(fixture, f, indent=2)
            f.write("\n")
        print(f"wrote {args.write_fixture}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
