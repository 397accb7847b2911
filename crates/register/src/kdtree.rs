//! A static 3-D k-d tree (Bentley 1975; Friedman, Bentley & Finkel 1977): median splits on the
//! widest axis, leaf buckets, nearest-neighbour, k-nearest and radius queries with pruning.

use glam::DVec3;

const LEAF: usize = 12;

#[derive(Clone, Copy, Debug)]
enum Node {
    Leaf { start: u32, end: u32 },
    Split { dim: u8, val: f64, left: u32, right: u32 },
}

/// A k-d tree over a fixed set of points; queries return indices into that set.
#[derive(Clone, Debug)]
pub struct KdTree {
    pts: Vec<DVec3>,
    /// The points in leaf order (`sorted[k] = pts[idx[k]]`), read by the queries.
    sorted: Vec<DVec3>,
    /// Point indices, permuted so every leaf is a contiguous range.
    idx: Vec<u32>,
    nodes: Vec<Node>,
    /// Bounds of the points (min, max).
    bounds: (DVec3, DVec3),
}

impl KdTree {
    /// Builds the tree (O(n log n)).
    pub fn new(points: &[DVec3]) -> Self {
        let mut tree = Self {
            pts: points.to_vec(),
            sorted: Vec::new(),
            idx: (0..points.len() as u32).collect(),
            nodes: Vec::new(),
            bounds: points
                .iter()
                .fold((DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)), |(lo, hi), &p| {
                    (lo.min(p), hi.max(p))
                }),
        };
        if !points.is_empty() {
            tree.nodes = build(&tree.pts, &mut tree.idx, 0);
        }
        tree.sorted = tree.idx.iter().map(|&i| tree.pts[i as usize]).collect();
        tree
    }

    /// The number of points.
    pub fn len(&self) -> usize {
        self.pts.len()
    }

    /// True when the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }

    /// The points, in their original order.
    pub fn points(&self) -> &[DVec3] {
        &self.pts
    }

    /// The nearest point within `sqrt(max_d2)` of `q`: its index and squared distance.
    pub fn nearest(&self, q: DVec3, max_d2: f64) -> Option<(u32, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = (u32::MAX, max_d2);
        self.nearest_root(q, &mut best);
        (best.0 != u32::MAX).then_some(best)
    }

    /// The search from the root, its cell the points' bounds: per axis the offset of `q` from
    /// the cell, their squared sum a lower bound of the distance of every point in the cell
    /// (Arya & Mount 1993's incremental distance), so that cells farther than the best so far
    /// are skipped whole, not only those beyond one splitting plane.
    fn nearest_root(&self, q: DVec3, best: &mut (u32, f64)) {
        let (lo, hi) = self.bounds;
        let off = (lo - q).max(DVec3::ZERO) - (q - hi).max(DVec3::ZERO);
        let rd = off.length_squared();
        if rd <= best.1 * (1.0 + 1e-12) {
            self.nearest_in(0, q, rd, &mut off.to_array(), best);
        }
    }

    /// [`nearest`](Self::nearest) with a guess: `hint`, a point index (`u32::MAX` for none),
    /// bounds the search by its own distance when that is within the limit, which prunes most
    /// of the tree when the guess is good (ICP's match of the previous iteration). The answer
    /// is the same as without the guess (the nearest, the lowest index among equals).
    pub fn nearest_from(&self, q: DVec3, max_d2: f64, hint: u32) -> Option<(u32, f64)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = (u32::MAX, max_d2);
        if let Some(h) = self.pts.get(hint as usize) {
            let d2 = (*h - q).length_squared();
            if d2 <= max_d2 {
                best = (hint, d2);
            }
        }
        self.nearest_root(q, &mut best);
        (best.0 != u32::MAX).then_some(best)
    }

    /// The nearest point of `node`'s cell, `rd` the squared distance of `q` from the cell and
    /// `off` its offsets per axis.
    fn nearest_in(&self, node: u32, q: DVec3, rd: f64, off: &mut [f64; 3], best: &mut (u32, f64)) {
        match self.nodes[node as usize] {
            Node::Leaf { start, end } => {
                for k in start as usize..end as usize {
                    let d2 = (self.sorted[k] - q).length_squared();
                    if d2 < best.1 || (d2 == best.1 && self.idx[k] < best.0) {
                        *best = (self.idx[k], d2);
                    }
                }
            }
            Node::Split { dim, val, left, right } => {
                let dim = dim as usize;
                let d = q[dim] - val;
                let (near, far) = if d < 0.0 { (left, right) } else { (right, left) };
                self.nearest_in(near, q, rd, off, best);
                // The far cell: its offset along `dim` becomes the distance to the plane.
                let old = off[dim];
                // (A relative slack covers the rounding of the running sum, so no point as
                // near as the best is ever skipped.)
                let far_rd = rd - old * old + d * d;
                if far_rd <= best.1 * (1.0 + 1e-12) {
                    off[dim] = d;
                    self.nearest_in(far, q, far_rd, off, best);
                    off[dim] = old;
                }
            }
        }
    }

    /// Indices of every point within `r` of `q` (appended to `out`, unordered).
    pub fn within(&self, q: DVec3, r: f64, out: &mut Vec<u32>) {
        if !self.nodes.is_empty() {
            self.within_in(0, q, r * r, out);
        }
    }

    fn within_in(&self, node: u32, q: DVec3, r2: f64, out: &mut Vec<u32>) {
        match self.nodes[node as usize] {
            Node::Leaf { start, end } => {
                for k in start as usize..end as usize {
                    if (self.sorted[k] - q).length_squared() <= r2 {
                        out.push(self.idx[k]);
                    }
                }
            }
            Node::Split { dim, val, left, right } => {
                let d = q[dim as usize] - val;
                let (near, far) = if d < 0.0 { (left, right) } else { (right, left) };
                self.within_in(near, q, r2, out);
                if d * d <= r2 {
                    self.within_in(far, q, r2, out);
                }
            }
        }
    }

    /// The `k` nearest points of `q`, nearest first, as (squared distance, index); `out` is
    /// cleared first.
    pub fn knn(&self, q: DVec3, k: usize, out: &mut Vec<(f64, u32)>) {
        out.clear();
        if !self.nodes.is_empty() && k > 0 {
            self.knn_in(0, q, k, out);
        }
    }

    fn knn_in(&self, node: u32, q: DVec3, k: usize, out: &mut Vec<(f64, u32)>) {
        match self.nodes[node as usize] {
            Node::Leaf { start, end } => {
                for m in start as usize..end as usize {
                    let (i, d2) = (self.idx[m], (self.sorted[m] - q).length_squared());
                    if out.len() < k || d2 < out[out.len() - 1].0 {
                        let pos = out.partition_point(|e| e.0 < d2 || (e.0 == d2 && e.1 < i));
                        out.insert(pos, (d2, i));
                        out.truncate(k);
                    }
                }
            }
            Node::Split { dim, val, left, right } => {
                let d = q[dim as usize] - val;
                let (near, far) = if d < 0.0 { (left, right) } else { (right, left) };
                self.knn_in(near, q, k, out);
                if out.len() < k || d * d <= out[out.len() - 1].0 {
                    self.knn_in(far, q, k, out);
                }
            }
        }
    }
}

/// Points above which the two halves of a cell are built in parallel.
const PARALLEL_BUILD: usize = 16_384;

/// The nodes of the subtree over `idx` (whose first entry is at `offset` in the whole
/// permutation), in depth-first order, root first: a median split on the cell's widest axis.
/// Large cells build their halves in parallel; the tree is the same at any thread count.
fn build(pts: &[DVec3], idx: &mut [u32], offset: usize) -> Vec<Node> {
    let mut nodes = Vec::new();
    build_into(pts, idx, offset, &mut nodes);
    nodes
}

/// [`build`], appending to `nodes` (ids are positions in `nodes`).
fn build_into(pts: &[DVec3], idx: &mut [u32], offset: usize, nodes: &mut Vec<Node>) {
    let n = idx.len();
    if n <= LEAF {
        nodes.push(Node::Leaf { start: offset as u32, end: (offset + n) as u32 });
        return;
    }
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    for &i in idx.iter() {
        lo = lo.min(pts[i as usize]);
        hi = hi.max(pts[i as usize]);
    }
    let ext = hi - lo;
    let dim = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    let mid = n / 2;
    idx.select_nth_unstable_by(mid, |&a, &b| pts[a as usize][dim].total_cmp(&pts[b as usize][dim]));
    let val = pts[idx[mid] as usize][dim];
    let id = nodes.len();
    nodes.push(Node::Leaf { start: 0, end: 0 });
    let (li, ri) = idx.split_at_mut(mid);
    let (left, right) = if n > PARALLEL_BUILD {
        let (a, b) = rayon::join(|| build(pts, li, offset), || build(pts, ri, offset + mid));
        // Append both subtrees, their child ids shifted to their new positions.
        let base_l = nodes.len() as u32;
        let base_r = base_l + a.len() as u32;
        for (sub, base) in [(a, base_l), (b, base_r)] {
            nodes.extend(sub.into_iter().map(|nd| match nd {
                Node::Split { dim, val, left, right } => {
                    Node::Split { dim, val, left: left + base, right: right + base }
                }
                leaf => leaf,
            }));
        }
        (base_l, base_r)
    } else {
        let l = nodes.len() as u32;
        build_into(pts, li, offset, nodes);
        let r = nodes.len() as u32;
        build_into(pts, ri, offset + mid, nodes);
        (l, r)
    };
    nodes[id] = Node::Split { dim: dim as u8, val, left, right };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn the_tree_does_not_depend_on_the_thread_count() {
        let mut rng = Rng::new(3);
        let pts: Vec<DVec3> = (0..40_000).map(|_| DVec3::new(rng.f64(), rng.f64(), rng.f64())).collect();
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let a = one.install(|| KdTree::new(&pts));
        let b = KdTree::new(&pts);
        assert_eq!(a.idx, b.idx);
        assert_eq!(format!("{:?}", a.nodes), format!("{:?}", b.nodes));
    }

    #[test]
    fn queries_match_brute_force() {
        let mut rng = Rng::new(7);
        let pts: Vec<DVec3> = (0..3000).map(|_| DVec3::new(rng.f64(), rng.f64(), rng.f64() * 0.1)).collect();
        let tree = KdTree::new(&pts);
        for _ in 0..200 {
            let q = DVec3::new(rng.f64(), rng.f64(), rng.f64() * 0.1);
            let brute =
                (0..pts.len()).min_by(|&a, &b| (pts[a] - q).length().total_cmp(&(pts[b] - q).length()));
            assert_eq!(tree.nearest(q, f64::INFINITY).map(|b| b.0 as usize), brute);
            for hint in [0u32, 17, 2999, u32::MAX] {
                assert_eq!(tree.nearest_from(q, 0.01, hint), tree.nearest(q, 0.01));
            }
            let mut w = Vec::new();
            tree.within(q, 0.05, &mut w);
            let n = pts.iter().filter(|p| (**p - q).length() <= 0.05).count();
            assert_eq!(w.len(), n);
            let mut k = Vec::new();
            tree.knn(q, 8, &mut k);
            let mut d: Vec<f64> = pts.iter().map(|p| (*p - q).length_squared()).collect();
            d.sort_by(f64::total_cmp);
            for (j, e) in k.iter().enumerate() {
                assert_eq!(e.0, d[j]);
            }
        }
    }
}
