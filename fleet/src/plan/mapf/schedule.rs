//! Executing the plan when robots are late or early: the order in which the plan has robots
//! pass each contested place becomes a set of dependencies, and a robot leaves a vertex only
//! once every robot that the plan has in a conflicting place before it has left that place
//! (the action dependency graph of Hönig et al., "Persistent and robust execution of MAPF
//! schedules in warehouses", RA-L 2019). The plan's times only set the order, so a robot that
//! falls behind delays those after it and nobody meets.
//!
//! Vertex `i` of a route is held from leaving vertex `i − 1` until leaving vertex `i` (vertex 0,
//! the start, from the beginning); progress is counted as the highest vertex a robot has left
//! (`−1`: none). The dependencies follow the plan's times, which never overlap for conflicting
//! holds, so they form no cycle: every robot can always go on once those before it have.

use super::reserve::Table;

/// One dependency: `agent` must have left its vertex `vertex`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct After {
    pub agent: u32,
    pub vertex: i32,
}

/// The dependencies of every planned agent. See the module docs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Schedule {
    /// `leave[a][i]`: what must have happened before agent `a` leaves its vertex `i`.
    leave: Vec<Vec<Vec<After>>>,
}

/// One planned agent's holds: the segment of each vertex and the ticks `[t0, t1)` it is held.
#[derive(Debug, Clone, PartialEq)]
pub struct Holds {
    pub segs: Vec<u32>,
    pub spans: Vec<(u32, u32)>,
}

impl Schedule {
    /// The dependencies of `holds` (per agent; `None` for an agent not planned) from the
    /// reservations in `table`, owners below `holds.len()` being agents.
    pub fn build(table: &Table, holds: &[Option<Holds>]) -> Self {
        let agents = holds.len() as u32;
        let leave = holds
            .iter()
            .enumerate()
            .map(|(j, h)| {
                let Some(h) = h else {
                    return Vec::new();
                };
                let mut leave = vec![Vec::new(); h.segs.len()];
                for (i, (&seg, &(t0, _))) in h.segs.iter().zip(&h.spans).enumerate().skip(1) {
                    for r in table.on(seg) {
                        if r.owner == j as u32 || r.owner >= agents {
                            continue;
                        }
                        // Held before this hold begins (or, were the plan ever to overlap,
                        // begun before: a wait rather than a meeting).
                        if r.t1 <= t0 || r.t0 < t0 {
                            let after = After {
                                agent: r.owner,
                                vertex: r.step,
                            };
                            if !leave[i - 1].contains(&after) {
                                leave[i - 1].push(after);
                            }
                        }
                    }
                }
                leave
            })
            .collect();
        Self { leave }
    }

    /// The first vertex from `from` on that agent `a` may not leave yet given every agent's
    /// progress `left`, and the dependency it waits for (`None`: it may go to its goal).
    pub fn hold_at(&self, a: usize, from: usize, left: &[i32]) -> Option<(usize, After)> {
        let l = self.leave.get(a)?;
        for (i, deps) in l.iter().enumerate().skip(from) {
            if i + 1 == l.len() {
                return None;
            }
            if let Some(d) = deps
                .iter()
                .find(|d| left.get(d.agent as usize).is_none_or(|&x| x < d.vertex))
            {
                return Some((i, *d));
            }
        }
        None
    }
}
