#!/usr/bin/env python3
"""bacal's `rational` model against `cv2.calibrateCamera(…, CALIB_RATIONAL_MODEL)` (issue #11).

    python3 scripts/compare_opencv_rational.py [OBS.json] [--cameras left,right]
        [--bacal target/release/bacal] [--json]

OBS defaults to fixtures/opencv-stereo/observations.json (OpenCV's corners of its stereo
sample). Each camera is calibrated alone (its views only) by both:
- OpenCV: `calibrateCameraExtended` with CALIB_RATIONAL_MODEL (k1…k6, p1, p2 free) and strict
  termination (COUNT+EPS, 1000 iterations, 1e-15), then polished in numpy from its solution
  (projectPoints' Jacobian): OpenCV's LM stops at its
  own criterion, which can be short of the optimum on this ill-conditioned model; the polished
  point (Levenberg–Marquardt until the Gauss–Newton step is below 1e-6 σ) is the optimum of
  the same cost, and both are reported;
- bacal: `bacal calibrate OBS_CAM --model rational -o CAL`.
Compared: RMS (tolerance 1e-4 px) and every intrinsic (difference in units of bacal's σ,
tolerance 0.1 σ), against the polished OpenCV optimum. Exit 1 if a comparison fails.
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
from bacal_json import Observations  # noqa: E402
from opencv_common import STRICT_CRITERIA, camera_points, cv2, residuals, rms_px  # noqa: E402

NAMES = ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4", "k5", "k6", "p1", "p2"]
# OpenCV's distCoeffs order k1 k2 p1 p2 k3 k4 k5 k6 → bacal's names.
CV_ORDER = ["k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"]
# projectPoints' Jacobian columns: rvec 0-2, tvec 3-5, fx fy cx cy 6-9, then distCoeffs 10-.
CV_COL = {"fx": 6, "fy": 7, "cx": 8, "cy": 9, **{n: 10 + i for i, n in enumerate(CV_ORDER)}}
TOL_RMS_PX = 1e-4
TOL_SIGMA = 0.1


def to_cv(p: dict) -> tuple[np.ndarray, np.ndarray]:
    k = np.array([[p["fx"], 0, p["cx"]], [0, p["fy"], p["cy"]], [0, 0, 1.0]])
    return k, np.array([p[n] for n in CV_ORDER])


def from_cv(k: np.ndarray, d: np.ndarray) -> dict:
    d = np.asarray(d, float).ravel()
    out = {"fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2]}
    out.update({n: d[i] for i, n in enumerate(CV_ORDER)})
    return {n: float(out[n]) for n in NAMES}


def _linearize(objs, imgs, p, rvecs, tvecs):
    k, d = to_cv(p)
    nv, ni = len(objs), len(NAMES)
    jac, res = [], []
    for i, (o, m) in enumerate(zip(objs, imgs)):
        proj, j = cv2.projectPoints(o, rvecs[i], tvecs[i], k, d)
        full = np.zeros((j.shape[0], ni + 6 * nv))
        full[:, :ni] = j[:, [CV_COL[n] for n in NAMES]]
        full[:, ni + 6 * i: ni + 6 * i + 6] = j[:, :6]
        jac.append(full)
        res.append((proj.reshape(-1, 2) - m).ravel())
    return np.vstack(jac), np.concatenate(res)


def _apply(p, rvecs, tvecs, delta):
    ni = len(NAMES)
    q = {n: p[n] + delta[c] for c, n in enumerate(NAMES)}
    rv = [r + delta[ni + 6 * i: ni + 6 * i + 3] for i, r in enumerate(rvecs)]
    tv = [t + delta[ni + 6 * i + 3: ni + 6 * i + 6] for i, t in enumerate(tvecs)]
    return q, rv, tv


def polish(objs, imgs, p: dict, rvecs, tvecs, max_steps=2000):
    """Levenberg–Marquardt from OpenCV's solution on the same cost (intrinsics + 6 per view,
    column-scaled normal equations), until the Gauss–Newton step is below 1e-6 σ of every
    parameter. Returns (params, rvecs, tvecs, σ per intrinsic, steps, last step in σ)."""
    rvecs = [np.asarray(r, float).ravel().copy() for r in rvecs]
    tvecs = [np.asarray(t, float).ravel().copy() for t in tvecs]
    p = dict(p)
    lam = 1e-6
    last = math.inf
    jm, r = _linearize(objs, imgs, p, rvecs, tvecs)
    for step in range(max_steps):
        s = 1.0 / np.sqrt(np.maximum(np.sum(jm * jm, axis=0), 1e-300))
        a = (jm * s).T @ (jm * s)
        g = (jm * s).T @ r
        gn = -s * np.linalg.solve(a, g)
        sigma0_sq = float(r @ r) / (len(r) - jm.shape[1])
        sig = s * np.sqrt(np.abs(np.diag(np.linalg.inv(a))) * sigma0_sq)
        last = float(np.max(np.abs(gn) / sig))
        if last < 1e-6:
            break
        while True:
            delta = -s * np.linalg.solve(a + lam * np.eye(len(a)), g)
            q, rv, tv = _apply(p, rvecs, tvecs, delta)
            jq, rq = _linearize(objs, imgs, q, rv, tv)
            if rq @ rq < r @ r:
                p, rvecs, tvecs, jm, r = q, rv, tv, jq, rq
                lam = max(lam / 10, 1e-12)
                break
            lam *= 10
            if lam > 1e12:
                break
        if lam > 1e12:
            break
    std = {n: float(sig[c]) for c, n in enumerate(NAMES)}
    return p, rvecs, tvecs, std, step, last


def one_camera(obs: Observations, obs_path: str, camera: str, bacal: str, workdir: str) -> dict:
    fids, objs, imgs = camera_points(obs, camera)
    size = obs.cameras[camera]
    out = cv2.calibrateCameraExtended(
        [o.astype(np.float64) for o in objs], [m.astype(np.float64) for m in imgs], size, None,
        np.zeros(8), flags=cv2.CALIB_RATIONAL_MODEL, criteria=STRICT_CRITERIA)
    rms_ret, k, d, rvecs, tvecs = out[:5]
    cv_params = from_cv(k, d)
    cv_rms = rms_px(residuals(objs, imgs, rvecs, tvecs, k, d))
    pol, prv, ptv, pol_std, steps, last = polish(objs, imgs, cv_params, rvecs, tvecs)
    pk, pd = to_cv(pol)
    pol_rms = rms_px(residuals(objs, imgs, prv, ptv, pk, pd))

    # bacal on this camera's views only.
    with open(obs_path) as f:
        doc = json.load(f)
    doc["cameras"] = {camera: doc["cameras"][camera]}
    doc.pop("reference_camera", None)
    frames = []
    for fr in doc["frames"]:
        views = [v for v in fr["views"] if v["camera"] == camera]
        if views:
            frames.append({**fr, "views": views})
    doc["frames"] = frames
    cam_obs = os.path.join(workdir, f"{camera}.json")
    cal_path = os.path.join(workdir, f"{camera}.cal.json")
    with open(cam_obs, "w") as f:
        json.dump(doc, f)
    proc = subprocess.run([bacal, "calibrate", cam_obs, "--model", "rational", "-o", cal_path, "-q"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return {"camera": camera, "views": len(objs), "observations": int(sum(len(o) for o in objs)),
                "opencv_rms_returned": float(rms_ret), "opencv_rms": cv_rms,
                "opencv_polished_rms": pol_rms, "polish_steps": steps, "polish_last_step_sigma": last,
                "bacal_error": proc.stderr.strip(), "pass": False}
    with open(cal_path) as f:
        cal = json.load(f)
    bc = cal["cameras"][camera]
    rows, ok = [], True
    for n in NAMES:
        b, o, o_raw = bc["intrinsics"][n], pol[n], cv_params[n]
        sigma = bc["std"][n]
        diff = (b - o) / sigma
        good = abs(diff) <= TOL_SIGMA
        ok &= good
        rows.append({"param": n, "bacal": b, "bacal_std": sigma, "opencv_std_polished": pol_std[n],
                     "opencv": o_raw, "opencv_polished": o, "diff_sigma": diff,
                     "opencv_raw_diff_sigma": (b - o_raw) / sigma, "pass": good})
    rms_ok = abs(cal["cameras"][camera].get("rms_px", cal["rms_px"]) - pol_rms) <= TOL_RMS_PX
    ok &= rms_ok
    return {"camera": camera, "views": len(objs), "observations": int(sum(len(o) for o in objs)),
            "opencv_rms_returned": float(rms_ret), "opencv_rms": cv_rms,
            "opencv_polished_rms": pol_rms, "polish_steps": steps, "polish_last_step_sigma": last,
            "bacal_rms": cal["cameras"][camera].get("rms_px", cal["rms_px"]),
            "rms_pass": rms_ok, "params": rows, "pass": ok}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("observations", nargs="?", default="fixtures/opencv-stereo/observations.json")
    ap.add_argument("--cameras", default="left,right")
    ap.add_argument("--bacal", default="target/release/bacal")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    obs = Observations(args.observations)
    results = []
    with tempfile.TemporaryDirectory(prefix="bacal-rational-") as workdir:
        for cam in args.cameras.split(","):
            results.append(one_camera(obs, args.observations, cam, args.bacal, workdir))
    if args.json:
        print(json.dumps(results, indent=1))
    else:
        for r in results:
            print(f"{r['camera']}: {r['views']} views, {r['observations']} points")
            if "bacal_error" in r:
                print(f"  OpenCV RMS {r['opencv_rms']:.6f} px (returned {r['opencv_rms_returned']:.6f}); polished "
                      f"{r['opencv_polished_rms']:.6f} px after {r['polish_steps']} LM steps "
                      f"(last Gauss–Newton step {r['polish_last_step_sigma']:.2g} σ)")
                print(f"  bacal FAILED: {r['bacal_error']}")
                continue
            print(f"  RMS px: bacal {r['bacal_rms']:.6f}, OpenCV {r['opencv_rms']:.6f} "
                  f"(returned {r['opencv_rms_returned']:.6f}), OpenCV polished {r['opencv_polished_rms']:.6f} "
                  f"({r['polish_steps']} GN steps) {'ok' if r['rms_pass'] else 'FAIL'}")
            print(f"  {'param':5} {'bacal':>14} {'σ':>10} {'OpenCV':>14} {'polished':>14} {'Δ/σ':>8} {'raw Δ/σ':>8}")
            for p in r["params"]:
                print(f"  {p['param']:5} {p['bacal']:14.8g} {p['bacal_std']:10.3g} {p['opencv']:14.8g} "
                      f"{p['opencv_polished']:14.8g} {p['diff_sigma']:8.4f} {p['opencv_raw_diff_sigma']:8.4f}"
                      f"{'' if p['pass'] else '  FAIL'}")
    return 0 if all(r["pass"] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
