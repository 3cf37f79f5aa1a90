#!/usr/bin/env python3
"""Which model-selection criterion picks the right distortion terms (issue #12 item 1).

    python3 scripts/study_model_selection.py --bacal target/release/bacal [--seeds 100]
        [--noise 0.5] [--criteria f-test,aic,bic,held-out] [--classes ...] [--jobs 2]
        [--thesis-seeds 100] [--out DIR]

For each truth class and seed: `bacal simulate --preset chessboard --seed S --noise-px 0`
gives the geometry (20 board poses, 1280×960, fx 1000 fy 1002 cx 641.3 cy 478.2); the pixels
are reprojected here with the class's Brown distortion (cv2.projectPoints, OpenCV's model =
bacal's `brown`) plus Gaussian noise of σ = --noise px per coordinate. Then
`bacal calibrate --model auto --criterion C` for every criterion, and once
`--model brown:<true terms>` for the σ of the true terms in the true model.

- **hit ≥ 3σ**: over the seeds where every true non-zero term has |truth| ≥ 3σ in the fit of
  the true model (the nested closure of the true terms: k3 ≠ 0 needs k1 k2 k3, p1 or p2 ≠ 0
  the unit p1 p2), the selected free terms equal that closure.
- **hit visible**: over every seed, the selected terms equal the closure of the true terms
  that are ≥ 3σ (what a selector that detects exactly the 3σ terms picks).
- **held-out RMS**: a test set of 20 new views of the same camera (the geometry of seed
  S + 100000, new noise), each view's pose fitted with the calibrated intrinsics held
  (cv2.solvePnP, iterative), RMS over its points; averaged over the seeds.

Classes (k1 k2 k3 p1 p2): `k3=p=0` (−0.25, 0.08, 0, 0, 0); `p!=0` (−0.25, 0.08, 0, 0.002,
−0.0015); `k3!=0` (−0.25, 0.08, 0.15, 0, 0); `default` (the preset: −0.25, 0.08, 0, 0.0008,
−0.0005). The thesis scene (`--preset thesis-two-plane`, two photogrammetric photos, truth
K1 K2 K3 P1 P2 = 0.01 0 ±1e-4 0 ±0.005: closure the full model) runs with its own noise
(default 0.01 px) and `--pixel-size 0.001`; it has one view per camera, so no held-out test.

Prints a Markdown table (the one in docs/calibration.md) and writes every record to
DIR/records.jsonl.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np

CLASSES = {
    "k3=p=0": (-0.25, 0.08, 0.0, 0.0, 0.0),
    "p!=0": (-0.25, 0.08, 0.0, 0.002, -0.0015),
    "k3!=0": (-0.25, 0.08, 0.15, 0.0, 0.0),
    "default": (-0.25, 0.08, 0.0, 0.0008, -0.0005),
}
TERMS = ["k1", "k2", "k3", "p1", "p2"]
THESIS_TERMS = ["K1", "K2", "K3", "P1", "P2"]


def qmat(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def run(cmd, cwd=None):
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)


def closure(values, names):
    """The nested closure of the non-zero terms: a radial prefix, the tangential unit."""
    radial = [i for i in range(3) if values[i] != 0.0]
    order = max(radial) + 1 if radial else 0
    free = set(names[:order])
    if values[3] != 0.0 or values[4] != 0.0:
        free |= {names[3], names[4]}
    return free


def simulate_views(bacal, seed, dist, noise, workdir, tag):
    """Board views of the chessboard preset's geometry (seed), reprojected with `dist`."""
    d = Path(workdir) / tag
    r = run([bacal, "simulate", "--preset", "chessboard", "--seed", str(seed),
             "--noise-px", "0", "--out", str(d)])
    if r.returncode != 0:
        raise RuntimeError(r.stderr)
    truth = json.loads((d / "truth.json").read_text())
    obs = json.loads((d / "observations.json").read_text())
    i = truth["cameras"]["left"]["intrinsics"]
    K = np.array([[i["fx"], 0, i["cx"]], [0, i["fy"], i["cy"]], [0, 0, 1.0]])
    k1, k2, k3, p1, p2 = dist
    D = np.array([k1, k2, p1, p2, k3])
    board = obs["targets"]["board"]
    cols, s = board["cols"], board["spacing"]
    rng = np.random.default_rng(seed * 7919 + (1 if tag == "test" else 0))
    poses = {f["id"]: f["rig_from_target"] for f in truth["frames"]}
    views = []
    for frame in obs["frames"]:
        pose = poses[frame["id"]]
        R, t = qmat(pose["rotation"]), np.array(pose["translation"])
        for view in frame["views"]:
            ids = [p[0] for p in view["points"]]
            X = np.array([[(k % cols) * s, (k // cols) * s, 0.0] for k in ids])
            uv, _ = cv2.projectPoints(X, cv2.Rodrigues(R)[0], t, K, D)
            uv = uv[:, 0] + rng.normal(0.0, noise, uv[:, 0].shape)
            view["points"] = [[k, float(u), float(v)] for k, (u, v) in zip(ids, uv)]
            views.append((X, uv))
    path = d / "observations.json"
    path.write_text(json.dumps(obs))
    return path, views


def calibrate(bacal, obs, model, criterion, workdir, tag, extra=()):
    yaml = Path(workdir) / f"{tag}.yaml"
    cmd = [bacal, "calibrate", str(obs), "--model", model, "--json", "--quiet",
           "--opencv-yaml", str(yaml), *extra]
    if criterion:
        cmd += ["--criterion", criterion]
    r = run(cmd)
    if r.returncode != 0:
        return None, None
    return json.loads(r.stdout), yaml


def free_terms(summary, camera, names):
    cam = summary["calibration"]["cameras"][camera]
    fixed = set(cam.get("fixed", []))
    return {n for n in names if n not in fixed}


def test_rms(yaml, views):
    fs = cv2.FileStorage(str(yaml), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    D = fs.getNode("distortion_coefficients").mat()
    fs.release()
    sq, n = 0.0, 0
    for X, uv in views:
        ok, rvec, tvec = cv2.solvePnP(X, uv, K, D, flags=cv2.SOLVEPNP_ITERATIVE)
        if not ok:
            continue
        pr, _ = cv2.projectPoints(X, rvec, tvec, K, D)
        sq += float(np.sum((pr[:, 0] - uv) ** 2))
        n += len(uv)
    return (sq / n) ** 0.5 if n else float("nan")


def true_term_t(summary, camera, values, names):
    """|truth|/σ of every true non-zero term in the true model's fit."""
    cam = summary["calibration"]["cameras"][camera]
    std = cam["std"]
    ts = {}
    for name, v in zip(names, values):
        if v != 0.0:
            sd = std.get(name)
            ts[name] = abs(v) / sd if sd else float("nan")
    return ts


def visible(values, names, ts):
    """The nested closure of the true terms that are ≥ 3σ in the true model."""
    return closure([v if ts.get(n, 0.0) >= 3.0 else 0.0 for n, v in zip(names, values)], names)


def chessboard_seed(args, cls, seed):
    dist = CLASSES[cls]
    want = closure(dist, TERMS)
    with tempfile.TemporaryDirectory() as tmp:
        obs, _ = simulate_views(args.bacal, seed, dist, args.noise, tmp, "train")
        _, test = simulate_views(args.bacal, seed + 100000, dist, args.noise, tmp, "test")
        true_model = "brown:" + ",".join(t for t in TERMS if t in want) if want else "brown:none"
        truth_fit, _ = calibrate(args.bacal, obs, true_model, None, tmp, "true")
        ts = true_term_t(truth_fit, "left", dist, TERMS) if truth_fit else {}
        t_min = min(ts.values(), default=float("inf"))
        seen = visible(dist, TERMS, ts)
        rec = {"class": cls, "seed": seed, "t_min": t_min, "t": ts, "criteria": {}}
        for crit in args.criteria:
            summary, yaml = calibrate(args.bacal, obs, "auto", crit, tmp, crit)
            if summary is None:
                rec["criteria"][crit] = {"failed": True}
                continue
            got = free_terms(summary, "left", TERMS)
            rec["criteria"][crit] = {
                "selected": sorted(got),
                "hit": got == want,
                "hit_visible": got == seen,
                "test_rms": test_rms(yaml, test),
                "has_k3_without_k2": "k3" in got and "k2" not in got,
            }
        return rec


def thesis_seed(args, seed):
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "thesis"
        r = run([args.bacal, "simulate", "--preset", "thesis-two-plane", "--seed", str(seed),
                 "--noise-px", str(args.thesis_noise), "--out", str(d)])
        if r.returncode != 0:
            raise RuntimeError(r.stderr)
        truth = json.loads((d / "truth.json").read_text())
        obs = d / "observations.json"
        extra = ["--pixel-size", "0.001"]
        full, _ = calibrate(args.bacal, obs, "photogrammetric", None, tmp, "true", extra)
        rec = {"class": "thesis", "seed": seed, "t_min": float("inf"), "t": {}, "criteria": {}}
        wants, seens = {}, {}
        for cam, c in truth["cameras"].items():
            values = [c["intrinsics"][n] for n in THESIS_TERMS]
            wants[cam] = closure(values, THESIS_TERMS)
            ts = true_term_t(full, cam, values, THESIS_TERMS) if full else {}
            rec["t"][cam] = ts
            rec["t_min"] = min(rec["t_min"], min(ts.values(), default=float("inf")))
            seens[cam] = visible(values, THESIS_TERMS, ts)
        for crit in args.criteria:
            summary, _ = calibrate(args.bacal, obs, "auto", crit, tmp, crit, extra)
            if summary is None:
                rec["criteria"][crit] = {"failed": True}
                continue
            hit = hit_visible = True
            bad_nesting = False
            selected = {}
            for cam, want in wants.items():
                got = free_terms(summary, cam, THESIS_TERMS)
                selected[cam] = sorted(got)
                hit &= got == want
                hit_visible &= got == seens[cam]
                bad_nesting |= "K3" in got and "K2" not in got
            rec["criteria"][crit] = {"selected": selected, "hit": hit,
                                     "hit_visible": hit_visible, "test_rms": float("nan"),
                                     "has_k3_without_k2": bad_nesting}
        return rec


def table(records, criteria):
    rows = []
    head = "| class | seeds (≥ 3σ) | " + " | ".join(
        f"{c}: hit ≥ 3σ / hit visible / test RMS" for c in criteria) + " |"
    rows.append(head)
    rows.append("|" + "---|" * (2 + len(criteria)))
    classes = []
    for r in records:
        if r["class"] not in classes:
            classes.append(r["class"])
    for cls in classes:
        rs = [r for r in records if r["class"] == cls]
        strong = [r for r in rs if r["t_min"] >= 3.0]
        cells = [cls, f"{len(rs)} ({len(strong)})"]
        for c in criteria:
            def rate(sub, key):
                ok = [r["criteria"].get(c, {}).get(key, False) for r in sub]
                return f"{100.0 * sum(ok) / len(ok):.0f} %" if ok else "–"
            rms = [r["criteria"][c].get("test_rms") for r in rs
                   if c in r["criteria"] and not r["criteria"][c].get("failed")]
            rms = [x for x in rms if x is not None and x == x]
            cells.append(f"{rate(strong, 'hit')} / {rate(rs, 'hit_visible')} / "
                         + (f"{np.mean(rms):.4f}" if rms else "–"))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bacal", default="target/release/bacal")
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--noise", type=float, default=0.5)
    ap.add_argument("--thesis-seeds", type=int, default=100)
    ap.add_argument("--thesis-noise", type=float, default=0.01)
    ap.add_argument("--criteria", default="f-test,aic,bic,held-out")
    ap.add_argument("--classes", default=",".join(CLASSES))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="study-model-selection")
    args = ap.parse_args()
    args.bacal = os.path.abspath(args.bacal)
    args.criteria = [c for c in args.criteria.split(",") if c]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(cls, s) for cls in args.classes.split(",") if cls
            for s in range(args.first_seed, args.first_seed + args.seeds)]
    jobs += [("thesis", s) for s in range(args.first_seed, args.first_seed + args.thesis_seeds)]

    def work(job):
        cls, s = job
        return thesis_seed(args, s) if cls == "thesis" else chessboard_seed(args, cls, s)

    records = []
    with ThreadPoolExecutor(max_workers=args.jobs) as pool, \
            open(out / "records.jsonl", "w") as f:
        for k, rec in enumerate(pool.map(work, jobs)):
            records.append(rec)
            f.write(json.dumps(rec) + "\n")
            f.flush()
            if (k + 1) % 20 == 0:
                print(f"{k + 1}/{len(jobs)}", file=sys.stderr)
    print(table(records, args.criteria))


if __name__ == "__main__":
    main()
