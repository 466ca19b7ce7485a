#!/usr/bin/env python3
"""The OpenCV blob pipeline of `opencv_detect_bench.py` over image files, one process, one
thread: what `tools/detect_vs_opencv.sh` times against `lps detect` on the same files.

    python3 tools/opencv_detect_files.py IMAGE...

Prints each file's ellipse count (not part of the test suite: the product and its tests are
Rust).
"""
import os
import sys

import cv2

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from opencv_detect_bench import pipeline  # noqa: E402


def main():
    cv2.setNumThreads(1)
    for path in sys.argv[1:]:
        img = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if img is None:
            sys.exit(f"cannot read {path}")
        print(f"{path}: {len(pipeline(img))} ellipses")


if __name__ == "__main__":
    main()
