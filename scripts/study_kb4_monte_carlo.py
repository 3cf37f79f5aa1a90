#!/usr/bin/env python3
"""Monte Carlo of `bacal calibrate --model kb4`: are the reported σ honest?

    python3 scripts/study_kb4_monte_carlo.py [--runs 200] [--noise-px 0.5] [--views 12]
        [--bacal target/release/bacal]

Per seed: `bacal simulate --preset chessboard --model kb4 --noise-px S --seed i` (a Kannala–
Brandt lens, the chessboard preset's views), then `bacal calibrate --model kb4` from bacal's own
(wide-angle) start. Per intrinsic: the empirical std of the estimates over the runs divided by
the mean reported σ (pass: 0.8–1.2) and the fraction of runs whose truth lies within 1.96 σ
(pass: 90–98 %). Exit 0 when every intrinsic passes, 1 otherwise.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NAMES = ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--noise-px", type=float, default=0.5)
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--bacal", default=os.path.join(REPO, "target/release/bacal"))
    args = ap.parse_args()
    est = {n: [] for n in NAMES}
    sig = {n: [] for n in NAMES}
    inside = {n: 0 for n in NAMES}
    truth = None
    failed = 0
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.runs):
            out = os.path.join(tmp, f"s{seed}")
            sim = subprocess.run([args.bacal, "simulate", "--preset", "chessboard", "--model", "kb4",
                                  "--views", str(args.views), "--noise-px", str(args.noise_px),
                                  "--seed", str(seed), "--out", out], capture_output=True, text=True)
            if sim.returncode != 0:
                sys.exit(f"error: simulate (seed {seed}): {sim.stderr.strip()}")
            cal_path = os.path.join(out, "cal.json")
            cal = subprocess.run([args.bacal, "calibrate", os.path.join(out, "observations.json"),
                                  "--model", "kb4", "-o", cal_path, "-q"], capture_output=True, text=True)
            if cal.returncode != 0:
                failed += 1
                continue
            with open(os.path.join(out, "truth.json")) as f:
                t = json.load(f)
            with open(cal_path) as f:
                c = json.load(f)
            name = next(iter(c["cameras"]))
            cam = c["cameras"][name]
            truth = t["cameras"][name]["intrinsics"]
            for n in NAMES:
                v, s = cam["intrinsics"][n], cam["std"][n]
                est[n].append(v)
                sig[n].append(s)
                inside[n] += abs(v - truth[n]) <= 1.96 * s
    runs = len(est["fx"])
    print(f"{runs} runs ({failed} failed), {args.views} views, {args.noise_px} px noise")
    print(f"  {'':4} {'truth':>12} {'mean':>12} {'std':>10} {'mean σ':>10} {'std/σ':>7} {'1.96σ cov':>9}")
    ok = failed == 0 and runs > 1
    for n in NAMES:
        m = sum(est[n]) / runs
        sd = math.sqrt(sum((x - m) ** 2 for x in est[n]) / (runs - 1))
        ms = sum(sig[n]) / runs
        ratio = sd / ms
        cov = inside[n] / runs
        good = 0.8 <= ratio <= 1.2 and 0.90 <= cov <= 0.98
        ok &= good
        print(f"  {n:4} {truth[n]:12.6g} {m:12.6g} {sd:10.3e} {ms:10.3e} {ratio:7.3f} {100 * cov:8.1f}%"
              f"{'' if good else '  FAIL'}")
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
