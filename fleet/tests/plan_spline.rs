//! The parametric cubic spline of paper eq. 35–36 (`fleet::plan::spline`): through the
//! waypoints, C¹ and C² at every joint, end headings as asked.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use fleet::plan::{Knots, Spline, SplineError};
use nalgebra::{Point2, Vector2};

fn waypoints() -> Vec<Point2<f64>> {
    vec![
        Point2::new(0.0, 0.0),
        Point2::new(1.0, 0.2),
        Point2::new(1.3, 1.5),
        Point2::new(4.0, 1.6),
        Point2::new(4.2, -0.5),
        Point2::new(2.0, -1.0),
    ]
}

/// dQ/dt and d²Q/dt² at the end (Λ = 1) of section i and the start (Λ = 0) of section i + 1.
fn joint(s: &Spline, i: usize) -> [(Vector2<f64>, Vector2<f64>); 2] {
    let (a, b) = (&s.sections[i], &s.sections[i + 1]);
    [
        (a.d1(1.0) / a.h, a.d2(1.0) / (a.h * a.h)),
        (b.d1(0.0) / b.h, b.d2(0.0) / (b.h * b.h)),
    ]
}

#[test]
fn joints_are_c1_and_c2_continuous_for_both_knot_choices() {
    for knots in [Knots::Uniform, Knots::ChordLength] {
        for end in [None, Some(-2.5)] {
            let s = Spline::fit(&waypoints(), 0.3, end, knots).unwrap();
            assert_eq!(s.sections.len(), 5);
            for i in 0..s.sections.len() - 1 {
                let [(d1a, d2a), (d1b, d2b)] = joint(&s, i);
                assert!(
                    (d1a - d1b).norm() < 1e-9 * d1a.norm().max(1.0),
                    "{knots:?} C¹ joint {i}"
                );
                assert!(
                    (d2a - d2b).norm() < 1e-9 * d2a.norm().max(1.0),
                    "{knots:?} C² joint {i}"
                );
                // C⁰ too: the joint is the waypoint.
                assert!((s.sections[i].point(1.0) - s.sections[i + 1].point(0.0)).norm() < 1e-12);
            }
        }
    }
}

#[test]
fn passes_through_every_waypoint() {
    let w = waypoints();
    let s = Spline::fit(&w, 0.0, Some(1.0), Knots::ChordLength).unwrap();
    for (i, sec) in s.sections.iter().enumerate() {
        assert!((sec.point(0.0) - w[i]).norm() < 1e-12);
        assert!((sec.point(1.0) - w[i + 1]).norm() < 1e-12);
    }
}

#[test]
fn start_and_final_headings_are_the_ones_asked() {
    for knots in [Knots::Uniform, Knots::ChordLength] {
        let s = Spline::fit(&waypoints(), 2.0, Some(-1.2), knots).unwrap();
        assert!((s.start_heading_rad() - 2.0).abs() < 1e-12);
        assert!((s.end_heading_rad() + 1.2).abs() < 1e-12);
        // Free final heading: the natural condition, zero second derivative at the end.
        let free = Spline::fit(&waypoints(), 2.0, None, knots).unwrap();
        let last = free.sections.last().unwrap();
        assert!(last.d2(1.0).norm() < 1e-9, "{knots:?}: {}", last.d2(1.0));
        assert!((free.start_heading_rad() - 2.0).abs() < 1e-12);
    }
}

#[test]
fn two_points_give_one_section_with_both_headings() {
    let (a, b) = (Point2::new(0.0, 0.0), Point2::new(3.2, 0.0));
    let s = Spline::fit(&[a, b], 0.0, Some(0.0), Knots::ChordLength).unwrap();
    assert_eq!(s.sections.len(), 1);
    // Straight: every point on the X axis.
    for k in 0..=10 {
        assert!(s.sections[0].point(k as f64 / 10.0).y.abs() < 1e-12);
    }
    // Headings off the chord: the one section leaves and arrives as asked, through both points.
    let (start_rad, end_rad) = (0.6, -0.9);
    let s = Spline::fit(&[a, b], start_rad, Some(end_rad), Knots::ChordLength).unwrap();
    assert_eq!(s.sections.len(), 1);
    assert!((s.start_heading_rad() - start_rad).abs() < 1e-12);
    assert!((s.end_heading_rad() - end_rad).abs() < 1e-12);
    assert!((s.sections[0].point(0.0) - a).norm() < 1e-12);
    assert!((s.sections[0].point(1.0) - b).norm() < 1e-12);
}

/// Largest distance from the spline to the polyline through its waypoints.
fn max_deviation(s: &Spline) -> f64 {
    let w = &s.waypoints;
    let seg_dist = |p: &Point2<f64>| {
        w.windows(2)
            .map(|ab| {
                let (a, b) = (ab[0], ab[1]);
                let d = b - a;
                let t = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
                (p - (a + d * t)).norm()
            })
            .fold(f64::INFINITY, f64::min)
    };
    s.sample(0.01)
        .iter()
        .map(|(_, _, p)| seg_dist(p))
        .fold(0.0, f64::max)
}

#[test]
fn uniform_knots_overshoot_no_more_than_chord_length_on_a_jog() {
    // A corridor route: a 0.3 m jog between two long straights (the shape A* gives at a door).
    let w = [
        Point2::new(0.0, 0.0),
        Point2::new(5.0, 0.0),
        Point2::new(5.3, 0.3),
        Point2::new(10.0, 0.3),
    ];
    let dev = |knots| max_deviation(&Spline::fit(&w, 0.0, Some(0.0), knots).unwrap());
    let (uniform, chord, centripetal) = (
        dev(Knots::Uniform),
        dev(Knots::ChordLength),
        dev(Knots::Centripetal),
    );
    // Same figures from an independent NumPy solve of the same equations (PAPER.md §5):
    // uniform 0.144 m, chord-length 0.497 m, centripetal 0.128 m.
    assert!((uniform - 0.144).abs() < 2e-3, "uniform {uniform}");
    assert!((chord - 0.497).abs() < 2e-3, "chord-length {chord}");
    assert!(
        (centripetal - 0.128).abs() < 2e-3,
        "centripetal {centripetal}"
    );
    assert!(uniform < chord);
    assert_eq!(Knots::default(), Knots::Uniform);
}

#[test]
fn refuses_fewer_than_two_distinct_points() {
    let p = Point2::new(1.0, 1.0);
    assert_eq!(
        Spline::fit(&[p, p], 0.0, None, Knots::ChordLength),
        Err(SplineError::TooFewPoints(1))
    );
    assert_eq!(
        Spline::fit(&[p, Point2::new(f64::NAN, 0.0)], 0.0, None, Knots::Uniform),
        Err(SplineError::NotFinite)
    );
}
