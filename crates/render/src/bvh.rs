//! A bounding volume hierarchy over triangles: binned SAH build (Wald 2007, "On fast
//! Construction of SAH-based Bounding Volume Hierarchies") of a binary tree, collapsed into a
//! 4-wide tree whose nodes hold their children's boxes side by side, so that one SIMD slab
//! test checks all four (Dammertz et al. 2008, "Shallow Bounding Volume Hierarchies for Fast
//! SIMD Ray Tracing of Incoherent Rays"); near-to-far stack traversal, Möller–Trumbore
//! intersection (1997).

use glam::{Vec3, Vec3A, Vec4};

use crate::math::Ray;

/// Number of SAH bins per axis.
const SAH_BINS: usize = 16;
/// Leaves never hold more triangles than this.
const MAX_LEAF: usize = 8;
/// Subtrees of at least this many triangles have their halves built in parallel.
const PARALLEL_BUILD: usize = 1 << 15;
/// Cost of a node traversal relative to one triangle test.
const TRAVERSAL_COST: f32 = 1.0;
/// Traversal stack depth (three entries per level of the 4-wide tree at most; the binary
/// build stops splitting long before 40 levels).
const STACK_SIZE: usize = 64;

/// An axis-aligned box.
#[derive(Clone, Copy, Debug)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Aabb::EMPTY
    }
}

impl Aabb {
    /// The empty box.
    pub const EMPTY: Aabb = Aabb { min: Vec3::splat(f32::INFINITY), max: Vec3::splat(f32::NEG_INFINITY) };

    /// Grows to include `p`.
    #[inline]
    pub fn grow(&mut self, p: Vec3) {
        self.min = self.min.min(p);
        self.max = self.max.max(p);
    }

    /// Grows to include `b`.
    #[inline]
    pub fn union(&mut self, b: &Aabb) {
        self.min = self.min.min(b.min);
        self.max = self.max.max(b.max);
    }

    /// True when `ray` meets the box before `t_max` (slab test; NaN-safe for axis-parallel
    /// rays through the slab planes only in the conservative direction).
    #[inline]
    pub fn hit(&self, ray: &Ray, t_max: f32) -> bool {
        let inv = ray.d.recip();
        let t0 = (self.min - ray.o) * inv;
        let t1 = (self.max - ray.o) * inv;
        let near = t0.min(t1).max_element().max(0.0);
        let far = t0.max(t1).min_element().min(t_max);
        !(near > far)
    }

    /// Half the surface area (enough for SAH ratios).
    #[inline]
    pub fn half_area(&self) -> f32 {
        let d = (self.max - self.min).max(Vec3::ZERO);
        d.x * d.y + d.y * d.z + d.z * d.x
    }
}

/// A node of the binary tree the build makes (and [`Bvh::collapse`] turns 4-wide).
#[derive(Clone, Copy, Debug)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Interior: index of the left child. Leaf: first triangle.
    first: u32,
    /// Leaf: number of triangles; interior: 0, with the right child's index in `right`.
    count: u32,
    right: u32,
}

/// A node of the 4-wide tree: its children's boxes as four lanes per coordinate (empty
/// lanes hold a box at infinity that no ray meets), and per child either a node index
/// (`count` 0) or a range of `count` triangles starting at `child`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node4 {
    min_x: Vec4,
    min_y: Vec4,
    min_z: Vec4,
    max_x: Vec4,
    max_y: Vec4,
    max_z: Vec4,
    child: [u32; 4],
    count: [u32; 4],
}

/// One triangle prepared for intersection: a vertex and two edges.
#[derive(Clone, Copy, Debug)]
pub struct TriAccel {
    p0: Vec3,
    e1: Vec3,
    e2: Vec3,
}

impl TriAccel {
    /// The triangle (a, b, c) in the form the intersection test takes.
    #[inline]
    pub fn new(a: Vec3, b: Vec3, c: Vec3) -> Self {
        Self { p0: a, e1: b - a, e2: c - a }
    }
}

/// A closest hit on a triangle of the BVH.
#[derive(Clone, Copy, Debug)]
pub struct TriHit {
    /// Ray parameter.
    pub t: f32,
    /// Index of the triangle in the build input.
    pub prim: u32,
    /// Barycentric of vertex 1.
    pub b1: f32,
    /// Barycentric of vertex 2.
    pub b2: f32,
}

/// The triangle BVH.
#[derive(Clone, Debug, Default)]
pub struct Bvh {
    /// The 4-wide tree; node 0 is the root.
    wide: Vec<Node4>,
    /// Bounds of everything, and how the root is entered: a node, or (for a tree that is one
    /// leaf) a triangle range.
    bounds: Aabb,
    root_leaf: Option<(u32, u32)>,
    tris: Vec<TriAccel>,
    /// Build-input index of each reordered triangle.
    prim_ids: Vec<u32>,
}

struct BuildPrim {
    bounds: Aabb,
    id: u32,
}

impl BuildPrim {
    /// The centre of its box (what the binning sorts by).
    #[inline(always)]
    fn centroid(&self) -> Vec3 {
        (self.bounds.min + self.bounds.max) * 0.5
    }
}

impl Bvh {
    /// Builds over triangles given by their three vertices.
    pub fn build(triangles: &[[Vec3; 3]]) -> Self {
        let mut prims: Vec<BuildPrim> = triangles
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let mut b = Aabb::EMPTY;
                t.iter().for_each(|&p| b.grow(p));
                BuildPrim { bounds: b, id: i as u32 }
            })
            .collect();
        let mut bvh = Bvh::default();
        if prims.is_empty() {
            return bvh;
        }
        // The binary tree, then its 4-wide collapse; the build records go before the
        // triangles are laid out in tree order (straight into huge-page memory).
        let nodes = Self::build_subtree(&mut prims, 0);
        bvh.prim_ids = prims.iter().map(|p| p.id).collect();
        drop(prims);
        bvh.tris = crate::mem::huge_page_collect(
            bvh.prim_ids.len(),
            bvh.prim_ids.iter().map(|&id| {
                let t = triangles[id as usize];
                TriAccel { p0: t[0], e1: t[1] - t[0], e2: t[2] - t[0] }
            }),
        );
        bvh.collapse(&nodes);
        bvh
    }

    /// Bytes the tree holds: its nodes, triangles and their build-input indices.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of_val(self.wide.as_slice())
            + std::mem::size_of_val(self.tris.as_slice())
            + std::mem::size_of_val(self.prim_ids.as_slice())
    }

    /// Number of nodes of the 4-wide tree.
    pub fn node_count(&self) -> usize {
        self.wide.len()
    }

    /// Bounds of everything.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Turns the binary tree into the 4-wide one: each wide node takes a binary node's two
    /// children and keeps opening the interior child of largest surface area among them until
    /// it has four (or only leaves).
    fn collapse(&mut self, nodes: &[Node]) {
        let root = nodes[0];
        self.bounds = Aabb { min: root.min, max: root.max };
        if root.count > 0 {
            self.root_leaf = Some((root.first, root.count));
            return;
        }
        let mut wide = Vec::with_capacity(nodes.len() / 2 + 1);
        Self::collapse_node(nodes, 0, &mut wide);
        self.wide = crate::mem::huge_page_copy(&wide);
    }

    fn collapse_node(nodes: &[Node], binary: u32, wide: &mut Vec<Node4>) -> u32 {
        let n = &nodes[binary as usize];
        let mut kids: Vec<u32> = vec![n.first, n.right];
        while kids.len() < 4 {
            let open = kids
                .iter()
                .enumerate()
                .filter(|(_, &k)| nodes[k as usize].count == 0)
                .max_by(|a, b| {
                    let area = |k: u32| {
                        let c = &nodes[k as usize];
                        Aabb { min: c.min, max: c.max }.half_area()
                    };
                    area(*a.1).total_cmp(&area(*b.1))
                })
                .map(|(i, _)| i);
            let Some(i) = open else { break };
            let k = kids.swap_remove(i);
            let c = &nodes[k as usize];
            kids.push(c.first);
            kids.push(c.right);
        }
        let index = wide.len() as u32;
        // An empty lane's box lies at +∞ on every axis: both slab distances share one sign.
        let empty = Vec4::splat(f32::INFINITY);
        wide.push(Node4 {
            min_x: empty,
            min_y: empty,
            min_z: empty,
            max_x: empty,
            max_y: empty,
            max_z: empty,
            child: [0; 4],
            count: [0; 4],
        });
        let mut node = wide[index as usize];
        for (lane, &k) in kids.iter().enumerate() {
            let c = nodes[k as usize];
            node.min_x[lane] = c.min.x;
            node.min_y[lane] = c.min.y;
            node.min_z[lane] = c.min.z;
            node.max_x[lane] = c.max.x;
            node.max_y[lane] = c.max.y;
            node.max_z[lane] = c.max.z;
            if c.count > 0 {
                node.child[lane] = c.first;
                node.count[lane] = c.count;
            } else {
                node.child[lane] = Self::collapse_node(nodes, k, wide);
            }
        }
        wide[index as usize] = node;
        index
    }

    /// The binary tree over `prims` (which start at `offset` of the whole list) as its own node
    /// list, root first. Large halves are built on two threads (rayon::join) and joined: the
    /// tree is the one the sequential build makes, at any thread count.
    fn build_subtree(prims: &mut [BuildPrim], offset: usize) -> Vec<Node> {
        if prims.len() < PARALLEL_BUILD {
            let mut nodes = Vec::with_capacity(2 * prims.len());
            Self::build_node(&mut nodes, prims, offset);
            return nodes;
        }
        let (root, mid) = Self::split_node(prims, offset);
        let Some(mid) = mid else { return vec![root] };
        let (left, right) = prims.split_at_mut(mid);
        let (mut nodes, r) =
            rayon::join(|| Self::build_subtree(left, offset), || Self::build_subtree(right, offset + mid));
        // Joined in the left half's list (no third copy of the nodes): root, left, right.
        let shift = |n: &Node, by: u32| {
            if n.count == 0 {
                Node { first: n.first + by, right: n.right + by, ..*n }
            } else {
                *n
            }
        };
        let left_len = nodes.len() as u32;
        nodes.iter_mut().for_each(|n| *n = shift(n, 1));
        nodes.reserve_exact(1 + r.len());
        nodes.insert(0, Node { count: 0, first: 1, right: 1 + left_len, ..root });
        nodes.extend(r.iter().map(|n| shift(n, 1 + left_len)));
        nodes
    }

    fn build_node(nodes: &mut Vec<Node>, prims: &mut [BuildPrim], offset: usize) -> u32 {
        let index = nodes.len() as u32;
        let (node, mid) = Self::split_node(prims, offset);
        nodes.push(node);
        let Some(mid) = mid else { return index };
        let (left, right) = prims.split_at_mut(mid);
        let l = Self::build_node(nodes, left, offset);
        let r = Self::build_node(nodes, right, offset + mid);
        let node = &mut nodes[index as usize];
        node.count = 0;
        node.first = l;
        node.right = r;
        index
    }

    /// The node over `prims` as a leaf, and where the binned SAH splits them (reordered), if
    /// it does.
    fn split_node(prims: &mut [BuildPrim], offset: usize) -> (Node, Option<usize>) {
        // Bounds in SIMD lanes (Vec3A) for the passes over the triangles.
        let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
        let (mut clo, mut chi) = (lo, hi);
        for p in prims.iter() {
            lo = lo.min(p.bounds.min.into());
            hi = hi.max(p.bounds.max.into());
            let c = Vec3A::from(p.centroid());
            clo = clo.min(c);
            chi = chi.max(c);
        }
        let bounds = Aabb { min: lo.into(), max: hi.into() };
        let cbounds = Aabb { min: clo.into(), max: chi.into() };
        let leaf = Node {
            min: bounds.min,
            max: bounds.max,
            first: offset as u32,
            count: prims.len() as u32,
            right: 0,
        };
        if prims.len() <= 2 {
            return (leaf, None);
        }
        // Binned SAH over the centroid bounds on every axis.
        let extent = cbounds.max - cbounds.min;
        let mut best = (f32::INFINITY, 0usize, 0usize);
        // The bins of all three axes in one pass over the triangles.
        let empty = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY), 0usize);
        let mut lane_bins = [[empty; SAH_BINS]; 3];
        let scales = Vec3::select(extent.cmpgt(Vec3::ZERO), SAH_BINS as f32 / extent, Vec3::ZERO);
        for p in prims.iter() {
            let f = (p.centroid() - cbounds.min) * scales;
            let (pl, ph) = (Vec3A::from(p.bounds.min), Vec3A::from(p.bounds.max));
            for (axis, bins) in lane_bins.iter_mut().enumerate() {
                let bin = &mut bins[(f[axis] as usize).min(SAH_BINS - 1)];
                bin.0 = bin.0.min(pl);
                bin.1 = bin.1.max(ph);
                bin.2 += 1;
            }
        }
        let all_bins = lane_bins.map(|bins| bins.map(|(l, h, n)| (Aabb { min: l.into(), max: h.into() }, n)));
        for (axis, bins) in all_bins.iter().enumerate() {
            if extent[axis] <= 0.0 {
                continue;
            }
            let mut right_area = [0.0f32; SAH_BINS];
            let mut right_count = [0usize; SAH_BINS];
            let mut acc = Aabb::EMPTY;
            let mut n = 0;
            for i in (1..SAH_BINS).rev() {
                acc.union(&bins[i].0);
                n += bins[i].1;
                right_area[i] = acc.half_area();
                right_count[i] = n;
            }
            let mut acc = Aabb::EMPTY;
            let mut n = 0;
            for i in 0..SAH_BINS - 1 {
                acc.union(&bins[i].0);
                n += bins[i].1;
                if n == 0 || right_count[i + 1] == 0 {
                    continue;
                }
                let cost = acc.half_area() * n as f32 + right_area[i + 1] * right_count[i + 1] as f32;
                if cost < best.0 {
                    best = (cost, axis, i + 1);
                }
            }
        }
        let leaf_cost = bounds.half_area() * prims.len() as f32;
        let split_cost = TRAVERSAL_COST * bounds.half_area() + best.0;
        let mid = if best.0.is_finite() && (split_cost < leaf_cost || prims.len() > MAX_LEAF) {
            let (axis, split) = (best.1, best.2);
            let scale = SAH_BINS as f32 / extent[axis];
            let mut i = 0;
            let mut j = prims.len();
            while i < j {
                let b =
                    (((prims[i].centroid()[axis] - cbounds.min[axis]) * scale) as usize).min(SAH_BINS - 1);
                if b < split {
                    i += 1;
                } else {
                    j -= 1;
                    prims.swap(i, j);
                }
            }
            i
        } else if prims.len() > MAX_LEAF {
            // Degenerate centroids: split in the middle of the list.
            prims.len() / 2
        } else {
            return (leaf, None);
        };
        (leaf, (mid != 0 && mid != prims.len()).then_some(mid))
    }

    #[inline(always)]
    pub(crate) fn intersect_tri(tri: &TriAccel, ray: &Ray, t_max: f32) -> Option<(f32, f32, f32)> {
        let pvec = ray.d.cross(tri.e2);
        let det = tri.e1.dot(pvec);
        if det.abs() < 1e-12 {
            return None;
        }
        let inv_det = 1.0 / det;
        let tvec = ray.o - tri.p0;
        let b1 = tvec.dot(pvec) * inv_det;
        if !(0.0..=1.0).contains(&b1) {
            return None;
        }
        let qvec = tvec.cross(tri.e1);
        let b2 = ray.d.dot(qvec) * inv_det;
        if b2 < 0.0 || b1 + b2 > 1.0 {
            return None;
        }
        let t = tri.e2.dot(qvec) * inv_det;
        (t > 0.0 && t < t_max).then_some((t, b1, b2))
    }

    /// The closest triangle hit with `t < t_max`.
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<TriHit> {
        self.closest_with(ray, t_max, |i, tm| Self::intersect_tri(&self.tris[i], ray, tm))
    }

    /// The closest hit with `t < t_max` of primitives tested by `test` (called with the build
    /// index of a primitive and the current `t_max`; returns `(t, b1, b2)`), over this BVH's
    /// boxes: for primitives whose shape depends on the ray (deforming triangles).
    pub(crate) fn intersect_prims(
        &self,
        ray: &Ray,
        t_max: f32,
        test: impl Fn(u32, f32) -> Option<(f32, f32, f32)>,
    ) -> Option<TriHit> {
        self.closest_with(ray, t_max, |i, tm| test(self.prim_ids[i], tm))
    }

    /// True when `test` reports a hit with `t < t_max` for any primitive (see
    /// [`Bvh::intersect_prims`]).
    pub(crate) fn occluded_prims(
        &self,
        ray: &Ray,
        t_max: f32,
        test: impl Fn(u32, f32) -> Option<(f32, f32, f32)>,
    ) -> bool {
        self.any_with(ray, t_max, |i, tm| test(self.prim_ids[i], tm).is_some())
    }

    #[inline(always)]
    fn closest_with(
        &self,
        ray: &Ray,
        mut t_max: f32,
        leaf: impl Fn(usize, f32) -> Option<(f32, f32, f32)>,
    ) -> Option<TriHit> {
        let mut best: Option<TriHit> = None;
        let mut test_range = |first: u32, count: u32, t_max: &mut f32| {
            for i in first as usize..(first + count) as usize {
                if let Some((t, b1, b2)) = leaf(i, *t_max) {
                    *t_max = t;
                    best = Some(TriHit { t, prim: i as u32, b1, b2 });
                }
            }
        };
        if let Some((first, count)) = self.root_leaf {
            test_range(first, count, &mut t_max);
        } else if !self.wide.is_empty() {
            let r = WideRay::new(ray);
            // Stack entries: node index and the distance at which the ray enters it.
            let mut stack = [(0u32, 0.0f32); STACK_SIZE];
            let mut sp = 1;
            while sp > 0 {
                sp -= 1;
                let (index, t_enter) = stack[sp];
                if t_enter > t_max {
                    continue;
                }
                let node = &self.wide[index as usize];
                let (mask, t_near) = r.hit4(node, t_max);
                if mask == 0 {
                    continue;
                }
                // Leaves now, in lane order; inner children onto the stack far to near.
                let mut inner = [(0u32, 0.0f32); 4];
                let mut n_inner = 0;
                for lane in 0..4 {
                    if mask & (1 << lane) == 0 {
                        continue;
                    }
                    if node.count[lane] > 0 {
                        if t_near[lane] <= t_max {
                            test_range(node.child[lane], node.count[lane], &mut t_max);
                        }
                    } else {
                        inner[n_inner] = (node.child[lane], t_near[lane]);
                        n_inner += 1;
                    }
                }
                let inner = &mut inner[..n_inner];
                inner.sort_unstable_by(|a, b| b.1.total_cmp(&a.1));
                for &e in inner.iter() {
                    if sp < STACK_SIZE {
                        stack[sp] = e;
                        sp += 1;
                    }
                }
            }
        }
        best.map(|h| TriHit { prim: self.prim_ids[h.prim as usize], ..h })
    }

    /// True when any triangle is hit with `t < t_max`.
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        self.any_with(ray, t_max, |i, tm| Self::intersect_tri(&self.tris[i], ray, tm).is_some())
    }

    #[inline(always)]
    fn any_with(&self, ray: &Ray, t_max: f32, leaf: impl Fn(usize, f32) -> bool) -> bool {
        let test_range =
            |first: u32, count: u32| (first as usize..(first + count) as usize).any(|i| leaf(i, t_max));
        if let Some((first, count)) = self.root_leaf {
            return test_range(first, count);
        }
        if self.wide.is_empty() {
            return false;
        }
        let r = WideRay::new(ray);
        let mut stack = [0u32; STACK_SIZE];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let node = &self.wide[stack[sp] as usize];
            let (mask, _) = r.hit4(node, t_max);
            for lane in 0..4 {
                if mask & (1 << lane) == 0 {
                    continue;
                }
                if node.count[lane] > 0 {
                    if test_range(node.child[lane], node.count[lane]) {
                        return true;
                    }
                } else if sp < STACK_SIZE {
                    stack[sp] = node.child[lane];
                    sp += 1;
                }
            }
        }
        false
    }
}

/// A ray set up for the four-box slab test: origin and inverse direction per axis, each
/// broadcast to four lanes.
struct WideRay {
    o: [Vec4; 3],
    inv_d: [Vec4; 3],
}

impl WideRay {
    #[inline(always)]
    fn new(ray: &Ray) -> Self {
        let inv = ray.d.recip();
        Self {
            o: [Vec4::splat(ray.o.x), Vec4::splat(ray.o.y), Vec4::splat(ray.o.z)],
            inv_d: [Vec4::splat(inv.x), Vec4::splat(inv.y), Vec4::splat(inv.z)],
        }
    }

    /// Which of the node's four boxes the ray meets within [0, t_max] (bit per lane), and
    /// where it enters each.
    #[inline(always)]
    fn hit4(&self, n: &Node4, t_max: f32) -> (u32, Vec4) {
        let tx0 = (n.min_x - self.o[0]) * self.inv_d[0];
        let tx1 = (n.max_x - self.o[0]) * self.inv_d[0];
        let ty0 = (n.min_y - self.o[1]) * self.inv_d[1];
        let ty1 = (n.max_y - self.o[1]) * self.inv_d[1];
        let tz0 = (n.min_z - self.o[2]) * self.inv_d[2];
        let tz1 = (n.max_z - self.o[2]) * self.inv_d[2];
        let near = tx0.min(tx1).max(ty0.min(ty1)).max(tz0.min(tz1)).max(Vec4::ZERO);
        let far = tx0.max(tx1).min(ty0.max(ty1)).min(tz0.max(tz1)).min(Vec4::splat(t_max));
        // An empty lane (box at +∞) enters at +∞, which no box of finite geometry does.
        ((near.cmple(far) & near.cmplt(Vec4::splat(f32::INFINITY))).bitmask(), near)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use inlay_core::rng::Pcg32;

    fn random_soup(n: usize, rng: &mut Pcg32) -> Vec<[Vec3; 3]> {
        let mut r = || rng.next_f32();
        (0..n)
            .map(|_| {
                let c = Vec3::new(r(), r(), r()) * 4.0 - 2.0;
                let a = Vec3::new(r(), r(), r()) * 0.3 - 0.15;
                let b = Vec3::new(r(), r(), r()) * 0.3 - 0.15;
                [c, c + a, c + b]
            })
            .collect()
    }

    /// Closest hits and occlusion of `rays` random rays through `tris` agree with testing
    /// every triangle.
    fn check_against_brute_force(tris: &[[Vec3; 3]], rays: usize, rng: &mut Pcg32) {
        let bvh = Bvh::build(tris);
        let accel: Vec<TriAccel> =
            tris.iter().map(|t| TriAccel { p0: t[0], e1: t[1] - t[0], e2: t[2] - t[0] }).collect();
        for _ in 0..rays {
            let o = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 6.0 - 3.0;
            let d = crate::sampling::uniform_sphere(glam::Vec2::new(rng.next_f32(), rng.next_f32()));
            let ray = Ray { o, d, time: 0.0 };
            let mut brute: Option<(f32, u32)> = None;
            for (i, t) in accel.iter().enumerate() {
                if let Some((tt, _, _)) = Bvh::intersect_tri(t, &ray, brute.map_or(f32::INFINITY, |b| b.0)) {
                    brute = Some((tt, i as u32));
                }
            }
            let hit = bvh.intersect(&ray, f32::INFINITY);
            assert_eq!(hit.map(|h| h.prim), brute.map(|b| b.1), "{} triangles", tris.len());
            if let (Some(h), Some(b)) = (hit, brute) {
                assert!((h.t - b.0).abs() < 1e-5);
            }
            assert_eq!(bvh.occluded(&ray, f32::INFINITY), brute.is_some());
            if let Some(b) = brute {
                assert!(!bvh.occluded(&ray, b.0 * 0.999));
            }
        }
    }

    #[test]
    fn matches_brute_force() {
        let mut rng = Pcg32::new(5, 1);
        let tris = random_soup(3000, &mut rng);
        check_against_brute_force(&tris, 2000, &mut rng);
    }

    /// Trees that are a single leaf, and 4-wide nodes with empty lanes.
    #[test]
    fn small_trees_match_brute_force() {
        let mut rng = Pcg32::new(11, 3);
        for n in [1usize, 2, 3, 5, 9, 17, 40] {
            // Denser soups, so that many rays hit something.
            let tris: Vec<[Vec3; 3]> =
                random_soup(n, &mut rng).into_iter().map(|t| t.map(|p| p * 0.5)).collect();
            check_against_brute_force(&tris, 400, &mut rng);
        }
        let empty = Bvh::build(&[]);
        let ray = Ray { o: Vec3::ZERO, d: Vec3::X, time: 0.0 };
        assert!(empty.intersect(&ray, f32::INFINITY).is_none() && !empty.occluded(&ray, f32::INFINITY));
    }
}
