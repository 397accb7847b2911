//! A progressive insertion (the studio's live preview): one plate, its scene built and its
//! splitting pilot run once, then passes of more samples each (the samples after the last
//! pass's), their layers averaged by sample count and composited after every pass: each
//! refinement is the insertion at the samples so far, as one render of that many would be.

use std::path::PathBuf;
use std::time::Instant;

use super::frame::{
    composite_frame, prepare_local, read_plate, render_frame, resize_frame, write_frame, Reuse,
};
use super::settings::{apply_overrides, plate_path, settings, Exposure, InsertSettings};
use crate::{bail, Observer, Result};

/// One refinement of a progressive insertion, as written.
#[derive(Clone, Debug)]
pub struct Refinement {
    /// Its index (0 first).
    pub level: usize,
    /// Samples per pixel so far.
    pub spp: u32,
    /// The final and its passes, as written.
    pub written: Vec<PathBuf>,
    /// Seconds since the insertion started.
    pub seconds: f64,
}

/// Inserts `a`'s objects into its plate in passes of `passes[k]` samples per pixel; after
/// each, writes the final of the samples so far to `out_of(k)` (and its passes into
/// `passes_of(k)` when given) and calls `each`. Stops early, with no error, when the observer
/// cancels.
pub fn progressive(
    a: &InsertSettings,
    passes: &[u32],
    out_of: &dyn Fn(usize) -> PathBuf,
    passes_of: &dyn Fn(usize) -> Option<PathBuf>,
    observer: &dyn Observer,
    each: &mut dyn FnMut(&Refinement),
) -> Result<()> {
    let t0 = Instant::now();
    if passes.is_empty() || passes.contains(&0) {
        bail!("a progressive insertion needs passes of at least one sample each, got {passes:?}");
    }
    let mut set = settings(a)?;
    let mut scene = inlay_scene::load_scene(&a.scene)?;
    apply_overrides(&mut scene, a)?;
    let plate_file = plate_path(a, &scene)?;
    let mut plate = read_plate(&plate_file, &set, &scene.camera)?;
    let polygon = prepare_local(&mut scene, &set)?;
    if let Exposure::Board(spec) = &set.exposure {
        let scale = super::frame::board_exposure_scale(&scene, spec, &set, observer)?;
        set.exposure = Exposure::Given(scale);
    }
    resize_frame(&set, &mut scene.camera, &mut plate, observer)?;
    // Built once; the pilot chooses the splitting for the samples of all passes.
    let total: u32 = passes.iter().sum();
    let seed = scene.file.render.seed;
    let ds = inlay_render::DifferentialScene::build_frame(&scene, 0);
    let splits = super::interpolate::splits(&ds.full, seed, 0, total, set.threads)?;
    let mut acc: Option<inlay_io::InsertionLayers> = None;
    let mut done = 0u32;
    for (level, &n) in passes.iter().enumerate() {
        if observer.cancelled() {
            return Ok(());
        }
        // Each refinement takes its count everywhere (its samples continue the last's).
        scene.file.render.spp = n;
        scene.file.render.noise = 0.0;
        let reuse = Reuse {
            scene: Some(ds.clone()),
            splits: Some(&splits),
            first_sample: done,
            ..Default::default()
        };
        let mut layers = match render_frame(&mut scene, &plate, &set, 0, observer, None, reuse) {
            Ok(l) => l,
            Err(e) if e.is_cancelled() => return Ok(()),
            Err(e) => return Err(e),
        };
        // The mean of all samples so far: the passes' means weighted by their counts.
        if let Some(prev) = &acc {
            let (wp, wn) = (done as f32 / (done + n) as f32, n as f32 / (done + n) as f32);
            let l = &mut layers.layers;
            let mix = |a: &mut [inlay_core::Rgb], b: &[inlay_core::Rgb]| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x = *y * wp + *x * wn)
            };
            mix(&mut l.objects.data, &prev.objects.data);
            mix(&mut l.local.data, &prev.local.data);
            let mixf =
                |a: &mut [f32], b: &[f32]| a.iter_mut().zip(b).for_each(|(x, y)| *x = *y * wp + *x * wn);
            mixf(&mut l.mask.data, &prev.mask.data);
            mixf(&mut l.local_alpha.data, &prev.local_alpha.data);
        }
        done += n;
        acc = Some(layers.layers.clone());
        let r = composite_frame(&scene, &plate, polygon.as_ref(), &set, 0, observer, layers)?;
        let out = out_of(level);
        let written = write_frame(&out, &r, &plate, passes_of(level).as_deref(), set.response.as_ref())?;
        each(&Refinement { level, spp: done, written, seconds: t0.elapsed().as_secs_f64() });
    }
    Ok(())
}
