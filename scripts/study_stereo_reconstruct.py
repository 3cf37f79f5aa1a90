#!/usr/bin/env python3
"""Seeded study of stereo reconstruction accuracy and covariance honesty: bacal against OpenCV.

    python3 scripts/study_stereo_reconstruct.py [--bacal PATH] [--runs N] [--views V]
        [--noise-px S] [--first-seed K] [--bacal-calibrate] [--bacal-model M]
        [--bacal-calibrate-args ARGS] [--preset chessboard|thesis-two-plane] [--no-opencv]
        [--json]

For each seed: `bacal simulate --preset chessboard --rig stereo` (truth known), then
- OpenCV: calibrateCamera ×2 + stereoCalibrate + undistortPoints + triangulatePoints
  (scripts/compare_opencv_stereo.py, which also writes its calibration with a covariance block,
  and triangulates with the true calibration for reference);
- bacal reconstruct with the true calibration (`--sigma-px` = the simulated noise);
- bacal reconstruct with OpenCV's calibration (same data), with and without
  `--propagate-calibration` (`--sigma-px calibration`);
- with `--bacal-calibrate`: bacal calibrate (`--covariance`) → bacal reconstruct, with and without
  `--propagate-calibration`;
- with `--independent`: the same, but the calibration comes from another seed's images (an
  independent calibration of the same rig), so its errors are independent of the points'.
With `--bacal-calibrate` also the defaults, `bacal calibrate` → `bacal reconstruct` without
flags (σ0 and the covariance block of the calibration, issue #12), and the pre-#12 default
(`--sigma-px observations --no-propagate-calibration`). `--preset thesis-two-plane`: seed 001's
two-photo scene (`bacal simulate --preset thesis-two-plane`, calibrated with
`--pixel-size 0.001`), bacal's pipelines only, errors against the truth's control points.
Reported per pipeline, over all seeds: 3-D RMS error against the truth (rig frame) and the mean
normalised squared error NEES = eᵀ Σ⁻¹ e of bacal's points (3 when the covariances are honest).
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

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bacal_json import quat_to_matrix  # noqa: E402


def run(cmd: list[str]) -> subprocess.CompletedProcess:
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr}")
    return p


def truth_poses(truth: dict) -> dict:
    out = {}
    for f in truth["frames"]:
        R = quat_to_matrix(f["rig_from_target"]["rotation"])
        t = np.asarray(f["rig_from_target"]["translation"], float)
        out[f["id"]] = (R, t)
    return out


def errors(points_path: str, truth: dict,
           target: dict | None = None) -> tuple[list[np.ndarray], list[np.ndarray | None]]:
    """Errors against the truth: chessboard corners (9 columns, 30 mm), or `target`'s points."""
    doc = json.load(open(points_path))
    poses = truth_poses(truth)
    es, covs = [], []
    for p in doc["points"]:
        R, t = poses[p["frame"]]
        i = p["id"]
        local = (np.asarray(target[str(i)], float) if target is not None
                 else np.array([(i % 9) * 30.0, (i // 9) * 30.0, 0.0]))
        X = R @ local + t
        es.append(np.asarray(p["xyz"], float) - X)
        c = p.get("cov")
        covs.append(None if c is None else np.array([[c[0], c[1], c[2]], [c[1], c[3], c[4]],
                                                     [c[2], c[4], c[5]]]))
    return es, covs


class Acc:
    def __init__(self):
        self.sq, self.n, self.nees, self.nn = 0.0, 0, 0.0, 0
        self.runs = []
        self.per_run: list[float] = []

    def add(self, es, covs=None):
        sq = sum(float(e @ e) for e in es)
        self.sq += sq
        self.n += len(es)
        self.runs.append(math.sqrt(sq / len(es)))
        if covs is not None:
            run_nees = [float(e @ np.linalg.solve(c, e)) for e, c in zip(es, covs)]
            self.nees += sum(run_nees)
            self.nn += len(run_nees)
            self.per_run.append(sum(run_nees) / len(run_nees))

    def add_rms(self, t3: dict):
        self.sq += t3["rms"] ** 2 * t3["count"]
        self.n += t3["count"]
        self.runs.append(t3["rms"])

    def summary(self):
        return {"rms_3d": math.sqrt(self.sq / self.n) if self.n else None, "points": self.n,
                "mean_nees": self.nees / self.nn if self.nn else None,
                "median_nees_per_run": (sorted(self.per_run)[len(self.per_run) // 2]
                                        if self.per_run else None),
                "nees_per_run": [round(x, 3) for x in self.per_run],
                "runs": len(self.runs)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bacal", default=os.path.join(HERE, "..", "target", "release", "bacal"))
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--noise-px", type=float, default=0.5)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--bacal-calibrate", action="store_true")
    ap.add_argument("--independent", action="store_true",
                    help="calibrate on seed + 100000 (independent images of the same rig)")
    ap.add_argument("--bacal-model", default=None,
                    help="`bacal calibrate --model` (default: bacal's default, auto)")
    ap.add_argument("--bacal-calibrate-args", default="",
                    help="more `bacal calibrate` arguments, one string (e.g. \"--significance 0.05\")")
    ap.add_argument("--no-opencv", action="store_true",
                    help="bacal's pipelines only (no OpenCV calibration or triangulation)")
    ap.add_argument("--preset", default="chessboard", choices=["chessboard", "thesis-two-plane"])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if args.preset == "thesis-two-plane":
        return thesis(args)
    B = args.bacal
    acc: dict[str, Acc] = {}

    def A(name):
        return acc.setdefault(name, Acc())

    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            seed = args.first_seed + k
            d = os.path.join(tmp, str(seed))
            run([B, "simulate", "--preset", "chessboard", "--rig", "stereo", "--views", str(args.views),
                 "--noise-px", str(args.noise_px), "--seed", str(seed), "--out", d])
            obs, truth_path = os.path.join(d, "observations.json"), os.path.join(d, "truth.json")
            truth = json.load(open(truth_path))
            cal_truth = os.path.join(d, "cal_truth.json")
            t = dict(truth)
            t["format"] = "bacal.calibration/1"
            json.dump(t, open(cal_truth, "w"))
            cal_obs = obs
            if args.independent:
                dc = os.path.join(tmp, f"{seed}-cal")
                run([B, "simulate", "--preset", "chessboard", "--rig", "stereo", "--views",
                     str(args.views), "--noise-px", str(args.noise_px), "--seed", str(seed + 100000),
                     "--out", dc])
                cal_obs = os.path.join(dc, "observations.json")

            cal_cv = os.path.join(d, "cal_cv.json")
            cmp = [sys.executable, os.path.join(HERE, "compare_opencv_stereo.py")]
            if args.no_opencv:
                pass
            elif args.independent:
                run(cmp + [cal_obs, "--write-calibration", cal_cv, "--json"])
                rep = json.loads(run(cmp + [obs, "--truth", truth_path, "--triangulate-with", cal_cv,
                                            "--json"]).stdout)
                t3 = rep["triangulation_given_calibration"]["truth_3d"]
            else:
                rep = json.loads(run(cmp + [obs, "--truth", truth_path, "--write-calibration", cal_cv,
                                            "--json"]).stdout)
                t3 = rep["triangulation"]["truth_3d"]
            if not args.no_opencv:
                A("opencv: stereoCalibrate → triangulatePoints").add_rms(t3)
                gt = json.loads(run(cmp + [obs, "--truth", truth_path, "--triangulate-with",
                                           cal_truth, "--json"]).stdout)
                A("opencv: true calibration → triangulatePoints").add_rms(
                    gt["triangulation_given_calibration"]["truth_3d"])

            def bacal_points(cal, extra, name):
                out = os.path.join(d, name.replace(" ", "_").replace("/", "_") + ".json")
                run([B, "reconstruct", obs, "--calibration", cal, "--output", out] + extra)
                es, covs = errors(out, truth)
                A(name).add(es, covs)

            bacal_points(cal_truth, ["--sigma-px", str(args.noise_px)], "bacal: true calibration")
            if not args.no_opencv:
                bacal_points(cal_cv, ["--sigma-px", "calibration", "--no-propagate-calibration"],
                             "bacal: OpenCV's calibration")
                bacal_points(cal_cv, ["--sigma-px", "calibration", "--propagate-calibration"],
                             "bacal: OpenCV's calibration, --propagate-calibration")
            if args.bacal_calibrate:
                cal_b = os.path.join(d, "cal_bacal.json")
                model = ["--model", args.bacal_model] if args.bacal_model else []
                run([B, "calibrate", cal_obs, "--output", cal_b, "--covariance"] + model
                    + args.bacal_calibrate_args.split())
                bacal_points(cal_b, ["--sigma-px", "calibration", "--no-propagate-calibration"],
                             "bacal: calibrate → reconstruct")
                bacal_points(cal_b, ["--sigma-px", "calibration", "--propagate-calibration"],
                             "bacal: calibrate → reconstruct --propagate-calibration")
                cal_d = os.path.join(d, "cal_default.json")
                run([B, "calibrate", cal_obs, "--output", cal_d] + model
                    + args.bacal_calibrate_args.split())
                bacal_points(cal_d, [], "bacal: calibrate → reconstruct, both default")
                bacal_points(cal_d, ["--sigma-px", "observations", "--no-propagate-calibration"],
                             "bacal: calibrate → reconstruct, pre-#12 default")
            print(f"seed {seed} done", file=sys.stderr)

    return report(args, acc)


def thesis(args) -> int:
    """bacal's pipelines on seed 001's two-photo scene (module doc)."""
    B = args.bacal
    acc: dict[str, Acc] = {}
    model = ["--model", args.bacal_model] if args.bacal_model else []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            seed = args.first_seed + k
            d = os.path.join(tmp, str(seed))
            sim = [B, "simulate", "--preset", "thesis-two-plane", "--noise-px", str(args.noise_px)]
            run(sim + ["--seed", str(seed), "--out", d])
            obs, truth = os.path.join(d, "observations.json"), json.load(
                open(os.path.join(d, "truth.json")))
            target = next(iter(json.load(open(obs))["targets"].values()))["points"]
            cal_obs = obs
            if args.independent:
                dc = os.path.join(tmp, f"{seed}-cal")
                run(sim + ["--seed", str(seed + 100000), "--out", dc])
                cal_obs = os.path.join(dc, "observations.json")
            cal = os.path.join(d, "cal.json")
            run([B, "calibrate", cal_obs, "--pixel-size", "0.001", "--output", cal] + model
                + args.bacal_calibrate_args.split())
            for name, extra in (("bacal: calibrate → reconstruct, both default", []),
                                ("bacal: calibrate → reconstruct, pre-#12 default",
                                 ["--sigma-px", "observations", "--no-propagate-calibration"]),
                                ("bacal: calibrate → reconstruct --no-propagate-calibration",
                                 ["--no-propagate-calibration"])):
                out = os.path.join(d, f"points{len(acc)}.json")
                run([B, "reconstruct", obs, "--calibration", cal, "--output", out] + extra)
                es, covs = errors(out, truth, target)
                acc.setdefault(name, Acc()).add(es, covs)
            print(f"seed {seed} done", file=sys.stderr)
    return report(args, acc)


def report(args, acc: dict) -> int:
    out = {"format": "bacal.study-stereo-reconstruct/1", "preset": args.preset, "runs": args.runs,
           "views": args.views, "noise_px": args.noise_px, "first_seed": args.first_seed,
           "independent": args.independent,
           "pipelines": {k: v.summary() for k, v in acc.items()}}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"{args.preset}: {args.runs} runs, {args.views} views, σ {args.noise_px} px, seeds {args.first_seed}…"
              f"{args.first_seed + args.runs - 1}{', independent calibration images' if args.independent else ''}")
        print(f"  {'pipeline':<58} {'3-D RMS (mm)':>13} {'mean NEES':>10} {'median/seed':>11}")
        for k, v in out["pipelines"].items():
            nees = "—" if v["mean_nees"] is None else f"{v['mean_nees']:.3f}"
            med = "—" if v["median_nees_per_run"] is None else f"{v['median_nees_per_run']:.3f}"
            print(f"  {k:<58} {v['rms_3d']:>13.5f} {nees:>10} {med:>11}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
