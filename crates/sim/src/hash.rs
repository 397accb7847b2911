//! A dense spatial hash for particle neighbourhoods (counting sort of particles into hashed
//! cells; Teschner et al., "Optimized spatial hashing for collision detection of deformable
//! objects", VMV 2003, with their three large primes).

use glam::DVec3;

/// Hash buckets per particle, at least (fewer collisions between distinct cells).
const BUCKETS_PER_PARTICLE: usize = 2;

/// Particles bucketed by the hashed integer cell they fall in; cells have side `2 · radius`
/// so that a ball of the query radius touches at most 2 × 2 × 2 of them.
#[derive(Clone, Debug, Default)]
pub struct SpatialHash {
    cell: f64,
    /// Bucket count − 1 (the count is a power of two).
    mask: usize,
    start: Vec<u32>,
    entries: Vec<u32>,
    cells: Vec<[i64; 3]>,
}

impl SpatialHash {
    /// An empty hash for neighbour queries within `radius` (metres, > 0).
    pub fn new(radius: f64) -> Self {
        Self { cell: 2.0 * radius, ..Self::default() }
    }

    fn cell_of(&self, p: DVec3) -> [i64; 3] {
        let c = (p / self.cell).floor();
        [c.x as i64, c.y as i64, c.z as i64]
    }

    fn bucket(&self, c: [i64; 3]) -> usize {
        let h = (c[0].wrapping_mul(73_856_093))
            ^ (c[1].wrapping_mul(19_349_663))
            ^ (c[2].wrapping_mul(83_492_791));
        (h as usize) & self.mask
    }

    /// Rebuilds the buckets for `points`.
    pub fn build(&mut self, points: &[DVec3]) {
        let buckets = (points.len() * BUCKETS_PER_PARTICLE).max(2).next_power_of_two();
        self.mask = buckets - 1;
        let mut cells = std::mem::take(&mut self.cells);
        cells.clear();
        cells.extend(points.iter().map(|p| self.cell_of(*p)));
        self.cells = cells;
        self.start.clear();
        self.start.resize(buckets + 1, 0);
        for c in &self.cells {
            let b = self.bucket(*c);
            self.start[b] += 1;
        }
        // Inclusive prefix sums: start[b] is the end of bucket b; the fill below decrements
        // it to the bucket's first entry, so bucket b is start[b]..start[b + 1].
        let mut sum = 0u32;
        for s in self.start.iter_mut() {
            sum += *s;
            *s = sum;
        }
        self.entries.clear();
        self.entries.resize(points.len(), 0);
        for (i, c) in self.cells.iter().enumerate() {
            let b = self.bucket(*c);
            self.start[b] -= 1;
            self.entries[self.start[b] as usize] = i as u32;
        }
    }

    /// Calls `f(j)` once for every particle in the 2 × 2 × 2 cells that the ball of the
    /// query radius around `p` can touch (the cell of `p` and, per axis, the neighbour on the side
    /// of `p`'s nearer face). The caller checks the actual distance.
    pub fn for_each_near(&self, p: DVec3, mut f: impl FnMut(u32)) {
        if self.start.len() < 2 {
            return;
        }
        let c = self.cell_of(p);
        let frac = p / self.cell - DVec3::new(c[0] as f64, c[1] as f64, c[2] as f64);
        let side = |x: f64| if x < 0.5 { -1 } else { 1 };
        let (sx, sy, sz) = (side(frac.x), side(frac.y), side(frac.z));
        for dz in [0, sz] {
            for dy in [0, sy] {
                for dx in [0, sx] {
                    let cell = [c[0] + dx, c[1] + dy, c[2] + dz];
                    let b = self.bucket(cell);
                    for &j in &self.entries[self.start[b] as usize..self.start[b + 1] as usize] {
                        // Distinct cells may share a bucket: keep only this cell's particles.
                        if self.cells[j as usize] == cell {
                            f(j);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_every_neighbour_within_a_cell() {
        let mut rng = inlay_core::rng::Pcg32::new(9, 2);
        let pts: Vec<DVec3> =
            (0..500).map(|_| DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64())).collect();
        let h = 0.1;
        let mut hash = SpatialHash::new(h);
        hash.build(&pts);
        for (i, p) in pts.iter().enumerate() {
            let mut found = Vec::new();
            hash.for_each_near(*p, |j| {
                if (pts[j as usize] - *p).length() < h {
                    found.push(j)
                }
            });
            found.sort_unstable();
            let brute: Vec<u32> =
                (0..pts.len() as u32).filter(|&j| (pts[j as usize] - *p).length() < h).collect();
            assert_eq!(found, brute, "particle {i}");
        }
    }
}
