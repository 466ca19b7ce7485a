//! `lps sim render` and `lps sim coverage`: the simulated world as tools.
//!
//! - `render` writes the frame one simulated camera captures at a time, with the robots at
//!   their start poses or at poses given on the command line.
//! - `coverage` draws the scenario's map with every camera's footprint on the floor (at the
//!   beacon height) and the number of cameras that see each point, walls occluding: the
//!   picture to plan an installation with. It also prints the covered areas and, for each
//!   mission, how much of its route each number of cameras sees.
//!
//! Units: metres and degrees on the command line; the picture's scale is `--px-per-m`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use edge::sim::{RobotView, SimWorld};
use image::{Rgb, RgbImage};
use nalgebra::{Point2, Point3, Vector3};
use schemas::geometry::{Pose2, wrap_angle};
use schemas::scenario::{Scenario, camera_sees};

/// A beacon's centre must project this far inside the image to count as seen: the T's arms
/// (10 cm at ≥ 2.5 m with f ≈ 750 px) reach ~30 px from its centre C.
const COVERAGE_MARGIN_PX: f64 = 30.0;
/// Route stretches are measured every this many metres.
const ROUTE_STEP_M: f64 = 0.05;

#[derive(Debug, Subcommand)]
pub enum SimCommand {
    /// Write the frame a simulated camera captures (robots at their start poses, or as given).
    Render(RenderArgs),
    /// Draw the map with each camera's floor footprint and how many cameras see each point.
    Coverage(CoverageArgs),
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The scenario file.
    #[arg(long)]
    scenario: PathBuf,
    /// The camera's name (as in the scenario, e.g. C1).
    #[arg(long)]
    camera: String,
    /// Sim time of the capture, seconds (selects the trigger, hence the frame's noise).
    #[arg(long, default_value_t = 0.0)]
    time: f64,
    /// Place a robot: ID=X,Y,YAW_DEG (metres, degrees). Repeatable; others stay at their start.
    #[arg(long = "pose", value_name = "ID=X,Y,YAW_DEG")]
    poses: Vec<String>,
    /// Output PNG (8-bit grey).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
pub struct CoverageArgs {
    /// The scenario file.
    #[arg(long)]
    scenario: PathBuf,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
    /// Picture scale, pixels per metre.
    #[arg(long, default_value_t = 40.0)]
    px_per_m: f64,
    /// Height of the plane to cover, metres (default: the robots' highest beacon, else 0.30).
    #[arg(long)]
    height: Option<f64>,
}

pub fn run(cmd: SimCommand) -> Result<ExitCode> {
    match cmd {
        SimCommand::Render(args) => render(args),
        SimCommand::Coverage(args) => coverage(args),
    }
}

fn parse_pose(text: &str) -> Result<(String, Pose2)> {
    let (id, rest) = text
        .split_once('=')
        .with_context(|| format!("--pose {text:?}: expected ID=X,Y,YAW_DEG"))?;
    let nums: Vec<f64> = rest
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--pose {text:?}: X, Y and YAW_DEG must be numbers"))?;
    let [x, y, yaw] = nums.as_slice() else {
        bail!("--pose {text:?}: expected three numbers X,Y,YAW_DEG");
    };
    if !(x.is_finite() && y.is_finite() && yaw.is_finite()) {
        bail!("--pose {text:?}: numbers must be finite");
    }
    Ok((
        id.to_string(),
        Pose2 {
            x_m: *x,
            y_m: *y,
            yaw_rad: wrap_angle(yaw.to_radians()),
        },
    ))
}

fn render(args: RenderArgs) -> Result<ExitCode> {
    let scenario = Scenario::load(&args.scenario)?;
    let world = SimWorld::new(&scenario)?;
    let index = world.camera_index(&args.camera)?;
    if !(args.time.is_finite() && args.time >= 0.0) {
        bail!(
            "--time must be a finite number of seconds ≥ 0, not {}",
            args.time
        );
    }
    let mut robots = world.start_views();
    for text in &args.poses {
        let (id, pose) = parse_pose(text)?;
        let Some(slot) = robots.iter_mut().find(|(rid, _)| *rid == id) else {
            bail!(
                "--pose {text:?}: no robot {id:?} in {}",
                args.scenario.display()
            );
        };
        slot.1 = RobotView {
            pose,
            v_mps: 0.0,
            omega_rad_s: 0.0,
        };
    }
    let seq = world.frame_at((args.time * 1e9).round() as u64);
    let frame = world.render(index, seq, &robots)?;
    frame
        .save(&args.out)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let camera = &scenario.cameras[index];
    println!(
        "{}: frame {seq} of camera {} at t = {:.3} s -> {}",
        scenario.name,
        camera.name,
        world.trigger_time_ns(seq) as f64 / 1e9,
        args.out.display()
    );
    for (id, view) in &robots {
        let visible = world.visible_discs(index, &[(id.clone(), *view)])?.len();
        let c = Point3::new(
            view.pose.x_m,
            view.pose.y_m,
            scenario
                .robot(id)
                .map(|r| r.beacon.height_m())
                .unwrap_or(0.0),
        );
        match camera.project(&c) {
            Ok(p) if camera.contains_pixel(&p) && visible > 0 => println!(
                "  {id}: C at ({:.2}, {:.2}) px, {visible} of 4 elements unoccluded",
                p.x, p.y
            ),
            _ => println!("  {id}: not in view"),
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Colours of the coverage picture.
const OUTSIDE: Rgb<u8> = Rgb([40, 40, 40]);
const OBSTACLE: Rgb<u8> = Rgb([110, 80, 50]);
const WALL: Rgb<u8> = Rgb([0, 0, 0]);
const ROUTE: Rgb<u8> = Rgb([255, 255, 255]);
/// Seen by 0, 1, 2, 3+ cameras.
const COUNT: [Rgb<u8>; 4] = [
    Rgb([200, 70, 60]),
    Rgb([235, 200, 80]),
    Rgb([110, 190, 100]),
    Rgb([90, 150, 220]),
];
/// Footprint outlines and camera marks, one colour per camera (cycled).
const CAMERA: [Rgb<u8>; 6] = [
    Rgb([170, 0, 170]),
    Rgb([0, 90, 200]),
    Rgb([230, 110, 0]),
    Rgb([0, 150, 150]),
    Rgb([120, 0, 40]),
    Rgb([60, 60, 160]),
];

fn coverage(args: CoverageArgs) -> Result<ExitCode> {
    let scenario = Scenario::load(&args.scenario)?;
    if !(args.px_per_m.is_finite() && (1.0..=400.0).contains(&args.px_per_m)) {
        bail!("--px-per-m must be from 1 to 400, not {}", args.px_per_m);
    }
    let height = match args.height {
        Some(h) if h.is_finite() && h >= 0.0 => h,
        Some(h) => bail!("--height must be a finite height ≥ 0 m, not {h}"),
        None => scenario
            .robots
            .iter()
            .map(|r| r.beacon.height_m())
            .fold(None, |m: Option<f64>, h| Some(m.map_or(h, |m| m.max(h))))
            .unwrap_or(0.30),
    };
    let map = &scenario.map;
    let Some((lo, hi)) = map.bounds() else {
        bail!("{}: the map has no free space", args.scenario.display());
    };
    let pad = 0.6;
    let (x0, y1) = (lo.x - pad, hi.y + pad);
    let scale = args.px_per_m;
    let legend_h = 40u32;
    let width = ((hi.x - lo.x + 2.0 * pad) * scale).ceil() as u32;
    let map_h = ((hi.y - lo.y + 2.0 * pad) * scale).ceil() as u32;
    if width as u64 * (map_h + legend_h) as u64 > 40_000_000 {
        bail!("the picture would be {width}×{map_h} px: lower --px-per-m");
    }
    let to_world = |px: u32, py: u32| {
        Point2::new(
            x0 + (px as f64 + 0.5) / scale,
            y1 - (py as f64 + 0.5) / scale,
        )
    };
    let to_px = |p: &Point2<f64>| ((p.x - x0) * scale, (y1 - p.y) * scale);

    let n_cams = scenario.cameras.len();
    let mut seen = vec![false; width as usize * map_h as usize * n_cams];
    let mut img = RgbImage::from_pixel(width, map_h + legend_h, OUTSIDE);
    let mut area = [0.0f64; 4];
    let cell_area = 1.0 / (scale * scale);
    for py in 0..map_h {
        for px in 0..width {
            let p = to_world(px, py);
            let in_obstacle = map
                .obstacles
                .iter()
                .any(|o| schemas::geometry::point_in_polygon(&p, &o.region.polygon));
            let free = map
                .free_space
                .iter()
                .any(|r| schemas::geometry::point_in_polygon(&p, &r.polygon));
            if !free {
                continue;
            }
            if in_obstacle {
                img.put_pixel(px, py, OBSTACLE);
                continue;
            }
            let q = Point3::new(p.x, p.y, height);
            let mut count = 0;
            for (i, cam) in scenario.cameras.iter().enumerate() {
                if camera_sees(cam, map, &q, scenario.sim.max_range_m, COVERAGE_MARGIN_PX) {
                    count += 1;
                    seen[(py as usize * width as usize + px as usize) * n_cams + i] = true;
                }
            }
            let k = count.min(3);
            area[k] += cell_area;
            img.put_pixel(px, py, COUNT[k]);
        }
    }
    // Footprint outlines, 2 px wide: pixels seen by a camera within 2 px of one it does not see.
    let is_seen = |px: i64, py: i64, i: usize| {
        px >= 0
            && py >= 0
            && px < width as i64
            && py < map_h as i64
            && seen[(py as usize * width as usize + px as usize) * n_cams + i]
    };
    for i in 0..n_cams {
        for py in 0..map_h as i64 {
            for px in 0..width as i64 {
                if is_seen(px, py, i)
                    && [
                        (1, 0),
                        (-1, 0),
                        (0, 1),
                        (0, -1),
                        (2, 0),
                        (-2, 0),
                        (0, 2),
                        (0, -2),
                    ]
                    .iter()
                    .any(|(dx, dy)| !is_seen(px + dx, py + dy, i))
                {
                    img.put_pixel(px as u32, py as u32, CAMERA[i % CAMERA.len()]);
                }
            }
        }
    }
    for w in &map.walls {
        let (a, b) = (to_px(&w.a), to_px(&w.b));
        draw_line(&mut img, a, b, 1.5, WALL, map_h);
    }
    // Mission routes from each robot's start.
    let mut route_report = Vec::new();
    for m in &scenario.missions {
        let Some(robot) = scenario.robot(&m.robot) else {
            continue;
        };
        let mut pts = vec![[robot.start.x_m, robot.start.y_m]];
        pts.extend(m.waypoints.iter().copied());
        let mut lengths = [0.0f64; 4];
        for seg in pts.windows(2) {
            let (a, b) = (Point2::from(seg[0]), Point2::from(seg[1]));
            draw_line(&mut img, to_px(&a), to_px(&b), 0.6, ROUTE, map_h);
            let len = (b - a).norm();
            let n = (len / ROUTE_STEP_M).ceil().max(1.0) as usize;
            for k in 0..n {
                let p = a + (b - a) * ((k as f64 + 0.5) / n as f64);
                let q = Point3::new(p.x, p.y, height);
                let c = scenario.cameras_seeing(&q, COVERAGE_MARGIN_PX).len().min(3);
                lengths[c] += len / n as f64;
            }
        }
        route_report.push((m.robot.clone(), lengths));
    }
    for (i, cam) in scenario.cameras.iter().enumerate() {
        let Ok(c) = cam.centre_in_world() else {
            continue;
        };
        let colour = CAMERA[i % CAMERA.len()];
        let (cx, cy) = to_px(&c.xy());
        // The optical axis's heading on the floor: a 0.6 m tick.
        if let Ok(pose) = cam.pose() {
            let axis = pose.inverse().rotation * Vector3::z();
            if let Some(dir) = Vector3::new(axis.x, axis.y, 0.0).try_normalize(1e-9) {
                let tip = c.xy() + dir.xy() * 0.6;
                draw_line(&mut img, (cx, cy), to_px(&tip), 1.0, colour, map_h);
            }
        }
        fill_disc(&mut img, cx, cy, 5.0, WALL, map_h);
        fill_disc(&mut img, cx, cy, 3.5, colour, map_h);
        draw_label(
            &mut img,
            cx as i64 + 7,
            cy as i64 - 12,
            &cam.name,
            WALL,
            2,
            map_h,
        );
    }
    // Legend: a swatch and its number for 0, 1, 2, 3+ cameras.
    for (k, colour) in COUNT.iter().enumerate() {
        let x = 10 + k as i64 * 70;
        let y = map_h as i64 + 8;
        for dy in 0..24 {
            for dx in 0..24 {
                put(&mut img, x + dx, y + dy, *colour, map_h + legend_h);
            }
        }
        let label = if k == 3 {
            "3+".to_string()
        } else {
            k.to_string()
        };
        draw_label(&mut img, x + 30, y + 4, &label, ROUTE, 3, map_h + legend_h);
    }
    img.save(&args.out)
        .with_context(|| format!("cannot write {}", args.out.display()))?;

    let total: f64 = area.iter().sum();
    println!(
        "{}: coverage at height {height:.2} m, range ≤ {} m -> {}",
        scenario.name,
        scenario.sim.max_range_m,
        args.out.display()
    );
    for (k, a) in area.iter().enumerate() {
        let label = if k == 3 {
            "3+".to_string()
        } else {
            k.to_string()
        };
        println!(
            "  seen by {label:>2} camera(s): {a:7.2} m² ({:5.1} %)",
            100.0 * a / total.max(f64::MIN_POSITIVE)
        );
    }
    for (robot, lengths) in route_report {
        println!(
            "  route of {robot}: {:.2} m seen by 0, {:.2} m by 1, {:.2} m by 2, {:.2} m by 3+ cameras",
            lengths[0], lengths[1], lengths[2], lengths[3]
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>, limit_h: u32) {
    if x >= 0 && y >= 0 && x < img.width() as i64 && y < limit_h.min(img.height()) as i64 {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn fill_disc(img: &mut RgbImage, cx: f64, cy: f64, r: f64, c: Rgb<u8>, limit_h: u32) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if (dx * dx + dy * dy) as f64 <= r * r {
                put(img, cx as i64 + dx, cy as i64 + dy, c, limit_h);
            }
        }
    }
}

/// A line of half-width `half` pixels.
fn draw_line(
    img: &mut RgbImage,
    a: (f64, f64),
    b: (f64, f64),
    half: f64,
    c: Rgb<u8>,
    limit_h: u32,
) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    let n = (len * 2.0).ceil().max(1.0) as usize;
    for k in 0..=n {
        let t = k as f64 / n as f64;
        fill_disc(
            img,
            a.0 + (b.0 - a.0) * t,
            a.1 + (b.1 - a.1) * t,
            half,
            c,
            limit_h,
        );
    }
}

/// 3×5 glyphs for the picture's few labels (camera names, legend counts).
fn glyph(ch: char) -> Option<[u8; 5]> {
    Some(match ch {
        '0' => [0b111, 0b101, 0b101, 0b101, 0b111],
        '1' => [0b010, 0b110, 0b010, 0b010, 0b111],
        '2' => [0b111, 0b001, 0b111, 0b100, 0b111],
        '3' => [0b111, 0b001, 0b111, 0b001, 0b111],
        '4' => [0b101, 0b101, 0b111, 0b001, 0b001],
        '5' => [0b111, 0b100, 0b111, 0b001, 0b111],
        '6' => [0b111, 0b100, 0b111, 0b101, 0b111],
        '7' => [0b111, 0b001, 0b010, 0b010, 0b010],
        '8' => [0b111, 0b101, 0b111, 0b101, 0b111],
        '9' => [0b111, 0b101, 0b111, 0b001, 0b111],
        'C' | 'c' => [0b111, 0b100, 0b100, 0b100, 0b111],
        '+' => [0b000, 0b010, 0b111, 0b010, 0b000],
        _ => return None,
    })
}

fn draw_label(img: &mut RgbImage, x: i64, y: i64, text: &str, c: Rgb<u8>, size: i64, limit_h: u32) {
    let mut cursor = x;
    for ch in text.chars() {
        if let Some(rows) = glyph(ch) {
            for (r, bits) in rows.iter().enumerate() {
                for col in 0..3 {
                    if bits & (0b100 >> col) != 0 {
                        for dy in 0..size {
                            for dx in 0..size {
                                put(
                                    img,
                                    cursor + col * size + dx,
                                    y + r as i64 * size + dy,
                                    c,
                                    limit_h,
                                );
                            }
                        }
                    }
                }
            }
        }
        cursor += 4 * size;
    }
}
