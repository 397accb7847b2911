//! `inlay undistort`: remove the lens distortion from a photo, or write ST maps of the lens.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use inlay_calibrate::undistort::{keep_all_k, st_maps, undistort_image};
use inlay_calibrate::SIZE_TOLERANCE_PX;
use inlay_composite::PreviewExposure;
use inlay_core::{Distortion, PinholeCamera};
use inlay_pipeline::preview::Look;

/// Undistort a photo with a calibrated camera, or write the lens's ST maps.
///
/// `--out` remaps the image (bilinear, in linear RGB) to the ideal pinhole camera: with the
/// same K (default; corners of the frame that see outside the photo are black) or, with
/// `--keep-all`, a new K that keeps every pixel of the photo; the camera of the result is
/// written beside it as `<OUT stem>.camera.json`. `--stmap OUT.exr` writes the ST maps Nuke's
/// STMap and Blender's Map UV read (s = (x+½)/W, t = 1 − (y+½)/H): the RGB channels hold the
/// undistort map (for each undistorted pixel, where to sample the photo) and the layer
/// `distort` the inverse (for each photo pixel, where to sample an undistorted/CG image).
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The photo (its size must match the camera's).
    pub image: PathBuf,
    /// Camera JSON (`inlay calibrate` output or any scene camera).
    #[arg(long)]
    pub camera: PathBuf,
    /// Undistorted image.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Use a new K that keeps every pixel of the photo instead of the same K.
    #[arg(long)]
    pub keep_all: bool,
    /// ST maps (an `.exr`: the maps are float).
    #[arg(long)]
    pub stmap: Option<PathBuf>,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    if args.out.is_none() && args.stmap.is_none() {
        bail!("nothing to do: give --out and/or --stmap");
    }
    // The outputs' names must say what is written, before any work.
    if let Some(out) = &args.out {
        inlay_io::ImageFormat::from_path(out)?;
    }
    if let Some(st) = &args.stmap {
        if !matches!(inlay_io::ImageFormat::from_path(st), Ok(inlay_io::ImageFormat::Exr)) {
            bail!("--stmap {}: ST maps are float (s, t) written as EXR; name the file .exr", st.display());
        }
    }
    inlay_pipeline::check_outputs(args.out.iter().chain(&args.stmap).map(|p| p.as_path()), None)?;
    let cam = inlay_io::read_camera(&args.camera)?;
    let new_k = if args.keep_all {
        keep_all_k(&cam).context("the distortion cannot be inverted at the image border; drop --keep-all")?
    } else {
        cam.k
    };
    if let Some(out) = &args.out {
        let plate = inlay_io::read_rgb(&args.image)?;
        let (w, h) = (cam.width as usize, cam.height as usize);
        if plate.width.abs_diff(w) > SIZE_TOLERANCE_PX || plate.height.abs_diff(h) > SIZE_TOLERANCE_PX {
            bail!(
                "{}: image is {}x{} but the camera was calibrated at {w}x{h}",
                args.image.display(),
                plate.width,
                plate.height
            );
        }
        let img = undistort_image(&plate, &cam, &new_k);
        inlay_io::write_rgb(out, &img)?;
        // An EXR's picture: an 8-bit source's radiance as it was (exposure 1), an HDR's at the
        // automatic exposure.
        let linear_in = inlay_io::ImageFormat::from_path(&args.image)?.is_linear();
        let exposure = if linear_in { PreviewExposure::Auto } else { PreviewExposure::Scale(1.0) };
        inlay_pipeline::preview::write_rgb_beside(out, &img, Look::Radiance(exposure))?;
        let pinhole = PinholeCamera { k: new_k, dist: Distortion::default(), ..cam.clone() };
        let cam_path = out.with_file_name(format!(
            "{}.camera.json",
            out.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_default()
        ));
        let json = serde_json::to_string_pretty(&pinhole)?;
        inlay_io::write_text(&cam_path, &(json + "\n"))?;
        println!(
            "{} (K fx {:.3} fy {:.3} cx {:.3} cy {:.3}; camera {})",
            out.display(),
            new_k[0][0],
            new_k[1][1],
            new_k[0][2],
            new_k[1][2],
            cam_path.display()
        );
    }
    if let Some(path) = &args.stmap {
        let (und, dis) = st_maps(&cam, &new_k);
        let layer = |name: &str, img: &inlay_core::Image<[f32; 2]>| inlay_io::Layer {
            name: name.into(),
            channels: vec!["R".into(), "G".into(), "B".into()],
            width: img.width,
            height: img.height,
            data: img.data.iter().flat_map(|p| [p[0], p[1], 0.0]).collect(),
        };
        let layers = [layer("beauty", &und), layer("distort", &dis)];
        inlay_io::exr_io::write_exr_layers(path, &layers)?;
        inlay_pipeline::preview::write_layers_beside(path, &layers, PreviewExposure::Scale(1.0))?;
        println!("{} (RGB: undistort map, layer distort: distort map)", path.display());
    }
    Ok(())
}
