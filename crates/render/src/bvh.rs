//! A bounding volume hierarchy over triangles: binned SAH build (Wald 2007, "On fast
//! Construction of SAH-based Bounding Volume Hierarchies"), depth-first flattened nodes,
//! ordered stack traversal, Möller–Trumbore intersection (1997).

use glam::{Vec3, Vec3A};

use crate::math::Ray;

/// Number of SAH bins per axis.
const SAH_BINS: usize = 16;
/// Leaves never hold more triangles than this.
const MAX_LEAF: usize = 8;
/// Cost of a node traversal relative to one triangle test.
const TRAVERSAL_COST: f32 = 1.0;
/// Traversal stack depth (the build's depth is bounded well below this).
const STACK_SIZE: usize = 64;

/// An axis-aligned box.
#[derive(Clone, Copy, Debug)]
pub struct Aabb {
    /// Minimum corner.
    pub min: Vec3,
    /// Maximum corner.
    pub max: Vec3,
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

#[derive(Clone, Copy, Debug)]
#[repr(C)]
struct Node {
    /// Box corners as SIMD vectors (the slab test is a handful of SSE instructions).
    min: Vec3A,
    max: Vec3A,
    /// Interior: index of the left child. Leaf: first triangle.
    first: u32,
    /// Leaf: number of triangles; interior: 0, with the right child's index in `right`.
    count: u32,
    right: u32,
    axis: u32,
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
    nodes: Vec<Node>,
    tris: Vec<TriAccel>,
    /// Build-input index of each reordered triangle.
    prim_ids: Vec<u32>,
}

struct BuildPrim {
    bounds: Aabb,
    centroid: Vec3,
    id: u32,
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
                BuildPrim { bounds: b, centroid: (b.min + b.max) * 0.5, id: i as u32 }
            })
            .collect();
        let mut bvh = Bvh { nodes: Vec::with_capacity(2 * triangles.len().max(1)), ..Default::default() };
        if prims.is_empty() {
            return bvh;
        }
        bvh.build_node(&mut prims, 0);
        bvh.tris = prims
            .iter()
            .map(|p| {
                let t = triangles[p.id as usize];
                TriAccel { p0: t[0], e1: t[1] - t[0], e2: t[2] - t[0] }
            })
            .collect();
        bvh.prim_ids = prims.iter().map(|p| p.id).collect();
        bvh.nodes = crate::mem::huge_page_copy(&bvh.nodes);
        bvh.tris = crate::mem::huge_page_copy(&bvh.tris);
        bvh
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// Bounds of everything.
    pub fn bounds(&self) -> Aabb {
        match self.nodes.first() {
            Some(n) => Aabb { min: n.min.into(), max: n.max.into() },
            None => Aabb::EMPTY,
        }
    }

    fn build_node(&mut self, prims: &mut [BuildPrim], offset: usize) -> u32 {
        let index = self.nodes.len() as u32;
        let mut bounds = Aabb::EMPTY;
        let mut cbounds = Aabb::EMPTY;
        for p in prims.iter() {
            bounds.union(&p.bounds);
            cbounds.grow(p.centroid);
        }
        self.nodes.push(Node {
            min: bounds.min.into(),
            max: bounds.max.into(),
            first: offset as u32,
            count: prims.len() as u32,
            right: 0,
            axis: 0,
        });
        if prims.len() <= 2 {
            return index;
        }
        // Binned SAH over the centroid bounds on every axis.
        let extent = cbounds.max - cbounds.min;
        let mut best = (f32::INFINITY, 0usize, 0usize);
        for axis in 0..3 {
            if extent[axis] <= 0.0 {
                continue;
            }
            let mut bins = [(Aabb::EMPTY, 0usize); SAH_BINS];
            let scale = SAH_BINS as f32 / extent[axis];
            for p in prims.iter() {
                let b = (((p.centroid[axis] - cbounds.min[axis]) * scale) as usize).min(SAH_BINS - 1);
                bins[b].0.union(&p.bounds);
                bins[b].1 += 1;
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
                let b = (((prims[i].centroid[axis] - cbounds.min[axis]) * scale) as usize).min(SAH_BINS - 1);
                if b < split {
                    i += 1;
                } else {
                    j -= 1;
                    prims.swap(i, j);
                }
            }
            self.nodes[index as usize].axis = axis as u32;
            i
        } else if prims.len() > MAX_LEAF {
            // Degenerate centroids: split in the middle of the list.
            prims.len() / 2
        } else {
            return index;
        };
        if mid == 0 || mid == prims.len() {
            return index;
        }
        let (left, right) = prims.split_at_mut(mid);
        let l = self.build_node(left, offset);
        let r = self.build_node(right, offset + mid);
        let node = &mut self.nodes[index as usize];
        node.count = 0;
        node.first = l;
        node.right = r;
        index
    }

    #[inline(always)]
    fn intersect_box(node: &Node, o: Vec3A, inv_d: Vec3A, t_max: f32) -> f32 {
        let t0 = (node.min - o) * inv_d;
        let t1 = (node.max - o) * inv_d;
        let tmin = t0.min(t1).max_element().max(0.0);
        let tmax = t0.max(t1).min_element().min(t_max);
        if tmin <= tmax {
            tmin
        } else {
            f32::INFINITY
        }
    }

    #[inline]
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
        if self.nodes.is_empty() {
            return None;
        }
        let inv_d = Vec3A::from(ray.d.recip());
        let o = Vec3A::from(ray.o);
        let neg = [inv_d.x < 0.0, inv_d.y < 0.0, inv_d.z < 0.0];
        let mut stack = [0u32; STACK_SIZE];
        let mut sp = 0;
        let mut node_idx = 0u32;
        let mut best: Option<TriHit> = None;
        if Self::intersect_box(&self.nodes[0], o, inv_d, t_max).is_infinite() {
            return None;
        }
        loop {
            let node = &self.nodes[node_idx as usize];
            if node.count > 0 {
                let first = node.first as usize;
                for i in first..first + node.count as usize {
                    if let Some((t, b1, b2)) = leaf(i, t_max) {
                        t_max = t;
                        best = Some(TriHit { t, prim: i as u32, b1, b2 });
                    }
                }
            } else {
                let (mut a, mut b) = (node.first, node.right);
                if neg[node.axis as usize] {
                    std::mem::swap(&mut a, &mut b);
                }
                let ta = Self::intersect_box(&self.nodes[a as usize], o, inv_d, t_max);
                let tb = Self::intersect_box(&self.nodes[b as usize], o, inv_d, t_max);
                match (ta.is_finite(), tb.is_finite()) {
                    (true, true) => {
                        let (near, far) = if ta <= tb { (a, b) } else { (b, a) };
                        if sp < STACK_SIZE {
                            stack[sp] = far;
                            sp += 1;
                        }
                        node_idx = near;
                        continue;
                    }
                    (true, false) => {
                        node_idx = a;
                        continue;
                    }
                    (false, true) => {
                        node_idx = b;
                        continue;
                    }
                    (false, false) => {}
                }
            }
            if sp == 0 {
                break;
            }
            sp -= 1;
            node_idx = stack[sp];
        }
        best.map(|h| TriHit { prim: self.prim_ids[h.prim as usize], ..h })
    }

    /// True when any triangle is hit with `t < t_max`.
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        self.any_with(ray, t_max, |i, tm| Self::intersect_tri(&self.tris[i], ray, tm).is_some())
    }

    #[inline(always)]
    fn any_with(&self, ray: &Ray, t_max: f32, leaf: impl Fn(usize, f32) -> bool) -> bool {
        if self.nodes.is_empty() {
            return false;
        }
        let inv_d = Vec3A::from(ray.d.recip());
        let o = Vec3A::from(ray.o);
        let mut stack = [0u32; STACK_SIZE];
        let mut sp = 0;
        let mut node_idx = 0u32;
        if Self::intersect_box(&self.nodes[0], o, inv_d, t_max).is_infinite() {
            return false;
        }
        loop {
            let node = &self.nodes[node_idx as usize];
            if node.count > 0 {
                let first = node.first as usize;
                for i in first..first + node.count as usize {
                    if leaf(i, t_max) {
                        return true;
                    }
                }
            } else {
                let (a, b) = (node.first, node.right);
                let ta = Self::intersect_box(&self.nodes[a as usize], o, inv_d, t_max);
                let tb = Self::intersect_box(&self.nodes[b as usize], o, inv_d, t_max);
                if ta.is_finite() {
                    if tb.is_finite() && sp < STACK_SIZE {
                        stack[sp] = b;
                        sp += 1;
                    }
                    node_idx = a;
                    continue;
                } else if tb.is_finite() {
                    node_idx = b;
                    continue;
                }
            }
            if sp == 0 {
                return false;
            }
            sp -= 1;
            node_idx = stack[sp];
        }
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

    #[test]
    fn matches_brute_force() {
        let mut rng = Pcg32::new(5, 1);
        let tris = random_soup(3000, &mut rng);
        let bvh = Bvh::build(&tris);
        let accel: Vec<TriAccel> =
            tris.iter().map(|t| TriAccel { p0: t[0], e1: t[1] - t[0], e2: t[2] - t[0] }).collect();
        for _ in 0..2000 {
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
            assert_eq!(hit.map(|h| h.prim), brute.map(|b| b.1));
            if let (Some(h), Some(b)) = (hit, brute) {
                assert!((h.t - b.0).abs() < 1e-5);
            }
            assert_eq!(bvh.occluded(&ray, f32::INFINITY), brute.is_some());
            if let Some(b) = brute {
                assert!(!bvh.occluded(&ray, b.0 * 0.999));
            }
        }
    }
}
