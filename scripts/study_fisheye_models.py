#!/usr/bin/env python3
"""double-sphere and eucm on the real > 180° BoofCV fisheye set, against OpenCV's fisheye model.

    python3 scripts/study_fisheye_models.py [OBS.json] [--models double-sphere,eucm]
        [--bacal target/release/bacal] [--no-loo] [--json]

OBS defaults to fixtures/boofcv-fisheye/observations.json (OpenCV's corners of the 26 views).
1. bacal: `bacal calibrate OBS --model M` on all 26 views: RMS and parameters, printed beside
   BoofCV's omnidirectional (Mei) result of its README (fx fy 398.77, cx 319.18, cy 319.72,
   ξ 1.133, radial −0.2497, 0.00967) and the unified-model equivalents of bacal's fits (EUCM
   with β = 1 is the unified model with ξ = α/(1 − α), γ = fx/(1 − α)).
2. OpenCV: `cv2.fisheye.calibrate` needs a careful start on this set (README): the
   equidistant focal guess r/θ, the principal point at the image centre, the views sorted by
   how far their corners reach, k3 k4 fixed on the first half, then one view added at a time
   (a view OpenCV rejects, or that raises the RMS above 1.5× its value, is left out);
   finally all kept views with k1…k4 free.
   Its own extrinsic start puts some views in a wrong pose, so the optimum of OpenCV's model
   is then polished in numpy (`kb4_optimum`, Levenberg–Marquardt over all) on every view
   whose corners all lie in front of the camera (cv::fisheye cannot image beyond 90°), each
   view started from the better of OpenCV's pose and the pose of bacal's first model.
3. Leave-one-out over the views both can use: each model is refitted without the view (bacal
   from its own start; OpenCV's model from its all-view optimum),
   then the held-out view is predicted: its pose alone is fitted (Levenberg–Marquardt here, in
   numpy, with the model's formula; start: the all-view pose) and its RMS reported. Summary:
   the RMS over all held-out points and the worst view, per model.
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

BOOFCV = {"fx": 398.77, "fy": 398.77, "cx": 319.18, "cy": 319.72, "xi": 1.133,
          "radial": [-0.2497, 0.00967]}
PARAMS = {"double-sphere": ["fx", "fy", "cx", "cy", "xi", "alpha"],
          "eucm": ["fx", "fy", "cx", "cy", "alpha", "beta"]}


def project(model: str, p: dict, pts: np.ndarray) -> np.ndarray:
    """The papers' formulas (no validity test: the fitted lenses image every corner)."""
    x, y, z = pts[:, 0], pts[:, 1], pts[:, 2]
    if model == "double-sphere":
        d1 = np.sqrt(x * x + y * y + z * z)
        zx = p["xi"] * d1 + z
        den = p["alpha"] * np.sqrt(x * x + y * y + zx * zx) + (1 - p["alpha"]) * zx
    elif model == "eucm":
        d = np.sqrt(p["beta"] * (x * x + y * y) + z * z)
        den = p["alpha"] * d + (1 - p["alpha"]) * z
    elif model == "kb4":
        k = np.array([[p["fx"], 0, p["cx"]], [0, p["fy"], p["cy"]], [0, 0, 1.0]])
        d = np.array([p["k1"], p["k2"], p["k3"], p["k4"]])
        uv, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, d)
        return uv.reshape(-1, 2)
    else:
        raise ValueError(model)
    return np.column_stack([p["fx"] * x / den + p["cx"], p["fy"] * y / den + p["cy"]])


def rodrigues(w: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(w, float).reshape(3, 1))[0]


def fit_pose(model: str, p: dict, obj: np.ndarray, uv: np.ndarray, r0: np.ndarray, t0: np.ndarray):
    """Levenberg–Marquardt over the pose (rotation vector, translation) with the intrinsics
    held, from the rotation matrix `r0` and translation `t0`; numeric Jacobian. Returns
    (RMS px, rotation matrix, translation)."""
    x = np.concatenate([cv2.Rodrigues(np.asarray(r0, float))[0].ravel(), np.asarray(t0, float)])

    def res(x):
        pts = obj @ rodrigues(x[:3]).T + x[3:]
        return (project(model, p, pts) - uv).ravel()

    lam = 1e-3
    r = res(x)
    for _ in range(200):
        jac = np.empty((len(r), 6))
        for j in range(6):
            h = 1e-7 * max(1.0, abs(x[j]))
            e = np.zeros(6)
            e[j] = h
            jac[:, j] = (res(x + e) - res(x - e)) / (2 * h)
        a, g = jac.T @ jac, jac.T @ r
        improved = False
        while lam < 1e10:
            step = -np.linalg.solve(a + lam * np.diag(np.diag(a)), g)
            r_new = res(x + step)
            if np.all(np.isfinite(r_new)) and r_new @ r_new < r @ r:
                x, r, lam, improved = x + step, r_new, max(lam / 10, 1e-12), True
                break
            lam *= 10
        if not improved or np.max(np.abs(step)) < 1e-12:
            break
    return math.sqrt(float(r @ r) / (len(r) // 2)), rodrigues(x[:3]), x[3:]


def bacal_calibrate(bacal: str, model: str, doc: dict, workdir: str, tag: str) -> dict:
    obs_path = os.path.join(workdir, f"{tag}.json")
    cal_path = os.path.join(workdir, f"{tag}.cal.json")
    with open(obs_path, "w") as f:
        json.dump(doc, f)
    proc = subprocess.run([bacal, "calibrate", obs_path, "--model", model, "-o", cal_path, "-q"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"bacal calibrate --model {model} ({tag}) failed: {proc.stderr.strip()}")
    with open(cal_path) as f:
        cal = json.load(f)
    os.remove(obs_path)
    os.remove(cal_path)
    return cal


def frame_poses(cal: dict) -> dict:
    """frame id → (R, t) of camera_from_target (the single camera is the rig)."""
    out = {}
    for fr in cal.get("frames", []):
        if "rig_from_target" in fr:
            pose = fr["rig_from_target"]
            out[str(fr["id"])] = (quat_to_matrix(pose["rotation"]), np.asarray(pose["translation"], float))
    return out


def opencv_fisheye(objs, imgs, size, order, start=None):
    """The careful path: returns (K, D, kept view indices, rvecs, tvecs, RMS)."""
    w, h = size
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    base = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW | cv2.fisheye.CALIB_USE_INTRINSIC_GUESS
    if start is None:
        reach = max(np.max(np.linalg.norm(m - [w / 2, h / 2], axis=1)) for m in imgs)
        f = reach / (math.pi / 2)
        k = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
        d = np.zeros(4)
        kept = list(order[: len(order) // 2])
        ok, k, d, rms = _fisheye(objs, imgs, size, kept, k, d, base | cv2.fisheye.CALIB_FIX_K3 | cv2.fisheye.CALIB_FIX_K4, crit)
        if not ok:
            raise RuntimeError("cv2.fisheye.calibrate failed on the central half")
        for v in order[len(order) // 2:]:
            ok, k2, d2, rms2 = _fisheye(objs, imgs, size, kept + [v], k, d, base, crit)
            # A view the model cannot represent (corners beyond 90°, which cv::fisheye folds
            # back) either fails or wrecks the fit: kept only if the RMS stays below 1.5× its
            # value (or 0.5 px).
            if ok and rms2 < max(0.5, 1.5 * rms):
                kept, k, d, rms = kept + [v], k2, d2, rms2
    else:
        k, d, kept = start
    out = cv2.fisheye.calibrate([objs[i].reshape(-1, 1, 3) for i in kept], [imgs[i].reshape(-1, 1, 2) for i in kept],
                                size, k.copy(), d.copy(), flags=base, criteria=crit)
    rms, k, d, rvecs, tvecs = out
    return k, np.asarray(d, float).ravel(), kept, rvecs, tvecs, float(rms)


def _fisheye(objs, imgs, size, views, k, d, flags, crit):
    try:
        out = cv2.fisheye.calibrate([objs[i].reshape(-1, 1, 3) for i in views],
                                    [imgs[i].reshape(-1, 1, 2) for i in views],
                                    size, k.copy(), d.copy(), flags=flags, criteria=crit)
        return True, out[1], np.asarray(out[2], float).ravel(), float(out[0])
    except cv2.error:
        return False, k, d, math.inf


KB4_NAMES = ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"]


def kb4_optimum(objs, imgs, views, p: dict, poses: dict, iterations=100):
    """Levenberg–Marquardt over OpenCV's fisheye model (cv2.fisheye.projectPoints; 8
    intrinsics + 6 per view, numeric block Jacobian) on `views`, from `p` and `poses`
    (view → (rvec, tvec)); each start pose is first refitted alone. This is the optimum of
    OpenCV's model on these views, free of cv2.fisheye.calibrate's own extrinsic start (which
    lands some views of this set in a wrong pose). Returns (params, poses, RMS px)."""
    poses = {v: fit_pose("kb4", p, objs[v], imgs[v], poses[v][0], poses[v][1])[1:] for v in views}
    ni = len(KB4_NAMES)

    def view_res(q, v, x):
        pts = objs[v] @ rodrigues(x[:3]).T + x[3:]
        return (project("kb4", q, pts) - imgs[v]).ravel()

    def pack(p, poses):
        return np.concatenate([[p[n] for n in KB4_NAMES]]
                              + [np.concatenate([cv2.Rodrigues(poses[v][0])[0].ravel(), poses[v][1]]) for v in views])

    def unpack(x):
        return ({n: x[c] for c, n in enumerate(KB4_NAMES)},
                {v: (x[ni + 6 * j: ni + 6 * j + 3], x[ni + 6 * j + 3: ni + 6 * j + 6]) for j, v in enumerate(views)})

    def as_matrices(ps):
        return {v: (rodrigues(w), t) for v, (w, t) in ps.items()}

    def residual(x):
        q, ps = unpack(x)
        return np.concatenate([view_res(q, v, np.concatenate(ps[v])) for v in views])

    x = pack(p, poses)
    r = residual(x)
    lam = 1e-3
    sizes = [len(objs[v]) * 2 for v in views]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    for _ in range(iterations):
        jac = np.zeros((len(r), len(x)))
        for c in range(len(x)):
            h = 1e-7 * max(1.0, abs(x[c]))
            e = np.zeros(len(x))
            e[c] = h
            if c < ni:
                jac[:, c] = (residual(x + e) - residual(x - e)) / (2 * h)
            else:
                j = (c - ni) // 6
                v = views[j]
                q, ps = unpack(x + e)
                qm, pm = unpack(x - e)
                jac[offsets[j]:offsets[j + 1], c] = (view_res(q, v, np.concatenate(ps[v])) - view_res(qm, v, np.concatenate(pm[v]))) / (2 * h)
        a, g = jac.T @ jac, jac.T @ r
        improved = False
        while lam < 1e10:
            step = -np.linalg.solve(a + lam * np.diag(np.diag(a)), g)
            r_new = residual(x + step)
            if np.all(np.isfinite(r_new)) and r_new @ r_new < r @ r:
                x, lam, improved = x + step, max(lam / 10, 1e-12), True
                done = (r @ r - r_new @ r_new) < 1e-12 * (r @ r)
                r = r_new
                break
            lam *= 10
        if not improved or done:
            break
    q, ps = unpack(x)
    return q, as_matrices(ps), math.sqrt(float(r @ r) / (len(r) // 2))


def kb4_params(k, d) -> dict:
    return {"fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2],
            "k1": d[0], "k2": d[1], "k3": d[2], "k4": d[3]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("observations", nargs="?", default="fixtures/boofcv-fisheye/observations.json")
    ap.add_argument("--models", default="double-sphere,eucm")
    ap.add_argument("--bacal", default="target/release/bacal")
    ap.add_argument("--no-loo", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    obs = Observations(args.observations)
    camera = next(iter(obs.cameras))
    fids, objs, imgs = camera_points(obs, camera)
    size = obs.cameras[camera]
    with open(args.observations) as f:
        doc = json.load(f)
    models = args.models.split(",")
    report = {"views": len(fids), "boofcv": BOOFCV, "models": {}}
    with tempfile.TemporaryDirectory(prefix="bacal-fisheye-") as workdir:
        full = {}
        for m in models:
            cal = bacal_calibrate(args.bacal, m, doc, workdir, m)
            cam = cal["cameras"][camera]
            full[m] = (cam["intrinsics"], frame_poses(cal))
            intr = cam["intrinsics"]
            entry = {"rms_px": cal["rms_px"], "intrinsics": intr, "std": cam.get("std", {}),
                     "warnings": cal.get("warnings", [])}
            if m == "eucm":
                a = intr["alpha"]
                entry["unified_equivalent"] = {"xi": a / (1 - a), "gamma_x": intr["fx"] / (1 - a),
                                               "gamma_y": intr["fy"] / (1 - a), "beta": intr["beta"]}
            report["models"][m] = entry
        # OpenCV's fisheye, the careful path.
        w, h = size
        order = sorted(range(len(fids)), key=lambda i: np.max(np.linalg.norm(imgs[i] - [w / 2, h / 2], axis=1)))
        k, d, kept, rvecs, tvecs, rms = opencv_fisheye(objs, imgs, size, order)
        # cv2.fisheye.calibrate's own extrinsic start puts some views of this set in a wrong
        # pose; the optimum of OpenCV's model is polished from the better of its pose and the
        # pose of bacal's first model, on every view whose corners all lie in front of the
        # camera in that pose (cv::fisheye divides by Z: it cannot image beyond 90°).
        ref_poses = full[models[0]][1]
        start, cv_views = {}, []
        for i, fid in enumerate(fids):
            cands = []
            if i in kept:
                j = kept.index(i)
                cands.append((rodrigues(np.asarray(rvecs[j], float).ravel()), np.asarray(tvecs[j], float).ravel()))
            if fid in ref_poses:
                r_b, t_b = ref_poses[fid]
                if np.all((objs[i] @ r_b.T + t_b)[:, 2] > 0):
                    cands.append((r_b, t_b))
            if not cands:
                continue
            best = min((fit_pose("kb4", kb4_params(k, d), objs[i], imgs[i], r0, t0) for r0, t0 in cands), key=lambda x: x[0])
            start[i] = (best[1], best[2])
            cv_views.append(i)
        cv_p, cv_poses, cv_rms = kb4_optimum(objs, imgs, cv_views, kb4_params(k, d), start)
        kept = cv_views
        report["opencv_fisheye"] = {"rms_px_calibrate": rms, "rms_px": cv_rms, "views": len(kept),
                                    "left_out": [fids[i] for i in range(len(fids)) if i not in kept],
                                    "intrinsics_calibrate": kb4_params(k, d), "intrinsics": cv_p}
        if not args.no_loo:
            loo = {m: [] for m in models + ["opencv-fisheye"]}
            for i in kept:
                fid = fids[i]
                rest = [j for j in kept if j != i]
                q, _, _ = kb4_optimum(objs, imgs, rest, cv_p, {v: cv_poses[v] for v in rest}, iterations=30)
                e, _, _ = fit_pose("kb4", q, objs[i], imgs[i], cv_poses[i][0], cv_poses[i][1])
                loo["opencv-fisheye"].append((fid, e))
                for m in models:
                    held = dict(doc)
                    held["frames"] = [fr for fr in doc["frames"] if str(fr["id"]) != fid]
                    cal = bacal_calibrate(args.bacal, m, held, workdir, f"{m}-loo-{fid}")
                    intr = cal["cameras"][camera]["intrinsics"]
                    r0, t0 = full[m][1][fid]
                    e, _, _ = fit_pose(m, intr, objs[i], imgs[i], r0, t0)
                    loo[m].append((fid, e))
                if not args.json:
                    print(f"  held out {fid}: " + ", ".join(f"{m} {loo[m][-1][1]:.3f}" for m in loo), file=sys.stderr)
            report["leave_one_out"] = {
                m: {"views": len(v), "rms_px": math.sqrt(np.mean([e * e for _, e in v])),
                    "worst": max(v, key=lambda x: x[1]), "per_view": dict(v)} for m, v in loo.items()}
    if args.json:
        print(json.dumps(report, indent=1, default=float))
        return 0
    print(f"BoofCV fisheye set: {report['views']} views")
    print(f"  BoofCV omnidirectional (README): {BOOFCV}")
    for m, e in report["models"].items():
        pr = ", ".join(f"{n} {e['intrinsics'][n]:.5g} ± {e['std'].get(n, float('nan')):.2g}" for n in PARAMS[m])
        print(f"  bacal {m}: RMS {e['rms_px']:.4f} px; {pr}")
        if "unified_equivalent" in e:
            print(f"    as a unified model: {e['unified_equivalent']}")
        for wn in e["warnings"]:
            print(f"    warning: {wn}")
    cvf = report["opencv_fisheye"]
    print(f"  OpenCV fisheye (careful start): calibrate's RMS {cvf['rms_px_calibrate']:.4f} px, "
          f"the model's optimum {cvf['rms_px']:.4f} px on {cvf['views']} views "
          f"(left out: {', '.join(cvf['left_out']) or 'none'}); {cvf['intrinsics']}")
    if "leave_one_out" in report:
        print("  leave-one-out (held-out view predicted, pose refitted):")
        for m, e in report["leave_one_out"].items():
            print(f"    {m:15} RMS {e['rms_px']:.4f} px over {e['views']} views, worst {e['worst'][0]} {e['worst'][1]:.3f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
