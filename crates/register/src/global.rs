//! The global start without a prior: Fast Point Feature Histograms (Rusu, Blodow & Beetz 2009)
//! on voxel-sampled key points of model and scene, correspondences by nearest feature, then
//! RANSAC (Fischler & Bolles 1981) over triples of correspondences with an edge-length
//! pre-check, each hypothesis solved by Kabsch/Horn (Horn 1987) and scored by its inliers.

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use crate::kdtree::KdTree;
use crate::model::Pose;
use crate::rng::Rng;

/// Histogram bins per angle (α, φ, θ).
const BINS: usize = 11;
/// Feature length (three histograms).
pub const FEATURE: usize = 3 * BINS;

/// Key points with normals and their FPFH descriptors.
#[derive(Clone, Debug)]
pub struct Features {
    /// Key point positions.
    pub points: Vec<DVec3>,
    /// Their unit normals.
    pub normals: Vec<DVec3>,
    /// One descriptor per point (each sub-histogram sums to 100).
    pub hist: Vec<[f32; FEATURE]>,
}

/// The Darboux-frame angles of a point pair (Rusu et al. 2008), binned into one simplified
/// point feature histogram per point (SPFH), then the FPFH: SPFH(p) + mean of the
/// neighbours' SPFH weighted by 1/distance (Rusu et al. 2009, eq. 3).
pub fn fpfh(points: &[DVec3], normals: &[DVec3], radius: f64) -> Features {
    let tree = KdTree::new(points);
    let neigh: Vec<Vec<u32>> = points
        .par_iter()
        .enumerate()
        .map(|(i, &p)| {
            let mut v = Vec::new();
            tree.within(p, radius, &mut v);
            v.retain(|&j| j as usize != i);
            v.sort_unstable();
            v
        })
        .collect();
    let spfh: Vec<[f32; FEATURE]> = (0..points.len())
        .into_par_iter()
        .map(|i| {
            let mut h = [0f32; FEATURE];
            for &j in &neigh[i] {
                let j = j as usize;
                if let Some((a, f, t)) = pair_angles(points[i], normals[i], points[j], normals[j]) {
                    let bin = |x: f64, lo: f64, hi: f64| {
                        (((x - lo) / (hi - lo) * BINS as f64) as usize).min(BINS - 1)
                    };
                    h[bin(a, -1.0, 1.0)] += 1.0;
                    h[BINS + bin(f, -1.0, 1.0)] += 1.0;
                    h[2 * BINS + bin(t, -std::f64::consts::PI, std::f64::consts::PI)] += 1.0;
                }
            }
            let n = neigh[i].len().max(1) as f32;
            h.iter_mut().for_each(|v| *v *= 100.0 / n);
            h
        })
        .collect();
    let hist = (0..points.len())
        .into_par_iter()
        .map(|i| {
            let mut h = spfh[i];
            let k = neigh[i].len();
            if k > 0 {
                let mut acc = [0f32; FEATURE];
                for &j in &neigh[i] {
                    let w = 1.0 / (points[i] - points[j as usize]).length().max(1e-9) as f32;
                    for (a, s) in acc.iter_mut().zip(spfh[j as usize].iter()) {
                        *a += w * s;
                    }
                }
                for (v, a) in h.iter_mut().zip(acc) {
                    *v += a / k as f32;
                }
            }
            // Each sub-histogram back to a sum of 100.
            for b in 0..3 {
                let s: f32 = h[b * BINS..(b + 1) * BINS].iter().sum();
                if s > 0.0 {
                    h[b * BINS..(b + 1) * BINS].iter_mut().for_each(|v| *v *= 100.0 / s);
                }
            }
            h
        })
        .collect();
    Features { points: points.to_vec(), normals: normals.to_vec(), hist }
}

/// (α, φ, θ) of a pair; the source is the point whose normal makes the smaller angle with the
/// line joining them (Rusu's choice, so the feature does not depend on the pair's order).
fn pair_angles(p1: DVec3, n1: DVec3, p2: DVec3, n2: DVec3) -> Option<(f64, f64, f64)> {
    let d = p2 - p1;
    let len = d.length();
    if len < 1e-12 {
        return None;
    }
    let d = d / len;
    let (ns, nt, d) = if n1.dot(d).abs() >= n2.dot(d).abs() { (n1, n2, d) } else { (n2, n1, -d) };
    let u = ns;
    let v = u.cross(d);
    let vl = v.length();
    if vl < 1e-12 {
        return None;
    }
    let v = v / vl;
    let w = u.cross(v);
    Some((v.dot(nt), u.dot(d), w.dot(nt).atan2(u.dot(nt))))
}

fn feature_d2(a: &[f32; FEATURE], b: &[f32; FEATURE]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Correspondences (model index, scene index): every scene key point's nearest model
/// feature, and every model key point's nearest scene feature (brute force in feature space).
pub fn correspondences(model: &Features, scene: &Features) -> Vec<(u32, u32)> {
    let nearest = |q: &[f32; FEATURE], set: &[[f32; FEATURE]]| -> u32 {
        let mut best = (f32::INFINITY, 0u32);
        for (j, h) in set.iter().enumerate() {
            let d = feature_d2(q, h);
            if d < best.0 {
                best = (d, j as u32);
            }
        }
        best.1
    };
    let mut c: Vec<(u32, u32)> =
        scene.hist.par_iter().enumerate().map(|(s, h)| (nearest(h, &model.hist), s as u32)).collect();
    let back: Vec<(u32, u32)> =
        model.hist.par_iter().enumerate().map(|(m, h)| (m as u32, nearest(h, &scene.hist))).collect();
    c.extend(back);
    c.sort_unstable();
    c.dedup();
    c
}

/// The rotation and translation minimising Σ|R·aᵢ + t − bᵢ|² (Kabsch 1976 / Horn 1987, SVD of
/// the cross-covariance with the reflection fixed).
pub fn kabsch(a: &[DVec3], b: &[DVec3]) -> Option<Pose> {
    let n = a.len() as f64;
    if a.len() < 3 {
        return None;
    }
    let ca = a.iter().copied().sum::<DVec3>() / n;
    let cb = b.iter().copied().sum::<DVec3>() / n;
    let mut h = nalgebra::Matrix3::<f64>::zeros();
    for (p, q) in a.iter().zip(b) {
        let x = *p - ca;
        let y = *q - cb;
        h += nalgebra::Vector3::new(y.x, y.y, y.z) * nalgebra::RowVector3::new(x.x, x.y, x.z);
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = nalgebra::Matrix3::<f64>::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let r = DMat3::from_cols_array(&[
        r[(0, 0)],
        r[(1, 0)],
        r[(2, 0)],
        r[(0, 1)],
        r[(1, 1)],
        r[(2, 1)],
        r[(0, 2)],
        r[(1, 2)],
        r[(2, 2)],
    ]);
    r.is_finite().then(|| Pose::new(r, cb - r * ca))
}

/// A RANSAC hypothesis: the pose `world_from_model` and its correspondence inlier count.
#[derive(Clone, Copy, Debug)]
pub struct Hypothesis {
    /// `world_from_model`.
    pub pose: Pose,
    /// Correspondences within the inlier distance.
    pub inliers: usize,
}

/// RANSAC over correspondences: triples whose pairwise edge lengths agree within 10 % (Open3D's
/// edge-length checker, after Buch et al. 2013) and span at least `min_edge`, scored by the
/// number of correspondences within `inlier_d`; stops when the best inlier ratio makes
/// `confidence` reached (the standard N = log(1 − p) / log(1 − w³)), at `max_iter` at most.
/// Iterations run in fixed blocks with seeds from their index, so the result does not depend
/// on the thread count. Returns the best hypotheses (distinct poses), best first, each refit to
/// all its inliers.
#[allow(clippy::too_many_arguments)]
pub fn ransac(
    model: &[DVec3],
    scene: &[DVec3],
    corr: &[(u32, u32)],
    inlier_d: f64,
    min_edge: f64,
    max_iter: usize,
    confidence: f64,
    seed: u64,
) -> Vec<Hypothesis> {
    const BLOCK: usize = 256;
    const WAVE: usize = 8;
    if corr.len() < 3 {
        return Vec::new();
    }
    let d2 = inlier_d * inlier_d;
    let count = |pose: &Pose| -> usize {
        corr.iter()
            .filter(|&&(m, s)| (pose.apply(model[m as usize]) - scene[s as usize]).length_squared() <= d2)
            .count()
    };
    let mut found: Vec<(usize, usize, Pose)> = Vec::new(); // (inliers, iteration, pose)
    let mut done = 0usize;
    let mut needed = max_iter;
    let mut block = 0usize;
    while done < needed.min(max_iter) {
        let blocks: Vec<usize> = (block..block + WAVE).collect();
        block += WAVE;
        let mut wave: Vec<(usize, usize, Pose)> = blocks
            .par_iter()
            .flat_map_iter(|&b| {
                let mut rng = Rng::new(seed ^ (b as u64).wrapping_mul(0x2545_F491_4F6C_DD1D));
                let mut best: Vec<(usize, usize, Pose)> = Vec::new();
                for it in 0..BLOCK {
                    let idx = [rng.below(corr.len()), rng.below(corr.len()), rng.below(corr.len())];
                    if idx[0] == idx[1] || idx[1] == idx[2] || idx[0] == idx[2] {
                        continue;
                    }
                    let a = idx.map(|i| model[corr[i].0 as usize]);
                    let s = idx.map(|i| scene[corr[i].1 as usize]);
                    let mut ok = true;
                    for (x, y) in [(0, 1), (1, 2), (0, 2)] {
                        let la = (a[x] - a[y]).length();
                        let ls = (s[x] - s[y]).length();
                        if la < min_edge || ls < min_edge || la.min(ls) < 0.9 * la.max(ls) {
                            ok = false;
                        }
                    }
                    if !ok {
                        continue;
                    }
                    let Some(pose) = kabsch(&a, &s) else { continue };
                    let n = count(&pose);
                    best.push((n, b * BLOCK + it, pose));
                    best.sort_by(|x, y| y.0.cmp(&x.0).then(x.1.cmp(&y.1)));
                    best.truncate(4);
                }
                best
            })
            .collect();
        found.append(&mut wave);
        found.sort_by(|x, y| y.0.cmp(&x.0).then(x.1.cmp(&y.1)));
        found.truncate(64);
        done += WAVE * BLOCK;
        if let Some(&(n, _, _)) = found.first() {
            let w = n as f64 / corr.len() as f64;
            let p3 = w * w * w;
            if p3 > 0.0 {
                needed =
                    if p3 >= 1.0 { 0 } else { ((1.0 - confidence).ln() / (1.0 - p3).ln()).ceil() as usize };
            }
        }
    }
    // Refit each of the best to its inliers, keep distinct poses.
    let mut out: Vec<Hypothesis> = Vec::new();
    for (_, _, pose) in found {
        let (a, s): (Vec<DVec3>, Vec<DVec3>) = corr
            .iter()
            .filter(|&&(m, s)| (pose.apply(model[m as usize]) - scene[s as usize]).length_squared() <= d2)
            .map(|&(m, s)| (model[m as usize], scene[s as usize]))
            .unzip();
        let pose = kabsch(&a, &s).unwrap_or(pose);
        let inliers = count(&pose);
        let distinct = out.iter().all(|h| {
            let (deg, dt) = h.pose.distance(&pose);
            deg > 10.0 || dt > 2.0 * inlier_d
        });
        if distinct {
            out.push(Hypothesis { pose, inliers });
        }
        if out.len() >= 32 {
            break;
        }
    }
    out.sort_by_key(|h| std::cmp::Reverse(h.inliers));
    out
}
