#!/usr/bin/env python3
"""Seeded study of gross outliers in `bacal calibrate` (issue #12, item 2).

    python3 scripts/study_outliers.py [--bacal PATH] [--runs N] [--first-seed K] [--views V]
        [--fraction F] [--min-px A] [--max-px B] [--single-px D] [--model M]
        [--calibrate-args ARGS] [--json]

For each seed: `bacal simulate --preset chessboard --views V --seed S` (σ = 0.5 px), then
- clean: `bacal calibrate` of the simulated observations (the reference fit and its σ);
- gross: a fraction F of the observations (chosen at random, seed S) moved by A–B px in a random
  direction, calibrated with the default (`--outliers reject`) and with `--outliers keep`
  (the plain fit of every observation, bacal's behaviour before);
- single: one corner moved by D px (default 700), default calibration.
Reported per case, over all seeds: the largest |θ − θ_clean| / σ_clean over the intrinsics
(worst seed and share of seeds ≤ 2), the share of the moved corners named in the JSON summary's
`calibration.outliers.list` and the share of the untouched corners named. `--model` is passed to
every calibration (default `brown`: the same model in every fit, so intrinsics compare one to one;
`auto` runs bacal's model selection). Needs a release `bacal` (`--bacal PATH`).
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import random
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))


def run(cmd: list[str]) -> subprocess.CompletedProcess:
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr}")
    return p


def calibrate(bacal: str, obs_path: str, extra: list[str]) -> dict:
    p = run([bacal, "calibrate", obs_path, "--json", "--quiet"] + extra)
    return json.loads(p.stdout)["calibration"]


def observations(doc: dict) -> list[tuple[str, str, int, list]]:
    """Every observation as (frame id, camera, point id, the [id, u, v] list to edit)."""
    out = []
    for f in doc["frames"]:
        for v in f["views"]:
            for p in v["points"]:
                out.append((f["id"], v["camera"], int(p[0]), p))
    return out


def move(p: list, rng: random.Random, size: float) -> None:
    a = rng.uniform(0.0, 2.0 * math.pi)
    p[1] += size * math.cos(a)
    p[2] += size * math.sin(a)


def deviation(cal: dict, clean: dict) -> float:
    """max over cameras and free intrinsics of |θ − θ_clean| / σ_clean."""
    worst = 0.0
    for name, cam in clean["cameras"].items():
        got = cal["cameras"][name]["intrinsics"]
        for k, sd in cam["std"].items():
            if sd and sd > 0:
                worst = max(worst, abs(got.get(k, 0.0) - cam["intrinsics"][k]) / sd)
    return worst


def named(cal: dict) -> set[tuple[str, str, int]]:
    return {(o["frame"], o["camera"], int(o["id"])) for o in cal["outliers"]["list"]}


class Case:
    def __init__(self):
        self.dev: list[float] = []
        self.moved = self.moved_named = self.clean = self.clean_named = 0

    def add(self, cal: dict, clean: dict, moved: set, all_obs: set):
        self.dev.append(deviation(cal, clean))
        n = named(cal)
        self.moved += len(moved)
        self.moved_named += len(n & moved)
        self.clean += len(all_obs - moved)
        self.clean_named += len(n - moved)

    def summary(self) -> dict:
        d = sorted(self.dev)
        share = lambda a, b: None if b == 0 else a / b  # noqa: E731
        return {"runs": len(d), "max_dev_sigma": d[-1] if d else None,
                "median_dev_sigma": d[len(d) // 2] if d else None,
                "share_within_2_sigma": sum(x <= 2.0 for x in d) / len(d) if d else None,
                "outliers_named": share(self.moved_named, self.moved),
                "inliers_named": share(self.clean_named, self.clean)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bacal", default=os.path.join(HERE, "..", "target", "release", "bacal"))
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--fraction", type=float, default=0.05)
    ap.add_argument("--min-px", type=float, default=30.0)
    ap.add_argument("--max-px", type=float, default=100.0)
    ap.add_argument("--single-px", type=float, default=700.0)
    ap.add_argument("--model", default="brown")
    ap.add_argument("--calibrate-args", default="", help="more `bacal calibrate` arguments")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    B = args.bacal
    extra = ["--model", args.model] + args.calibrate_args.split()
    cases = {k: Case() for k in ("clean, default", "gross, default (reject)",
                                 "gross, --outliers keep", "single, default (reject)",
                                 "single, --outliers keep")}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            seed = args.first_seed + k
            d = os.path.join(tmp, str(seed))
            run([B, "simulate", "--preset", "chessboard", "--views", str(args.views), "--seed",
                 str(seed), "--out", d])
            obs_path = os.path.join(d, "observations.json")
            doc = json.load(open(obs_path))
            all_obs = {(f, c, i) for f, c, i, _ in observations(doc)}
            clean = calibrate(B, obs_path, extra + ["--outliers", "keep"])
            cases["clean, default"].add(calibrate(B, obs_path, extra), clean, set(), all_obs)

            rng = random.Random(seed)
            gross = copy.deepcopy(doc)
            obs = observations(gross)
            chosen = rng.sample(range(len(obs)), round(args.fraction * len(obs)))
            for i in chosen:
                move(obs[i][3], rng, rng.uniform(args.min_px, args.max_px))
            moved = {obs[i][:3] for i in chosen}
            gross_path = os.path.join(d, "gross.json")
            json.dump(gross, open(gross_path, "w"))
            cases["gross, default (reject)"].add(calibrate(B, gross_path, extra), clean, moved,
                                                 all_obs)
            cases["gross, --outliers keep"].add(
                calibrate(B, gross_path, extra + ["--outliers", "keep"]), clean, moved, all_obs)

            single = copy.deepcopy(doc)
            obs = observations(single)
            i = rng.randrange(len(obs))
            move(obs[i][3], rng, args.single_px)
            single_path = os.path.join(d, "single.json")
            json.dump(single, open(single_path, "w"))
            for name, more in (("single, default (reject)", []),
                               ("single, --outliers keep", ["--outliers", "keep"])):
                cases[name].add(calibrate(B, single_path, extra + more), clean, {obs[i][:3]},
                                all_obs)
            print(f"seed {seed} done", file=sys.stderr)
    out = {"format": "bacal.study-outliers/1", "runs": args.runs, "first_seed": args.first_seed,
           "views": args.views, "fraction": args.fraction, "moved_px": [args.min_px, args.max_px],
           "single_px": args.single_px, "model": args.model,
           "cases": {k: v.summary() for k, v in cases.items()}}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{args.runs} seeds from {args.first_seed}, {args.views} views, --model {args.model}; "
          f"gross: {100 * args.fraction:g} % moved {args.min_px:g}–{args.max_px:g} px; single: "
          f"{args.single_px:g} px")
    fmt = lambda x, f: "—" if x is None else format(x, f)  # noqa: E731
    print(f"  {'case':<28} {'max dev σ':>10} {'median':>8} {'≤ 2σ':>7} {'outl. named':>12} "
          f"{'inl. named':>11}")
    for k, v in out["cases"].items():
        print(f"  {k:<28} {fmt(v['max_dev_sigma'], '10.3f')} {fmt(v['median_dev_sigma'], '8.3f')} "
              f"{fmt(v['share_within_2_sigma'], '7.1%')} {fmt(v['outliers_named'], '12.1%')} "
              f"{fmt(v['inliers_named'], '11.3%')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
