//! Marching cubes (Lorensen & Cline 1987) on a list of cells of a regular grid, with the
//! per-case triangulation built once from the cube's faces instead of a typed-in table: on
//! each face the sign changes pair into segments (an ambiguous face, two diagonal corners
//! inside, keeps its inside corners apart, a rule that depends on the face alone, so two
//! cells sharing the face agree and the surface has no holes), the segments are oriented
//! with the inside on a fixed side and chained into loops, and each loop is fanned into
//! triangles whose normals point outward. A vertex sits on the zero of the field along its
//! edge (linear interpolation refined by regula falsi on the field itself).

use std::sync::OnceLock;

use inlay_core::glam::DVec3;
use rayon::prelude::*;

use crate::mesh::HullMesh;

/// Corner `c` of the unit cube (bits x, y, z).
fn corner(c: usize) -> DVec3 {
    DVec3::new((c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64)
}

/// The cube's 12 edges: `axis·4 + k`, from the corner with `axis` bit 0 (the other two bits
/// given by k) along `axis`.
fn edge_corners(e: usize) -> (usize, usize) {
    let axis = e / 4;
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let c0 = ((e & 1) << u) | (((e >> 1) & 1) << v);
    (c0, c0 | (1 << axis))
}

/// The edge joining corners `a` and `b` (which differ in one bit).
fn edge_between(a: usize, b: usize) -> usize {
    let diff = a ^ b;
    let axis = diff.trailing_zeros() as usize;
    let lo = a.min(b);
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    axis * 4 + ((lo >> u) & 1) + 2 * ((lo >> v) & 1)
}

fn edge_mid(e: usize) -> DVec3 {
    let (a, b) = edge_corners(e);
    (corner(a) + corner(b)) * 0.5
}

/// Loops of edges for one case (bit c set = corner c inside), outward-oriented.
fn case_loops(case: usize) -> Vec<Vec<u8>> {
    let inside = |c: usize| case >> c & 1 == 1;
    let mut next = [usize::MAX; 12];
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in 0..2 {
            let base = side << axis;
            let cs = [base, base | 1 << u, base | 1 << u | 1 << v, base | 1 << v];
            let n = if side == 1 { 1.0 } else { -1.0 } * corner(1 << axis);
            let ins: Vec<bool> = cs.iter().map(|&c| inside(c)).collect();
            let count = ins.iter().filter(|&&b| b).count();
            // Segments as (edge, edge, reference corner, reference is inside).
            let mut segs: Vec<(usize, usize, usize, bool)> = Vec::new();
            let e = |i: usize| edge_between(cs[i % 4], cs[(i + 1) % 4]);
            match count {
                1 | 3 => {
                    let odd = (0..4).find(|&i| ins[i] == (count == 1)).expect("one odd corner");
                    segs.push((e(odd + 3), e(odd), cs[odd], count == 1));
                }
                2 if ins[0] == ins[2] => {
                    // Ambiguous: the inside corners are kept apart.
                    for i in (0..4).filter(|&i| ins[i]) {
                        segs.push((e(i + 3), e(i), cs[i], true));
                    }
                }
                2 => {
                    let a = (0..4).find(|&i| ins[i] && !ins[(i + 3) % 4]).expect("first inside corner");
                    // Inside corners a and a+1: the crossings are on edges (a−1, a) and (a+1, a+2).
                    segs.push((e(a + 3), e(a + 1), cs[a], true));
                }
                _ => {}
            }
            for (p, q, r, r_in) in segs {
                let (pm, qm) = (edge_mid(p), edge_mid(q));
                let s = n.dot((qm - pm).cross(corner(r) - pm));
                let (from, to) = if (s < 0.0) == r_in { (p, q) } else { (q, p) };
                next[from] = to;
            }
        }
    }
    let mut loops = Vec::new();
    let mut used = [false; 12];
    for start in 0..12 {
        if next[start] == usize::MAX || used[start] {
            continue;
        }
        let mut l = Vec::new();
        let mut e = start;
        while !used[e] {
            used[e] = true;
            l.push(e as u8);
            e = next[e];
        }
        loops.push(l);
    }
    loops
}

/// Whether two cube edges lie on a common face.
fn share_face(a: usize, b: usize) -> bool {
    let (a0, a1) = edge_corners(a);
    let (b0, b1) = edge_corners(b);
    (0..3).any(|axis| {
        let bit = |c: usize| c >> axis & 1;
        let s = bit(a0);
        bit(a1) == s && bit(b0) == s && bit(b1) == s
    })
}

/// A loop ready to triangulate: rotated so that its fan's diagonals never join two vertices
/// of one face (a neighbour's fan could use the same diagonal: the surface would pinch), or,
/// when no rotation avoids that, fanned around a vertex added at its centre.
#[derive(Clone, Debug)]
struct Loop {
    edges: Vec<u8>,
    centre: bool,
}

fn fan_ready(l: &[u8]) -> Loop {
    let n = l.len();
    for start in 0..n {
        let r: Vec<u8> = (0..n).map(|i| l[(start + i) % n]).collect();
        if (2..n - 1).all(|i| !share_face(r[0] as usize, r[i] as usize)) {
            return Loop { edges: r, centre: false };
        }
    }
    Loop { edges: l.to_vec(), centre: true }
}

/// The 256 cases' loops.
fn table() -> &'static [Vec<Loop>] {
    static T: OnceLock<Vec<Vec<Loop>>> = OnceLock::new();
    T.get_or_init(|| (0..256).map(|c| case_loops(c).iter().map(|l| fan_ready(l)).collect()).collect())
}

/// A loop fanned around a centre vertex: the centre's key, then the loop's edge keys.
type CentreLoop = (u64, Vec<u64>);

/// Keys at or above this name a loop's centre vertex, not an edge's.
const CENTRE_KEYS: u64 = 1 << 62;

/// A regular grid of cubic cells: vertex (i, j, k) at `origin + h·(i, j, k)`, `cells` cells a side.
#[derive(Clone, Copy, Debug)]
pub struct Grid {
    /// World position of vertex (0, 0, 0).
    pub origin: DVec3,
    /// Cell side (m).
    pub h: f64,
    /// Cells along x, y, z.
    pub cells: [usize; 3],
}

impl Grid {
    /// A vertex's key (its index in the vertex array).
    fn key(&self, i: usize, j: usize, k: usize) -> u64 {
        let (nx, ny) = (self.cells[0] as u64 + 1, self.cells[1] as u64 + 1);
        i as u64 + nx * (j as u64 + ny * k as u64)
    }

    fn unkey(&self, key: u64) -> [usize; 3] {
        let (nx, ny) = (self.cells[0] as u64 + 1, self.cells[1] as u64 + 1);
        [(key % nx) as usize, (key / nx % ny) as usize, (key / (nx * ny)) as usize]
    }

    /// The world position of vertex (i, j, k).
    pub fn vertex(&self, v: [usize; 3]) -> DVec3 {
        self.origin + self.h * DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
    }
}

/// Marching cubes over `cells` (lowest-vertex indices) of `grid` on `field` (inside where
/// positive). Cells not listed must not hold the surface. The output is the same at any
/// thread count.
pub fn march(grid: &Grid, cells: &[[usize; 3]], field: &(dyn Fn(DVec3) -> f64 + Sync)) -> HullMesh {
    let tab = table();
    let corner_key =
        |c: &[usize; 3], n: usize| grid.key(c[0] + (n & 1), c[1] + (n >> 1 & 1), c[2] + (n >> 2 & 1));
    // 1. The field at every corner of every cell, once.
    let mut keys: Vec<u64> =
        cells.par_iter().flat_map_iter(|c| (0..8).map(move |n| corner_key(c, n))).collect();
    keys.par_sort_unstable();
    keys.dedup();
    let values: Vec<f64> = keys.par_iter().map(|&k| field(grid.vertex(grid.unkey(k)))).collect();
    let value = |k: u64| values[keys.binary_search(&k).expect("corner evaluated")];
    // 2. Triangles as global edge keys (vertex key · 3 + axis), and the loops that need a
    // centre vertex (its key, then the loop's edge keys).
    let (tris, centres): (Vec<Vec<[u64; 3]>>, Vec<Vec<CentreLoop>>) = cells
        .par_iter()
        .map(|c| {
            let f: [f64; 8] = std::array::from_fn(|n| value(corner_key(c, n)));
            let case = (0..8).fold(0usize, |acc, n| acc | ((f[n] > 0.0) as usize) << n);
            let ek = |e: u8| {
                let (a, _) = edge_corners(e as usize);
                corner_key(c, a) * 3 + (e as u64 / 4)
            };
            let mut out = Vec::new();
            let mut centres = Vec::new();
            for (li, l) in tab[case].iter().enumerate() {
                let keys: Vec<u64> = l.edges.iter().map(|&e| ek(e)).collect();
                if l.centre {
                    let ck = CENTRE_KEYS + corner_key(c, 0) * 8 + li as u64;
                    for i in 0..keys.len() {
                        out.push([ck, keys[i], keys[(i + 1) % keys.len()]]);
                    }
                    centres.push((ck, keys));
                } else {
                    for i in 1..keys.len() - 1 {
                        out.push([keys[0], keys[i], keys[i + 1]]);
                    }
                }
            }
            (out, centres)
        })
        .unzip();
    let tris: Vec<[u64; 3]> = tris.into_iter().flatten().collect();
    let centres: Vec<CentreLoop> = centres.into_iter().flatten().collect();
    // 3. One vertex per crossed edge, on the field's zero.
    let mut edges: Vec<u64> = tris.iter().flatten().copied().filter(|&k| k < CENTRE_KEYS).collect();
    edges.par_sort_unstable();
    edges.dedup();
    let positions: Vec<[f64; 3]> = edges
        .par_iter()
        .map(|&ek| {
            let (vk, axis) = (ek / 3, (ek % 3) as usize);
            let v0 = grid.unkey(vk);
            let mut v1 = v0;
            v1[axis] += 1;
            let (p0, p1) = (grid.vertex(v0), grid.vertex(v1));
            let (f0, f1) = (value(vk), value(grid.key(v1[0], v1[1], v1[2])));
            crossing(p0, p1, f0, f1, field).to_array()
        })
        .collect();
    // Centre vertices (rare) at the mean of their loop's, after the edges'.
    let mut positions = positions;
    let edge_index = |k: u64| edges.binary_search(&k).expect("edge has a vertex");
    let mut centre_keys: Vec<u64> = Vec::with_capacity(centres.len());
    for (ck, keys) in &centres {
        let mean = keys.iter().map(|&k| DVec3::from_array(positions[edge_index(k)])).sum::<DVec3>()
            / keys.len() as f64;
        positions.push(mean.to_array());
        centre_keys.push(*ck);
    }
    let index = |k: u64| {
        if k >= CENTRE_KEYS {
            (edges.len() + centre_keys.iter().position(|&c| c == k).expect("centre listed")) as u32
        } else {
            edge_index(k) as u32
        }
    };
    let triangles: Vec<[u32; 3]> =
        tris.iter().map(|t| t.map(index)).filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2]).collect();
    HullMesh::new(positions, triangles)
}

/// The zero of `field` between `p0` (value `f0`) and `p1` (`f1`, of the other sign): linear
/// interpolation, then regula falsi (Illinois variant) on the field, a few steps.
fn crossing(p0: DVec3, p1: DVec3, f0: f64, f1: f64, field: &(dyn Fn(DVec3) -> f64 + Sync)) -> DVec3 {
    let interp = |a: f64, b: f64, fa: f64, fb: f64| {
        let t = a - fa * (b - a) / (fb - fa);
        if t.is_finite() {
            t.clamp(a.min(b), a.max(b))
        } else {
            0.5 * (a + b)
        }
    };
    let (mut a, mut b, mut fa, mut fb) = (0.0f64, 1.0f64, f0, f1);
    let mut side = 0;
    for _ in 0..2 {
        let t = interp(a, b, fa, fb);
        let ft = field(p0 + (p1 - p0) * t);
        if ft == 0.0 {
            return p0 + (p1 - p0) * t;
        }
        if (ft > 0.0) == (fa > 0.0) {
            a = t;
            fa = ft;
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        } else {
            b = t;
            fb = ft;
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        }
    }
    p0 + (p1 - p0) * interp(a, b, fa, fb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_closes_into_loops_of_three_or_more() {
        for (case, loops) in table().iter().enumerate() {
            let crossed = (0..12)
                .filter(|&e| {
                    let (a, b) = edge_corners(e);
                    (case >> a & 1) != (case >> b & 1)
                })
                .count();
            let used: usize = loops.iter().map(|l| l.edges.len()).sum();
            assert_eq!(used, crossed, "case {case}");
            assert!(loops.iter().all(|l| l.edges.len() >= 3), "case {case}: {loops:?}");
        }
    }

    #[test]
    fn a_sphere_field_gives_a_closed_outward_mesh_of_the_right_volume() {
        let r = 0.7;
        let n = 24;
        let grid = Grid { origin: DVec3::splat(-1.0), h: 2.0 / n as f64, cells: [n; 3] };
        let cells: Vec<[usize; 3]> = (0..n * n * n).map(|i| [i % n, i / n % n, i / (n * n)]).collect();
        let f = |p: DVec3| r - p.length();
        let m = march(&grid, &cells, &f);
        assert!(m.is_closed(), "open mesh");
        let v = m.volume();
        let exact = 4.0 / 3.0 * std::f64::consts::PI * r * r * r;
        assert!((v - exact).abs() / exact < 0.01, "{v} vs {exact}");
        // Normals point away from the centre.
        for (p, nrm) in m.positions.iter().zip(&m.normals) {
            assert!(DVec3::from_array(*p).dot(DVec3::from_array(*nrm)) > 0.0);
        }
    }
}
