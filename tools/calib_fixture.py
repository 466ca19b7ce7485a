#!/usr/bin/env python3
"""A real-image fixture for `lps calibrate intrinsics --points`: OpenCV's sample chessboard
views (left01.jpg ... left14.jpg, 640 x 480; Debian's opencv-doc installs them under
/usr/share/doc/opencv-doc/examples/data/) and what cv2.calibrateCamera makes of them.

Writes, under deploy/tests/data/points/:
- opencv_left.json: LPS's own point file (docs/DESIGN.md, "Point files"): the corners of each
  view in which cv2.findChessboardCorners finds the 9 x 6 inner corners, refined by
  cv2.cornerSubPix (11 x 11 window, 30 iterations or 0.001 px, as OpenCV's calibration sample);
- opencv_left_reference.json: cv2.calibrateCamera on those same points, with LPS's model
  (fx, fy, cx, cy, k1, k2, p1, p2: CALIB_FIX_K3, no skew; 200 iterations or eps 1e-15).

LPS's pattern file describes only the asymmetric circle grid, dot (i, j) at
((2j + i mod 2) s, i s): every other corner of a chessboard is such a grid. Pattern row i is the
chessboard's corner column i (9 of them), pattern column j picks corner row 2j + i mod 2 (of
6), so the fixture holds 9 x 3 = 27 of the 54 corners per view with s = one square. OpenCV is
run on the same 27 points (the figures the test compares with), and, for reference only, on all
54 corners ("all_corners").

    apt-get install -y opencv-doc && pip install opencv-python-headless numpy
    python3 tools/calib_fixture.py [/usr/share/doc/opencv-doc/examples/data]

Only the project's fixtures need this script; the product and its tests run without Python.
"""
import glob
import gzip
import json
import os
import sys

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "deploy", "tests", "data", "points")
BOARD = (9, 6)  # inner corners, OpenCV's (columns, rows)
SQUARE_M = 0.025  # the pitch does not enter the intrinsics; any positive value will do
PATTERN = {
    "type": "asymmetric_circles",
    "rows": 9,
    "cols": 3,
    "spacing": SQUARE_M,
    "dot_diameter": 0.01,
}
CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)
SUBPIX = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)


def read_grey(path):
    if path.endswith(".gz"):
        with gzip.open(path) as f:
            data = np.frombuffer(f.read(), dtype=np.uint8)
        return cv2.imdecode(data, cv2.IMREAD_GRAYSCALE)
    return cv2.imread(path, cv2.IMREAD_GRAYSCALE)


def subset(corners):
    """The pattern's 27 points from OpenCV's 54 corners (row-major, 9 per row)."""
    c = corners.reshape(BOARD[1], BOARD[0], 2)
    return np.array(
        [c[2 * j + i % 2, i] for i in range(PATTERN["rows"]) for j in range(PATTERN["cols"])],
        dtype=np.float32,
    )


def calibrate(obj, views, size):
    rms, k, dist, _, _ = cv2.calibrateCamera(
        [obj] * len(views),
        [v.reshape(-1, 1, 2) for v in views],
        size,
        None,
        None,
        flags=cv2.CALIB_FIX_K3,
        criteria=CRITERIA,
    )
    return {
        "rms_px": rms,
        "fx": k[0, 0],
        "fy": k[1, 1],
        "cx": k[0, 2],
        "cy": k[1, 2],
        "distortion": dist.ravel().tolist()[:5],
    }


def main(src):
    paths = sorted(
        p
        for p in glob.glob(os.path.join(src, "left[0-9][0-9].jpg*"))
        if p.endswith((".jpg", ".jpg.gz"))
    )
    if not paths:
        sys.exit(f"no left??.jpg under {src}")
    names, corners, size = [], [], None
    for path in paths:
        img = read_grey(path)
        size = (img.shape[1], img.shape[0])
        found, c = cv2.findChessboardCorners(img, BOARD)
        name = os.path.basename(path).removesuffix(".gz")
        if not found:
            print(f"{name}: no chessboard, left out")
            continue
        c = cv2.cornerSubPix(img, c, (11, 11), (-1, -1), SUBPIX)
        names.append(name)
        corners.append(c.reshape(-1, 2))
    views = [subset(c) for c in corners]
    # The pattern file's layout, OpenCV's asymmetric grid: dot (i, j) at ((2j + i mod 2)·s, i·s).
    s = PATTERN["spacing"]
    obj = np.array(
        [[(2 * j + i % 2) * s, i * s, 0.0] for i in range(PATTERN["rows"]) for j in range(PATTERN["cols"])],
        dtype=np.float32,
    )
    full = np.array(
        [[x * s, y * s, 0.0] for y in range(BOARD[1]) for x in range(BOARD[0])], dtype=np.float32
    )
    points = {
        "pattern": PATTERN,
        "image_width": size[0],
        "image_height": size[1],
        "images": names,
        "views": [[[round(float(x), 4), round(float(y), 4)] for x, y in v] for v in views],
    }
    # OpenCV on the points exactly as written (rounded to 1e-4 px).
    written = [np.array(v, dtype=np.float32) for v in points["views"]]
    reference = {
        "made_by": "tools/calib_fixture.py",
        "opencv_version": cv2.__version__,
        "flags": "CALIB_FIX_K3",
        "images": names,
        "opencv": calibrate(obj, written, size),
        "all_corners": calibrate(full, corners, size),
    }
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, "opencv_left.json"), "w") as f:
        json.dump(points, f)
        f.write("\n")
    with open(os.path.join(OUT, "opencv_left_reference.json"), "w") as f:
        json.dump(reference, f, indent=1)
        f.write("\n")
    print(json.dumps(reference, indent=1))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/usr/share/doc/opencv-doc/examples/data")
