//! A bounding volume hierarchy over triangles: binned SAH build (Wald 2007, "On fast
//! Construction of SAH-based Bounding Volume Hierarchies") of a binary tree, collapsed into an
//! 8-wide tree whose nodes hold their children's boxes side by side, so that one SIMD slab
//! test checks all eight (Dammertz et al. 2008, "Shallow Bounding Volume Hierarchies for Fast
//! SIMD Ray Tracing of Incoherent Rays"; eight wide as Embree's AVX kernels, Wald et al. 2014):
//! one AVX2 test where the CPU has it, two four-lane halves otherwise, the same bits either way;
//! near-to-far stack traversal. Leaves hold their triangles four to a SIMD pack and the SAH
//! counts their cost in packs (Wald et al. 2014, "Embree: A Kernel Framework for Efficient CPU
//! Ray Tracing"); Möller–Trumbore intersection (1997) of a pack's four triangles at once.

use std::mem::MaybeUninit;

use glam::{Vec3, Vec3A, Vec4};

use crate::math::Ray;

/// Number of SAH bins per axis.
const SAH_BINS: usize = 16;
/// Triangles a pack holds side by side (one SIMD intersection test).
const LANES: usize = 4;
/// Leaves never hold more triangles than this.
const MAX_LEAF: usize = 16;
/// Subtrees of at least this many triangles have their halves built in parallel.
const PARALLEL_BUILD: usize = 1 << 15;
/// Cost of a node traversal relative to one pack's intersection test.
const TRAVERSAL_COST: f32 = 1.0;
/// Children of a node of the wide tree.
const WIDTH: usize = 8;
/// Below this depth of the binary tree a node that splits does so at its centroids' median on
/// its widest axis instead of where the SAH says, so that no tree is deeper than this plus
/// log₂(triangles / 4) levels, [`MAX_DEPTH`] (the SAH alone peels a geometric series of sizes
/// off one at a time). Meshes' trees are far shallower than this, and unchanged by it.
const SAH_DEPTH: u32 = 32;
/// Deepest a binary tree gets: [`SAH_DEPTH`] levels, then halving down to packs of four for up
/// to 2³⁴ triangles.
const MAX_DEPTH: usize = SAH_DEPTH as usize + 32;
/// Traversal stack depth: a wide node pushes at most seven children, and the wide tree is no
/// deeper than the binary one, so the stack never overflows.
const STACK_SIZE: usize = (WIDTH - 1) * MAX_DEPTH;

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

/// A node of the binary tree the build makes (and [`Bvh::collapse`] turns 8-wide).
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

/// A node of the wide tree: its children's boxes as eight lanes per coordinate (min x, y, z,
/// max x, y, z; empty lanes hold a box at infinity that no ray meets), and per child either a
/// node index (`count` 0) or a leaf of `count` triangles whose packs start at pack `child`.
/// 256 bytes, four cache lines; each row of lanes is 32-byte aligned for one AVX load.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
struct Node8 {
    bounds: [[Vec4; 2]; 6],
    child: [u32; WIDTH],
    count: [u32; WIDTH],
}

/// Four triangles side by side, a vertex and two edges each as four lanes per coordinate
/// (Embree's "triangle4", Wald et al. 2014), so that one SIMD Möller–Trumbore test checks all
/// four. An empty lane is all zero: its determinant is 0 and no ray hits it.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(16))]
struct Tri4 {
    p0: [Vec4; 3],
    e1: [Vec4; 3],
    e2: [Vec4; 3],
}

impl Tri4 {
    const EMPTY: Tri4 = Tri4 { p0: [Vec4::ZERO; 3], e1: [Vec4::ZERO; 3], e2: [Vec4::ZERO; 3] };

    /// Puts the triangle (a, b, c) in lane `lane`.
    fn set(&mut self, lane: usize, [a, b, c]: [Vec3; 3]) {
        let (e1, e2) = (b - a, c - a);
        for axis in 0..3 {
            self.p0[axis][lane] = a[axis];
            self.e1[axis][lane] = e1[axis];
            self.e2[axis][lane] = e2[axis];
        }
    }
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
    /// The wide tree; node 0 is the root.
    wide: Vec<Node8>,
    /// Bounds of everything, and how the root is entered: a node, or (for a tree that is one
    /// leaf) its first pack and triangle count.
    bounds: Aabb,
    root_leaf: Option<(u32, u32)>,
    /// The triangles in leaf order, four to a pack, each leaf from a new pack (empty for a
    /// tree over boxes, whose primitives the caller tests).
    tris: Vec<Tri4>,
    /// Build-input index of the triangle in each lane of each pack (`u32::MAX`: empty lane).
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

/// Inserts `e` among the first `*n` entries of `list`, which are sorted far to near by `t`.
#[inline(always)]
fn insert_far_to_near<T: Copy>(list: &mut [T; WIDTH], n: &mut usize, e: T, t: impl Fn(&T) -> f32) {
    let mut k = *n;
    while k > 0 && t(&list[k - 1]) < t(&e) {
        list[k] = list[k - 1];
        k -= 1;
    }
    list[k] = e;
    *n += 1;
}

/// Packs a leaf of `n` triangles takes: the SAH's unit of intersection cost.
#[inline(always)]
fn blocks(n: usize) -> f32 {
    n.div_ceil(LANES) as f32
}

impl Bvh {
    /// Builds over triangles given by their three vertices.
    pub fn build(triangles: &[[Vec3; 3]]) -> Self {
        Self::build_with(triangles.len(), |i| triangles[i])
    }

    /// Builds over `count` triangles, triangle `i` given by `triangle(i)` (called twice per
    /// triangle, from any thread): for meshes, which need no copy of their triangles.
    pub fn build_with(count: usize, triangle: impl Fn(usize) -> [Vec3; 3] + Sync) -> Self {
        let mut bvh = Self::build_boxes_with(count, |i| {
            let mut b = Aabb::EMPTY;
            triangle(i).iter().for_each(|&p| b.grow(p));
            b
        });
        // The packs in leaf order, straight into huge-page memory.
        bvh.tris = crate::mem::huge_page_collect(
            bvh.prim_ids.len() / LANES,
            bvh.prim_ids.chunks_exact(LANES).map(|ids| {
                let mut pack = Tri4::EMPTY;
                for (lane, &id) in ids.iter().enumerate().filter(|(_, &id)| id != u32::MAX) {
                    pack.set(lane, triangle(id as usize));
                }
                pack
            }),
        );
        bvh
    }

    /// Builds over boxes alone, for primitives the caller tests itself
    /// ([`Bvh::intersect_prims`], [`Bvh::occluded_prims`]); `intersect` and `occluded` find
    /// nothing in such a tree.
    pub(crate) fn build_boxes(boxes: &[Aabb]) -> Self {
        Self::build_boxes_with(boxes.len(), |i| boxes[i])
    }

    fn build_boxes_with(count: usize, bounds: impl Fn(usize) -> Aabb + Sync) -> Self {
        use rayon::prelude::*;
        let mut prims: Vec<BuildPrim> =
            (0..count).into_par_iter().map(|i| BuildPrim { bounds: bounds(i), id: i as u32 }).collect();
        let mut bvh = Bvh::default();
        if prims.is_empty() {
            return bvh;
        }
        // The binary tree, then its 8-wide collapse; the build records go before the caller
        // lays out the triangles.
        let nodes = Self::build_subtree(&mut prims, 0, 0);
        bvh.collapse(&nodes, &prims);
        bvh
    }

    /// Bytes the tree holds: its nodes, triangles and their build-input indices.
    pub fn memory_bytes(&self) -> usize {
        std::mem::size_of_val(self.wide.as_slice())
            + std::mem::size_of_val(self.tris.as_slice())
            + std::mem::size_of_val(self.prim_ids.as_slice())
    }

    /// Number of nodes of the wide tree.
    pub fn node_count(&self) -> usize {
        self.wide.len()
    }

    /// Bounds of everything.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Turns the binary tree into the wide one (see [`Bvh::wide_kids`]) and lays out the
    /// leaves' triangle indices in packs of four, each leaf from a new pack.
    fn collapse(&mut self, nodes: &[Node], prims: &[BuildPrim]) {
        let root = nodes[0];
        self.bounds = Aabb { min: root.min, max: root.max };
        let packs: usize =
            nodes.iter().filter(|n| n.count > 0).map(|n| (n.count as usize).div_ceil(LANES)).sum();
        let mut ids = vec![u32::MAX; packs * LANES];
        let mut next_pack = 0usize;
        let mut place = |first: u32, count: u32| -> u32 {
            let pack = next_pack;
            for (k, p) in prims[first as usize..(first + count) as usize].iter().enumerate() {
                ids[pack * LANES + k] = p.id;
            }
            next_pack += (count as usize).div_ceil(LANES);
            pack as u32
        };
        if root.count > 0 {
            self.root_leaf = Some((place(root.first, root.count), root.count));
        } else {
            let mut wide = crate::mem::huge_page_vec(Self::wide_count(nodes, 0));
            Self::collapse_node(nodes, 0, &mut wide, &mut place);
            self.wide = wide;
        }
        self.prim_ids = ids;
    }

    /// The children of the wide node made from binary node `binary`: its two children, then
    /// opening the interior one of largest surface area among them until there are eight (or
    /// only leaves).
    fn wide_kids(nodes: &[Node], binary: u32) -> ([u32; WIDTH], usize) {
        let n = &nodes[binary as usize];
        let mut kids = [0; WIDTH];
        (kids[0], kids[1]) = (n.first, n.right);
        let mut len = 2;
        while len < WIDTH {
            let area = |k: u32| {
                let c = &nodes[k as usize];
                Aabb { min: c.min, max: c.max }.half_area()
            };
            let open = (0..len)
                .filter(|&i| nodes[kids[i] as usize].count == 0)
                .max_by(|&a, &b| area(kids[a]).total_cmp(&area(kids[b])));
            let Some(i) = open else { break };
            let c = nodes[kids[i] as usize];
            kids[i] = kids[len - 1];
            kids[len - 1] = c.first;
            kids[len] = c.right;
            len += 1;
        }
        (kids, len)
    }

    /// Number of wide nodes the subtree of binary node `binary` collapses to.
    fn wide_count(nodes: &[Node], binary: u32) -> usize {
        let (kids, len) = Self::wide_kids(nodes, binary);
        1 + kids[..len]
            .iter()
            .filter(|&&k| nodes[k as usize].count == 0)
            .map(|&k| Self::wide_count(nodes, k))
            .sum::<usize>()
    }

    fn collapse_node(
        nodes: &[Node],
        binary: u32,
        wide: &mut Vec<Node8>,
        place: &mut impl FnMut(u32, u32) -> u32,
    ) -> u32 {
        let (kids, len) = Self::wide_kids(nodes, binary);
        let index = wide.len() as u32;
        // An empty lane's box lies at +∞ on every axis: both slab distances share one sign.
        let mut node =
            Node8 { bounds: [[Vec4::splat(f32::INFINITY); 2]; 6], child: [0; WIDTH], count: [0; WIDTH] };
        wide.push(node);
        for (lane, &k) in kids[..len].iter().enumerate() {
            let c = nodes[k as usize];
            for (row, v) in [c.min.x, c.min.y, c.min.z, c.max.x, c.max.y, c.max.z].into_iter().enumerate() {
                node.bounds[row][lane / 4][lane % 4] = v;
            }
            if c.count > 0 {
                node.child[lane] = place(c.first, c.count);
                node.count[lane] = c.count;
            } else {
                node.child[lane] = Self::collapse_node(nodes, k, wide, place);
            }
        }
        wide[index as usize] = node;
        index
    }

    /// The binary tree over `prims` (which start at `offset` of the whole list) as its own node
    /// list, root first. Large halves are built on two threads (rayon::join) and joined: the
    /// tree is the one the sequential build makes, at any thread count.
    fn build_subtree(prims: &mut [BuildPrim], offset: usize, depth: u32) -> Vec<Node> {
        if prims.len() < PARALLEL_BUILD {
            // Leaves hold at least one pack's worth where they can: about n/2 nodes.
            let mut nodes = Vec::with_capacity(prims.len() / 2 + 1);
            Self::build_node(&mut nodes, prims, offset, depth);
            return nodes;
        }
        let (root, mid) = Self::split_node(prims, offset, depth);
        let Some(mid) = mid else { return vec![root] };
        let (left, right) = prims.split_at_mut(mid);
        let (mut nodes, r) = rayon::join(
            || Self::build_subtree(left, offset, depth + 1),
            || Self::build_subtree(right, offset + mid, depth + 1),
        );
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

    fn build_node(nodes: &mut Vec<Node>, prims: &mut [BuildPrim], offset: usize, depth: u32) -> u32 {
        let index = nodes.len() as u32;
        let (node, mid) = Self::split_node(prims, offset, depth);
        nodes.push(node);
        let Some(mid) = mid else { return index };
        let (left, right) = prims.split_at_mut(mid);
        let l = Self::build_node(nodes, left, offset, depth + 1);
        let r = Self::build_node(nodes, right, offset + mid, depth + 1);
        let node = &mut nodes[index as usize];
        node.count = 0;
        node.first = l;
        node.right = r;
        index
    }

    /// The node over `prims` as a leaf, and where the binned SAH splits them (reordered), if
    /// it does. Intersection costs count packs of four (a leaf of up to four triangles costs
    /// one test), as Embree's builder counts blocks.
    fn split_node(prims: &mut [BuildPrim], offset: usize, depth: u32) -> (Node, Option<usize>) {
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
        // One pack: a split costs a traversal more and still one test per side.
        if prims.len() <= LANES {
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
                let cost = acc.half_area() * blocks(n) + right_area[i + 1] * blocks(right_count[i + 1]);
                if cost < best.0 {
                    best = (cost, axis, i + 1);
                }
            }
        }
        let leaf_cost = bounds.half_area() * blocks(prims.len());
        let split_cost = TRAVERSAL_COST * bounds.half_area() + best.0;
        let splits = best.0.is_finite() && (split_cost < leaf_cost || prims.len() > MAX_LEAF);
        let mid = if splits && depth >= SAH_DEPTH {
            // Deep in the tree: halve at the centroids' median on the widest axis.
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let mid = prims.len() / 2;
            prims.select_nth_unstable_by(mid, |a, b| a.centroid()[axis].total_cmp(&b.centroid()[axis]));
            mid
        } else if splits {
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

    /// Möller–Trumbore: `(t, b1, b2)` when `ray` hits `tri` at `0 < t < t_max`.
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
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has the features `intersect_avx2` is compiled for.
            return unsafe { self.intersect_avx2(ray, t_max) };
        }
        self.intersect_in::<Lanes4>(ray, t_max)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn intersect_avx2(&self, ray: &Ray, t_max: f32) -> Option<TriHit> {
        self.intersect_in::<Lanes8>(ray, t_max)
    }

    /// [`Bvh::intersect`] with the slab test `S`.
    #[inline(always)]
    fn intersect_in<S: SlabTest>(&self, ray: &Ray, t_max: f32) -> Option<TriHit> {
        let r = WideRay::new(ray);
        let hit = self.closest_with::<S>(
            &r,
            t_max,
            #[inline(always)]
            |first, count, t_max| {
                let mut best = None;
                for pack in first as usize..first as usize + (count as usize).div_ceil(LANES) {
                    if let Some((lane, t, b1, b2)) = r.nearest4(&self.tris[pack], *t_max) {
                        *t_max = t;
                        best = Some(((pack * LANES + lane) as u32, t, b1, b2));
                    }
                }
                best
            },
        );
        hit.map(|(slot, t, b1, b2)| TriHit { t, prim: self.prim_ids[slot as usize], b1, b2 })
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
        let hit = self.closest_with::<Lanes4>(&WideRay::new(ray), t_max, |first, count, t_max| {
            let mut best = None;
            let start = first as usize * LANES;
            for slot in start..start + count as usize {
                if let Some((t, b1, b2)) = test(self.prim_ids[slot], *t_max) {
                    *t_max = t;
                    best = Some((slot as u32, t, b1, b2));
                }
            }
            best
        });
        hit.map(|(slot, t, b1, b2)| TriHit { t, prim: self.prim_ids[slot as usize], b1, b2 })
    }

    /// True when `test` reports a hit with `t < t_max` for any primitive (see
    /// [`Bvh::intersect_prims`]).
    pub(crate) fn occluded_prims(
        &self,
        ray: &Ray,
        t_max: f32,
        test: impl Fn(u32, f32) -> Option<(f32, f32, f32)>,
    ) -> bool {
        self.any_with::<Lanes4>(&WideRay::new(ray), t_max, |first, count| {
            let start = first as usize * LANES;
            (start..start + count as usize).any(|slot| test(self.prim_ids[slot], t_max).is_some())
        })
    }

    /// Near-to-far traversal: `leaf(first_pack, count, &mut t_max)` tests a leaf's primitives
    /// against the current `t_max`, lowers it to its closest hit and returns that hit
    /// `(slot, t, b1, b2)`; the closest of all.
    #[inline(always)]
    fn closest_with<S: SlabTest>(
        &self,
        r: &WideRay,
        mut t_max: f32,
        mut leaf: impl FnMut(u32, u32, &mut f32) -> Option<(u32, f32, f32, f32)>,
    ) -> Option<(u32, f32, f32, f32)> {
        let mut best = None;
        let mut test_leaf = |first: u32, count: u32, t_max: &mut f32| {
            if let Some(h) = leaf(first, count, t_max) {
                best = Some(h);
            }
        };
        if let Some((first, count)) = self.root_leaf {
            test_leaf(first, count, &mut t_max);
        } else if !self.wide.is_empty() {
            // Stack entries: node index and the distance at which the ray enters it (left
            // unwritten until pushed: clearing a stack per ray costs as much as a node test). The
            // nearest inner child of a node is visited next without a trip through the stack
            // (as Embree's traversal does).
            let mut stack = [MaybeUninit::<(u32, f32)>::uninit(); STACK_SIZE];
            let mut sp = 0;
            let mut index = 0u32;
            loop {
                let node = &self.wide[index as usize];
                let (mut mask, t_near) = S::hit8(r, node, t_max);
                // Children sorted far to near, leaves apart from inner nodes (insertion sorts
                // of at most eight).
                let mut inner = [(0u32, 0.0f32); WIDTH];
                let mut leaves = [(0u32, 0u32, 0.0f32); WIDTH];
                let (mut n, mut n_leaves) = (0, 0);
                while mask != 0 {
                    let lane = mask.trailing_zeros() as usize;
                    mask &= mask - 1;
                    let t = t_near[lane];
                    if node.count[lane] > 0 {
                        insert_far_to_near(
                            &mut leaves,
                            &mut n_leaves,
                            (node.child[lane], node.count[lane], t),
                            |e| e.2,
                        );
                    } else {
                        insert_far_to_near(&mut inner, &mut n, (node.child[lane], t), |e| e.1);
                    }
                }
                if n > 0 {
                    // The next node loads while the leaves are tested.
                    crate::mem::prefetch_lines(&self.wide[inner[n - 1].0 as usize]);
                }
                // The leaves now, nearest first.
                for &(first, count, t) in leaves[..n_leaves].iter().rev() {
                    if t <= t_max {
                        test_leaf(first, count, &mut t_max);
                    }
                }
                // A leaf may have brought t_max in front of the nearest inner children.
                while n > 0 && inner[n - 1].1 > t_max {
                    n -= 1;
                }
                if n > 0 {
                    for &e in &inner[..n - 1] {
                        stack[sp] = MaybeUninit::new(e);
                        sp += 1;
                    }
                    index = inner[n - 1].0;
                    continue;
                }
                // The nearest stacked node still in front of the closest hit, if any.
                loop {
                    if sp == 0 {
                        return best;
                    }
                    sp -= 1;
                    // SAFETY: entries below `sp` were written.
                    if unsafe { stack[sp].assume_init() }.1 <= t_max {
                        break;
                    }
                }
                // SAFETY: as above.
                index = unsafe { stack[sp].assume_init() }.0;
            }
        }
        best
    }

    /// True when any triangle is hit with `t < t_max`.
    pub fn occluded(&self, ray: &Ray, t_max: f32) -> bool {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has the features `occluded_avx2` is compiled for.
            return unsafe { self.occluded_avx2(ray, t_max) };
        }
        self.occluded_in::<Lanes4>(ray, t_max)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn occluded_avx2(&self, ray: &Ray, t_max: f32) -> bool {
        self.occluded_in::<Lanes8>(ray, t_max)
    }

    /// [`Bvh::occluded`] with the slab test `S`.
    #[inline(always)]
    fn occluded_in<S: SlabTest>(&self, ray: &Ray, t_max: f32) -> bool {
        let r = WideRay::new(ray);
        self.any_with::<S>(&r, t_max, |first, count| {
            (first as usize..first as usize + (count as usize).div_ceil(LANES))
                .any(|pack| r.hits4(&self.tris[pack], t_max).0 != 0)
        })
    }

    /// Any-hit traversal: true as soon as `leaf(first_pack, count)` reports a hit.
    #[inline(always)]
    fn any_with<S: SlabTest>(&self, r: &WideRay, t_max: f32, leaf: impl Fn(u32, u32) -> bool) -> bool {
        if let Some((first, count)) = self.root_leaf {
            return leaf(first, count);
        }
        if self.wide.is_empty() {
            return false;
        }
        // The first inner child found is visited next, the others stacked.
        let mut stack = [MaybeUninit::<u32>::uninit(); STACK_SIZE];
        let mut sp = 0;
        let mut index = 0u32;
        loop {
            let node = &self.wide[index as usize];
            let (mut mask, _) = S::hit8(r, node, t_max);
            let mut next = None;
            while mask != 0 {
                let lane = mask.trailing_zeros() as usize;
                mask &= mask - 1;
                if node.count[lane] > 0 {
                    if leaf(node.child[lane], node.count[lane]) {
                        return true;
                    }
                } else if next.is_none() {
                    next = Some(node.child[lane]);
                } else {
                    stack[sp] = MaybeUninit::new(node.child[lane]);
                    sp += 1;
                }
            }
            index = match next {
                Some(i) => i,
                None if sp > 0 => {
                    sp -= 1;
                    // SAFETY: entries below `sp` were written.
                    unsafe { stack[sp].assume_init() }
                }
                None => return false,
            };
        }
    }
}

/// A ray set up for the four-lane tests: origin, direction and inverse direction per axis,
/// each broadcast to four lanes.
struct WideRay {
    o: [Vec4; 3],
    d: [Vec4; 3],
    inv_d: [Vec4; 3],
}

impl WideRay {
    #[inline(always)]
    fn new(ray: &Ray) -> Self {
        let inv = ray.d.recip();
        Self {
            o: [Vec4::splat(ray.o.x), Vec4::splat(ray.o.y), Vec4::splat(ray.o.z)],
            d: [Vec4::splat(ray.d.x), Vec4::splat(ray.d.y), Vec4::splat(ray.d.z)],
            inv_d: [Vec4::splat(inv.x), Vec4::splat(inv.y), Vec4::splat(inv.z)],
        }
    }

    /// Which of four boxes (rows of lanes min x, y, z, max x, y, z) the ray meets within
    /// [0, t_max] (bit per lane), and where it enters each.
    #[inline(always)]
    fn hit4(&self, b: [Vec4; 6], t_max: f32) -> (u32, Vec4) {
        let tx0 = (b[0] - self.o[0]) * self.inv_d[0];
        let tx1 = (b[3] - self.o[0]) * self.inv_d[0];
        let ty0 = (b[1] - self.o[1]) * self.inv_d[1];
        let ty1 = (b[4] - self.o[1]) * self.inv_d[1];
        let tz0 = (b[2] - self.o[2]) * self.inv_d[2];
        let tz1 = (b[5] - self.o[2]) * self.inv_d[2];
        let near = tx0.min(tx1).max(ty0.min(ty1)).max(tz0.min(tz1)).max(Vec4::ZERO);
        // An empty lane (box at +∞) enters at +∞ or leaves at −∞; capping the far end at the
        // largest float keeps it out of unbounded rays too.
        let far = tx0.max(tx1).min(ty0.max(ty1)).min(tz0.max(tz1)).min(Vec4::splat(t_max.min(f32::MAX)));
        (near.cmple(far).bitmask(), near)
    }

    /// Möller–Trumbore on the pack's four triangles at once, in the scalar test's operations
    /// and order ([`Bvh::intersect_tri`], so that both give the same bits): the lanes hit at
    /// `0 < t < t_max` (bit per lane), and each lane's `t`, `b1`, `b2`.
    #[inline(always)]
    fn hits4(&self, tri: &Tri4, t_max: f32) -> (u32, Vec4, Vec4, Vec4) {
        let [dx, dy, dz] = self.d;
        let [e1x, e1y, e1z] = tri.e1;
        let [e2x, e2y, e2z] = tri.e2;
        // pvec = d × e2; det = e1 · pvec.
        let px = dy * e2z - e2y * dz;
        let py = dz * e2x - e2z * dx;
        let pz = dx * e2y - e2x * dy;
        let det = e1x * px + e1y * py + e1z * pz;
        let inv_det = Vec4::ONE / det;
        // tvec = o − p0; b1 = tvec · pvec / det.
        let tx = self.o[0] - tri.p0[0];
        let ty = self.o[1] - tri.p0[1];
        let tz = self.o[2] - tri.p0[2];
        let b1 = (tx * px + ty * py + tz * pz) * inv_det;
        // qvec = tvec × e1; b2 = d · qvec / det; t = e2 · qvec / det.
        let qx = ty * e1z - e1y * tz;
        let qy = tz * e1x - e1z * tx;
        let qz = tx * e1y - e1x * ty;
        let b2 = (dx * qx + dy * qy + dz * qz) * inv_det;
        let t = (e2x * qx + e2y * qy + e2z * qz) * inv_det;
        let hit = det.abs().cmpge(Vec4::splat(1e-12))
            & b1.cmpge(Vec4::ZERO)
            & b1.cmple(Vec4::ONE)
            & b2.cmpge(Vec4::ZERO)
            & (b1 + b2).cmple(Vec4::ONE)
            & t.cmpgt(Vec4::ZERO)
            & t.cmplt(Vec4::splat(t_max));
        (hit.bitmask(), t, b1, b2)
    }

    /// The pack's nearest hit at `0 < t < t_max` (the first lane of equals): `(lane, t, b1, b2)`.
    #[inline(always)]
    fn nearest4(&self, tri: &Tri4, t_max: f32) -> Option<(usize, f32, f32, f32)> {
        let (mut mask, t, b1, b2) = self.hits4(tri, t_max);
        if mask == 0 {
            return None;
        }
        let mut lane = mask.trailing_zeros() as usize;
        mask &= mask - 1;
        while mask != 0 {
            let l = mask.trailing_zeros() as usize;
            if t[l] < t[lane] {
                lane = l;
            }
            mask &= mask - 1;
        }
        Some((lane, t[lane], b1[lane], b2[lane]))
    }
}

/// The slab test of a node's eight boxes: which the ray meets within [0, t_max] (bit per
/// lane) and where it enters each.
trait SlabTest {
    fn hit8(r: &WideRay, n: &Node8, t_max: f32) -> (u32, [f32; WIDTH]);
}

/// The test as two four-lane halves (SSE).
struct Lanes4;

impl SlabTest for Lanes4 {
    #[inline(always)]
    fn hit8(r: &WideRay, n: &Node8, t_max: f32) -> (u32, [f32; WIDTH]) {
        let half = |h: usize| r.hit4(n.bounds.map(|row| row[h]), t_max);
        let ((m0, n0), (m1, n1)) = (half(0), half(1));
        let mut near = [0.0; WIDTH];
        near[..4].copy_from_slice(&n0.to_array());
        near[4..].copy_from_slice(&n1.to_array());
        (m0 | (m1 << 4), near)
    }
}

/// The test in one eight-lane pass (AVX), in [`WideRay::hit4`]'s operations and order, so
/// that both give the same bits. Used only inside functions compiled for AVX2.
#[cfg(target_arch = "x86_64")]
struct Lanes8;

#[cfg(target_arch = "x86_64")]
impl SlabTest for Lanes8 {
    #[inline(always)]
    fn hit8(r: &WideRay, n: &Node8, t_max: f32) -> (u32, [f32; WIDTH]) {
        use std::arch::x86_64::*;
        // SAFETY: only reached from functions compiled with AVX2 on a CPU that has it (the
        // dispatch in `intersect` and `occluded`); each row of lanes is 32 bytes, 32-aligned.
        unsafe {
            let row = |k: usize| _mm256_load_ps(n.bounds[k].as_ptr() as *const f32);
            let splat = |v: Vec4| _mm256_set1_ps(v.x);
            let (ox, oy, oz) = (splat(r.o[0]), splat(r.o[1]), splat(r.o[2]));
            let (ix, iy, iz) = (splat(r.inv_d[0]), splat(r.inv_d[1]), splat(r.inv_d[2]));
            let tx0 = _mm256_mul_ps(_mm256_sub_ps(row(0), ox), ix);
            let tx1 = _mm256_mul_ps(_mm256_sub_ps(row(3), ox), ix);
            let ty0 = _mm256_mul_ps(_mm256_sub_ps(row(1), oy), iy);
            let ty1 = _mm256_mul_ps(_mm256_sub_ps(row(4), oy), iy);
            let tz0 = _mm256_mul_ps(_mm256_sub_ps(row(2), oz), iz);
            let tz1 = _mm256_mul_ps(_mm256_sub_ps(row(5), oz), iz);
            let near = _mm256_max_ps(
                _mm256_max_ps(
                    _mm256_max_ps(_mm256_min_ps(tx0, tx1), _mm256_min_ps(ty0, ty1)),
                    _mm256_min_ps(tz0, tz1),
                ),
                _mm256_setzero_ps(),
            );
            let far = _mm256_min_ps(
                _mm256_min_ps(
                    _mm256_min_ps(_mm256_max_ps(tx0, tx1), _mm256_max_ps(ty0, ty1)),
                    _mm256_max_ps(tz0, tz1),
                ),
                _mm256_set1_ps(t_max.min(f32::MAX)),
            );
            let mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OS>(near, far)) as u32;
            let mut out = [0.0f32; WIDTH];
            _mm256_storeu_ps(out.as_mut_ptr(), near);
            (mask, out)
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

    /// The four-lane test gives the scalar test's answers bit for bit, lane by lane, and an
    /// empty lane is never hit.
    #[test]
    fn pack_test_matches_the_scalar_test() {
        let mut rng = Pcg32::new(3, 9);
        let mut hits = 0;
        for _ in 0..2000 {
            let soup = random_soup(3, &mut rng);
            let mut pack = Tri4::EMPTY;
            for (lane, t) in soup.iter().enumerate() {
                pack.set(lane, *t);
            }
            let o = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 4.0 - 2.0;
            // Aimed at a point of one triangle (some graze past others, some end before).
            let [a, b, c] = soup[(rng.next_f32() * 3.0) as usize % 3];
            let (u, v) = (rng.next_f32(), rng.next_f32());
            let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
            let target = a + (b - a) * u + (c - a) * v;
            let ray = Ray { o, d: (target - o).normalize(), time: 0.0 };
            let t_max = if rng.next_f32() < 0.5 { f32::INFINITY } else { 4.0 * rng.next_f32() };
            let (mask, t, b1, b2) = WideRay::new(&ray).hits4(&pack, t_max);
            assert_eq!(mask & 0b1000, 0, "the empty lane");
            for (lane, tri) in soup.iter().enumerate() {
                let scalar = Bvh::intersect_tri(&TriAccel::new(tri[0], tri[1], tri[2]), &ray, t_max);
                let simd = (mask & (1 << lane) != 0).then(|| (t[lane], b1[lane], b2[lane]));
                assert_eq!(
                    scalar.map(|h| (h.0.to_bits(), h.1.to_bits(), h.2.to_bits())),
                    simd.map(|h| (h.0.to_bits(), h.1.to_bits(), h.2.to_bits()))
                );
                hits += scalar.is_some() as usize;
            }
        }
        assert!(hits > 1000, "{hits} hits: the rays aim at the triangles");
    }

    /// The eight-lane slab test gives the two halves' answers bit for bit: the lanes met and
    /// where the ray enters each, for boxes the ray meets, misses, starts in, and empty lanes
    /// (rays along an axis included, whose slabs give infinities and NaNs).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_eight_lane_slab_test_gives_the_halves_bits() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            println!("skipped: this CPU has no AVX2");
            return;
        }
        #[target_feature(enable = "avx2")]
        fn wide(r: &WideRay, n: &Node8, t_max: f32) -> (u32, [f32; WIDTH]) {
            Lanes8::hit8(r, n, t_max)
        }
        let mut rng = Pcg32::new(7, 2);
        let mut met = 0;
        for i in 0..20_000 {
            let mut node =
                Node8 { bounds: [[Vec4::splat(f32::INFINITY); 2]; 6], child: [0; 8], count: [0; 8] };
            for lane in 0..WIDTH - (i % 3) {
                let c = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 4.0 - 2.0;
                let e = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
                for (row, v) in [c.x, c.y, c.z, c.x + e.x, c.y + e.y, c.z + e.z].into_iter().enumerate() {
                    node.bounds[row][lane / 4][lane % 4] = v;
                }
            }
            let o = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 4.0 - 2.0;
            // Aimed at the first box's centre (the others met by chance), or along an axis.
            let b = |row: usize| node.bounds[row][0][0];
            let centre = Vec3::new(b(0) + b(3), b(1) + b(4), b(2) + b(5)) * 0.5;
            let mut d = (centre - o).normalize();
            if i % 7 == 0 {
                d = [Vec3::X, Vec3::NEG_Y, Vec3::Z][i % 3];
            }
            let r = WideRay::new(&Ray { o, d, time: 0.0 });
            let t_max = if i % 2 == 0 { f32::INFINITY } else { 3.0 * rng.next_f32() };
            let (m4, n4) = Lanes4::hit8(&r, &node, t_max);
            // SAFETY: the CPU has AVX2 (checked above).
            let (m8, n8) = unsafe { wide(&r, &node, t_max) };
            assert_eq!(m4, m8, "ray {i}");
            assert_eq!(n4.map(f32::to_bits), n8.map(f32::to_bits), "ray {i}");
            met += m4.count_ones();
        }
        assert!(met > 10_000, "{met} boxes met: the rays reach the boxes");
    }

    /// Triangles whose sizes and positions form a geometric series, which the SAH peels off a
    /// few at a time (37 levels deep without the limit): the tree goes below [`SAH_DEPTH`], so
    /// the median splits run, stays within [`MAX_DEPTH`], and answers as testing every
    /// triangle does.
    #[test]
    fn a_geometric_series_stays_shallow_and_matches_brute_force() {
        let mut rng = Pcg32::new(2, 8);
        let tris: Vec<[Vec3; 3]> = (0..380)
            .map(|k| {
                let s = 0.8f32.powi(k);
                let c = Vec3::new(s, 0.5 * s, 0.25 * s);
                [c, c + Vec3::new(0.3 * s, 0.0, 0.0), c + Vec3::new(0.0, 0.3 * s, 0.1 * s)]
            })
            .collect();
        let mut prims: Vec<BuildPrim> = tris
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let mut b = Aabb::EMPTY;
                t.iter().for_each(|&p| b.grow(p));
                BuildPrim { bounds: b, id: i as u32 }
            })
            .collect();
        let nodes = Bvh::build_subtree(&mut prims, 0, 0);
        fn depth(nodes: &[Node], i: u32) -> usize {
            let n = &nodes[i as usize];
            if n.count > 0 {
                1
            } else {
                1 + depth(nodes, n.first).max(depth(nodes, n.right))
            }
        }
        let d = depth(&nodes, 0);
        assert!(d > SAH_DEPTH as usize && d <= MAX_DEPTH, "depth {d}");
        check_against_brute_force(&tris, 2000, &mut rng);
    }

    #[test]
    fn matches_brute_force() {
        let mut rng = Pcg32::new(5, 1);
        let tris = random_soup(3000, &mut rng);
        check_against_brute_force(&tris, 2000, &mut rng);
    }

    /// Trees that are a single leaf, and wide nodes with empty lanes.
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
