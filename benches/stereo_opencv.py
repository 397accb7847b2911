#!/usr/bin/env python3
"""inlay stereo against OpenCV's StereoSGBM on the same rectified pair, with the rendered truth.

    cargo run --release -p inlay-stereo --example stereo_bench -- target/stereo_bench 5
    ../shared/peers/.venv/bin/python benches/stereo_opencv.py target/stereo_bench

The example renders the stereo tests' 640x480 fixture (a textured table with a box and a
sphere, two cameras 10 cm apart), times `inlay_stereo::reconstruct` with 128 disparities, and
writes the rectified pair inlay matched (rect_left.png, rect_right.png), inlay's depth and the
truth (the renderer's depth pass from the left rectified camera) as raw f32 rows
(depth_inlay.f32, depth_truth.f32; 0 = no depth), and bench.json (focal_px, baseline_m, ...).

This script runs StereoSGBM (8 paths, MODE_HH, the same 128 disparities, left-right check
disp12MaxDiff = 1, speckle filter 100 px) on that pair and prints one JSON line: for each of
inlay and OpenCV, the coverage and median / 90th-percentile relative depth error over the
truth's pixels that both photos see (truth > 0, the match inside the right image and covered
by it), and OpenCV's compute time (2 threads).
"""
import json
import os
import sys
import time

import cv2
import numpy as np


def main():
    d = sys.argv[1] if len(sys.argv) > 1 else "target/stereo_bench"
    meta = json.load(open(os.path.join(d, "bench.json")))
    w, h, nd = meta["width"], meta["height"], meta["disparities"]
    fb = meta["focal_px"] * meta["baseline_m"]
    left = cv2.imread(os.path.join(d, "rect_left.png"), cv2.IMREAD_GRAYSCALE)
    right = cv2.imread(os.path.join(d, "rect_right.png"), cv2.IMREAD_GRAYSCALE)
    truth = np.fromfile(os.path.join(d, "depth_truth.f32"), "<f4").reshape(h, w)
    ours = np.fromfile(os.path.join(d, "depth_inlay.f32"), "<f4").reshape(h, w)

    cv2.setNumThreads(2)
    block = 5
    sgbm = cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=nd,
        blockSize=block,
        P1=8 * block * block,
        P2=32 * block * block,
        disp12MaxDiff=1,
        uniquenessRatio=5,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_HH,
    )
    times = []
    for _ in range(3):
        t = time.perf_counter()
        disp = sgbm.compute(left, right).astype(np.float32) / 16.0
        times.append(time.perf_counter() - t)
    theirs = np.where(disp > 0, fb / np.maximum(disp, 1e-6), 0.0)

    # Pixels both photos see: truth, the match inside the right image, both non-black.
    ys, xs = np.mgrid[0:h, 0:w]
    with np.errstate(divide="ignore"):
        dt = np.where(truth > 0, fb / np.maximum(truth, 1e-9), -1.0)
    xr = np.round(xs - dt).astype(int)
    inside = (truth > 0) & (dt < nd - 1) & (xr >= 0) & (xr < w)
    xr_c = np.clip(xr, 0, w - 1)
    seen = inside & (left > 0) & (right[ys, xr_c] > 0)

    def stats(z):
        ok = seen & (z > 0)
        rel = np.abs(z[ok] - truth[ok]) / truth[ok]
        return {
            "coverage": float(ok.sum() / seen.sum()),
            "median_rel_error": float(np.median(rel)),
            "p90_rel_error": float(np.percentile(rel, 90)),
        }

    print(json.dumps({
        "pixels": int(seen.sum()),
        "inlay": {**stats(ours), "time_s": meta.get("best_s")},
        "opencv_sgbm_hh": {**stats(theirs), "time_s": min(times), "opencv": cv2.__version__},
    }))


if __name__ == "__main__":
    main()
