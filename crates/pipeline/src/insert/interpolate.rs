//! In-between frames (`insert --frames A-B --interpolate K`): every K-th frame of the range
//! is rendered in full (a key); a frame between two keys takes its layers (objects, local
//! scene, mask, local coverage) from them by reverse reprojection (Nehab et al. 2007) through
//! the per-frame cameras, and renders only the pixels reprojection cannot give:
//! - where the moving objects (animated, or a mesh per frame) are seen, shadow, reflect or
//!   hide the sky, by a cheap pass ([`inlay_render::reuse::moving_influence`]);
//! - view-dependent surfaces (glossy, mirror, glass: only diffuse reflection looks the same
//!   from another camera);
//! - pixels at a surface discontinuity (their value mixes surfaces another view mixes
//!   differently) where the objects change the plate: elsewhere the change is zero whatever
//!   the mix;
//! - disocclusions: surface points neither key saw, saw on the same surface, or saw at a
//!   pixel it could reuse (one the moving objects changed at the key's time).
//!
//! A rendered pixel takes the sample streams a full render gives it, with the nearer key's
//! splitting factors (its pilot need not run again); a reprojected one blends the two keys,
//! weighted by their nearness in time. Where a synthetic object covers a rendered pixel (its
//! centre sees one, away from the object's edges) the composite is the objects' layer: the
//! render traces the full scene alone there and the local layer (the scene without the
//! objects, which does not move) is reprojected from the keys through the surface behind the
//! object, where they saw it. The keys are the full renders, byte for byte.

use std::time::Instant;

use inlay_composite::reproject::{discontinuities, Footprint, Reprojection, SurfaceView};
use inlay_core::{Image, Rgb};
use inlay_render::reuse::{local_surfaces, moving_influence, surfaces, InfluenceOptions, Surfaces};
use inlay_render::split::SplitMap;
use inlay_render::RenderScene;
use rayon::prelude::*;

use crate::{Observer, Result};

/// A pixel whose radiance the moving objects change by more than this share (the influence
/// estimate averaged over [`INFLUENCE_BOX_PX`]²) is rendered. Measured on `demo --video`
/// (640 px, 24 frames, K = 4; 2026-12-21): 0.1, 0.2 and 0.3 give a final-vs-truth error of
/// 0.00948, 0.00954 and 0.00966 (0.00953 rendering every frame; where the objects change the
/// image 0.02544, 0.02560, 0.02597 against 0.02547), a change this small being below a
/// 16-spp render's own noise there, and render 6.7 %, 5.1 % and 4.6 % of the in-between
/// frames' pixels (with a pixel's margin around all of it; with the margin only where the
/// objects are seen, as below, 0.2 gives 0.00956, 0.02567 and 4.8 %).
const INFLUENCE_THRESHOLD: f32 = 0.2;
/// The square the influence estimate is averaged over (shadows and reflections are estimated
/// per block of about 1/80 of the width).
const INFLUENCE_BOX_PX: usize = 5;

/// Which of the scene's objects move: an animation, or a mesh per frame (`per_frame`, by
/// object; None: any mesh may be one).
pub(super) fn moving_objects(scene: &inlay_scene::LoadedScene, per_frame: Option<&[bool]>) -> Vec<bool> {
    scene
        .file
        .objects
        .iter()
        .enumerate()
        .map(|(i, o)| {
            o.animation.is_some() || per_frame.map_or(o.path.is_some(), |p| p.get(i).copied().unwrap_or(true))
        })
        .collect()
}

/// What the cheap pass finds of one frame.
pub(super) struct Analysis {
    surfaces: Surfaces,
    /// Pixels that must be rendered in this frame whatever the keys hold (and that a key may
    /// not lend): changed by the moving objects, or view-dependent.
    own: Vec<bool>,
    /// Pixels at a surface discontinuity: their value mixes surfaces another view mixes
    /// differently, which only matters where the objects change the plate.
    edges: Vec<bool>,
    /// The surfaces the local scene (without the synthetic objects) shows at the pixel
    /// centres: where the local layer reprojects from.
    local: Surfaces,
    /// Pixels whose local layer a key may lend: its local surface is neither view-dependent
    /// nor at a discontinuity (the local scene does not move: nothing else changes it).
    local_usable: Vec<bool>,
    /// Pixels whose centre sees a synthetic object away from its edges: the composite there
    /// is the objects' layer, so a local layer taken from the keys (not the render's own
    /// samples) costs it nothing.
    covered: Vec<bool>,
    /// Seconds it took.
    pub(super) seconds: f64,
}

/// The cheap pass of frame `frame` of `ds` (its render scenes, camera and keys set): the
/// surfaces at the pixel centres, with and without the synthetic objects, and the moving
/// objects' influence.
pub(super) fn analyse(
    ds: &inlay_render::DifferentialScene,
    moving: &[bool],
    seed: u64,
    frame: u32,
    threads: Option<usize>,
    observer: &dyn Observer,
) -> Result<Analysis> {
    let t0 = Instant::now();
    let scene = &ds.full;
    let s = surfaces(scene, threads)?;
    // The local scene differs only where a synthetic object is seen.
    let on_object: Vec<bool> = s.object.iter().map(|&o| o >= 0).collect();
    let local = local_surfaces(&ds.local, &s, &on_object, threads)?;
    let opts = InfluenceOptions { seed, frame, ..Default::default() };
    let influence = moving_influence(scene, moving, &s, &opts, threads, Some(observer.cancel_flag()))?
        .ok_or_else(|| crate::Error::Cancelled(format!("interrupted while analysing frame {frame}")))?;
    let (w, h) = (s.camera.width as usize, s.camera.height as usize);
    let smooth = box_mean(&influence, w, h, INFLUENCE_BOX_PX / 2);
    let edges = discontinuities(&view(&s));
    // One pixel more around where the moving objects are seen: motion blur and the pixel
    // filter reach over it (the smoothed shadows and reflections need no margin).
    let seen = dilate(&influence.iter().map(|&v| v >= 1.0).collect::<Vec<_>>(), w, h);
    let grown: Vec<bool> = (0..w * h).map(|i| seen[i] || smooth[i] > INFLUENCE_THRESHOLD).collect();
    let own = (0..w * h).map(|i| grown[i] || s.view_dependent[i]).collect();
    let local_edges = discontinuities(&view(&local));
    let local_usable = (0..w * h).map(|i| !local.view_dependent[i] && !local_edges[i]).collect();
    let covered = (0..w * h).map(|i| on_object[i] && !edges[i]).collect();
    Ok(Analysis {
        surfaces: s,
        own,
        edges,
        local,
        local_usable,
        covered,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

fn view(s: &Surfaces) -> SurfaceView<'_> {
    SurfaceView { camera: &s.camera, position: &s.position, normal: &s.normal }
}

/// The pixels within one pixel (3×3) of a set one.
fn dilate(v: &[bool], w: usize, h: usize) -> Vec<bool> {
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            (y.saturating_sub(1)..(y + 2).min(h))
                .any(|yy| (x.saturating_sub(1)..(x + 2).min(w)).any(|xx| v[yy * w + xx]))
        })
        .collect()
}

/// The mean over the (2r + 1)² square around each pixel (clipped at the edges).
fn box_mean(v: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        (0..w * h)
            .into_par_iter()
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let (c, n) = if horizontal { (x, w) } else { (y, h) };
                let (lo, hi) = (c.saturating_sub(r), (c + r).min(n - 1));
                let sum: f32 =
                    (lo..=hi).map(|k| if horizontal { src[y * w + k] } else { src[k * w + x] }).sum();
                sum / (hi - lo + 1) as f32
            })
            .collect()
    };
    pass(&pass(v, true), false)
}

/// A rendered key frame, kept for the frames between it and the next.
pub(super) struct Key {
    frame: u32,
    analysis: Analysis,
    /// The pixels a frame may take from it.
    usable: Vec<bool>,
    layers: inlay_io::InsertionLayers,
    /// Its splitting factors (the pilot's choice), lent to the frames near it.
    splits: SplitMap,
}

/// The splitting factors of frame `frame`'s render (the pilot's choice over the image, as a
/// whole render makes it).
pub(super) fn splits(
    scene: &RenderScene,
    seed: u64,
    frame: u32,
    spp: u32,
    threads: Option<usize>,
) -> Result<SplitMap> {
    Ok(SplitMap::for_image(scene, seed, frame, spp, threads)?)
}

impl Key {
    /// Its frame number.
    pub(super) fn frame(&self) -> u32 {
        self.frame
    }

    /// Its splitting factors.
    pub(super) fn splits(&self) -> &SplitMap {
        &self.splits
    }

    /// A key from its analysis, its rendered layers and its splitting factors.
    pub(super) fn new(
        frame: u32,
        analysis: Analysis,
        layers: &inlay_io::InsertionLayers,
        splits: SplitMap,
    ) -> Self {
        // An edge pixel is lent only where the objects changed nothing (the same value in both
        // layers, no coverage): there the mix of surfaces is the plate's own.
        let usable = (0..analysis.own.len())
            .map(|i| !analysis.own[i] && (!analysis.edges[i] || unchanged(layers, i)))
            .collect();
        Self { frame, analysis, usable, layers: layers.clone(), splits }
    }
}

/// Whether the objects changed nothing at pixel `i` of a key's layers.
fn unchanged(layers: &inlay_io::InsertionLayers, i: usize) -> bool {
    layers.objects.data[i] == layers.local.data[i] && layers.mask.data[i] == 0.0
}

/// How an in-between frame is made: the pixels to render, and for the others where the keys
/// hold them.
pub(super) struct Plan {
    /// Pixels to render.
    pub(super) render: Vec<bool>,
    /// Rendered pixels whose local layer is rendered too (the others take it from the keys).
    pub(super) render_local: Vec<bool>,
    sources: Vec<Sources>,
    /// For the rendered pixels that take their local layer from the keys: where it is.
    local_sources: Vec<(usize, Sources)>,
}

/// Where a reprojected pixel's value comes from: its footprint in the key before and the key
/// after, each with its weight.
type Sources = [Option<(Footprint, f32)>; 2];

impl Plan {
    /// The share of the frame's pixels rendered.
    pub(super) fn rendered_share(&self) -> f64 {
        self.render.iter().filter(|&&r| r).count() as f64 / self.render.len().max(1) as f64
    }
}

/// Plans frame `frame` from its analysis and the keys around it (`next` is None past the
/// range's last key); its time is added to the analysis'. A rendered pixel that a synthetic
/// object covers takes its local layer from the keys where they hold it.
pub(super) fn plan(frame: u32, analysis: &mut Analysis, prev: &Key, next: Option<&Key>) -> Plan {
    let t0 = Instant::now();
    let a = &*analysis;
    let (w, h) = (a.surfaces.camera.width as usize, a.surfaces.camera.height as usize);
    let (target, target_local) = (view(&a.surfaces), view(&a.local));
    fn views(k: &Key) -> (SurfaceView<'_>, SurfaceView<'_>) {
        (view(&k.analysis.surfaces), view(&k.analysis.local))
    }
    let (prev_views, next_views) = (views(prev), next.map(views));
    let from_prev = Reprojection::new(&target, &prev_views.0, &prev.usable);
    let from_next = next.zip(next_views.as_ref()).map(|(k, v)| Reprojection::new(&target, &v.0, &k.usable));
    let local_prev = Reprojection::new(&target_local, &prev_views.1, &prev.analysis.local_usable);
    let local_next = next
        .zip(next_views.as_ref())
        .map(|(k, v)| Reprojection::new(&target_local, &v.1, &k.analysis.local_usable));
    // Nearer keys weigh more (linear in time).
    let (w_prev, w_next) = match next {
        Some(n) => {
            let span = (n.frame - prev.frame) as f32;
            ((n.frame - frame) as f32 / span, (frame - prev.frame) as f32 / span)
        }
        None => (1.0, 0.0),
    };
    let blend = |fa: Option<Footprint>, fb: Option<Footprint>| -> Sources {
        match (fa, fb) {
            (Some(fa), Some(fb)) => [Some((fa, w_prev)), Some((fb, w_next))],
            // One key alone carries all the weight.
            (Some(fa), None) => [Some((fa, 1.0)), None],
            (None, Some(fb)) => [None, Some((fb, 1.0))],
            (None, None) => [None, None],
        }
    };
    let (render, sources): (Vec<bool>, Vec<Sources>) = (0..w * h)
        .into_par_iter()
        .map(|i| {
            // A pixel the frame renders anyway needs no footprint.
            if a.own[i] {
                return (true, [None, None]);
            }
            let src = blend(from_prev.footprint(i), from_next.as_ref().and_then(|r| r.footprint(i)));
            // An edge pixel is reprojected only from pixels the objects left unchanged.
            let keys = [prev, next.unwrap_or(prev)];
            let edge_ok = !a.edges[i]
                || src.iter().zip(keys).all(|(s, k)| {
                    s.is_none_or(|(fp, _)| {
                        (0..4).all(|t| fp.weights[t] == 0.0 || unchanged(&k.layers, fp.pixels[t] as usize))
                    })
                });
            (src.iter().all(Option::is_none) || !edge_ok, src)
        })
        .unzip();
    // Rendered pixels an object covers take their local layer from the keys where they hold it.
    let local_sources: Vec<(usize, Sources)> = (0..w * h)
        .into_par_iter()
        .filter(|&i| a.own[i] && a.covered[i] && a.local_usable[i])
        .filter_map(|i| {
            let src = blend(local_prev.footprint(i), local_next.as_ref().and_then(|r| r.footprint(i)));
            src.iter().any(Option::is_some).then_some((i, src))
        })
        .collect();
    let mut render_local = render.clone();
    for (i, _) in &local_sources {
        render_local[*i] = false;
    }
    let plan = Plan { render, render_local, sources, local_sources };
    analysis.seconds += t0.elapsed().as_secs_f64();
    plan
}

/// The frame's layers: the rendered pixels as rendered (their local layer, where the plan
/// took it from the keys, reprojected), the others reprojected from the keys.
pub(super) fn fill(plan: &Plan, prev: &Key, next: Option<&Key>, rendered: &mut inlay_io::InsertionLayers) {
    let keys = [Some(prev), next];
    let values: Vec<Option<(Rgb, Rgb, f32, f32)>> = plan
        .sources
        .par_iter()
        .zip(&plan.render)
        .map(|(src, &rendered)| {
            if rendered {
                return None;
            }
            let (mut o, mut l, mut m, mut a) = (Rgb::ZERO, Rgb::ZERO, 0.0f32, 0.0f32);
            for (k, s) in keys.iter().zip(src) {
                if let (Some(k), Some((fp, wgt))) = (k, s) {
                    o += fp.sample(&k.layers.objects) * *wgt;
                    l += fp.sample(&k.layers.local) * *wgt;
                    m += fp.sample(&k.layers.mask) * *wgt;
                    a += fp.sample(&k.layers.local_alpha) * *wgt;
                }
            }
            Some((o, l, m, a))
        })
        .collect();
    for (i, v) in values.into_iter().enumerate() {
        if let Some((o, l, m, a)) = v {
            rendered.objects.data[i] = o;
            rendered.local.data[i] = l;
            rendered.mask.data[i] = m;
            rendered.local_alpha.data[i] = a;
        }
    }
    // Rendered pixels without their local layer: the keys' local layer there.
    for (i, src) in &plan.local_sources {
        let (mut l, mut a) = (Rgb::ZERO, 0.0f32);
        for (k, s) in keys.iter().zip(src) {
            if let (Some(k), Some((fp, wgt))) = (k, s) {
                l += fp.sample(&k.layers.local) * *wgt;
                a += fp.sample(&k.layers.local_alpha) * *wgt;
            }
        }
        rendered.local.data[*i] = l;
        rendered.local_alpha.data[*i] = a;
    }
}

/// The image of which pixels were rendered (white; grey: the objects' layer alone, the local
/// layer from the keys) and reprojected (black), for a person to look at beside the passes.
pub(super) fn rendered_image(plan: &Plan, w: usize, h: usize) -> Image<f32> {
    let data = plan
        .render
        .iter()
        .zip(&plan.render_local)
        .map(|(&r, &l)| match (r, l) {
            (true, true) => 1.0,
            (true, false) => 0.5,
            _ => 0.0,
        })
        .collect();
    Image { width: w, height: h, data }
}
