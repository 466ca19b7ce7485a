#!/usr/bin/env python3
"""Cross-check of `edge::calib::calibrate_intrinsics` with OpenCV.

Reads a dot-centre file written by the `calib_rendered` test (run it with
LPS_WRITE_CALIB_CENTRES=FILE), runs cv2.calibrateCamera on the same centres with the same model
(fx, fy, u0, v0, k1, k2, p1, p2; k3 fixed at 0; no skew) and writes OpenCV's result into the
file under "opencv". The file is then the fixture edge/tests/calib_opencv.rs reads.

    LPS_WRITE_CALIB_CENTRES=$PWD/edge/tests/data/calib/lab_centres.json \
        cargo test -p edge --test calib_rendered
    python3 tools/opencv_calibrate.py edge/tests/data/calib/lab_centres.json

Only the project's fixtures need this script; the product and its tests run without Python.
"""
import json
import sys

import cv2
import numpy as np


def main(path):
    with open(path) as f:
        data = json.load(f)
    p = data["pattern"]
    rows, cols, s = p["rows"], p["cols"], p["spacing"]
    # The pattern file's layout: dot (i, j) at ((2j + i mod 2)·s, i·s, 0), row-major.
    obj = np.array(
        [[(2 * j + i % 2) * s, i * s, 0.0] for i in range(rows) for j in range(cols)],
        dtype=np.float32,
    )
    views = [np.array(v, dtype=np.float32).reshape(-1, 1, 2) for v in data["views"]]
    size = (data["image_width"], data["image_height"])
    flags = cv2.CALIB_FIX_K3
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    rms, k, dist, _, _ = cv2.calibrateCamera(
        [obj] * len(views), views, size, None, None, flags=flags, criteria=criteria
    )
    dist = dist.ravel().tolist()
    data["opencv"] = {
        "version": cv2.__version__,
        "flags": "CALIB_FIX_K3",
        "rms_px": rms,
        "fx": k[0, 0],
        "fy": k[1, 1],
        "cx": k[0, 2],
        "cy": k[1, 2],
        "distortion": dist[:5],
    }
    with open(path, "w") as f:
        json.dump(data, f, indent=1)
        f.write("\n")
    print(json.dumps(data["opencv"], indent=1))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: opencv_calibrate.py CENTRES.json")
    main(sys.argv[1])
