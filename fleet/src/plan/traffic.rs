//! The multi-robot rule: a robot whose path would meet another robot within the safety radius
//! waits until the way is clear.
//!
//! Two checks, world metres: (1) a point of my upcoming path comes within the safety radius of
//! another robot's **position**, and closer to it than I am now (moving away from a neighbour
//! is always allowed): I wait. (2) my upcoming path comes within the safety radius of another
//! robot's **upcoming path** and that robot has priority (smaller id) and is not itself
//! waiting: I wait. Rule (2) orders crossing robots; rule (1) keeps anyone from driving into a
//! robot that stands still. Two robots that face each other in a corridor both wait under rule
//! (1): deadlock is reported by the caller's mission timeout, not resolved here.

use nalgebra::Point2;

/// One robot as the rule sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct TrafficRobot {
    /// Robot id (priority: the smaller id goes first).
    pub id: String,
    /// Current position.
    pub position: Point2<f64>,
    /// Its path ahead (a horizon of a few metres, sampled), empty when it has no mission.
    pub upcoming: Vec<Point2<f64>>,
    /// It is waiting (so it does not claim its path).
    pub waiting: bool,
}

/// Why a robot must wait.
#[derive(Debug, Clone, PartialEq)]
pub struct WaitFor {
    /// The robot in the way.
    pub other: String,
    /// The point of my path where we would meet.
    pub at: Point2<f64>,
}

fn min_distance(path: &[Point2<f64>], p: &Point2<f64>) -> Option<(f64, Point2<f64>)> {
    path.iter()
        .map(|q| ((q - p).norm(), *q))
        .min_by(|a, b| a.0.total_cmp(&b.0))
}

/// Whether `me` must wait for one of `others` (see the module docs), and for whom.
pub fn must_wait(
    me: &TrafficRobot,
    others: &[TrafficRobot],
    safety_radius_m: f64,
) -> Option<WaitFor> {
    for o in others.iter().filter(|o| o.id != me.id) {
        let now = (me.position - o.position).norm();
        if let Some((d, at)) = min_distance(&me.upcoming, &o.position)
            && d < safety_radius_m
            && d < now - 1e-6
        {
            return Some(WaitFor {
                other: o.id.clone(),
                at,
            });
        }
    }
    for o in others
        .iter()
        .filter(|o| o.id != me.id && o.id < me.id && !o.waiting)
    {
        for q in &o.upcoming {
            if let Some((d, at)) = min_distance(&me.upcoming, q)
                && d < safety_radius_m
            {
                return Some(WaitFor {
                    other: o.id.clone(),
                    at,
                });
            }
        }
    }
    None
}
