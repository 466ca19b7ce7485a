//! `trajectories.png` of `lps demo` (the paper's Figs. 14–16): the map with each robot's
//! intended route, true path and the fleet's estimate, one colour per robot; a legend; and a
//! panel of each robot's estimate error over time in millimetres, since at the map's scale the
//! estimate lies on the true path.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use schemas::scenario::Scenario;

use super::legend::{Entry, Key, Legend, Stroke};
use super::map::{self, CAMERA, FloorPalette, MapChart, MapStyle};
use super::{Area, Canvas, FONT, PictureError, TITLE_BAND_PX, text_style, titled};
use crate::report::Recording;
use offline::floor::{FloorCoverage, FloorGrid};

use crate::report::COVERAGE_MARGIN_PX;

/// Scale of the map, pixels per metre, and the floor shown beyond the map's bounds, metres.
const PX_PER_M: f64 = 50.0;
const PAD_M: f64 = 0.5;
/// Height of the tinted plane when the scenario has no robot, metres.
const DEFAULT_BEACON_HEIGHT_M: f64 = 0.3;
/// The picture is at least this wide, so the legend and the error panel fit beside each other.
const MIN_WIDTH_PX: u32 = 1100;
/// Width of the legend and height of the error panel below the map, pixels.
const LEGEND_WIDTH_PX: u32 = 560;
const ERROR_PANEL_PX: u32 = 300;

/// The floor, pale so that the paths stand out.
const STYLE: MapStyle = MapStyle {
    floor: FloorPalette {
        outside: RGBColor(60, 60, 60),
        obstacle: RGBColor(110, 80, 50),
        seen_by: [
            RGBColor(240, 205, 200),
            RGBColor(250, 240, 200),
            RGBColor(215, 240, 210),
            RGBColor(205, 225, 250),
        ],
    },
    outline_px: 1,
};
/// One colour per robot (cycled), apart from the cameras'.
pub(super) const ROBOT: [RGBColor; 6] = [
    RGBColor(210, 0, 0),
    RGBColor(0, 140, 0),
    RGBColor(20, 30, 170),
    RGBColor(130, 70, 20),
    RGBColor(230, 0, 140),
    RGBColor(110, 110, 0),
];
/// The keys of line meanings in the legend, whatever the robot.
const NEUTRAL: RGBColor = RGBColor(80, 80, 80);
/// The fleet's estimate: dots on the true path.
const ESTIMATE: RGBColor = RGBColor(0, 0, 0);

fn robot_colour(k: usize) -> RGBColor {
    ROBOT[k % ROBOT.len()]
}

/// Draw `trajectories.png` into `dir`.
pub fn write_trajectories(
    scenario: &Scenario,
    rec: &Recording,
    dir: &Path,
) -> Result<PathBuf, PictureError> {
    let grid = FloorGrid::around(scenario, PX_PER_M, PAD_M)?;
    let height_m = scenario
        .robots
        .first()
        .map_or(DEFAULT_BEACON_HEIGHT_M, |r| r.beacon.height_m());
    let floor = FloorCoverage::compute(scenario, grid, height_m, COVERAGE_MARGIN_PX);
    let (panel_w, panel_h) = map::panel_size(&grid);
    let width = panel_w.max(MIN_WIDTH_PX);
    let legend = legend(rec, height_m);
    let bottom_h = legend.height(LEGEND_WIDTH_PX).max(ERROR_PANEL_PX);
    let mut canvas = Canvas::new(width, TITLE_BAND_PX + panel_h + bottom_h)?;
    {
        let root = canvas.area();
        let duration_s = rec.end_ns.saturating_sub(rec.start_ns) as f64 * 1e-9;
        let title = format!(
            "Scenario {}: where each robot was sent, where it went and where the fleet \
             estimated it ({duration_s:.0} s of sim time)",
            scenario.name
        );
        let body = titled(&root, &title)?;
        let (map_row, bottom) = body.split_vertically(panel_h);
        let (map_area, _) = map_row.split_horizontally(panel_w);
        let mut chart = map::draw_map(&map_area, scenario, &floor, STYLE)?;
        draw_paths(&mut chart, scenario, rec)?;
        let (legend_area, error_area) = bottom.split_horizontally(LEGEND_WIDTH_PX);
        legend.draw(&legend_area)?;
        draw_errors(&error_area, rec)?;
        root.present()?;
    }
    let path = dir.join("trajectories.png");
    canvas.save(&path)?;
    Ok(path)
}

/// Per robot: the intended route (dashed, from its start through its waypoints, each marked
/// with its Table 1 name), the true path (solid), the fleet's estimate (dots), its id at the
/// start.
fn draw_paths(
    chart: &mut MapChart<'_, '_>,
    scenario: &Scenario,
    rec: &Recording,
) -> Result<(), PictureError> {
    let small = (FONT, 12).into_font();
    for (k, (id, r)) in rec.robots.iter().enumerate() {
        let colour = robot_colour(k);
        if let Some(spec) = scenario.robot(id) {
            let route = std::iter::once((spec.start.x_m, spec.start.y_m))
                .chain(r.waypoints.iter().map(|w| (w[0], w[1])));
            chart.draw_series(DashedLineSeries::new(route, 8, 5, colour.stroke_width(2)))?;
            chart.draw_series(r.waypoints.iter().enumerate().map(|(i, w)| {
                EmptyElement::at((w[0], w[1]))
                    + Cross::new((0, 0), 5, colour.stroke_width(2))
                    + Text::new(format!("P{}", i + 1), (6, 3), small.color(&colour))
            }))?;
        }
        let truth = r.truth.iter().map(|(_, p)| (p[0], p[1]));
        chart.draw_series(LineSeries::new(truth, colour.stroke_width(2)))?;
        let estimate = r.estimates.iter().map(|e| (e.pose[0], e.pose[1]));
        chart.draw_series(DottedLineSeries::new(estimate, 0, 6, |c| {
            Circle::new(c, 1, ESTIMATE.filled())
        }))?;
        if let Some((_, p)) = r.truth.first() {
            chart.draw_series(std::iter::once(
                EmptyElement::at((p[0], p[1]))
                    + Circle::new((0, 0), 5, colour.filled())
                    + Text::new(id.clone(), (7, -20), text_style().color(&colour)),
            ))?;
        }
    }
    Ok(())
}

/// The legend: the robots' colours, what each line means, the floor's colours.
fn legend(rec: &Recording, height_m: f64) -> Legend {
    let robots = std::iter::once(Entry::new(Key::Heading, "robots:"))
        .chain(
            rec.robots
                .keys()
                .enumerate()
                .map(|(k, id)| Entry::new(Key::Line(robot_colour(k), 3, Stroke::Solid), id)),
        )
        .collect();
    let lines = vec![
        Entry::new(Key::Line(NEUTRAL, 2, Stroke::Dashed), "intended route"),
        Entry::new(Key::Cross(NEUTRAL), "waypoint (P1 …)"),
        Entry::new(Key::Disc(NEUTRAL), "start"),
        Entry::new(Key::Line(NEUTRAL, 2, Stroke::Solid), "true path"),
        Entry::new(Key::Line(ESTIMATE, 1, Stroke::Dotted), "fleet's estimate"),
    ];
    let floor = &STYLE.floor;
    let seen = vec![
        Entry::new(Key::Heading, "floor seen by:"),
        Entry::new(Key::Swatch(floor.seen_by[0]), "no camera"),
        Entry::new(Key::Swatch(floor.seen_by[1]), "1"),
        Entry::new(Key::Swatch(floor.seen_by[2]), "2"),
        Entry::new(Key::Swatch(floor.seen_by[3]), "3+ cameras"),
    ];
    let other = vec![
        Entry::new(Key::Swatch(floor.obstacle), "obstacle"),
        Entry::new(Key::Swatch(floor.outside), "outside"),
        Entry::new(Key::Camera(CAMERA[0]), "camera; its outline on the floor"),
        Entry::new(
            Key::Heading,
            format!("(floor colours at the beacons' height, {height_m:.2} m)"),
        ),
    ];
    Legend {
        title: None,
        groups: vec![robots, lines, seen, other],
    }
}

/// Each robot's estimate error (the distance from the fleet's estimate to the true position
/// at the estimate's stamp) over sim time, millimetres.
fn draw_errors(area: &Area<'_>, rec: &Recording) -> Result<(), PictureError> {
    let series = error_series(rec);
    let t_max = (rec.end_ns.saturating_sub(rec.start_ns) as f64 * 1e-9).max(1.0);
    let e_max = series
        .iter()
        .flat_map(|s| s.iter().map(|(_, e)| *e))
        .fold(0.0, f64::max)
        .max(0.1)
        * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(
            "estimate error: distance from the fleet's estimate to the true position",
            text_style(),
        )
        .margin(12)
        .set_label_area_size(LabelAreaPosition::Left, 60)
        .set_label_area_size(LabelAreaPosition::Bottom, 44)
        .build_cartesian_2d(0.0..t_max, 0.0..e_max)?;
    chart
        .configure_mesh()
        .x_desc("sim time (s)")
        .y_desc("error (mm)")
        .label_style(text_style())
        .axis_desc_style(text_style())
        .bold_line_style(BLACK.mix(0.12))
        .light_line_style(TRANSPARENT)
        .draw()?;
    for (k, points) in series.into_iter().enumerate() {
        chart.draw_series(LineSeries::new(points, robot_colour(k).stroke_width(2)))?;
    }
    Ok(())
}

/// Per robot (in the recording's order), its estimate errors as `(sim time s, error mm)`.
pub(super) fn error_series(rec: &Recording) -> Vec<Vec<(f64, f64)>> {
    rec.robots
        .values()
        .map(|r| {
            r.estimate_errors()
                .map(|(e, error_m)| {
                    let t_s = e.stamp_ns.saturating_sub(rec.start_ns) as f64 * 1e-9;
                    (t_s, error_m * 1000.0)
                })
                .collect()
        })
        .collect()
}
