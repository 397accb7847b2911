//! Merging two mirror-ball views taken about 90° apart (Debevec 1998 §3.2, "Stitching"): each
//! view is unreliable near its own camera direction (the photographer's reflection) and
//! directly behind the ball (the stretched blind spot); the other view covers both.
//!
//! Steps: (1) both views are unwrapped to world-aligned lat-long maps (view 2 already turned by
//! its nominal angle); (2) the residual turn about +Z is found by an exhaustive search of
//! column shifts of view 2 within ±[`REGISTRATION_SEARCH_DEG`], minimising the mean squared
//! log-luminance difference where both views are trustworthy; (3) the maps are blended with
//! per-view weights that fall smoothly to 0 towards each view's camera and blind-spot
//! directions, so no seam shows.

use glam::Vec3;
use inlay_core::color::luminance;
use inlay_core::{Image, Rgb};
use rayon::prelude::*;

use crate::error::ProbeError;
use crate::mapping::Mapping;

/// Residual rotation searched around the nominal angle, degrees.
pub const REGISTRATION_SEARCH_DEG: f64 = 10.0;
/// A view's weight is 0 within this angle of its blind spot (straight behind the ball) …
pub const BLIND_SPOT_INNER_DEG: f32 = 35.0;
/// … and 1 beyond this angle.
pub const BLIND_SPOT_OUTER_DEG: f32 = 70.0;
/// A view's weight is 0 within this angle of its camera direction (the photographer, camera
/// and tripod reflected around the ball's centre) …
pub const CAMERA_INNER_DEG: f32 = 25.0;
/// … and 1 beyond this angle.
pub const CAMERA_OUTER_DEG: f32 = 45.0;
/// Cap on the squared log difference in the registration cost.
const ROBUST_CAP: f64 = 0.25;
/// Floor added to luminance before taking logs in the registration cost.
const LOG_FLOOR: f32 = 1e-4;

fn smoothstep(lo: f32, hi: f32, x: f32) -> f32 {
    let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Trust in a view whose camera lies in world direction `camera` for direction `d`.
pub fn view_weight(d: Vec3, camera: Vec3) -> f32 {
    let a_cam = d.dot(camera).clamp(-1.0, 1.0).acos().to_degrees();
    let a_blind = 180.0 - a_cam;
    smoothstep(CAMERA_INNER_DEG, CAMERA_OUTER_DEG, a_cam)
        * smoothstep(BLIND_SPOT_INNER_DEG, BLIND_SPOT_OUTER_DEG, a_blind)
}

/// The result of [`merge_two_views`].
#[derive(Clone, Debug)]
pub struct TwoViewMerge {
    /// The blended lat-long map.
    pub env: Image<Rgb>,
    /// The refined angle of view 2 (nominal + residual), degrees.
    pub second_angle_deg: f64,
    /// The residual found by registration, degrees.
    pub residual_deg: f64,
}

/// Camera direction of a view turned by `angle_deg` about +Z (view 1: +X).
fn camera_dir(angle_deg: f64) -> Vec3 {
    let a = angle_deg.to_radians();
    Vec3::new(a.cos() as f32, a.sin() as f32, 0.0)
}

/// Merges two world-aligned lat-long maps of the same size: `view1` from a camera on +X,
/// `view2` from a camera turned by about `second_angle_deg` about +Z (already applied).
pub fn merge_two_views(
    view1: &Image<Rgb>,
    view2: &Image<Rgb>,
    second_angle_deg: f64,
) -> Result<TwoViewMerge, ProbeError> {
    let (w, h) = (view1.width, view1.height);
    if (view2.width, view2.height) != (w, h) || w == 0 || h == 0 {
        return Err(ProbeError::Invalid(format!(
            "the two views must be lat-long maps of one size ({}x{} vs {}x{})",
            w, h, view2.width, view2.height
        )));
    }
    let dirs: Vec<Vec3> = (0..w * h)
        .map(|i| {
            Mapping::LatLong.direction((i % w) as f32 + 0.5, (i / w) as f32 + 0.5, w, h).unwrap_or(Vec3::Z)
        })
        .collect();
    let log1: Vec<f32> = view1.data.iter().map(|p| (luminance(*p).max(0.0) + LOG_FLOOR).ln()).collect();
    let log2: Vec<f32> = view2.data.iter().map(|p| (luminance(*p).max(0.0) + LOG_FLOOR).ln()).collect();
    // (2) Registration: shifting view 2 by k columns turns it by k·360/W degrees about +Z
    // (columns run towards −φ, so a positive turn is a shift to the left).
    let deg_per_col = 360.0 / w as f64;
    let max_k = (REGISTRATION_SEARCH_DEG / deg_per_col).ceil() as i64;
    let cam1 = camera_dir(0.0);
    let cost = |k: i64| -> f64 {
        let cam2 = camera_dir(second_angle_deg + k as f64 * deg_per_col);
        let (mut s, mut n) = (0.0f64, 0.0f64);
        for i in (0..w * h).step_by(3) {
            let d = dirs[i];
            let wgt = view_weight(d, cam1) * view_weight(d, cam2);
            if wgt < 0.5 {
                continue;
            }
            let (x, y) = (i % w, i / w);
            let xs = (x as i64 + k).rem_euclid(w as i64) as usize;
            // Squared log difference, capped so that what one view alone shows (a person who
            // moved, a reflection) cannot dominate.
            let diff = (log1[i] - log2[y * w + xs]) as f64;
            s += wgt as f64 * (diff * diff).min(ROBUST_CAP);
            n += wgt as f64;
        }
        if n > 0.0 {
            s / n
        } else {
            f64::INFINITY
        }
    };
    let costs: Vec<(i64, f64)> = (-max_k..=max_k).into_par_iter().map(|k| (k, cost(k))).collect();
    let (best_k, best_c) =
        costs.iter().copied().fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
    // Sub-column refinement: the vertex of the parabola through the best cost and its two
    // neighbours, so a true turn between two columns is not rounded to the wrong one.
    let at = |k: i64| costs.iter().find(|(kk, _)| *kk == k).map(|(_, c)| *c);
    let frac = match (at(best_k - 1), at(best_k + 1)) {
        (Some(cm), Some(cp)) if cm.is_finite() && cp.is_finite() => {
            let curv = cm - 2.0 * best_c + cp;
            if curv > 0.0 {
                (0.5 * (cm - cp) / curv).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        }
        _ => 0.0,
    };
    let shift = best_k as f64 + frac;
    let residual = shift * deg_per_col;
    let angle = second_angle_deg + residual;
    let cam2 = camera_dir(angle);
    // (3) Blend; where neither view is trusted (cannot happen for views ≥ 60° apart) take
    // the view farther from its blind spot.
    let mut out = vec![Rgb::ZERO; w * h];
    out.par_iter_mut().enumerate().for_each(|(i, px)| {
        let d = dirs[i];
        let (x, y) = (i % w, i / w);
        // View 2 shifted by the fractional column offset (linear interpolation, wrapping).
        let xf = x as f64 + shift;
        let x0 = xf.floor();
        let t = (xf - x0) as f32;
        let xs0 = (x0 as i64).rem_euclid(w as i64) as usize;
        let xs1 = (xs0 + 1) % w;
        let (a, b) = (view1.data[i], view2.data[y * w + xs0] * (1.0 - t) + view2.data[y * w + xs1] * t);
        let (w1, w2) = (view_weight(d, cam1), view_weight(d, cam2));
        *px = if w1 + w2 > 0.0 {
            (a * w1 + b * w2) / (w1 + w2)
        } else if d.dot(cam1) > d.dot(cam2) {
            a
        } else {
            b
        };
    });
    Ok(TwoViewMerge {
        env: Image { width: w, height: h, data: out },
        second_angle_deg: angle,
        residual_deg: residual,
    })
}
