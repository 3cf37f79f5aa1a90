#!/usr/bin/env python3
"""Seeded study of the sparse vehicle: B-spline trajectory against per-frame BA (issue #6).

    python3 scripts/study_vehicle_trajectory.py [--bacal PATH] [--seeds 1-24]
        [--knot-spacing auto|SECONDS] [--motion-prior SIGMA_ACC,SIGMA_ANGACC]
        [--noise-draws N --geometry-seed S] [--json]

Seeds mode (default): for each seed, `bacal simulate --preset vehicle --sparse --seed S`, then
`bacal adjust observations.json --initial initial.json --truth truth.json --compare
--knot-spacing K --json`. Reported per seed: the B-spline spacing, each model's position and
angle RMS against the truth (on its own frames, after `bacal adjust`'s similarity alignment),
the change of the B-spline against per-frame BA, the same change on the frames both estimate
(`pose_errors_common_frames`), and a check of the frames with fewer than 3 points: per-frame BA
must name every one of them (with its point count) in its rank-deficiency warning and exclude
it, the B-spline must estimate every frame.

With `--motion-prior` the B-spline of the comparison carries the acceleration prior (`bacal
adjust --motion-prior`); a second `--compare` run without it gives the plain B-spline of the
same seed, and the table adds the prior's change against per-frame BA and against the plain
B-spline (columns `Δ … (prior)` and `prior vs plain`). Δ columns and the summary then refer to
the B-spline with the prior.

Noise-draws mode (`--noise-draws N`): one geometry (`--geometry-seed`, simulated noise-free),
`N` independent draws of Gaussian pixel noise (σ = `--noise-px` per coordinate, NumPy seed
`--noise-seed`) added to its observations; the same start for every draw. It separates the
variance of the noise from that of the geometry: the RMS over draws is the expected error of
each estimator on that scene.

Summary: median change (position, angle), the fraction of runs with both ≥ 30 % lower, and the
RMS of each model's error over the runs. Needs a release `bacal` (default
`target/release/bacal`). Exit 1 if a frame check fails, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(cmd: list[str]) -> subprocess.CompletedProcess:
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr}")
    return p


def seeds_arg(s: str) -> list[int]:
    out: list[int] = []
    for part in s.split(","):
        if "-" in part:
            a, b = part.split("-")
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    if not out:
        raise argparse.ArgumentTypeError("no seeds")
    return out


def starved_frames(obs: dict) -> dict[str, int]:
    """Frames with fewer than 3 observed points: id -> count."""
    out = {}
    for f in obs["frames"]:
        n = sum(len(v["points"]) for v in f["views"])
        if n < 3:
            out[f["id"]] = n
    return out


POSITION_SPACING: list[str] = []


def adjust(bacal: str, d: str, obs: str, spacing: str,
           prior: str | None = None) -> tuple[dict, str]:
    extra = (["--motion-prior", prior] if prior else []) + POSITION_SPACING
    p = run(
        [bacal, "adjust", obs, "--initial", os.path.join(d, "initial.json"),
         "--truth", os.path.join(d, "truth.json"), "--compare", "--knot-spacing", spacing,
         "--json", "-q", *extra]
    )
    return json.loads(p.stdout), p.stderr


def evaluate_all(bacal: str, d: str, path: str, spacing: str, prior: str | None) -> dict:
    s, err = adjust(bacal, d, path, spacing, prior)
    obs = json.load(open(path))
    r = evaluate(s, err, obs)
    if prior:
        plain, perr = adjust(bacal, d, path, spacing)
        p = evaluate(plain, perr, obs)
        r["plain_knot_spacing_s"] = p["knot_spacing_s"]
        r["plain_pos"], r["plain_ang"] = p["bs_pos"], p["bs_ang"]
        r["plain_d_pos"], r["plain_d_ang"] = p["d_pos"], p["d_ang"]
        r["vs_plain_pos"] = r["bs_pos"] / p["bs_pos"] - 1
        r["vs_plain_ang"] = r["bs_ang"] / p["bs_ang"] - 1
    return r


def evaluate(summary: dict, stderr: str, obs: dict) -> dict:
    rows = {r["model"]: r for r in summary["comparison"]}
    pf, bs = rows["per-frame"], rows["bspline"]
    if "error" in pf or "error" in bs:
        raise SystemExit(f"a model failed: {pf.get('error')} {bs.get('error')}")
    pfe, bse = pf["pose_errors"], bs["pose_errors"]
    bsc = bs.get("pose_errors_common_frames", bse)
    starved = starved_frames(obs)
    # Per-frame BA's warning names every starved frame with its count and calls it rank deficient.
    warn = [ln for ln in stderr.splitlines()
            if ln.startswith("warning (per-frame)") and "fewer than 3 points" in ln]
    named = dict(re.findall(r"`(\d+)` \((\d+) points?\)", warn[0])) if warn else {}
    reported = bool(warn) and "rank deficient" in warn[0] and all(
        named.get(f) == str(n) for f, n in starved.items()
    )
    n_frames = len(obs["frames"])
    return {
        "knot_spacing_s": bs["knot_spacing_s"],
        "position_knot_spacing_s": bs.get("position_knot_spacing_s", bs["knot_spacing_s"]),
        "pf_frames": pf["frames_estimated"],
        "bs_frames": bs["frames_estimated"],
        "frames": n_frames,
        "pf_pos": pfe["position_rms"], "pf_ang": pfe["angle_rms_deg"],
        "bs_pos": bse["position_rms"], "bs_ang": bse["angle_rms_deg"],
        "bsc_pos": bsc["position_rms"], "bsc_ang": bsc["angle_rms_deg"],
        "d_pos": bse["position_rms"] / pfe["position_rms"] - 1,
        "d_ang": bse["angle_rms_deg"] / pfe["angle_rms_deg"] - 1,
        "dc_pos": bsc["position_rms"] / pfe["position_rms"] - 1,
        "dc_ang": bsc["angle_rms_deg"] / pfe["angle_rms_deg"] - 1,
        "starved": len(starved),
        "starved_reported_by_per_frame": reported,
        "starved_estimated_by_bspline": bs["frames_estimated"] == n_frames,
    }


def pct(x: float) -> str:
    return f"{100 * x:+.0f} %"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bacal", default=os.path.join(ROOT, "target", "release", "bacal"))
    ap.add_argument("--seeds", type=seeds_arg, default=seeds_arg("1-24"))
    ap.add_argument("--knot-spacing", default="auto")
    ap.add_argument("--speed-variation", type=float, default=0.0,
                    help="m/s: `bacal simulate --speed-variation` (0: constant speed)")
    ap.add_argument("--position-knot-spacing", default=None,
                    help="auto|same|SECONDS (bacal's default when omitted)")
    ap.add_argument("--motion-prior", default=None,
                    help="SIGMA_ACC[,SIGMA_ANGACC] (m/s², rad/s²) for the B-spline")
    ap.add_argument("--noise-draws", type=int, default=0)
    ap.add_argument("--geometry-seed", type=int, default=1)
    ap.add_argument("--noise-px", type=float, default=0.5)
    ap.add_argument("--noise-seed", type=int, default=12345)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    if a.position_knot_spacing:
        POSITION_SPACING.extend(["--position-knot-spacing", a.position_knot_spacing])
    if not os.path.exists(a.bacal):
        print(f"error: no bacal at {a.bacal} (cargo build --release -p ba-cli)", file=sys.stderr)
        return 2
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        if a.noise_draws > 0:
            d = os.path.join(tmp, "geometry")
            run([a.bacal, "simulate", "--preset", "vehicle", "--sparse", "--seed",
                 str(a.geometry_seed), "--noise-px", "0", "--speed-variation",
                 str(a.speed_variation), "--out", d])
            clean = json.load(open(os.path.join(d, "observations.json")))
            rng = np.random.default_rng(a.noise_seed)
            for k in range(a.noise_draws):
                obs = json.loads(json.dumps(clean))
                for f in obs["frames"]:
                    for v in f["views"]:
                        for p in v["points"]:
                            p[1] += rng.normal(0.0, a.noise_px)
                            p[2] += rng.normal(0.0, a.noise_px)
                path = os.path.join(d, "noisy.json")
                with open(path, "w") as fh:
                    json.dump(obs, fh)
                r = evaluate_all(a.bacal, d, path, a.knot_spacing, a.motion_prior)
                r["run"] = k
                results.append(r)
        else:
            for seed in a.seeds:
                d = os.path.join(tmp, f"seed{seed}")
                run([a.bacal, "simulate", "--preset", "vehicle", "--sparse", "--seed",
                     str(seed), "--speed-variation", str(a.speed_variation), "--out", d])
                path = os.path.join(d, "observations.json")
                r = evaluate_all(a.bacal, d, path, a.knot_spacing, a.motion_prior)
                r["run"] = seed
                results.append(r)

    col = np.array([[r[k] for k in ("d_pos", "d_ang", "dc_pos", "dc_ang")] for r in results])
    both = float(np.mean((col[:, 0] <= -0.3) & (col[:, 1] <= -0.3)))
    both_c = float(np.mean((col[:, 2] <= -0.3) & (col[:, 3] <= -0.3)))

    def rms(key: str) -> float:
        return float(np.sqrt(np.mean([r[key] ** 2 for r in results])))

    summary = {
        "mode": "noise-draws" if a.noise_draws else "seeds",
        "knot_spacing": a.knot_spacing,
        "motion_prior": a.motion_prior,
        "runs": len(results),
        "median_change": {"position": float(np.median(col[:, 0])),
                          "angle": float(np.median(col[:, 1]))},
        "median_change_common_frames": {"position": float(np.median(col[:, 2])),
                                        "angle": float(np.median(col[:, 3]))},
        "fraction_both_30pct_lower": both,
        "fraction_both_30pct_lower_common_frames": both_c,
        "rms_over_runs": {k: rms(k) for k in
                          ("pf_pos", "pf_ang", "bs_pos", "bs_ang", "bsc_pos", "bsc_ang")},
        "starved_checks_pass": all(r["starved_reported_by_per_frame"]
                                   and r["starved_estimated_by_bspline"] for r in results),
    }
    if a.motion_prior:
        plain = np.array([[r["plain_d_pos"], r["plain_d_ang"]] for r in results])
        vs = np.array([[r["vs_plain_pos"], r["vs_plain_ang"]] for r in results])
        summary["plain_bspline"] = {
            "median_change": {"position": float(np.median(plain[:, 0])),
                              "angle": float(np.median(plain[:, 1]))},
            "fraction_both_30pct_lower": float(np.mean((plain[:, 0] <= -0.3)
                                                       & (plain[:, 1] <= -0.3))),
            "rms_over_runs": {"pos": rms("plain_pos"), "ang": rms("plain_ang")},
        }
        summary["prior_vs_plain_median_change"] = {"position": float(np.median(vs[:, 0])),
                                                   "angle": float(np.median(vs[:, 1]))}
        summary["prior_better_in_both"] = int(np.sum((vs[:, 0] < 0) & (vs[:, 1] < 0)))
    if a.json:
        print(json.dumps({"runs": results, "summary": summary}, indent=2))
    elif a.motion_prior:
        what = "draw" if a.noise_draws else "seed"
        print(f"| {what} | Δt s (plain / prior) | per-frame frames | per-frame pos m | "
              "per-frame angle ° | bspline pos m | bspline angle ° | bspline+prior pos m | "
              "bspline+prior angle ° | Δ pos (plain) | Δ angle (plain) | Δ pos (prior) | "
              "Δ angle (prior) | prior vs plain pos | prior vs plain angle | < 3-pt frames: "
              "rank deficient in per-frame / estimated by bspline+prior |")
        print("|" + " --- |" * 16)
        for r in results:
            print(f"| {r['run']} | {r['plain_knot_spacing_s']:.2f} / {r['knot_spacing_s']:.2f} | "
                  f"{r['pf_frames']}/{r['frames']} | {r['pf_pos']:.3f} | {r['pf_ang']:.3f} | "
                  f"{r['plain_pos']:.3f} | {r['plain_ang']:.3f} | {r['bs_pos']:.3f} | "
                  f"{r['bs_ang']:.3f} | {pct(r['plain_d_pos'])} | {pct(r['plain_d_ang'])} | "
                  f"{pct(r['d_pos'])} | {pct(r['d_ang'])} | {pct(r['vs_plain_pos'])} | "
                  f"{pct(r['vs_plain_ang'])} | {r['starved']}: "
                  f"{'yes' if r['starved_reported_by_per_frame'] else 'NO'} / "
                  f"{'yes' if r['starved_estimated_by_bspline'] else 'NO'} |")
        m, pl = summary["median_change"], summary["plain_bspline"]
        q, v = summary["rms_over_runs"], summary["prior_vs_plain_median_change"]
        print()
        print(f"runs: {len(results)}; motion prior {a.motion_prior}")
        print(f"median change against per-frame: plain {pct(pl['median_change']['position'])} / "
              f"{pct(pl['median_change']['angle'])}, with prior {pct(m['position'])} / "
              f"{pct(m['angle'])}")
        print(f"both ≥ 30 % lower: plain {100 * pl['fraction_both_30pct_lower']:.0f} %, with "
              f"prior {100 * both:.0f} % of runs")
        print(f"RMS over runs: per-frame {q['pf_pos']:.3f} m {q['pf_ang']:.3f}°; plain "
              f"{pl['rms_over_runs']['pos']:.3f} m {pl['rms_over_runs']['ang']:.3f}°; prior "
              f"{q['bs_pos']:.3f} m {q['bs_ang']:.3f}°")
        print(f"prior against plain: median {pct(v['position'])} / {pct(v['angle'])}; better "
              f"in both on {summary['prior_better_in_both']} of {len(results)} runs")
        print("< 3-point frames reported rank deficient by per-frame BA and estimated by the "
              f"B-spline with the prior in every run: "
              f"{'yes' if summary['starved_checks_pass'] else 'NO'}")
    else:
        what = "draw" if a.noise_draws else "seed"
        print(f"| {what} | Δt s (rotations / positions) | per-frame frames | per-frame pos m | "
              "per-frame angle ° | "
              "bspline pos m | bspline angle ° | Δ pos | Δ angle | Δ pos (common) | "
              "Δ angle (common) | < 3-pt frames: rank deficient in per-frame / estimated "
              "by bspline |")
        print("|" + " --- |" * 12)
        for r in results:
            print(f"| {r['run']} | {r['knot_spacing_s']:.2f} / {r['position_knot_spacing_s']:.2f} | "
                  f"{r['pf_frames']}/{r['frames']} | "
                  f"{r['pf_pos']:.3f} | {r['pf_ang']:.3f} | {r['bs_pos']:.3f} | "
                  f"{r['bs_ang']:.3f} | {pct(r['d_pos'])} | {pct(r['d_ang'])} | "
                  f"{pct(r['dc_pos'])} | {pct(r['dc_ang'])} | {r['starved']}: "
                  f"{'yes' if r['starved_reported_by_per_frame'] else 'NO'} / "
                  f"{'yes' if r['starved_estimated_by_bspline'] else 'NO'} |")
        m, mc = summary["median_change"], summary["median_change_common_frames"]
        q = summary["rms_over_runs"]
        print()
        print(f"runs: {len(results)}; median change position {pct(m['position'])}, angle "
              f"{pct(m['angle'])}; on common frames {pct(mc['position'])}, {pct(mc['angle'])}")
        print(f"both ≥ 30 % lower: {100 * both:.0f} % of runs ({100 * both_c:.0f} % on common "
              "frames)")
        print(f"RMS over runs: per-frame {q['pf_pos']:.3f} m {q['pf_ang']:.3f}°; bspline "
              f"{q['bs_pos']:.3f} m {q['bs_ang']:.3f}° (common frames {q['bsc_pos']:.3f} m "
              f"{q['bsc_ang']:.3f}°)")
        print("< 3-point frames reported rank deficient by per-frame BA and estimated by the "
              f"B-spline in every run: {'yes' if summary['starved_checks_pass'] else 'NO'}")
    return 0 if summary["starved_checks_pass"] else 1


if __name__ == "__main__":
    sys.exit(main())
