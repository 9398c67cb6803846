//! The hexagonal lattice modules dock on (MATH.md §5): pointy-top hexagons in axial
//! coordinates (q, r); the centre of cell (q, r) is at x = d (q + r/2), y = 1.5 a r with
//! d = √3 a, and the six neighbours are at distance d.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::collections::{HashSet, VecDeque};

/// An axial lattice cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Axial q.
    pub q: i32,
    /// Axial r.
    pub r: i32,
}

/// The six axial neighbour offsets.
pub const NEIGHBOUR_OFFSETS: [(i32, i32); 6] = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, -1), (-1, 1)];

impl Cell {
    /// A cell from axial coordinates.
    pub const fn new(q: i32, r: i32) -> Self {
        Self { q, r }
    }
    /// Centre of this cell in the lattice frame [m] (z = 0), for hexagon side `side_m`.
    pub fn centre_m(self, side_m: f64) -> Vector3<f64> {
        let d = 3f64.sqrt() * side_m;
        Vector3::new(d * (self.q as f64 + self.r as f64 / 2.0), 1.5 * side_m * self.r as f64, 0.0)
    }
    /// The six edge-adjacent cells.
    pub fn neighbours(self) -> impl Iterator<Item = Cell> {
        NEIGHBOUR_OFFSETS.into_iter().map(move |(dq, dr)| Cell::new(self.q + dq, self.r + dr))
    }
    /// True when the two cells share an edge.
    pub fn is_adjacent(self, other: Cell) -> bool {
        self.neighbours().any(|n| n == other)
    }
    /// Hex distance in cells.
    pub fn distance(self, other: Cell) -> i32 {
        let dq = self.q - other.q;
        let dr = self.r - other.r;
        (dq.abs() + dr.abs() + (dq + dr).abs()) / 2
    }
}

impl std::fmt::Display for Cell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "({}, {})", self.q, self.r)
    }
}

/// Cells not reachable from the first cell through edge adjacency (empty when connected).
pub fn disconnected_cells(cells: &[Cell]) -> Vec<Cell> {
    let Some(&first) = cells.first() else {
        return Vec::new();
    };
    let all: HashSet<Cell> = cells.iter().copied().collect();
    let mut seen = HashSet::from([first]);
    let mut queue = VecDeque::from([first]);
    while let Some(c) = queue.pop_front() {
        for n in c.neighbours() {
            if all.contains(&n) && seen.insert(n) {
                queue.push_back(n);
            }
        }
    }
    cells.iter().copied().filter(|c| !seen.contains(c)).collect()
}

/// The first `n` cells of the hexagonal spiral around (0, 0): a compact blob, ring by ring.
pub fn hex_blob(n: usize) -> Vec<Cell> {
    let mut cells = vec![Cell::new(0, 0)];
    let mut radius = 1;
    while cells.len() < n {
        for q in -radius..=radius {
            for r in -radius..=radius {
                let c = Cell::new(q, r);
                if c.distance(Cell::new(0, 0)) == radius && cells.len() < n {
                    cells.push(c);
                }
            }
        }
        radius += 1;
    }
    cells.truncate(n);
    cells
}

/// Index (into `cells`) of the most central cell: the one minimising the sum of squared
/// centre distances to all others (ARCHITECTURE.md §3). Ties go to the lowest `ids` entry.
pub fn most_central<I: Copy + Ord>(cells: &[Cell], ids: &[I]) -> Option<usize> {
    let centres: Vec<Vector3<f64>> = cells.iter().map(|c| c.centre_m(1.0)).collect();
    let cost = |i: usize| centres.iter().map(|c| (c - centres[i]).norm_squared()).sum::<f64>();
    (0..cells.len()).min_by(|&a, &b| {
        let (ca, cb) = (cost(a), cost(b));
        // Costs are sums of squares of lattice vectors: equal costs are equal to round-off.
        if (ca - cb).abs() <= 1e-9 * (1.0 + ca.abs()) { ids[a].cmp(&ids[b]) } else { ca.total_cmp(&cb) }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_are_one_side_distance_apart() {
        let a = 0.2;
        let o = Cell::new(0, 0);
        for n in o.neighbours() {
            let d = (n.centre_m(a) - o.centre_m(a)).norm();
            assert!(approx::abs_diff_eq!(d, 3f64.sqrt() * a, epsilon = 1e-12), "{n}: {d}");
            assert_eq!(o.distance(n), 1);
        }
    }

    #[test]
    fn an_island_is_reported_disconnected() {
        let cells = [Cell::new(0, 0), Cell::new(1, 0), Cell::new(3, 0)];
        assert_eq!(disconnected_cells(&cells), vec![Cell::new(3, 0)]);
    }
}
