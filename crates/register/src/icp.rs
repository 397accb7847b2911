//! Robust trimmed point-to-plane ICP (Chen & Medioni 1992; the point-to-point original is
//! Besl & McKay 1992): measured points are matched to their nearest model sample (k-d tree),
//! the residual is the distance to that sample's tangent plane, the worst matches are trimmed
//! (Chetverikov et al. 2002), the rest weighted by Huber's loss with its scale from the MAD,
//! and Gauss–Newton steps on the 6-DoF twist (or on yaw and x, y for an object resting on
//! the ground) update the pose.

use glam::DVec3;
use nalgebra::{Matrix6, Vector6};
use rayon::prelude::*;

use crate::kdtree::KdTree;
use crate::model::{orthonormalize, rotation_exp, Pose, Samples};

/// Points per parallel chunk: sums are formed per chunk and added in chunk order, so a
/// result does not depend on the thread count.
const CHUNK: usize = 2048;

/// The model's dense surface samples, indexed for nearest-neighbour queries.
#[derive(Clone, Debug)]
pub struct ModelIndex {
    tree: KdTree,
    normals: Vec<DVec3>,
    /// Mean spacing of the samples (m).
    pub spacing: f64,
}

impl ModelIndex {
    /// Indexes the samples of a surface of `area` m².
    pub fn new(samples: &Samples, area: f64) -> Self {
        let spacing = (area / samples.points.len().max(1) as f64).sqrt();
        Self { tree: KdTree::new(&samples.points), normals: samples.normals.clone(), spacing }
    }

    /// The samples.
    pub fn points(&self) -> &[DVec3] {
        self.tree.points()
    }

    /// The normals of the samples.
    pub fn normals(&self) -> &[DVec3] {
        &self.normals
    }
}

/// The pose parameters ICP may change.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dof {
    /// Rotation and translation.
    Full,
    /// Yaw about the model's Z and translation along the model's X and Y (an object whose Z
    /// stays the world's: resting on the ground).
    Planar,
}

/// ICP settings.
#[derive(Clone, Copy, Debug)]
pub struct IcpOptions {
    /// Most Gauss–Newton iterations.
    pub max_iter: usize,
    /// Fraction of the matched points kept (the best ones).
    pub keep: f64,
    /// Largest point-to-sample distance at the start (m).
    pub gate_m: f64,
    /// Smallest gate (m).
    pub min_gate_m: f64,
    /// Free parameters.
    pub dof: Dof,
    /// Tukey's biweight (c = 4.685 σ, redescending: far matches get no weight) instead of
    /// Huber's loss; for a start already near the optimum.
    pub tukey: bool,
}

/// One correspondence: residual along the model normal, distance to the sample, the point in
/// model coordinates and the sample's normal.
#[derive(Clone, Copy, Debug)]
struct Match {
    r: f64,
    d: f64,
    p: DVec3,
    n: DVec3,
}

fn matches(index: &ModelIndex, points: &[DVec3], model_from_world: &Pose, gate: f64) -> Vec<Match> {
    let mut hints = vec![u32::MAX; points.len()];
    matches_from(index, points, model_from_world, gate, &mut hints)
}

/// The matches within `gate`, each point's search started from its sample in `hints` (its
/// match of the previous iteration, `u32::MAX` for none), which is then updated; the result
/// does not depend on the hints.
fn matches_from(
    index: &ModelIndex,
    points: &[DVec3],
    model_from_world: &Pose,
    gate: f64,
    hints: &mut [u32],
) -> Vec<Match> {
    let g2 = gate * gate;
    points
        .par_chunks(CHUNK)
        .zip(hints.par_chunks_mut(CHUNK))
        .map(|(c, h)| {
            c.iter()
                .zip(h.iter_mut())
                .filter_map(|(&pw, hint)| {
                    let p = model_from_world.apply(pw);
                    let found = index.tree.nearest_from(p, g2, *hint);
                    *hint = found.map_or(u32::MAX, |f| f.0);
                    let (i, d2) = found?;
                    let q = index.tree.points()[i as usize];
                    let n = index.normals[i as usize];
                    Some(Match { r: n.dot(p - q), d: d2.sqrt(), p, n })
                })
                .collect::<Vec<_>>()
        })
        .collect::<Vec<_>>()
        .concat()
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let m = v.len() / 2;
    *v.select_nth_unstable_by(m, f64::total_cmp).1
}

/// The Jacobian row of a point-to-plane residual with respect to a left twist (ω, v) of
/// `model_from_world`: r = n·(p − q), dr/dω = p × n, dr/dv = n.
fn jacobian(m: &Match) -> Vector6<f64> {
    let c = m.p.cross(m.n);
    Vector6::new(c.x, c.y, c.z, m.n.x, m.n.y, m.n.z)
}

/// The result of an ICP run.
#[derive(Clone, Copy, Debug)]
pub struct IcpResult {
    /// `world_from_model`.
    pub pose: Pose,
    /// Iterations run.
    pub iterations: usize,
    /// The last gate (m).
    pub gate_m: f64,
    /// Whether the steps became negligible before `max_iter`.
    pub converged: bool,
}

/// Runs ICP from `start` (`world_from_model`) on the measured `points`.
pub fn icp(index: &ModelIndex, points: &[DVec3], start: Pose, opt: &IcpOptions) -> IcpResult {
    let mut g = start.inverse();
    let mut gate = opt.gate_m.max(opt.min_gate_m);
    let mut iterations = 0;
    let mut converged = false;
    let mut hints = vec![u32::MAX; points.len()];
    while iterations < opt.max_iter {
        iterations += 1;
        let mut ms = matches_from(index, points, &g, gate, &mut hints);
        if ms.len() < 12 {
            break;
        }
        // Trimming: keep the best `keep` fraction by distance.
        let keep_n = ((ms.len() as f64 * opt.keep).ceil() as usize).clamp(6, ms.len());
        if keep_n < ms.len() {
            ms.select_nth_unstable_by(keep_n - 1, |a, b| a.d.total_cmp(&b.d));
            ms.truncate(keep_n);
        }
        // Robust scale from the MAD of the residuals; Huber weights (k = 1.345 σ) or Tukey's
        // biweight (c = 4.685 σ).
        let mut abs_r: Vec<f64> = ms.iter().map(|m| m.r.abs()).collect();
        let sigma = (1.4826 * median(&mut abs_r)).max(1e-6);
        let (k, tc) = (1.345 * sigma, 4.685 * sigma);
        let tukey = opt.tukey;
        let (h, b) = ms
            .par_chunks(CHUNK)
            .map(|c| {
                let mut h = Matrix6::<f64>::zeros();
                let mut b = Vector6::<f64>::zeros();
                for m in c {
                    let a = m.r.abs();
                    let w = if tukey {
                        let u = a / tc;
                        if u < 1.0 {
                            (1.0 - u * u).powi(2)
                        } else {
                            0.0
                        }
                    } else if a <= k {
                        1.0
                    } else {
                        k / a
                    };
                    let j = jacobian(m);
                    h += w * j * j.transpose();
                    b += w * m.r * j;
                }
                (h, b)
            })
            .collect::<Vec<_>>()
            .into_iter()
            .fold((Matrix6::zeros(), Vector6::zeros()), |(h, b), (h2, b2)| (h + h2, b + b2));
        let xi = match opt.dof {
            Dof::Full => {
                let Some(ch) = (h + Matrix6::identity() * 1e-12 * h.trace()).cholesky() else { break };
                -ch.solve(&b)
            }
            Dof::Planar => {
                let ix = [2usize, 3, 4];
                let h3 = nalgebra::Matrix3::from_fn(|r, c| h[(ix[r], ix[c])]);
                let b3 = nalgebra::Vector3::from_fn(|r, _| b[ix[r]]);
                let Some(ch) = (h3 + nalgebra::Matrix3::identity() * 1e-12 * h3.trace()).cholesky() else {
                    break;
                };
                let x = -ch.solve(&b3);
                Vector6::new(0.0, 0.0, x[0], x[1], x[2], 0.0)
            }
        };
        let w = DVec3::new(xi[0], xi[1], xi[2]);
        let v = DVec3::new(xi[3], xi[4], xi[5]);
        let dr = rotation_exp(w);
        g = Pose::new(orthonormalize(dr * g.r), dr * g.t + v);
        // The gate follows the distances of the kept matches (4 robust σ), never below the floor.
        let mut ds: Vec<f64> = ms.iter().map(|m| m.d).collect();
        gate = gate.min(4.0 * 1.4826 * median(&mut ds)).max(opt.min_gate_m);
        if w.length() < 1e-7 && v.length() < 1e-8 {
            converged = true;
            break;
        }
    }
    IcpResult { pose: g.inverse(), iterations, gate_m: gate, converged }
}

/// How well a pose explains the points.
#[derive(Clone, Debug)]
pub struct Fit {
    /// Points matched within the gate.
    pub matched: usize,
    /// Inliers: matched with |residual| ≤ 3 σ.
    pub inliers: usize,
    /// RMS point-to-plane residual of the inliers (m).
    pub rms_m: f64,
    /// Robust σ of the residuals (1.4826 · MAD, m).
    pub sigma_m: f64,
    /// Covariance of the twist (ω, v) of `model_from_world` (left perturbation, model frame):
    /// σ² (JᵀJ)⁻¹ over the inliers; `None` when the normal matrix is singular.
    pub twist_cov: Option<Matrix6<f64>>,
    /// Bounds of the inliers in model coordinates (min, max).
    pub inlier_bounds: (DVec3, DVec3),
}

/// Evaluates a pose on every point: matches within `gate`, inliers within 3 σ (σ from the
/// MAD of the matched residuals, at least `min_sigma`), their RMS and the pose covariance.
pub fn evaluate(index: &ModelIndex, points: &[DVec3], pose: &Pose, gate: f64, min_sigma: f64) -> Fit {
    let g = pose.inverse();
    let ms = matches(index, points, &g, gate);
    let mut abs_r: Vec<f64> = ms.par_iter().map(|m| m.r.abs()).collect();
    let sigma = (1.4826 * median(&mut abs_r)).max(min_sigma);
    // Sums per chunk of the matches, added in chunk order (the same at any thread count).
    let sums: Vec<(Matrix6<f64>, f64, DVec3, DVec3, usize)> = ms
        .par_chunks(CHUNK)
        .map(|c| {
            let mut h = Matrix6::<f64>::zeros();
            let mut ss = 0.0;
            let mut lo = DVec3::splat(f64::INFINITY);
            let mut hi = DVec3::splat(f64::NEG_INFINITY);
            let mut n = 0;
            for m in c.iter().filter(|m| m.r.abs() <= 3.0 * sigma) {
                let j = jacobian(m);
                h += j * j.transpose();
                ss += m.r * m.r;
                lo = lo.min(m.p);
                hi = hi.max(m.p);
                n += 1;
            }
            (h, ss, lo, hi, n)
        })
        .collect();
    let mut h = Matrix6::<f64>::zeros();
    let mut ss = 0.0;
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    let mut n = 0;
    for (h2, ss2, lo2, hi2, n2) in sums {
        h += h2;
        ss += ss2;
        lo = lo.min(lo2);
        hi = hi.max(hi2);
        n += n2;
    }
    let rms = if n > 0 { (ss / n as f64).sqrt() } else { f64::NAN };
    let var = if n > 6 { ss / (n - 6) as f64 } else { f64::NAN };
    let twist_cov = h.try_inverse().map(|hi| hi * var).filter(|c| c.iter().all(|v| v.is_finite()));
    Fit { matched: ms.len(), inliers: n, rms_m: rms, sigma_m: sigma, twist_cov, inlier_bounds: (lo, hi) }
}

/// A score comparable across poses (MSAC, Torr & Zisserman 2000): Σ max(0, 1 − (d/τ)²) over
/// the points, d the distance to the nearest model sample.
pub fn score(index: &ModelIndex, points: &[DVec3], pose: &Pose, tau: f64) -> f64 {
    let g = pose.inverse();
    let t2 = tau * tau;
    points
        .par_chunks(CHUNK)
        .map(|c| {
            c.iter()
                .filter_map(|&pw| index.tree.nearest(g.apply(pw), t2).map(|(_, d2)| 1.0 - d2 / t2))
                .sum::<f64>()
        })
        .collect::<Vec<f64>>()
        .iter()
        .sum()
}
