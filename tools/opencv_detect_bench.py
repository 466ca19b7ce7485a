#!/usr/bin/env python3
"""Time an OpenCV blob pipeline on the detection benchmark frame, for BENCHMARKS.md.

The pipeline is the usual OpenCV answer to "find bright discs and their ellipses": a global
threshold (the same rule as `edge::detect`'s default: median + max(6 sigma, 5 % of full scale),
sigma from the MAD of horizontal neighbour differences), `connectedComponentsWithStats`, and
per component of 4..2000 px `findContours` + `fitEllipse` on its bounding box. One thread.

    python3 tools/opencv_detect_bench.py [edge/tests/data/detect/bench_frame.png]

Prints the median and quartiles over 300 runs and what was found (not part of the test suite:
the product and its tests are Rust).
"""
import statistics
import sys
import time

import cv2
import numpy as np


def threshold_level(img):
    sample = img[::4, ::4]
    level = float(np.median(sample))
    diffs = np.abs(np.diff(sample.astype(np.int32), axis=1))
    sigma = max(float(np.median(diffs)) * 1.4826 / np.sqrt(2.0), 0.2887)
    return level + max(6.0 * sigma, 0.05 * 255.0)


def pipeline(img, t=None):
    if t is None:
        t = threshold_level(img)
    _, binary = cv2.threshold(img, t, 255, cv2.THRESH_BINARY)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
    ellipses = []
    for i in range(1, n):
        x, y, w, h, area = stats[i]
        if area < 4 or area > 2000:
            continue
        roi = (labels[y:y + h, x:x + w] == i).astype(np.uint8)
        contours, _ = cv2.findContours(roi, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        if contours and len(contours[0]) >= 5:
            (cx, cy), axes, angle = cv2.fitEllipse(contours[0])
            ellipses.append((cx + x, cy + y, axes, angle))
    return ellipses


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "edge/tests/data/detect/bench_frame.png"
    img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if img is None:
        sys.exit(f"cannot read {path}")
    cv2.setNumThreads(1)
    for _ in range(20):
        pipeline(img)
    times = []
    for _ in range(300):
        t0 = time.perf_counter()
        found = pipeline(img)
        times.append(time.perf_counter() - t0)
    report(f"OpenCV {cv2.__version__}, {img.shape[1]}x{img.shape[0]}, threshold rule included", times, found)
    t = threshold_level(img)
    times = []
    for _ in range(300):
        t0 = time.perf_counter()
        found = pipeline(img, t)
        times.append(time.perf_counter() - t0)
    report("OpenCV calls only (threshold level given)", times, found)


def report(title, times, found):
    q = statistics.quantiles(times, n=4)
    print(f"{title}: median {statistics.median(times) * 1e6:.0f} us "
          f"(quartiles {q[0] * 1e6:.0f}-{q[2] * 1e6:.0f} us), {len(found)} ellipses")


if __name__ == "__main__":
    main()
