//! Finding the target among an image's bright blobs and ordering its dots as the pattern file
//! defines (docs/DESIGN.md: OpenCV's asymmetric circle grid, dot (i, j) at ((2j + i mod 2)·s, i·s)).
//!
//! The dots of the asymmetric grid are a subset of a square lattice turned by 45° (basis
//! (1, 1)·s and (−1, 1)·s in the target frame). Starting from a dot near the middle and two of
//! its nearest neighbours, the lattice is grown dot by dot, each step predicted from the local
//! step (which follows perspective and lens distortion smoothly). The integer lattice found is
//! then matched to the pattern: of the lattice maps that fit the rows × cols layout, the one that
//! keeps the image's orientation is kept; the target is seen from its front, its z axis pointing
//! away from the camera (OpenCV's convention). An odd number of rows leaves exactly one. The
//! layout is symmetric about its middle row, so a target seen from the back looks like the front
//! turned over: it is ordered (wrongly) without complaint, and the target must face the cameras.
//!
//! Pixels in, pixels out (raw, OpenCV's convention).

use std::collections::{HashMap, VecDeque};

use nalgebra::{Matrix2, Point2, Vector2};
use schemas::target::Pattern;

/// A dot is accepted where predicted when it lies within this fraction of the local lattice step
/// from the prediction. Other lattice dots are at least ~0.7 step away from any prediction (the
/// lattice's shortest vector, foreshortened by up to 45° of tilt), so 0.35 separates the two.
pub const PREDICTION_TOLERANCE: f64 = 0.35;
/// Seeds tried (dots nearest the centroid), and nearest neighbours tried as lattice basis.
const SEEDS: usize = 6;
const NEIGHBOURS: usize = 6;
/// Two neighbour directions closer than this |cos| are too parallel to span the lattice.
const MAX_BASIS_COS: f64 = 0.85;

/// Why an image's blobs are not the target.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    #[error("partial grid: {found} bright dots, the {rows}×{cols} target has {expected}")]
    Partial {
        found: usize,
        expected: usize,
        rows: u32,
        cols: u32,
    },
    #[error("no {rows}×{cols} asymmetric grid among the {found} bright dots: {reason}")]
    NotAGrid {
        found: usize,
        rows: u32,
        cols: u32,
        reason: String,
    },
    #[error("ambiguous grid: {count} orderings of the dots fit the {rows}×{cols} layout")]
    Ambiguous { count: usize, rows: u32, cols: u32 },
}

/// Order the target's dots among blob centres: returns the pixel of each `pattern.points()` entry.
pub fn order_grid(
    pattern: &Pattern,
    centres: &[Point2<f64>],
) -> Result<Vec<Point2<f64>>, GridError> {
    let expected = pattern.len();
    let found = centres.len();
    let (rows, cols) = (pattern.rows, pattern.cols);
    if found < expected {
        return Err(GridError::Partial {
            found,
            expected,
            rows,
            cols,
        });
    }
    if centres
        .iter()
        .any(|p| !(p.x.is_finite() && p.y.is_finite()))
    {
        return Err(GridError::NotAGrid {
            found,
            rows,
            cols,
            reason: "a centre is not finite".into(),
        });
    }
    let n = found as f64;
    let centroid = centres.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / n;
    let mut seeds: Vec<usize> = (0..found).collect();
    seeds.sort_by(|a, b| {
        (centres[*a].coords - centroid)
            .norm()
            .total_cmp(&(centres[*b].coords - centroid).norm())
    });
    let mut best = 0;
    for &seed in seeds.iter().take(SEEDS) {
        let p = centres[seed];
        let mut near: Vec<usize> = (0..found).filter(|i| *i != seed).collect();
        near.sort_by(|a, b| {
            (centres[*a] - p)
                .norm()
                .total_cmp(&(centres[*b] - p).norm())
        });
        near.truncate(NEIGHBOURS);
        let mut bases = vec![];
        for (x, &a) in near.iter().enumerate() {
            for &b in near.iter().skip(x + 1) {
                let (u, w) = (centres[a] - p, centres[b] - p);
                let cos = u.dot(&w) / (u.norm() * w.norm());
                if cos.abs() < MAX_BASIS_COS {
                    bases.push((u, w, u.norm() + w.norm()));
                }
            }
        }
        bases.sort_by(|a, b| a.2.total_cmp(&b.2));
        for (u, w, _) in bases {
            let lattice = grow(centres, seed, u, w);
            let assigned = lattice.iter().filter(|c| c.is_some()).count();
            best = best.max(assigned);
            if assigned != expected {
                continue;
            }
            match match_pattern(pattern, centres, &lattice) {
                Match::One(order) => return Ok(order),
                Match::Many(count) => return Err(GridError::Ambiguous { count, rows, cols }),
                Match::None => {}
            }
        }
    }
    Err(GridError::NotAGrid {
        found,
        rows,
        cols,
        reason: if best == expected {
            "the dots form a lattice of the right size but not the asymmetric layout".into()
        } else {
            format!("at most {best} dots form one lattice, {expected} needed")
        },
    })
}

/// Lattice coordinates of the dots reached from `seed` with start steps `u`, `w`.
fn grow(
    centres: &[Point2<f64>],
    seed: usize,
    u: Vector2<f64>,
    w: Vector2<f64>,
) -> Vec<Option<(i32, i32)>> {
    let mut coords: Vec<Option<(i32, i32)>> = vec![None; centres.len()];
    let mut at: HashMap<(i32, i32), usize> = HashMap::new();
    let mut basis = vec![(u, w); centres.len()];
    let mut queue = VecDeque::new();
    coords[seed] = Some((0, 0));
    at.insert((0, 0), seed);
    queue.push_back(seed);
    while let Some(i) = queue.pop_front() {
        let Some((a, b)) = coords[i] else { continue };
        let (bu, bw) = basis[i];
        let p = centres[i];
        for (da, db, step) in [(1, 0, bu), (-1, 0, -bu), (0, 1, bw), (0, -1, -bw)] {
            let next = (a + da, b + db);
            if at.contains_key(&next) {
                continue;
            }
            // Constant step along the line where the dot behind is known.
            let step = match at.get(&(a - da, b - db)) {
                Some(&back) => p - centres[back],
                None => step,
            };
            let predicted = p + step;
            let Some((q, dist)) = nearest(centres, &predicted) else {
                continue;
            };
            if dist > PREDICTION_TOLERANCE * step.norm() {
                continue;
            }
            if coords[q].is_some() {
                // Already placed elsewhere: the lattice folds on itself; this basis is wrong.
                return vec![None; centres.len()];
            }
            coords[q] = Some(next);
            at.insert(next, q);
            let actual = centres[q] - p;
            basis[q] = match (da, db) {
                (1, _) => (actual, bw),
                (-1, _) => (-actual, bw),
                (_, 1) => (bu, actual),
                _ => (bu, -actual),
            };
            queue.push_back(q);
        }
    }
    coords
}

fn nearest(centres: &[Point2<f64>], p: &Point2<f64>) -> Option<(usize, f64)> {
    centres
        .iter()
        .enumerate()
        .map(|(i, c)| (i, (c - p).norm()))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

enum Match {
    One(Vec<Point2<f64>>),
    Many(usize),
    None,
}

/// Find the integer maps from lattice coordinates to target (x, y) (units of the spacing) that
/// put the reached dots exactly on the pattern, and keep those that preserve orientation.
fn match_pattern(
    pattern: &Pattern,
    centres: &[Point2<f64>],
    lattice: &[Option<(i32, i32)>],
) -> Match {
    // Lattice steps are the target's (±1, ±1), (±2, 0) or (0, ±2) (a basis of nearest
    // neighbours); a map's columns are two of these with |det| = 2.
    const STEPS: [(i32, i32); 8] = [
        (1, 1),
        (-1, 1),
        (1, -1),
        (-1, -1),
        (2, 0),
        (-2, 0),
        (0, 2),
        (0, -2),
    ];
    let dots: Vec<(usize, (i32, i32))> = lattice
        .iter()
        .enumerate()
        .filter_map(|(i, c)| c.map(|c| (i, c)))
        .collect();
    let (rows, cols) = (pattern.rows as i32, pattern.cols as i32);
    let mut kept: Vec<Vec<Point2<f64>>> = vec![];
    for c1 in STEPS {
        for c2 in STEPS {
            if (c1.0 * c2.1 - c1.1 * c2.0).abs() != 2 {
                continue;
            }
            let xy: Vec<(i32, i32)> = dots
                .iter()
                .map(|(_, (m, n))| (c1.0 * m + c2.0 * n, c1.1 * m + c2.1 * n))
                .collect();
            let Some(min_y) = xy.iter().map(|p| p.1).min() else {
                continue;
            };
            let Some(min_x) = xy.iter().filter(|p| p.1 == min_y).map(|p| p.0).min() else {
                continue;
            };
            let mut order: Vec<Option<Point2<f64>>> = vec![None; pattern.len()];
            let mut ok = true;
            for ((dot, _), (x, y)) in dots.iter().zip(&xy) {
                let (x, y) = (x - min_x, y - min_y);
                let i = y;
                let shifted = x - i % 2;
                if i < 0 || i >= rows || shifted < 0 || shifted % 2 != 0 || shifted / 2 >= cols {
                    ok = false;
                    break;
                }
                let idx = (i * cols + shifted / 2) as usize;
                match order.get_mut(idx) {
                    Some(slot @ None) => *slot = Some(centres[*dot]),
                    _ => {
                        ok = false;
                        break;
                    }
                }
            }
            let Some(order) = order.into_iter().collect::<Option<Vec<_>>>().filter(|_| ok) else {
                continue;
            };
            if orientation(pattern, &order) > 0.0 && !kept.contains(&order) {
                kept.push(order);
            }
        }
    }
    match kept.len() {
        0 => Match::None,
        1 => Match::One(kept.swap_remove(0)),
        n => Match::Many(n),
    }
}

/// Sign of the determinant of the least-squares affine map from target (x, y) to pixels.
fn orientation(pattern: &Pattern, ordered: &[Point2<f64>]) -> f64 {
    let pts = pattern.points();
    let n = pts.len() as f64;
    let mt = pts
        .iter()
        .fold(Vector2::zeros(), |a, p| a + Vector2::new(p.x, p.y))
        / n;
    let mi = ordered.iter().fold(Vector2::zeros(), |a, p| a + p.coords) / n;
    let mut sxx = Matrix2::zeros();
    let mut sux = Matrix2::zeros();
    for (p, q) in pts.iter().zip(ordered) {
        let x = Vector2::new(p.x, p.y) - mt;
        let u = q.coords - mi;
        sxx += x * x.transpose();
        sux += u * x.transpose();
    }
    // A = Sux·Sxx⁻¹, and det Sxx > 0, so sign(det A) = sign(det Sux).
    sux.determinant()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use nalgebra::{Point3, Rotation3, Vector3};

    fn pattern() -> Pattern {
        Pattern {
            rows: 5,
            cols: 6,
            spacing_m: 0.03,
            dot_diameter_m: 0.01,
        }
    }

    fn view(pattern: &Pattern, rotation: Vector3<f64>, centre: Vector3<f64>) -> Vec<Point2<f64>> {
        let cam = crate::calib::fixtures::lab_camera();
        let r = Rotation3::new(rotation);
        let middle = Vector3::new(0.165 / 2.0, 0.06, 0.0);
        pattern
            .points()
            .iter()
            .map(|p| {
                let c = r * (p.coords - middle) + centre;
                cam.project_camera_point(&Point3::from(c)).unwrap()
            })
            .collect()
    }

    #[test]
    fn orders_a_tilted_distorted_view_as_the_pattern() {
        let p = pattern();
        for rot in [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.5, -0.3, 2.5),
            Vector3::new(-0.6, 0.4, -1.4),
            Vector3::new(0.2, 0.7, 3.1),
        ] {
            let truth = view(&p, rot, Vector3::new(0.05, -0.03, 0.35));
            // Shuffle deterministically.
            let mut shuffled = truth.clone();
            shuffled.reverse();
            shuffled.rotate_left(7);
            let ordered = order_grid(&p, &shuffled).unwrap();
            assert_eq!(ordered, truth, "rotation {rot:?}");
        }
    }

    #[test]
    fn refuses_a_partial_grid() {
        let p = pattern();
        let mut pts = view(&p, Vector3::new(0.1, 0.2, 0.3), Vector3::new(0.0, 0.0, 0.4));
        pts.truncate(25);
        assert!(matches!(
            order_grid(&p, &pts),
            Err(GridError::Partial {
                found: 25,
                expected: 30,
                ..
            })
        ));
    }

    #[test]
    fn refuses_a_grid_of_other_dimensions() {
        let p = pattern();
        let other = Pattern {
            rows: 5,
            cols: 7,
            ..p.clone()
        };
        let mut pts = view(
            &other,
            Vector3::new(0.1, 0.2, 0.3),
            Vector3::new(0.0, 0.0, 0.4),
        );
        pts.truncate(30);
        let err = order_grid(&p, &pts).unwrap_err();
        assert!(matches!(err, GridError::NotAGrid { .. }), "{err}");
    }

    #[test]
    fn ignores_a_stray_spot_off_the_lattice() {
        let p = pattern();
        let truth = view(&p, Vector3::new(0.3, 0.1, 0.2), Vector3::new(0.0, 0.0, 0.4));
        let mut pts = truth.clone();
        pts.push(Point2::new(20.0, 30.0));
        assert_eq!(order_grid(&p, &pts).unwrap(), truth);
    }
}
