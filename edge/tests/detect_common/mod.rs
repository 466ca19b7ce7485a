//! A small pixel-space renderer for the detection tests and benchmark: elliptical luminous
//! discs with exact area coverage (supersampled), Gaussian blur, ambient light, noise and
//! quantisation to 8 bits. Pixels (u, v), OpenCV convention (pixel centres at integers).
//! The disc positions are the truth the detector is measured against.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use edge::sim::Spot;
use nalgebra::{Matrix2, Point2, Point3};
use schemas::beacon::{BeaconDesign, BeaconRegistry, t_design};
use schemas::camera::{Camera, Distortion, Intrinsics, look_at};
use statrs::function::erf::erf;

/// Samples per pixel along each axis for the coverage.
pub const SUPERSAMPLE: usize = 8;

/// An elliptical disc in the image: centre, semi-axes, angle of `semi_a` from +u, level above
/// the background of a fully covered pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PxDisc {
    pub centre: Point2<f64>,
    pub semi_a: f64,
    pub semi_b: f64,
    pub angle: f64,
    pub level: f64,
}

impl PxDisc {
    pub fn round(u: f64, v: f64, diameter: f64, level: f64) -> Self {
        PxDisc {
            centre: Point2::new(u, v),
            semi_a: diameter / 2.0,
            semi_b: diameter / 2.0,
            angle: 0.0,
            level,
        }
    }
}

/// Lighting and sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scene {
    pub ambient: f64,
    pub blur_sigma: f64,
    pub noise_sigma: f64,
    /// Horizontal ambient gradient, grey levels per pixel (sunlight across the room).
    pub gradient_per_px: f64,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            ambient: 20.0,
            blur_sigma: 0.8,
            noise_sigma: 2.0,
            gradient_per_px: 0.0,
        }
    }
}

/// A reproducible fast generator (SplitMix64).
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        schemas::mix::split_mix64(self.0)
    }
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        schemas::mix::unit_interval(self.next_u64())
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// The noise-free signal (grey levels above ambient) of `discs`, blurred.
pub fn signal(width: u32, height: u32, discs: &[PxDisc], blur_sigma: f64) -> Vec<f32> {
    signal_ss(width, height, discs, blur_sigma, SUPERSAMPLE)
}

/// [`signal`] with `ss × ss` coverage samples per pixel.
pub fn signal_ss(
    width: u32,
    height: u32,
    discs: &[PxDisc],
    blur_sigma: f64,
    ss: usize,
) -> Vec<f32> {
    let (w, h) = (width as usize, height as usize);
    let mut out = vec![0f32; w * h];
    let kr = (4.0 * blur_sigma).ceil() as i64;
    let kernel: Vec<f64> = if blur_sigma > 0.0 {
        // The Gaussian integrated over each pixel (erf differences), normalised.
        let cdf = |x: f64| 0.5 * (1.0 + erf(x / (blur_sigma * std::f64::consts::SQRT_2)));
        let k: Vec<f64> = (-kr..=kr)
            .map(|i| cdf(i as f64 + 0.5) - cdf(i as f64 - 0.5))
            .collect();
        let s: f64 = k.iter().sum();
        k.iter().map(|x| x / s).collect()
    } else {
        vec![1.0]
    };
    let kr = (kernel.len() as i64 - 1) / 2;
    for d in discs {
        let ext = d.semi_a.max(d.semi_b) + 1.0;
        let (u0, u1) = (
            (d.centre.x - ext).floor() as i64,
            (d.centre.x + ext).ceil() as i64,
        );
        let (v0, v1) = (
            (d.centre.y - ext).floor() as i64,
            (d.centre.y + ext).ceil() as i64,
        );
        let (pw, ph) = ((u1 - u0 + 1) as usize, (v1 - v0 + 1) as usize);
        let mut cov = vec![0f64; pw * ph];
        let (s, c) = d.angle.sin_cos();
        let n = ss;
        for y in 0..ph {
            for x in 0..pw {
                let mut inside = 0;
                for sy in 0..n {
                    for sx in 0..n {
                        let pu = (u0 + x as i64) as f64 - 0.5 + (sx as f64 + 0.5) / n as f64;
                        let pv = (v0 + y as i64) as f64 - 0.5 + (sy as f64 + 0.5) / n as f64;
                        let (du, dv) = (pu - d.centre.x, pv - d.centre.y);
                        let a = (c * du + s * dv) / d.semi_a;
                        let b = (-s * du + c * dv) / d.semi_b;
                        if a * a + b * b <= 1.0 {
                            inside += 1;
                        }
                    }
                }
                cov[y * pw + x] = inside as f64 / (n * n) as f64 * d.level;
            }
        }
        // Separable blur of the patch, padded by the kernel radius.
        let (bw, bh) = (pw + 2 * kr as usize, ph + 2 * kr as usize);
        let mut tmp = vec![0f64; bw * ph];
        for y in 0..ph {
            for x in 0..pw {
                let v = cov[y * pw + x];
                if v == 0.0 {
                    continue;
                }
                for (k, kv) in kernel.iter().enumerate() {
                    tmp[y * bw + x + k] += v * kv;
                }
            }
        }
        let mut blurred = vec![0f64; bw * bh];
        for y in 0..ph {
            for x in 0..bw {
                let v = tmp[y * bw + x];
                if v == 0.0 {
                    continue;
                }
                for (k, kv) in kernel.iter().enumerate() {
                    blurred[(y + k) * bw + x] += v * kv;
                }
            }
        }
        for y in 0..bh {
            let v = v0 - kr + y as i64;
            if v < 0 || v >= h as i64 {
                continue;
            }
            for x in 0..bw {
                let u = u0 - kr + x as i64;
                if u < 0 || u >= w as i64 {
                    continue;
                }
                out[v as usize * w + u as usize] += blurred[y * bw + x] as f32;
            }
        }
    }
    out
}

/// A table of standard normal deviates, reused with random offsets so that many frames cost
/// little to make.
pub struct NoiseTable(Vec<f32>);

impl NoiseTable {
    pub fn new(seed: u64) -> Self {
        let mut rng = Rng::new(seed);
        NoiseTable((0..1 << 18).map(|_| rng.normal() as f32).collect())
    }

    /// An endless stream of the deviates for frame `seed`: from a random offset at a random odd
    /// stride.
    pub fn stream(&self, seed: u64) -> impl Iterator<Item = f64> + '_ {
        let mut rng = Rng::new(seed);
        let mask = self.0.len() - 1; // a power of two
        let mut at = (rng.next_u64() as usize) & mask;
        let stride = 1 + (rng.next_u64() as usize % 7) * 2;
        std::iter::repeat_with(move || {
            at = (at + stride) & mask;
            self.0[at] as f64
        })
    }
}

/// Ambient + gradient + signal + noise, rounded and clipped to 8 bits.
pub fn quantise(
    width: u32,
    signal: &[f32],
    scene: &Scene,
    noise: &NoiseTable,
    seed: u64,
) -> Vec<u8> {
    signal
        .iter()
        .zip(noise.stream(seed))
        .enumerate()
        .map(|(i, (&s, z))| {
            let u = (i % width as usize) as f64;
            let v = scene.ambient + scene.gradient_per_px * u + s as f64 + scene.noise_sigma * z;
            v.round().clamp(0.0, 255.0) as u8
        })
        .collect()
}

/// One 8-bit frame of `discs`.
pub fn render(width: u32, height: u32, discs: &[PxDisc], scene: &Scene, seed: u64) -> Vec<u8> {
    let noise = NoiseTable::new(seed ^ 0xABCD);
    let s = signal(width, height, discs, scene.blur_sigma);
    quantise(width, &s, scene, &noise, seed)
}

/// The discs of a beacon at pose (x, y, yaw) seen by `camera`: each disc's image is the affine
/// image (local Jacobian of the projection) of the horizontal disc, centred on its projected
/// centre, which is the truth.
pub fn beacon_px_discs(
    camera: &Camera,
    design: &BeaconDesign,
    x: f64,
    y: f64,
    yaw: f64,
    level: f64,
) -> [PxDisc; 4] {
    let (s, c) = yaw.sin_cos();
    design.elements.map(|e| {
        let p = Point3::new(x + c * e.x - s * e.y, y + s * e.x + c * e.y, e.z);
        let (px, j) = camera.project_with_jacobian(&p).unwrap();
        // Image of the unit circle of the horizontal plane: J2·(cos, sin).
        let j2 = Matrix2::new(j[(0, 0)], j[(0, 1)], j[(1, 0)], j[(1, 1)]);
        let svd = j2.svd(true, false);
        let u = svd.u.unwrap();
        let r = design.element_diameter_m / 2.0;
        PxDisc {
            centre: px,
            semi_a: r * svd.singular_values[0],
            semi_b: r * svd.singular_values[1],
            angle: u[(1, 0)].atan2(u[(0, 0)]),
            level,
        }
    })
}

/// Intrinsics of a wall camera of the paper's kind: 768×576, f = 740 px, principal point at the
/// image centre, with `distortion` (`[k1, k2, p1, p2, k3]`).
pub fn intrinsics_740(distortion: [f64; 5]) -> Intrinsics {
    Intrinsics {
        fx: 740.0,
        fy: 740.0,
        cx: 383.5,
        cy: 287.5,
        distortion: Distortion::from_array(distortion),
    }
}

/// A wall camera of the paper's kind with mild distortion, at `centre` looking at `target`.
pub fn wall_camera(centre: Point3<f64>, target: Point3<f64>) -> Camera {
    let pose = look_at(&centre, &target, &nalgebra::Vector3::z()).unwrap();
    Camera::new("c1", 768, 576, intrinsics_740([-0.05, 0.01, 0.0, 0.0, 0.0])).with_pose(pose)
}

/// Distortion of the lighting scenes' camera: moderate barrel plus a little tangential.
pub const LIGHTING_DISTORTION: [f64; 5] = [-0.2, 0.08, 0.0005, -0.0003, 0.0];

/// The camera of the lighting scenes and the detection benchmark: 2.5 m up, looking at
/// (2.5, 0, 0.3) m, [`LIGHTING_DISTORTION`].
pub fn lighting_camera() -> Camera {
    let pose = look_at(
        &Point3::new(0.0, 0.0, 2.5),
        &Point3::new(2.5, 0.0, 0.3),
        &nalgebra::Vector3::z(),
    )
    .unwrap();
    Camera::new("c1", 768, 576, intrinsics_740(LIGHTING_DISTORTION)).with_pose(pose)
}

/// A luminous patch on the floor (a lamp's reflection, a sun spot), `level` grey levels at its
/// centre.
pub fn floor_spot(x: f64, y: f64, radius_m: f64, level: f64) -> Spot {
    Spot {
        centre_world: Point3::new(x, y, 0.0),
        normal_world: nalgebra::Vector3::z_axis(),
        radius_m,
        level,
    }
}

/// Five bright floor spots among the robots of the lighting scenes (paper Fig. 17).
pub fn bright_spots() -> Vec<Spot> {
    vec![
        floor_spot(2.8, 0.4, 0.03, 230.0),
        floor_spot(2.2, 0.5, 0.015, 200.0),
        floor_spot(3.6, -0.5, 0.2, 180.0),
        floor_spot(1.8, 0.2, 0.01, 240.0),
        floor_spot(2.9, -0.3, 0.012, 220.0),
    ]
}

/// A camera of any size: focal length `f` px, principal point at the centre, mild barrel
/// distortion, at `centre` looking at `target`.
pub fn small_camera(w: u32, h: u32, f: f64, centre: Point3<f64>, target: Point3<f64>) -> Camera {
    let intr = Intrinsics {
        fx: f,
        fy: f,
        cx: (w as f64 - 1.0) / 2.0,
        cy: (h as f64 - 1.0) / 2.0,
        distortion: Distortion::from_array([-0.05, 0.01, 0.0, 0.0, 0.0]),
    };
    let pose = look_at(&centre, &target, &nalgebra::Vector3::z()).unwrap();
    Camera::new("c1", w, h, intr).with_pose(pose)
}

/// Spots of the kinds that fool detectors: round lamps of any size and brightness, elongated
/// reflections, and a sun spot cut into pieces by a window frame (stripes of a large disc).
pub fn random_spots(rng: &mut Rng, width: u32, height: u32, count: usize) -> Vec<PxDisc> {
    let mut out = Vec::new();
    for _ in 0..count {
        let u = rng.range(0.0, width as f64);
        let v = rng.range(0.0, height as f64);
        match (rng.uniform() * 3.0) as u32 {
            0 => {
                let d = rng.range(2.0, 30.0);
                out.push(PxDisc::round(u, v, d, rng.range(40.0, 260.0)));
            }
            1 => {
                let a = rng.range(3.0, 20.0);
                out.push(PxDisc {
                    centre: Point2::new(u, v),
                    semi_a: a,
                    semi_b: a * rng.range(0.1, 0.4),
                    angle: rng.range(0.0, std::f64::consts::PI),
                    level: rng.range(40.0, 260.0),
                });
            }
            _ => {
                // A sun spot cut by bars: a row of short fat pieces.
                let pieces = 2 + (rng.uniform() * 4.0) as usize;
                let step = rng.range(4.0, 9.0);
                let level = rng.range(100.0, 260.0);
                let angle = rng.range(0.0, std::f64::consts::PI);
                for k in 0..pieces {
                    out.push(PxDisc {
                        centre: Point2::new(
                            u + k as f64 * step * angle.cos(),
                            v + k as f64 * step * angle.sin(),
                        ),
                        semi_a: step * 0.3,
                        semi_b: rng.range(4.0, 12.0),
                        angle,
                        level,
                    });
                }
            }
        }
    }
    out
}

/// Each robot's id and the true image centres of its A, B, C, D.
pub type Truth = Vec<(String, [Point2<f64>; 4])>;

/// The benchmark scene (BENCHMARKS.md, "Detection"): the paper's 768×576 camera 2.5 m up,
/// three robots 2–3.6 m away, artificial light with five bright spots, rendered by `edge::sim`
/// with seed 42. Returns the camera, the frame and each robot's true projected centres.
pub fn bench_scene() -> (Camera, image::GrayImage, Truth) {
    use edge::sim::{RenderSettings, SimCamera, beacon_discs};
    use schemas::geometry::Pose2;
    let cam = lighting_camera();
    let settings = RenderSettings {
        ambient: 20.0,
        read_noise_sigma: 2.0,
        spots: bright_spots(),
        ..RenderSettings::default()
    };
    let reg = three_designs();
    let robots = [
        ("r1", 2.5, 0.0, 0.3),
        ("r2", 3.2, 0.9, 2.0),
        ("r3", 2.0, -0.6, -1.2),
    ];
    let mut discs = Vec::new();
    let mut truth = Vec::new();
    for (id, x, y, yaw) in robots {
        let p = Pose2 {
            x_m: x,
            y_m: y,
            yaw_rad: yaw,
        };
        let d = beacon_discs(reg.get(id).unwrap(), &p, 0.0, 0.0, 400.0);
        truth.push((
            id.to_string(),
            d.map(|disc| cam.project(&disc.centre_world).unwrap()),
        ));
        discs.extend(d);
    }
    let img = SimCamera::new(&cam, &settings)
        .unwrap()
        .render(&discs, 42)
        .unwrap();
    (cam, img, truth)
}

/// The three designs of the detection tests and benchmark: r2's stem and r3's bar are longer
/// than r1's.
pub fn three_designs() -> BeaconRegistry {
    BeaconRegistry {
        designs: vec![
            t_design("r1", 0.10, 0.06, 0.30),
            t_design("r2", 0.14, 0.06, 0.30),
            t_design("r3", 0.10, 0.09, 0.30),
        ],
    }
}

/// How one frame of the real-light test set is lit (`detect_real_light`).
#[derive(Debug, Clone, Copy)]
pub struct Light {
    pub ambient: f64,
    /// Grey levels from one side of the frame to the other, along `ramp_angle`.
    pub ramp: f64,
    pub ramp_angle: f64,
    /// Fraction of the light lost in the corners (cos⁴-like, quadratic in the radius).
    pub vignetting: f64,
    pub noise_sigma: f64,
    pub blur_sigma: f64,
}

impl Light {
    pub fn random(rng: &mut Rng) -> Light {
        Light {
            ambient: rng.range(5.0, 60.0),
            ramp: rng.range(0.0, 40.0),
            ramp_angle: rng.range(0.0, std::f64::consts::TAU),
            vignetting: rng.range(0.0, 0.35),
            noise_sigma: rng.range(1.0, 3.0),
            blur_sigma: rng.range(0.6, 1.2),
        }
    }
}

/// (ambient + ramp + signal) × vignetting + noise, rounded and clipped to 8 bits.
pub fn expose(
    w: u32,
    h: u32,
    signal: &[f32],
    light: &Light,
    noise: &NoiseTable,
    seed: u64,
) -> Vec<u8> {
    let mut z = noise.stream(seed);
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let (s, c) = light.ramp_angle.sin_cos();
    // The ramp spans `ramp` between the frame's extreme points along its direction.
    let span = (w as f64 * c.abs() + h as f64 * s.abs()).max(1.0);
    let r2_max = cx * cx + cy * cy;
    let mut out = Vec::with_capacity(signal.len());
    for v in 0..h as usize {
        let dy = v as f64 - cy;
        for u in 0..w as usize {
            let dx = u as f64 - cx;
            let background = light.ambient + light.ramp * ((dx * c + dy * s) / span + 0.5);
            let gain = 1.0 - light.vignetting * (dx * dx + dy * dy) / r2_max;
            let value = (background + signal[v * w as usize + u] as f64) * gain
                + light.noise_sigma * z.next().unwrap_or(0.0);
            out.push(value.round().clamp(0.0, 255.0) as u8);
        }
    }
    out
}

/// The benchmark's cluttered frame (BENCHMARKS.md, "Detection"): `camera` (the benchmark's),
/// a 40-level ramp across the frame, 30 % vignetting, noise σ 2.5, blur σ 1.0, the benchmark's
/// three robots and eight lamps, reflections and cut sun spots, seed 7.
pub fn cluttered_frame(camera: &Camera) -> Vec<u8> {
    let light = Light {
        ambient: 30.0,
        ramp: 40.0,
        ramp_angle: 0.3,
        vignetting: 0.3,
        noise_sigma: 2.5,
        blur_sigma: 1.0,
    };
    let mut rng = Rng::new(7);
    let (w, h) = (camera.width, camera.height);
    let mut signal = signal_ss(w, h, &random_spots(&mut rng, w, h, 8), light.blur_sigma, 1);
    let reg = three_designs();
    for (id, x, y, yaw) in [
        ("r1", 2.5, 0.0, 0.3),
        ("r2", 3.2, 0.9, 2.0),
        ("r3", 2.0, -0.6, -1.2),
    ] {
        let discs = beacon_px_discs(camera, reg.get(id).unwrap(), x, y, yaw, 200.0);
        for (a, b) in signal
            .iter_mut()
            .zip(signal_ss(w, h, &discs, light.blur_sigma, 4))
        {
            *a += b;
        }
    }
    expose(w, h, &signal, &light, &NoiseTable::new(7), 7)
}

/// Up to `count` robots of [`three_designs`] anywhere on the floor of paper test 2's room in
/// `cam`'s view within `max_range_m`, all four discs inside the frame by 8 px, 0.5 m apart,
/// their LEDs 120–230 grey levels dimmed by `dimming` (a fraction).
pub fn plant_robots(
    rng: &mut Rng,
    cam: &Camera,
    count: usize,
    max_range_m: f64,
    dimming: f64,
) -> Vec<(String, [PxDisc; 4])> {
    let reg = three_designs();
    let mut out: Vec<(String, [PxDisc; 4], (f64, f64))> = Vec::new();
    let mut tries = 0;
    while out.len() < count && tries < 200 {
        tries += 1;
        let design = &reg.designs[(rng.uniform() * 3.0) as usize];
        let (x, y, yaw) = (
            rng.range(-1.9, 4.9),
            rng.range(-4.5, 1.9),
            rng.range(-3.1, 3.1),
        );
        let centre = cam.centre_in_world().unwrap();
        let range = (nalgebra::Point3::new(x, y, 0.3) - centre).norm();
        if range > max_range_m
            || out
                .iter()
                .any(|(_, _, (ox, oy))| (x - ox).hypot(y - oy) < 0.5)
        {
            continue;
        }
        let level = rng.range(120.0, 230.0) * (1.0 - dimming);
        // Well in front of the camera and in its frame, so that every disc projects.
        let in_view = cam
            .project(&nalgebra::Point3::new(x, y, 0.3))
            .is_ok_and(|p| {
                p.x > 20.0
                    && p.y > 20.0
                    && p.x < cam.width as f64 - 21.0
                    && p.y < cam.height as f64 - 21.0
            });
        if !in_view {
            continue;
        }
        let discs = beacon_px_discs(cam, design, x, y, yaw, level);
        let inside = discs.iter().all(|p| {
            p.centre.x > 8.0
                && p.centre.y > 8.0
                && p.centre.x < cam.width as f64 - 9.0
                && p.centre.y < cam.height as f64 - 9.0
        });
        if inside {
            out.push((design.robot.clone(), discs, (x, y)));
        }
    }
    out.into_iter().map(|(id, d, _)| (id, d)).collect()
}

/// For each of `discs`, the blobs of `frame` within 3 px of it (a whole-frame scan): area,
/// whether it passes as a disc, distance to the disc's centre (px). For the tests' debug lines.
pub fn blobs_near(
    frame: &edge::detect::FrameView<'_, u8>,
    config: &edge::detect::DetectConfig,
    discs: &[PxDisc],
) -> Vec<String> {
    let (blobs, _) = edge::detect::segment(frame, &[], config);
    discs
        .iter()
        .map(|d| {
            blobs
                .iter()
                .filter(|b| (b.centroid - d.centre).norm() < 3.0)
                .map(|b| {
                    let miss = (b.centroid - d.centre).norm();
                    format!("{}:{}:{miss:.2}", b.area_px, config.is_disc(b))
                })
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}
