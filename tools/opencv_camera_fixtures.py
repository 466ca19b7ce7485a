#!/usr/bin/env python3
"""Golden fixtures for the camera model, made with OpenCV.

Writes schemas/tests/data/opencv_camera.json:
- `camera`: a 768×576 camera with strong distortion (k1 = -0.38) in the camera-file layout;
- `project`: world points and the raw pixels `cv2.projectPoints` gives for them, spread over
  the whole image out to its corners, at depths from 1.5 to 9 m;
- `undistort`: raw pixels on a grid over the whole image (corners included) and the normalized
  coordinates `cv2.undistortPoints` gives for them, iterated to convergence
  (criteria COUNT+EPS, 1000 iterations, eps 1e-15; OpenCV's default of 5 iterations is far
  from converged at the corners under this distortion).

Run from the repository root: python3 tools/opencv_camera_fixtures.py
(made with opencv-python-headless 5.1.0.95, numpy 2.4).
"""
import json

import cv2
import numpy as np

W, H = 768, 576
K = np.array([[800.0, 0.0, 383.2], [0.0, 805.0, 289.7], [0.0, 0.0, 1.0]])
D = np.array([-0.38, 0.17, 0.0012, -0.0009, -0.03])
rvec = np.array([[0.9], [-0.35], [0.2]])
tvec = np.array([[-0.4], [1.1], [3.2]])
R, _ = cv2.Rodrigues(rvec)
CRIT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 1000, 1e-15)


def undistort(px):
    pts = np.asarray(px, dtype=np.float64).reshape(-1, 1, 2)
    return cv2.undistortPoints(pts, K, D, criteria=CRIT).reshape(-1, 2)


def main():
    rng = np.random.default_rng(20261213)
    # Projection: pick target pixels over the whole image (corners included), find their rays,
    # place points on them at random depths, and let OpenCV project the world points.
    us = np.linspace(-0.5, W - 0.5, 40)
    vs = np.linspace(-0.5, H - 0.5, 30)
    grid = np.array([(u, v) for v in vs for u in us])
    jitter = rng.uniform(-3.0, 3.0, grid.shape)
    target = np.clip(grid + jitter, -0.5, [W - 0.5, H - 0.5])
    n = undistort(target)
    depth = rng.uniform(1.5, 9.0, len(n))
    cam = np.column_stack([n * depth[:, None], depth])
    world = (R.T @ (cam.T - tvec)).T
    px, _ = cv2.projectPoints(world.reshape(-1, 1, 3), rvec, tvec, K, D)
    px = px.reshape(-1, 2)

    # Undistortion: a grid of raw pixels, corners exactly included.
    us2 = np.linspace(-0.5, W - 0.5, 41)
    vs2 = np.linspace(-0.5, H - 0.5, 31)
    raw = np.array([(u, v) for v in vs2 for u in us2])
    norm = undistort(raw)
    default = cv2.undistortPoints(raw.reshape(-1, 1, 2), K, D).reshape(-1, 2)

    out = {
        "note": "made by tools/opencv_camera_fixtures.py with OpenCV " + cv2.__version__,
        "camera": {
            "camera_name": "opencv_fixture",
            "image_width": W,
            "image_height": H,
            "camera_matrix": {"rows": 3, "cols": 3, "data": K.flatten().tolist()},
            "distortion_model": "plumb_bob",
            "distortion_coefficients": {"rows": 1, "cols": 5, "data": D.tolist()},
            "extrinsics": {"rotation": R.flatten().tolist(), "translation": tvec.flatten().tolist()},
        },
        "project": {"world": world.tolist(), "pixels": px.tolist()},
        "undistort": {
            "pixels": raw.tolist(),
            "normalized": norm.tolist(),
            "normalized_opencv_default_criteria": default.tolist(),
        },
    }
    with open("schemas/tests/data/opencv_camera.json", "w") as f:
        json.dump(out, f, indent=None)
        f.write("\n")
    print(f"{len(world)} projection points, {len(raw)} undistortion points")


if __name__ == "__main__":
    main()
