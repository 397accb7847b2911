//! Triangle-mesh colliders: a bounding-volume hierarchy over the triangles for closest-point
//! queries, and signed distances from angle-weighted pseudo-normals (Bærentzen and Aanæs,
//! "Signed distance computation using the angle weighted pseudonormal", IEEE TVCG 11(3), 2005).

use std::collections::HashMap;

use glam::DVec3;

/// Triangles per BVH leaf.
const LEAF_SIZE: usize = 4;
/// Triangles with a smaller doubled area are dropped as degenerate (m²).
const DEGENERATE_AREA: f64 = 1e-18;

#[derive(Clone, Copy, Debug)]
struct Node {
    min: DVec3,
    max: DVec3,
    /// Leaf: first triangle in `order`; interior: index of the left child (right = left + 1).
    first: u32,
    /// Leaf: triangle count; 0 for interior nodes.
    count: u32,
}

/// Where on a triangle the closest point lies (which pseudo-normal signs the distance).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Feature {
    Face,
    /// Edge `i` joins corners `i` and `(i + 1) % 3`.
    Edge(usize),
    Vertex(usize),
}

/// A static triangle mesh (in the collider's local frame) ready for signed-distance queries.
/// Meant for closed, consistently wound meshes (outward normals counter-clockwise); open
/// meshes work as two-sided shells only where the query point is on the front side.
#[derive(Clone, Debug)]
pub struct TriangleMesh {
    positions: Vec<DVec3>,
    triangles: Vec<[u32; 3]>,
    face_normals: Vec<DVec3>,
    edge_normals: Vec<[DVec3; 3]>,
    vertex_normals: Vec<DVec3>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

/// The closest mesh point to a query and the signed distance (positive outside).
#[derive(Clone, Copy, Debug)]
pub struct MeshContact {
    /// Signed distance, metres (positive on the side the normals point to).
    pub distance: f64,
    /// Unit outward normal at the contact (from the closest point towards an outside query).
    pub normal: DVec3,
}

impl TriangleMesh {
    /// Builds the mesh and its BVH. Degenerate triangles are dropped; `None` if no triangle
    /// is left or an index is out of range or a coordinate is not finite.
    pub fn new(positions: Vec<DVec3>, triangles: &[[u32; 3]]) -> Option<Self> {
        if positions.iter().any(|p| !p.is_finite()) {
            return None;
        }
        let n = positions.len();
        let mut tris = Vec::with_capacity(triangles.len());
        let mut face_normals = Vec::with_capacity(triangles.len());
        for t in triangles {
            if t.iter().any(|&i| i as usize >= n) {
                return None;
            }
            let [a, b, c] = t.map(|i| positions[i as usize]);
            let cr = (b - a).cross(c - a);
            if cr.length() > DEGENERATE_AREA {
                tris.push(*t);
                face_normals.push(cr.normalize());
            }
        }
        if tris.is_empty() {
            return None;
        }
        // Pseudo-normals: edges get the sum of their (one or two) faces' normals, vertices the
        // incident face normals weighted by the incident angle (Bærentzen and Aanæs, eq. 2).
        let mut edge_sum: HashMap<(u32, u32), DVec3> = HashMap::new();
        let mut vertex_normals = vec![DVec3::ZERO; n];
        for (t, fnorm) in tris.iter().zip(&face_normals) {
            for k in 0..3 {
                let (i, j) = (t[k], t[(k + 1) % 3]);
                *edge_sum.entry((i.min(j), i.max(j))).or_insert(DVec3::ZERO) += *fnorm;
                let p = positions[t[k] as usize];
                let e1 = (positions[t[(k + 1) % 3] as usize] - p).normalize_or_zero();
                let e2 = (positions[t[(k + 2) % 3] as usize] - p).normalize_or_zero();
                let angle = e1.dot(e2).clamp(-1.0, 1.0).acos();
                vertex_normals[t[k] as usize] += angle * *fnorm;
            }
        }
        let edge_normals = tris
            .iter()
            .zip(&face_normals)
            .map(|(t, fnorm)| {
                std::array::from_fn(|k| {
                    let (i, j) = (t[k], t[(k + 1) % 3]);
                    edge_sum.get(&(i.min(j), i.max(j))).copied().unwrap_or(*fnorm).normalize_or(*fnorm)
                })
            })
            .collect();
        for v in &mut vertex_normals {
            *v = v.normalize_or_zero();
        }
        let mut mesh = Self {
            positions,
            triangles: tris,
            face_normals,
            edge_normals,
            vertex_normals,
            order: Vec::new(),
            nodes: Vec::new(),
        };
        mesh.build_bvh();
        Some(mesh)
    }

    /// An axis-aligned box `[min, max]` with outward-facing triangles (12 triangles).
    pub fn cuboid(min: DVec3, max: DVec3) -> Option<Self> {
        let p = |x: bool, y: bool, z: bool| {
            DVec3::new(
                if x { max.x } else { min.x },
                if y { max.y } else { min.y },
                if z { max.z } else { min.z },
            )
        };
        let positions: Vec<DVec3> = (0..8).map(|i| p(i & 1 != 0, i & 2 != 0, i & 4 != 0)).collect();
        // Corner index = x + 2y + 4z; each face counter-clockwise seen from outside.
        let quads: [[u32; 4]; 6] =
            [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let tris: Vec<[u32; 3]> =
            quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect();
        Self::new(positions, &tris)
    }

    /// A mesh from loaded mesh data (positions in the collider's local frame).
    pub fn from_mesh_data(m: &inlay_io::MeshData) -> Option<Self> {
        let positions =
            m.positions.iter().map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)).collect();
        Self::new(positions, &m.indices)
    }

    /// Number of (non-degenerate) triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    fn bounds(&self, tris: &[u32]) -> (DVec3, DVec3) {
        let mut lo = DVec3::splat(f64::INFINITY);
        let mut hi = DVec3::splat(f64::NEG_INFINITY);
        for &t in tris {
            for &i in &self.triangles[t as usize] {
                lo = lo.min(self.positions[i as usize]);
                hi = hi.max(self.positions[i as usize]);
            }
        }
        (lo, hi)
    }

    /// Top-down build with a median split on the longest axis of the centroids' box.
    fn build_bvh(&mut self) {
        self.order = (0..self.triangles.len() as u32).collect();
        let centroid = |m: &Self, t: u32| {
            let [a, b, c] = m.triangles[t as usize].map(|i| m.positions[i as usize]);
            (a + b + c) / 3.0
        };
        let (lo, hi) = self.bounds(&self.order);
        self.nodes.push(Node { min: lo, max: hi, first: 0, count: self.order.len() as u32 });
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let Node { first, count, .. } = self.nodes[ni];
            if (count as usize) <= LEAF_SIZE {
                continue;
            }
            let range = first as usize..(first + count) as usize;
            let mut clo = DVec3::splat(f64::INFINITY);
            let mut chi = DVec3::splat(f64::NEG_INFINITY);
            for &t in &self.order[range.clone()] {
                let c = centroid(self, t);
                clo = clo.min(c);
                chi = chi.max(c);
            }
            let ext = chi - clo;
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            let mid = range.len() / 2;
            let mut slice = std::mem::take(&mut self.order);
            slice[range.clone()].select_nth_unstable_by(mid, |&a, &b| {
                centroid(self, a)[axis].total_cmp(&centroid(self, b)[axis])
            });
            self.order = slice;
            let left = self.nodes.len();
            let (l_first, l_count) = (first, mid as u32);
            let (r_first, r_count) = (first + mid as u32, count - mid as u32);
            for (f, c) in [(l_first, l_count), (r_first, r_count)] {
                let (lo, hi) = self.bounds(&self.order[f as usize..(f + c) as usize]);
                self.nodes.push(Node { min: lo, max: hi, first: f, count: c });
            }
            self.nodes[ni].first = left as u32;
            self.nodes[ni].count = 0;
            stack.push(left);
            stack.push(left + 1);
        }
    }

    /// The closest point of the mesh to `p` if it lies within `max_distance`, with the signed
    /// distance (sign from the pseudo-normal of the closest feature).
    pub fn closest(&self, p: DVec3, max_distance: f64) -> Option<MeshContact> {
        let mut best_d2 = max_distance * max_distance;
        let mut best: Option<(u32, DVec3, Feature)> = None;
        let mut stack = [0u32; 64];
        let mut top = 1usize;
        while top > 0 {
            top -= 1;
            let node = self.nodes[stack[top] as usize];
            let q = p.clamp(node.min, node.max);
            if (q - p).length_squared() > best_d2 {
                continue;
            }
            if node.count == 0 {
                if top + 2 <= stack.len() {
                    stack[top] = node.first;
                    stack[top + 1] = node.first + 1;
                    top += 2;
                }
                continue;
            }
            for &t in &self.order[node.first as usize..(node.first + node.count) as usize] {
                let [a, b, c] = self.triangles[t as usize].map(|i| self.positions[i as usize]);
                let (cp, feature) = closest_point_on_triangle(p, a, b, c);
                let d2 = (cp - p).length_squared();
                if d2 <= best_d2 {
                    best_d2 = d2;
                    best = Some((t, cp, feature));
                }
            }
        }
        let (t, cp, feature) = best?;
        let pseudo = match feature {
            Feature::Face => self.face_normals[t as usize],
            Feature::Edge(k) => self.edge_normals[t as usize][k],
            Feature::Vertex(k) => self.vertex_normals[self.triangles[t as usize][k] as usize],
        };
        let offset = p - cp;
        let dist = offset.length();
        let sign = if offset.dot(pseudo) >= 0.0 { 1.0 } else { -1.0 };
        let normal = if dist > 1e-12 { offset / dist * sign } else { pseudo };
        Some(MeshContact { distance: sign * dist, normal })
    }
}

/// The closest point to `p` on triangle `abc` and the feature it lies on, by the Voronoi
/// regions of the vertices, edges and face (Ericson, "Real-Time Collision Detection", 2005,
/// §5.1.5).
fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> (DVec3, Feature) {
    let ab = b - a;
    let ac = c - a;
    let ap = p - a;
    let d1 = ab.dot(ap);
    let d2 = ac.dot(ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, Feature::Vertex(0));
    }
    let bp = p - b;
    let d3 = ab.dot(bp);
    let d4 = ac.dot(bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, Feature::Vertex(1));
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (a + v * ab, Feature::Edge(0));
    }
    let cp = p - c;
    let d5 = ab.dot(cp);
    let d6 = ac.dot(cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, Feature::Vertex(2));
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (a + w * ac, Feature::Edge(2));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (b + w * (c - b), Feature::Edge(1));
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (a + ab * v + ac * w, Feature::Face)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_signed_distance_matches_analytic() {
        let m = TriangleMesh::cuboid(DVec3::splat(-0.5), DVec3::splat(0.5)).expect("box");
        let analytic = |p: DVec3| {
            let q = p.abs() - DVec3::splat(0.5);
            q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
        };
        let mut rng = inlay_core::rng::Pcg32::new(3, 1);
        for _ in 0..2000 {
            let p = DVec3::new(rng.next_f64(), rng.next_f64(), rng.next_f64()) * 2.0 - 1.0;
            let c = m.closest(p, 10.0).expect("within range");
            assert!((c.distance - analytic(p)).abs() < 1e-9, "{p}: {} vs {}", c.distance, analytic(p));
            assert!((c.normal.length() - 1.0).abs() < 1e-9);
        }
        assert!(m.closest(DVec3::new(2.0, 0.0, 0.0), 1.0).is_none());
    }
}
