#!/usr/bin/env python3
"""Cross-check of fleet/src/plan/spline.rs and of the knot choice recorded in PAPER.md §5.

Solves the same clamped cubic spline (C1/C2 at the joints, end headings fixed, end derivative =
heading x end chord) with a dense NumPy solve instead of the Rust Thomas algorithm, for three
knot spacings, and prints the largest distance from the curve to the polyline through its
waypoints on a few route shapes. The "jog" figures are asserted in
fleet/tests/plan_spline.rs (uniform_knots_overshoot_no_more_than_chord_length_on_a_jog); the
chi2 gate of fleet/src/ekf.rs is printed too.

Run: python3 tools/plan_spline_overshoot.py  (needs numpy and scipy; the Rust code does not)
"""
import numpy as np
from scipy.stats import chi2


def max_deviation(points, start_heading, end_heading, spans):
    P = np.array(points, float)
    n = len(P)
    chords = np.linalg.norm(np.diff(P, axis=0), axis=1)
    h = spans(chords)
    unit = lambda a: np.array([np.cos(a), np.sin(a)])
    A = np.zeros((n, n))
    R = np.zeros((n, 2))
    A[0, 0] = 1.0
    R[0] = unit(start_heading) * chords[0] / h[0]
    for i in range(1, n - 1):
        A[i, i - 1] = 1 / h[i - 1]
        A[i, i] = 2 * (1 / h[i - 1] + 1 / h[i])
        A[i, i + 1] = 1 / h[i]
        R[i] = 3 * ((P[i] - P[i - 1]) / h[i - 1] ** 2 + (P[i + 1] - P[i]) / h[i] ** 2)
    A[n - 1, n - 1] = 1.0
    R[n - 1] = unit(end_heading) * chords[-1] / h[-1]
    m = np.linalg.solve(A, R)
    curve = []
    for i in range(n - 1):
        for l in np.linspace(0, 1, 400):
            h00, h10 = 2 * l**3 - 3 * l**2 + 1, l**3 - 2 * l**2 + l
            h01, h11 = -2 * l**3 + 3 * l**2, l**3 - l**2
            curve.append(h00 * P[i] + h10 * h[i] * m[i] + h01 * P[i + 1] + h11 * h[i] * m[i + 1])

    def to_polyline(p):
        best = np.inf
        for a, b in zip(P[:-1], P[1:]):
            d = b - a
            t = np.clip(np.dot(p - a, d) / np.dot(d, d), 0, 1)
            best = min(best, np.linalg.norm(p - (a + t * d)))
        return best

    return max(to_polyline(p) for p in curve)


SHAPES = {
    "jog": ([(0, 0), (5, 0), (5.3, 0.3), (10, 0.3)], 0.0, 0.0),
    "L corner": ([(0, 0), (3, 0), (3, 3)], 0.0, np.pi / 2),
    "door": ([(0, 0), (2.9, 1.0), (3.1, 1.0), (6, 2)], 0.0, 0.0),
    "zigzag": ([(0, 0), (1, 0.2), (1.3, 1.5), (4, 1.6), (4.2, -0.5), (2, -1)], 0.3, -2.5),
    "room to corridor": ([(0.5, 0.5), (5.5, 1.6), (19, 1.6)], 0.0, 0.0),
}

print("| route | uniform (paper) | chord-length | centripetal |")
print("| --- | --- | --- | --- |")
for name, (pts, a, b) in SHAPES.items():
    u = max_deviation(pts, a, b, lambda c: np.ones_like(c))
    c = max_deviation(pts, a, b, lambda c: c)
    s = max_deviation(pts, a, b, np.sqrt)
    print(f"| {name} | {u:.3f} m | {c:.3f} m | {s:.3f} m |")
print()
print(f"CHI2_3DOF_P999 = {float(chi2.ppf(0.999, 3))!r}")
