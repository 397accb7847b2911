#!/usr/bin/env python3
"""ANALYSIS ONLY — not run by tests, not a dependency of inlay.

OpenCV side of the study "fx on opencv_stereo_9x6: inlay vs OpenCV corners" in
crates/calibrate/BENCHMARKS.md. OpenCV (cv2) is used as an oracle here only.

  detect OUT.json IMAGES...      OpenCV's corners: findChessboardCorners (ADAPTIVE_THRESH |
                                 NORMALIZE_IMAGE) + cornerSubPix winSize (11, 11), 30 iterations /
                                 0.001, as in OpenCV's calibration sample. Also --win N.
  compare A.json B.json          per view and per corner A − B: mean offset, RMS, max, and the
                                 pattern: a similarity (shift, scale, rotation) about the board's
                                 centroid fitted to the differences, the radial component about the
                                 image centre, the components along the local row / column
                                 directions, and the residual after the similarity.
  jpeg DIR QUALITY               view_*.png → view_*.jpg at a JPEG quality (the real left views
                                 use the quality-50 luminance table), and DIR/truth.json: the
                                 ground truth as a corner file (for `compare`).
  calib CORNERS.json [--fix-aspect] [--truth GT.json]
                                 cv2.calibrateCamera on a corner set (cross-check of inlay's solver).

Corner files: {"image basename": [[x, y], ...]} in OpenCV's / inlay's order (identical on these
sets: the 9×6 board's colouring fixes it), pixel centres at integer coordinates in both.
"""

import glob
import json
import os
import sys

import cv2
import numpy as np

SIZE = (9, 6)
SQUARE = 0.025


def detect(out, paths, win=11):
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 1e-3)
    res = {}
    for p in paths:
        g = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(g, SIZE, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if not ok:
            print(f"{os.path.basename(p)}: not found", file=sys.stderr)
            continue
        c = cv2.cornerSubPix(g, c, (win, win), (-1, -1), crit)
        c = c.reshape(-1, 2).astype(float)
        # OpenCV may start at either end of a 9×6 board; inlay's order has the dark square
        # between corners 0, 1, 9, 10 and a clockwise row→column turn. Report OpenCV's order
        # as it is but warn when it is reversed relative to inlay's convention.
        a, b = c[1] - c[0], c[SIZE[0]] - c[0]
        if a[0] * b[1] - a[1] * b[0] < 0:
            print(f"{os.path.basename(p)}: counter-clockwise order", file=sys.stderr)
        res[os.path.basename(p)] = c.tolist()
    with open(out, "w") as f:
        json.dump(res, f)


def similarity_fit(p, d):
    """d ≈ t + s (p − m) + r J (p − m), J = 90° turn. Returns t, s, r, residual RMS."""
    m = p.mean(0)
    q = p - m
    jq = np.stack([-q[:, 1], q[:, 0]], 1)
    n = len(p)
    A = np.zeros((2 * n, 4))
    A[0::2, 0] = 1
    A[1::2, 1] = 1
    A[0::2, 2], A[1::2, 2] = q[:, 0], q[:, 1]
    A[0::2, 3], A[1::2, 3] = jq[:, 0], jq[:, 1]
    x, *_ = np.linalg.lstsq(A, d.reshape(-1), rcond=None)
    res = d.reshape(-1) - A @ x
    return x[:2], x[2], x[3], float(np.sqrt(np.mean(res.reshape(-1, 2) ** 2) * 2))


def local_dirs(p):
    """Unit row (i+1) and column (j+1) directions at every corner from its neighbours."""
    g = p.reshape(SIZE[1], SIZE[0], 2)
    row = np.gradient(g, axis=1)
    col = np.gradient(g, axis=0)
    row /= np.linalg.norm(row, axis=2, keepdims=True)
    col /= np.linalg.norm(col, axis=2, keepdims=True)
    return row.reshape(-1, 2), col.reshape(-1, 2)


def compare(fa, fb, centre=(342.0, 235.0)):
    A, B = json.load(open(fa)), json.load(open(fb))
    names = sorted(set(A) & set(B))
    alld, allp, scales = [], [], []
    print(f"{'view':10} {'mean dx':>8} {'mean dy':>8} {'rms':>6} {'max':>6} | {'scale':>9} {'rot':>9} "
          f"{'resid':>6} | {'radial':>7} {'along row':>9} {'along col':>9} {'toward ctr':>10}")
    for n in names:
        a, b = np.array(A[n]), np.array(B[n])
        d = a - b
        t, s, r, res = similarity_fit(b, d)
        rv = b - np.array(centre)
        rad = np.sum(d * rv, 1) / np.linalg.norm(rv, axis=1)
        rowd, cold = local_dirs(b)
        along_row = np.sum(d * rowd, 1)
        along_col = np.sum(d * cold, 1)
        cv = b.mean(0) - b
        toward = np.sum(d * cv, 1) / np.maximum(np.linalg.norm(cv, axis=1), 1e-9)
        nrm = np.linalg.norm(d, axis=1)
        print(f"{n:10} {d[:, 0].mean():+8.3f} {d[:, 1].mean():+8.3f} {np.sqrt(np.mean(nrm ** 2)):6.3f} "
              f"{nrm.max():6.3f} | {s * 1e3:+8.2f}‰ {r * 1e3:+8.2f}‰ {res:6.3f} | {rad.mean():+7.3f} "
              f"{along_row.mean():+9.3f} {along_col.mean():+9.3f} {toward.mean():+10.3f}")
        alld.append(d)
        allp.append(b)
        scales.append(s)
    d, p = np.concatenate(alld), np.concatenate(allp)
    nrm = np.linalg.norm(d, axis=1)
    rv = p - np.array(centre)
    rad = np.sum(d * rv, 1) / np.linalg.norm(rv, axis=1)
    print(f"all {len(d)} corners: mean ({d[:, 0].mean():+.4f}, {d[:, 1].mean():+.4f}) rms {np.sqrt(np.mean(nrm ** 2)):.4f} "
          f"median |d| {np.median(nrm):.4f} max {nrm.max():.3f}; radial mean {rad.mean():+.4f}, "
          f"corr(radial, r) {np.corrcoef(rad, np.linalg.norm(rv, axis=1))[0, 1]:+.3f}")
    sc = np.array(scales) * 1e3
    print(f"similarity scale about the board centroid, per view: mean {sc.mean():+.3f}‰, median "
          f"{np.median(sc):+.3f}‰, min {sc.min():+.3f}‰, max {sc.max():+.3f}‰")


def to_jpeg(d, q):
    for p in sorted(glob.glob(os.path.join(d, "view_*.png"))):
        g = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(p[:-4] + ".jpg", g, [cv2.IMWRITE_JPEG_QUALITY, int(q)])
    # The ground truth as a corner file keyed like the JPEGs, for `compare`.
    gt = json.load(open(os.path.join(d, "ground_truth.json")))
    truth = {v["image"].replace(".png", ".jpg"): v["corners_px"] for v in gt["views"]}
    with open(os.path.join(d, "truth.json"), "w") as f:
        json.dump(truth, f)


def calib(fc, fix_aspect=False, truth=None):
    C = json.load(open(fc))
    names = sorted(C)
    objp = np.zeros((SIZE[0] * SIZE[1], 3), np.float32)
    objp[:, :2] = np.mgrid[0:SIZE[0], 0:SIZE[1]].T.reshape(-1, 2) * SQUARE
    img = [np.array(C[n], np.float32).reshape(-1, 1, 2) for n in names]
    flags = cv2.CALIB_FIX_ASPECT_RATIO if fix_aspect else 0
    K0 = np.eye(3)
    rms, K, dist, *_ = cv2.calibrateCamera([objp] * len(img), img, (640, 480), K0, None, flags=flags)
    line = f"cv2.calibrateCamera {len(img)} views: fx {K[0, 0]:.3f} fy {K[1, 1]:.3f} cx {K[0, 2]:.3f} cy {K[1, 2]:.3f} rms {rms:.4f}"
    if truth:
        fx = json.load(open(truth))["K"][0][0]
        line += f"  fx error {K[0, 0] - fx:+.3f} px"
    print(line)


def main():
    a = sys.argv[1:]
    if not a:
        print(__doc__)
    elif a[0] == "detect":
        win = 11
        if "--win" in a:
            i = a.index("--win")
            win = int(a[i + 1])
            a = a[:i] + a[i + 2:]
        detect(a[1], a[2:], win)
    elif a[0] == "compare":
        compare(a[1], a[2])
    elif a[0] == "jpeg":
        to_jpeg(a[1], a[2])
    elif a[0] == "calib":
        truth = a[a.index("--truth") + 1] if "--truth" in a else None
        calib(a[1], "--fix-aspect" in a, truth)
    else:
        print(__doc__)


if __name__ == "__main__":
    main()
