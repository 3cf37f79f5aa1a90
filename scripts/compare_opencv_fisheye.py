#!/usr/bin/env python3
"""`bacal calibrate --model kb4` against `cv2.fisheye.calibrate` on the real > 180° BoofCV set.

    python3 scripts/compare_opencv_fisheye.py [OBS.json] [--bacal target/release/bacal]
        [--write-fixture fixtures/boofcv-fisheye/opencv-fisheye-optimum.json]
        [--all-views [--write-fixture-all fixtures/boofcv-fisheye/kb4-optimum-all-views.json]]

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

--all-views (issue #11: "on all 26 views"): cv::fisheye cannot image the corners beyond 90°,
so cv2.fisheye.calibrate has no optimum on all 26 views. Its model extends there unchanged
when θ is taken as atan2(√(X² + Y²), Z) (which is atan(r) for Z > 0, checked here against
cv2.fisheye.projectPoints): OpenCV's 23-view solution is polished in numpy (Levenberg–Marquardt,
central-difference Jacobian) to that model's optimum on all 26 views, the 3 other views started
from bacal's poses; bacal on all 26 views from its own start must reach it (same pass rule).
--write-fixture-all stores that optimum for the e2e test.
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


def kb4_project(p: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """OpenCV's fisheye model with θ = atan2(ρ, Z): pixels of camera-frame points (N×3)."""
    fx, fy, cx, cy, k1, k2, k3, k4 = p
    rho = np.hypot(pts[:, 0], pts[:, 1])
    th = np.arctan2(rho, pts[:, 2])
    t2 = th * th
    thd = th * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
    scale = np.where(rho > 1e-12, thd / np.maximum(rho, 1e-300), 1.0 / np.where(pts[:, 2] != 0, pts[:, 2], 1.0))
    return np.column_stack([fx * pts[:, 0] * scale + cx, fy * pts[:, 1] * scale + cy])


def rodrigues(w) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(w, float).reshape(3, 1))[0]


def polish_all(objs, imgs, p0: np.ndarray, poses0: list, iterations: int = 200):
    """Levenberg–Marquardt over the 8 intrinsics and every view's pose (rotation vector,
    translation) of `kb4_project`, from `p0` and `poses0` ([(rvec, tvec)]). Returns (params,
    poses, RMS px)."""
    nv = len(objs)
    x = np.concatenate([p0] + [np.concatenate([np.ravel(r), np.ravel(t)]) for r, t in poses0])
    sizes = [2 * len(o) for o in objs]
    offs = np.concatenate([[0], np.cumsum(sizes)])

    def view_res(p, xv, j):
        pts = objs[j].reshape(-1, 3) @ rodrigues(xv[:3]).T + xv[3:]
        return (kb4_project(p, pts) - imgs[j].reshape(-1, 2)).ravel()

    def residual(x):
        return np.concatenate([view_res(x[:8], x[8 + 6 * j: 14 + 6 * j], j) for j in range(nv)])

    r = residual(x)
    lam = 1e-3
    for _ in range(iterations):
        jac = np.zeros((len(r), len(x)))
        for c in range(len(x)):
            h = 1e-6 * max(1.0, abs(x[c]))
            e = np.zeros(len(x))
            e[c] = h
            if c < 8:
                jac[:, c] = (residual(x + e) - residual(x - e)) / (2 * h)
            else:
                j = (c - 8) // 6
                sl = slice(8 + 6 * j, 14 + 6 * j)
                jac[offs[j]:offs[j + 1], c] = (view_res(x[:8], (x + e)[sl], j) - view_res(x[:8], (x - e)[sl], j)) / (2 * h)
        a, g = jac.T @ jac, jac.T @ r
        improved, done = False, False
        while lam < 1e12:
            step = -np.linalg.solve(a + lam * np.diag(np.diag(a)), g)
            r_new = residual(x + step)
            if np.all(np.isfinite(r_new)) and r_new @ r_new <= r @ r:
                done = (r @ r - r_new @ r_new) <= 1e-15 * (r @ r)
                x, r, lam, improved = x + step, r_new, max(lam / 10, 1e-15), True
                break
            lam *= 10
        if not improved or done:
            break
    poses = [(x[8 + 6 * j: 11 + 6 * j], x[11 + 6 * j: 14 + 6 * j]) for j in range(nv)]
    return x[:8], poses, math.sqrt(float(r @ r) / (len(r) // 2))


def fit_pose(p, obj, img, w0, t0, iterations: int = 100):
    """Levenberg–Marquardt over one view's pose with the intrinsics `p` held. Returns (RMS px,
    rvec, tvec)."""
    x = np.concatenate([np.ravel(w0), np.ravel(t0)]).astype(float)

    def res(x):
        return (kb4_project(p, obj.reshape(-1, 3) @ rodrigues(x[:3]).T + x[3:]) - img.reshape(-1, 2)).ravel()

    r, lam = res(x), 1e-3
    for _ in range(iterations):
        jac = np.empty((len(r), 6))
        for c in range(6):
            h = 1e-6 * max(1.0, abs(x[c]))
            e = np.zeros(6)
            e[c] = h
            jac[:, c] = (res(x + e) - res(x - e)) / (2 * h)
        a, g = jac.T @ jac, jac.T @ r
        improved = False
        while lam < 1e12:
            step = -np.linalg.solve(a + lam * np.diag(np.diag(a)), g)
            r_new = res(x + step)
            if np.all(np.isfinite(r_new)) and r_new @ r_new < r @ r:
                x, r, lam, improved = x + step, r_new, max(lam / 10, 1e-15), True
                break
            lam *= 10
        if not improved:
            break
    return math.sqrt(float(r @ r) / (len(r) // 2)), x[:3], x[3:]


def all_views(args, doc, fids, objs, imgs, width, height, full, max_angle) -> int:
    """The --all-views comparison (module docstring)."""
    camera = next(iter(doc["cameras"]))
    inside = [i for i, f in enumerate(fids) if max_angle[f] < 90.0]
    kept, k, d, rv, tv = opencv_careful([objs[i] for i in inside], [imgs[i] for i in inside],
                                        (width, height), width, height)
    p0 = np.array([k[0, 0], k[1, 1], k[0, 2], k[1, 2], *np.ravel(d)])
    # The extension is OpenCV's model in front of the camera.
    o, i0 = objs[inside[kept[0]]], imgs[inside[kept[0]]]
    uv_cv, _ = cv2.fisheye.projectPoints(o, rv[0], tv[0], k, d)
    pts = o.reshape(-1, 3) @ rodrigues(rv[0]).T + np.ravel(tv[0])
    agree = float(np.abs(uv_cv.reshape(-1, 2) - kb4_project(p0, pts)).max())
    poses = {fr["id"]: fr["rig_from_target"] for fr in full["frames"]}
    # Each view starts from the better of OpenCV's pose (when OpenCV kept it) and bacal's,
    # each first refitted alone (cv2.fisheye.calibrate's own extrinsic start lands some views
    # of this set in a wrong pose).
    start = []
    for idx, fid in enumerate(fids):
        cands = [(cv2.Rodrigues(quat_to_matrix(poses[fid]["rotation"]))[0].ravel(),
                  np.asarray(poses[fid]["translation"], float))]
        cands += [(np.ravel(rv[j]), np.ravel(tv[j])) for j, ii in enumerate(kept) if inside[ii] == idx]
        best = min((fit_pose(p0, objs[idx], imgs[idx], w0, t0) for w0, t0 in cands), key=lambda c: c[0])
        start.append((best[1], best[2]))
    p, _, rms = polish_all(objs, imgs, p0, start)
    print(f"cv2.fisheye.calibrate on {len(kept)} views within 90°; its model with θ = atan2(ρ, Z) "
          f"equals cv2.fisheye.projectPoints in front of the camera to {agree:.1e} px")
    print(f"that model's optimum on all {len(fids)} views (polished in numpy from OpenCV's solution): "
          f"RMS {rms:.6f} px; bacal from its own start: RMS {full['rms_px']:.6f} px "
          f"(Δ {full['rms_px'] - rms:+.2e})")
    cam = full["cameras"][camera]
    ok = abs(full["rms_px"] - rms) <= 1e-4
    print(f"  {'':4} {'bacal':>14} {'optimum':>14} {'σ (bacal)':>11} {'Δ/σ':>8}")
    for n, v in zip(NAMES, p):
        b, sd = cam["intrinsics"][n], cam["std"][n]
        z = (b - v) / sd
        ok &= abs(z) <= 0.1
        print(f"  {n:4} {b:14.8f} {v:14.8f} {sd:11.3e} {z:+8.4f}")
    print("PASS" if ok else "FAIL")
    if args.write_fixture_all:
        with open(args.write_fixture_all, "w") as f:
            json.dump({"format": "bacal.opencv-fisheye-optimum/1",
                       "source": "cv2.fisheye.calibrate (OpenCV %s) on the %d views within 90°, careful "
                                 "start, then its model with θ = atan2(ρ, Z) polished in numpy to the "
                                 "optimum on all views of fixtures/boofcv-fisheye/observations.json "
                                 "(scripts/compare_opencv_fisheye.py --all-views)" % (cv2.__version__, len(kept)),
                       "views": list(fids), "rms_px": rms,
                       "intrinsics": {n: float(v) for n, v in zip(NAMES, p)}}, f, indent=2)
            f.write("\n")
        print(f"wrote {args.write_fixture_all}")
    return 0 if ok else 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("obs", nargs="?", default=os.path.join(REPO, "fixtures/boofcv-fisheye/observations.json"))
    ap.add_argument("--bacal", default=os.path.join(REPO, "target/release/bacal"))
    ap.add_argument("--write-fixture")
    ap.add_argument("--all-views", action="store_true")
    ap.add_argument("--write-fixture-all")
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
        if args.all_views or args.write_fixture_all:
            return all_views(args, doc, fids, objs, imgs, width, height, full, max_angle)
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
