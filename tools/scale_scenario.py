#!/usr/bin/env python3
"""Writes deploy/scenarios/scale-50x16.toml: fifty robots in a 20 x 20 m hall seen by sixteen
cameras on a 4 x 4 grid, for the scale benchmark (`cargo bench -p deploy --bench scale`).

    python3 tools/scale_scenario.py > deploy/scenarios/scale-50x16.toml

Cameras: 5 m up, looking down (tilted 0.3 m off the vertical so their up direction is defined),
768 x 576 with a wide lens (f = 400 px): each sees about 9 x 7 m of floor, so a robot is seen by
two to four cameras. Beacons: one design for all (shared designs are told apart by tracking),
twice the paper's size so that the T resolves across a camera's whole floor.
"""

HALL = 20.0
CAM_XY = [2.5, 7.5, 12.5, 17.5]


def main():
    out = []
    w = out.append
    w("# Fifty robots and sixteen cameras in a 20 x 20 m hall: the scale benchmark's building.")
    w("# Made by tools/scale_scenario.py; fields: see README.md in this directory.")
    w('name = "scale-50x16"')
    w('description = "Fifty robots in a 20 x 20 m hall seen by sixteen cameras on a 4 x 4 grid"')
    w("")
    w("[sim]")
    w("frame_rate_hz = 25.0")
    w("exposure_s = 0.01")
    w("seed = 50")
    w("time_scale = 1.0")
    w("control_rate_hz = 20.0")
    w("physics_rate_hz = 200.0")
    w("odometry_rate_hz = 50.0")
    w("duration_s = 60.0")
    w("max_range_m = 8.0")
    w("")
    w("[sensor]")
    w("read_noise_sigma = 1.5")
    w("shot_noise_gain = 0.25")
    w("blur_sigma_px = 0.6")
    w("supersample = 4")
    w("saturation = 255.0")
    w("beacon_radiance = 1200.0")
    w("beacon_beam_exponent = 1.0")
    w("")
    w("[[map.free_space]]")
    w('name = "hall"')
    w(f"polygon = [[0.0, 0.0], [{HALL}, 0.0], [{HALL}, {HALL}], [0.0, {HALL}]]")
    w("")
    n = 0
    for y in CAM_XY:
        for x in CAM_XY:
            n += 1
            w("[[cameras]]")
            w(f'name = "C{n}"')
            w("width = 768")
            w("height = 576")
            w("fx = 400.0")
            w("fy = 400.0")
            w("cx = 383.5")
            w("cy = 287.5")
            w("distortion = [-0.05, 0.01, 0.0, 0.0, 0.0]")
            w(f"position = [{x}, {y}, 5.0]")
            w(f"look_at = [{x + 0.3}, {y}, 0.3]")
            w("")
    w("[lighting]")
    w("ambient = 12.0")
    w("")
    k = 0
    for i in range(5):
        for j in range(10):
            k += 1
            x, y = 2.0 + 4.0 * i, 1.0 + 2.0 * j
            w("[[robots]]")
            w(f'id = "r{k}"')
            w("beacon = { stem_m = 0.2, half_bar_m = 0.12, height_m = 0.30, element_diameter_m = 0.04 }")
            w(f"start = [{x}, {y}, {(k * 37) % 360}.0]")
            w("wheel_base_m = 0.38")
            w("wheel_radius_m = 0.0825")
            w("max_speed_mps = 0.5")
            w("max_accel_mps2 = 0.5")
            w("")
            w("[robots.odometry]")
            w("left_radius_error = 0.004")
            w("right_radius_error = -0.003")
            w("wheel_base_error = 0.01")
            w("slip_sigma = 0.01")
            w("slip_correlation_s = 0.5")
            w("encoder_ticks_per_rev = 2048")
            w("encoder_noise_ticks = 0.5")
            w("")
    print("\n".join(out).rstrip())


if __name__ == "__main__":
    main()
