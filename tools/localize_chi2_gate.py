#!/usr/bin/env python3
"""Print the shape gate table of fleet/src/localize.rs: chi2.isf(SHAPE_GATE_TAIL, k), k = 1..30.

Run: python3 tools/localize_chi2_gate.py  (needs scipy; the Rust code does not)
"""
from scipy.stats import chi2

TAIL = 1e-6
print("const SHAPE_GATE_TABLE: [f64; 30] = [")
for k in range(1, 31):
    print(f"    {float(chi2.isf(TAIL, k))!r}, // {k}")
print("];")
