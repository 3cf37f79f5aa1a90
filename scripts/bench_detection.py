#!/usr/bin/env python3
"""Per-image chessboard detection time: OpenCV findChessboardCorners + cornerSubPix beside
bacal's find_chessboard, on the same images (a benchmark command, not a test).

    cargo build --release -p ba-core --example bench_chessboard
    python3 scripts/bench_detection.py COLSxROWS IMAGE... [--repeat N]

OpenCV runs single-threaded (cv2.setNumThreads(1)) with its default flags and
cornerSubPix((11, 11), (-1, -1), (EPS + MAX_ITER, 30, 1e-3)), as scripts/detect_corners.py;
bacal runs `target/release/examples/bench_chessboard` (one thread). Both report the median of
N runs per image (image decoding excluded). Prints one line per image and the means.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

try:
    import cv2
except ImportError:  # pragma: no cover
    sys.exit("error: OpenCV for Python is missing: pip install -r scripts/requirements.txt")

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(REPO, "target", "release", "examples", "bench_chessboard")
CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)


def opencv_ms(path: str, size: tuple[int, int], repeat: int) -> tuple[bool, float]:
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise RuntimeError(f"cannot read image {path}")
    times, found = [], False
    for _ in range(repeat):
        t = time.perf_counter()
        found, corners = cv2.findChessboardCorners(img, size)
        if found:
            cv2.cornerSubPix(img, corners, (11, 11), (-1, -1), CRITERIA)
        times.append((time.perf_counter() - t) * 1e3)
    return bool(found), statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("size", help="COLSxROWS inner corners, e.g. 9x6")
    ap.add_argument("images", nargs="+")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--bin", default=BIN, help="the bench_chessboard binary (default: the release "
                    "build; a dev build with ba-core at opt-level 3 is close)")
    args = ap.parse_args()
    try:
        cols, rows = (int(x) for x in args.size.split("x"))
    except ValueError:
        print(f"error: board size {args.size!r} is not COLSxROWS", file=sys.stderr)
        return 2
    if not os.path.exists(args.bin):
        print(f"error: {args.bin} missing: cargo build --release -p ba-core --example bench_chessboard",
              file=sys.stderr)
        return 2
    cv2.setNumThreads(1)
    out = subprocess.run([args.bin, args.size, *args.images, "--repeat", str(args.repeat), "--json"],
                         check=True, capture_output=True, text=True).stdout
    bacal = {json.loads(line)["image"]: json.loads(line) for line in out.splitlines() if line}
    rows_out, cv_total, ba_total = [], 0.0, 0.0
    print(f"{'image':<28} {'OpenCV ms':>10} {'bacal ms':>9}  found (OpenCV/bacal)")
    for path in args.images:
        found_cv, ms_cv = opencv_ms(path, (cols, rows), args.repeat)
        b = bacal[path]
        cv_total += ms_cv
        ba_total += b["ms"]
        rows_out.append((path, ms_cv, b["ms"]))
        print(f"{os.path.basename(path):<28} {ms_cv:>10.2f} {b['ms']:>9.2f}  "
              f"{'yes' if found_cv else 'no'}/{'yes' if b['found'] else 'no'}")
    n = len(args.images)
    print(f"mean per image: OpenCV {cv_total / n:.2f} ms, bacal {ba_total / n:.2f} ms "
          f"(bacal/OpenCV {ba_total / max(cv_total, 1e-9):.2f}×) over {n} images")
    return 0


if __name__ == "__main__":
    sys.exit(main())
