#!/usr/bin/env python3
"""Point-file fixtures for `lps calibrate intrinsics|chain --points`, written by OpenCV itself.

Writes, under deploy/tests/data/points/:
- lab_opencv.json: the 12 lab views of edge/tests/data/calib/lab_centres.json as OpenCV
  FileStorage JSON (cv2.FileStorage, one (N, 1, 2) float32 matrix per frame, named frame_00...);
- stereo_c0.json, stereo_c1.json: two cameras' views of the same 8 target placements (the lab
  pattern projected by cv2.projectPoints through known poses, Gaussian noise 0.1 px, seed 7),
  frame names shared, with one frame only c1 has (it must be ignored);
- golden.json: what OpenCV computes on those same files, read back with cv2.FileStorage:
  cv2.calibrateCamera (CALIB_FIX_K3) on lab_opencv.json, and cv2.stereoCalibrate
  (CALIB_FIX_INTRINSIC, the cameras' true intrinsics) on the stereo pair: R, T (c1 from c0)
  and the RMS.

    python3 tools/opencv_point_fixtures.py

Only the project's fixtures need this script; the product and its tests run without Python.
"""
import json
import os

import cv2
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "deploy", "tests", "data", "points")
CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-15)


def object_points(p):
    rows, cols, s = p["rows"], p["cols"], p["spacing"]
    # The pattern file's layout, OpenCV's asymmetric grid: dot (i, j) at ((2j + i mod 2)·s, i·s).
    return np.array(
        [[(2 * j + i % 2) * s, i * s, 0.0] for i in range(rows) for j in range(cols)],
        dtype=np.float32,
    )


def write_frames(path, frames, extra=None):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_FORMAT_JSON)
    for name, pts in frames:
        fs.write(name, np.asarray(pts, dtype=np.float32).reshape(-1, 1, 2))
    fs.release()


def read_frames(path):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_JSON)
    root = fs.root()
    out = {}
    for name in root.keys():
        out[name] = root.getNode(name).mat().reshape(-1, 1, 2).astype(np.float32)
    fs.release()
    return out


def camera_matrix(k):
    return np.array([[k["fx"], 0, k["cx"]], [0, k["fy"], k["cy"]], [0, 0, 1]], dtype=np.float64)


def main():
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(ROOT, "edge", "tests", "data", "calib", "lab_centres.json")) as f:
        lab = json.load(f)
    pattern = lab["pattern"]
    obj = object_points(pattern)
    size = (lab["image_width"], lab["image_height"])

    # Intrinsics from the lab views, through OpenCV's own file.
    lab_file = os.path.join(OUT, "lab_opencv.json")
    write_frames(lab_file, [(f"frame_{i:02d}", v) for i, v in enumerate(lab["views"])])
    views = read_frames(lab_file)
    rms, k, dist, _, _ = cv2.calibrateCamera(
        [obj] * len(views), list(views.values()), size, None, None,
        flags=cv2.CALIB_FIX_K3, criteria=CRITERIA,
    )
    d = dist.ravel().tolist()
    intrinsics = {"rms_px": rms, "fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2],
                  "distortion": d[:5]}

    # Two cameras seeing the same placements: c1 1.2 m to the right of c0, turned 20° towards it.
    truth = {"fx": 740.0, "fy": 745.0, "cx": 383.5, "cy": 287.5}
    dist_true = np.array([-0.35, 0.12, 0.001, -0.0015, 0.0])
    K = camera_matrix(truth)
    r_c1 = cv2.Rodrigues(np.array([0.02, np.radians(22.0), 0.01]))[0]
    t_c1 = np.array([-1.2, 0.03, 0.25])
    rng = np.random.default_rng(7)
    frames0, frames1 = [], []
    centre = obj.mean(axis=0)
    for n in range(9):
        rvec = np.array([0.3 * np.sin(n), 0.4 * np.cos(1.3 * n), 0.2 * n - 0.8])
        r = cv2.Rodrigues(rvec)[0]
        # The target 1.6–2.2 m in front of c0, a little towards c1.
        t = np.array([0.35 + 0.05 * np.cos(n), 0.02 * n - 0.1, 1.6 + 0.08 * n]) - r @ centre
        p0, _ = cv2.projectPoints(obj, cv2.Rodrigues(r)[0], t, K, dist_true)
        r1 = r_c1 @ r
        t1 = r_c1 @ t + t_c1
        p1, _ = cv2.projectPoints(obj, cv2.Rodrigues(r1)[0], t1, K, dist_true)
        p0 = p0.reshape(-1, 2) + rng.normal(0, 0.1, (len(obj), 2))
        p1 = p1.reshape(-1, 2) + rng.normal(0, 0.1, (len(obj), 2))
        for p in (p0, p1):
            assert (p[:, 0] > 0).all() and (p[:, 0] < size[0]).all(), p
            assert (p[:, 1] > 0).all() and (p[:, 1] < size[1]).all(), p
        name = f"placement_{n}"
        if n < 8:
            frames0.append((name, p0))
        frames1.append((name, p1))
    c0_file = os.path.join(OUT, "stereo_c0.json")
    c1_file = os.path.join(OUT, "stereo_c1.json")
    write_frames(c0_file, frames0)
    write_frames(c1_file, frames1)
    v0, v1 = read_frames(c0_file), read_frames(c1_file)
    shared = [n for n in v1 if n in v0]
    rms_s, _, _, _, _, R, T, _, _ = cv2.stereoCalibrate(
        [obj] * len(shared), [v0[n] for n in shared], [v1[n] for n in shared],
        K, dist_true, K, dist_true, size, flags=cv2.CALIB_FIX_INTRINSIC, criteria=CRITERIA,
    )
    golden = {
        "note": "made by tools/opencv_point_fixtures.py from OpenCV's own files; see its docstring",
        "opencv_version": cv2.__version__,
        "pattern": pattern,
        "image_width": size[0],
        "image_height": size[1],
        "intrinsics": intrinsics,
        "stereo": {
            "intrinsics": {**truth, "distortion": dist_true.tolist()},
            "frames": shared,
            "rms_px": rms_s,
            "rotation": R.ravel().tolist(),
            "translation": T.ravel().tolist(),
            "true_rotation": r_c1.ravel().tolist(),
            "true_translation": t_c1.tolist(),
        },
    }
    with open(os.path.join(OUT, "golden.json"), "w") as f:
        json.dump(golden, f, indent=1)
        f.write("\n")
    print(json.dumps({"intrinsics_rms": rms, "stereo_rms": rms_s, "T": T.ravel().tolist()}))


if __name__ == "__main__":
    main()
