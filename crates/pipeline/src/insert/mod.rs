//! The insert stage: a scene's synthetic objects put into its plate by differential rendering
//! (Debevec 1998) or its attenuation variant (Karsch et al. 2011), one image or every frame of
//! a sequence.

mod frame;
mod interpolate;
mod progressive;
mod sequence;
mod settings;

use std::time::Instant;

use crate::{Observer, Result};
pub use frame::FrameLayers;
use frame::{board_exposure_scale, insert_frame, prepare_local, read_plate, resize_frame, write_frame};
pub use progressive::{progressive, Refinement};
use settings::{apply_overrides, plate_path, settings};
pub use settings::{Exposure, InsertSettings, Resize, SequenceSettings};

/// Inserts the objects: one plate, or every frame of `s.sequence`. Returns the summary (what
/// `--json` prints). A cancelled run returns [`crate::Error::Cancelled`] saying what was kept.
pub fn run(s: &InsertSettings, observer: &dyn Observer) -> Result<serde_json::Value> {
    // Every output checked before the work: the final (a sequence's by its frame pattern,
    // `DIR/frame_%04d.exr` or the pattern given) and the passes' folder.
    let finals = match &s.sequence {
        Some(_) => std::path::PathBuf::from(sequence::finals_pattern(&s.out)?),
        None => s.out.clone(),
    };
    crate::check_outputs([finals.as_path()], s.passes.as_deref())?;
    match &s.sequence {
        Some(seq) => sequence::run_sequence(s, seq, observer),
        None => run_single(s, observer),
    }
}

/// `inlay insert` of one plate.
fn run_single(a: &InsertSettings, observer: &dyn Observer) -> Result<serde_json::Value> {
    let t_start = Instant::now();
    inlay_io::ImageFormat::from_path(&a.out)?;
    let mut set = settings(a)?;
    let mut scene = inlay_scene::load_scene(&a.scene)?;
    scene.notes.iter().for_each(|n| observer.note(&format!("warning: {n}")));
    apply_overrides(&mut scene, a)?;

    // The plate: linear radiance at the camera's size.
    let plate_file = plate_path(a, &scene)?;
    let mut plate = read_plate(&plate_file, &set, &scene.camera)?;
    // What is given at the plate's full size — the ground polygon's pixels, the reference
    // view's board — is resolved before a smaller insertion scales camera and plate.
    let polygon = prepare_local(&mut scene, &set)?;
    if let Exposure::Board(spec) = &set.exposure {
        let scale = board_exposure_scale(&scene, spec, &set, observer)?;
        set.exposure = Exposure::Given(scale);
    }
    resize_frame(&set, &mut scene.camera, &mut plate, observer)?;
    let (cw, ch) = (scene.camera.width as usize, scene.camera.height as usize);
    let (spp, seed) = (scene.file.render.spp, scene.file.render.seed);
    let scene_albedo = scene_ground_albedo(&scene);
    let r = insert_frame(scene, &plate, polygon.as_ref(), &set, 0, observer).map_err(|e| {
        if e.is_cancelled() {
            crate::Error::Cancelled(format!("{e}: nothing written"))
        } else {
            e
        }
    })?;

    // Outputs.
    let written = write_frame(&a.out, &r, &plate, a.passes.as_deref(), set.response.as_ref())?;
    let total_s = t_start.elapsed().as_secs_f64();
    let pipeline_s = r.unit_s + r.objects_s + r.local_s + r.composite_s;
    let j = serde_json::json!({
        "scene": a.scene, "plate": plate_file, "mode": set.mode.name(), "out": written,
        "width": cw, "height": ch, "spp": spp, "seed": seed,
        "objects_render_s": r.objects_s, "local_render_s": r.local_s, "composite_s": r.composite_s,
        "unit_albedo_render_s": r.unit_s, "exposure_scale": r.scale, "exposure_source": a.exposure.source(),
        "implied_ground_albedo": r.implied_albedo.map(|c| c.to_array()), "smooth_sigma_px": a.smooth, "albedo": if r.albedo_img.is_some() { "plate" } else { "uniform" },
        "ground_polygon": polygon.as_ref().map(|p| p.world_points().iter().map(|v| v.to_array()).collect::<Vec<_>>()),
        "render_and_composite_s": pipeline_s, "total_s": total_s,
        "distortion_outside_px": r.outside,
    });
    let names: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
    observer.note(&format!(
        "inserted ({} mode, {}x{}, {} spp): {}objects {:.2} s + local {:.2} s + composite {:.2} s = {:.2} s \
         ({:.2} s with loading); wrote {}",
        set.mode.name(),
        cw,
        ch,
        spp,
        if r.albedo_img.is_some() {
            format!("unit-albedo local {:.2} s + ", r.unit_s)
        } else {
            String::new()
        },
        r.objects_s,
        r.local_s,
        r.composite_s,
        pipeline_s,
        total_s,
        names.join(", ")
    ));
    observer.note(&exposure_line(a.exposure.source(), r.scale, r.implied_albedo, &scene_albedo));
    if r.outside > 0 {
        observer.note(&format!(
            "note: {} plate pixels see beyond the rendered frame through the lens; they keep the plate",
            r.outside
        ));
    }
    Ok(j)
}

/// The scene's uniform ground albedo, or what stands in for it, for the exposure line.
fn scene_ground_albedo(scene: &inlay_scene::LoadedScene) -> String {
    let from_plate = scene.file.local.as_ref().is_some_and(|l| l.albedo == inlay_scene::AlbedoSource::Plate);
    match scene.file.ground.as_ref() {
        _ if from_plate => "measured from the plate".into(),
        Some(g) if g.texture.is_none() => {
            format!("scene: [{:.3}, {:.3}, {:.3}]", g.albedo[0], g.albedo[1], g.albedo[2])
        }
        Some(_) => "scene: a texture".into(),
        None => "no ground".into(),
    }
}

/// One line on the exposure used and the ground albedo it implies.
pub(crate) fn exposure_line(
    source: &str,
    scale: f32,
    implied: Option<inlay_core::Rgb>,
    scene_albedo: &str,
) -> String {
    match implied {
        Some(a) => format!(
            "exposure: scale {scale:.5} ({source}); at it the plate implies a ground albedo of [{:.3}, {:.3}, {:.3}] ({scene_albedo}){}",
            a.x,
            a.y,
            a.z,
            if a.max_element() > 1.0 { " — above 1: the plate is brighter than the light predicts (exposure or light wrong?)" } else { "" }
        ),
        None => format!("exposure: scale {scale:.5} ({source})"),
    }
}
