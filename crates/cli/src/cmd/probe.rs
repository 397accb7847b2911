//! `inlay probe`: unwrap a mirror-ball photo or convert an environment map; extract lights.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use glam::DMat3;
use inlay_probe::perspective::{unwrap_ball_oriented, Intrinsics, PerspectiveBall};
use inlay_probe::resample::DEFAULT_SUPERSAMPLE;
use inlay_probe::{
    convert, detect_ball, extract_lights, merge_two_views, unwrap_ball, BallCircle, LightOptions, Mapping,
};

/// Turn a light probe into an environment map in the world frame.
///
/// With `--circle CX,CY,R` the input is a photo of a mirrored ball (an HDR radiance map from
/// `inlay hdr`, or any image) and the ball inside that circle is unwrapped (orthographic
/// mirror-sphere model; pixel centres at integers, top-left pixel (0, 0)). Without it the input
/// is an environment map in mapping `--from` and is converted. `--rotate DEG` turns the map
/// about +Z (counter-clockwise seen from above). `--lights FILE` extracts bright sources as
/// distant lights (the scene's `lights` JSON shape) and removes their energy from the map unless
/// `--keep-lights`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mirror-ball photo (with --circle) or environment map (mapping --from).
    pub input: PathBuf,
    /// Output environment map (.exr, .hdr, .pfm).
    #[arg(long)]
    pub out: PathBuf,
    /// The ball's circle in the photo: CX,CY,R in pixels, or `auto` to find it.
    #[arg(long)]
    pub circle: Option<String>,
    /// A second mirror-ball photo taken from about `--second-angle` degrees further round
    /// (counter-clockwise seen from above); it replaces the first view's photographer and blind
    /// spot. Needs --circle (and --second-circle when its ball is elsewhere).
    #[arg(long)]
    pub second: Option<PathBuf>,
    /// Nominal angle of the second view, degrees (refined by registration).
    #[arg(long, default_value_t = 90.0)]
    pub second_angle: f64,
    /// The ball's circle in the second photo, or `auto` (default: the first's).
    #[arg(long)]
    pub second_circle: Option<String>,
    /// Camera JSON of the ball photo (`inlay calibrate` output; lens distortion must already be
    /// removed): selects the exact perspective reflection model, and its pose (`R`) orients the
    /// probe in the world frame (the calibration board's), tilt included; `--rotate` then adds a
    /// turn about world +Z.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Focal length of the ball photo in pixels (principal point at the image centre): selects
    /// the exact perspective reflection model. Without --camera or --focal-px the ball is
    /// treated as seen orthographically (a long lens).
    #[arg(long)]
    pub focal_px: Option<f64>,
    /// Mapping of the input when it is an environment map: latlong, angular, mirrorball, cube.
    #[arg(long, default_value = "latlong")]
    pub from: String,
    /// Mapping of the output: latlong, angular, mirrorball, cube.
    #[arg(long, default_value = "latlong")]
    pub format: String,
    /// Output width in pixels (default: 1024 for lat-long, 512 for disc maps, 6·256 for cube);
    /// the height follows from the mapping.
    #[arg(long)]
    pub width: Option<usize>,
    /// Rotation about +Z, degrees.
    #[arg(long, default_value_t = 0.0)]
    pub rotate: f64,
    /// Sub-pixel samples per axis.
    #[arg(long, default_value_t = DEFAULT_SUPERSAMPLE)]
    pub supersample: usize,
    /// Write the extracted lights to this JSON file.
    #[arg(long)]
    pub lights: Option<PathBuf>,
    /// Rescale the brightest light (a sun clipped in every exposure) to give this illuminance
    /// on a surface facing it (map units × sr); needs --lights.
    #[arg(long)]
    pub sun_illuminance: Option<f64>,
    /// Keep the lights' energy in the map (by default it is moved into the lights).
    #[arg(long)]
    pub keep_lights: bool,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

fn out_size(m: Mapping, width: Option<usize>) -> (usize, usize) {
    match m {
        Mapping::LatLong => {
            let w = width.unwrap_or(1024);
            (w, (w / 2).max(1))
        }
        Mapping::Angular | Mapping::MirrorBall => {
            let w = width.unwrap_or(512);
            (w, w)
        }
        Mapping::Cube => {
            let w = width.unwrap_or(6 * 256);
            (w, (w / 6).max(1))
        }
    }
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    if args.sun_illuminance.is_some() && args.lights.is_none() {
        bail!("--sun-illuminance needs --lights FILE");
    }
    let fmt = inlay_io::ImageFormat::from_path(&args.out)?;
    if !fmt.is_linear() {
        bail!("{}: the environment map must be .exr, .hdr or .pfm (linear)", args.out.display());
    }
    let to: Mapping = args.format.parse()?;
    let from: Mapping = args.from.parse()?;
    let parse_circle = |s: &Option<String>, photo: &std::path::Path| -> Result<Option<BallCircle>> {
        match s.as_deref() {
            None => Ok(None),
            Some("auto") => {
                let img = inlay_io::read_rgb(photo)?;
                Ok(Some(detect_ball(&img).with_context(|| format!("{}: finding the ball", photo.display()))?))
            }
            Some(t) => Ok(Some(t.parse()?)),
        }
    };
    let circle = parse_circle(&args.circle, &args.input)?;
    let second_circle = match &args.second {
        Some(p) => parse_circle(&args.second_circle, p)?,
        None => None,
    };
    if args.second.is_some() && circle.is_none() {
        bail!("--second needs --circle (the ball's circle in the first photo)");
    }
    let (w, h) = out_size(to, args.width);
    to.check_size(w, h).context("--width")?;
    let input = inlay_io::read_rgb(&args.input)?;

    // Build the lat-long first when lights are wanted (extraction works on lat-long) or two
    // views are merged.
    let work_map = if args.lights.is_some() || args.second.is_some() { Mapping::LatLong } else { to };
    let (ww, wh) = if work_map == to { (w, h) } else { out_size(Mapping::LatLong, None) };
    // The photo's intrinsics and, from a camera JSON, its camera_from_world rotation.
    let intrinsics =
        |img: &inlay_core::Image<inlay_core::Rgb>| -> Result<Option<(Intrinsics, Option<DMat3>)>> {
            if let Some(p) = &args.camera {
                let text =
                    std::fs::read_to_string(p).with_context(|| format!("{}: cannot read", p.display()))?;
                let cam: inlay_core::PinholeCamera = serde_json::from_str(&text)
                    .with_context(|| format!("{}: not a camera JSON", p.display()))?;
                if (cam.width as usize, cam.height as usize) != (img.width, img.height) {
                    bail!(
                        "{}: camera is {}x{} but the photo is {}x{}",
                        p.display(),
                        cam.width,
                        cam.height,
                        img.width,
                        img.height
                    );
                }
                let (f, c) = (cam.focal(), cam.principal_point());
                let k = Intrinsics { fx: f.x, fy: f.y, cx: c.x, cy: c.y };
                return Ok(Some((k, Some(cam.camera_from_world_rotation()))));
            }
            Ok(args.focal_px.map(|f| {
                let k = Intrinsics {
                    fx: f,
                    fy: f,
                    cx: (img.width as f64 - 1.0) / 2.0,
                    cy: (img.height as f64 - 1.0) / 2.0,
                };
                (k, None)
            }))
        };
    // With a calibrated camera the probe is oriented by the camera's pose (then turned by
    // `rotate` about world +Z); otherwise `rotate` alone orients it.
    let unwrap = |img: &inlay_core::Image<inlay_core::Rgb>,
                  c: BallCircle,
                  rotate: f64|
     -> Result<inlay_core::Image<inlay_core::Rgb>> {
        Ok(match intrinsics(img)? {
            Some((k, pose)) => {
                let ball = PerspectiveBall::new(k, c)?;
                let turn = DMat3::from_rotation_z(rotate.to_radians());
                let world_from_probe = match pose {
                    Some(r) => turn * ball.world_from_probe(r),
                    None => turn,
                };
                unwrap_ball_oriented(img, &ball, world_from_probe, work_map, ww, wh, args.supersample)?
            }
            None => unwrap_ball(img, c, work_map, ww, wh, rotate, args.supersample)?,
        })
    };
    let mut env = match circle {
        Some(c) => unwrap(&input, c, args.rotate).with_context(|| args.input.display().to_string())?,
        None => {
            if args.rotate != 0.0 {
                bail!(
                    "--rotate applies to --circle (ball) input; rotate a map with the scene's rotation_deg"
                );
            }
            convert(&input, from, work_map, ww, wh, args.supersample)
                .with_context(|| args.input.display().to_string())?
        }
    };
    let mut registration = None;
    if let (Some(second), Some(c1)) = (&args.second, circle) {
        let photo2 = inlay_io::read_rgb(second)?;
        let c2 = second_circle.unwrap_or(c1);
        let v2 = unwrap_ball(
            &photo2,
            c2,
            Mapping::LatLong,
            ww,
            wh,
            args.rotate + args.second_angle,
            args.supersample,
        )
        .with_context(|| second.display().to_string())?;
        let m = merge_two_views(&env, &v2, args.second_angle)?;
        env = m.env;
        registration =
            Some(serde_json::json!({"second_angle_deg": m.second_angle_deg, "residual_deg": m.residual_deg}));
        if args.lights.is_none() && to != Mapping::LatLong {
            env = convert(&env, Mapping::LatLong, to, w, h, args.supersample)?;
        }
    }
    let mut lights_json = None;
    if let Some(path) = &args.lights {
        let opts = LightOptions { remove: !args.keep_lights, ..Default::default() };
        let (mut lights, rest) = extract_lights(&env, &opts)?;
        if let Some(e) = args.sun_illuminance {
            let sun = lights.first_mut().context("--sun-illuminance: no light was extracted")?;
            sun.rescale_to_illuminance(e)?;
        }
        env = rest;
        let json = serde_json::to_string_pretty(&lights)?;
        inlay_io::write_atomic(path, |w| {
            std::io::Write::write_all(w, (json + "\n").as_bytes())
                .map_err(|e| inlay_io::IoError::new(path, e))
        })?;
        lights_json = Some(serde_json::to_value(&lights)?);
        if to != Mapping::LatLong {
            env = convert(&env, Mapping::LatLong, to, w, h, args.supersample)?;
        }
    }
    inlay_io::write_rgb(&args.out, &env)?;
    if args.json {
        let summary = serde_json::json!({
            "out": args.out,
            "format": to.name(),
            "width": env.width,
            "height": env.height,
            "source": if circle.is_some() { "mirrorball photo" } else { from.name() },
            "circle": circle,
            "rotate_deg": args.rotate,
            "lights": lights_json,
            "two_view_registration": registration,
        });
        println!("{summary}");
    } else {
        println!(
            "{}: {} {}x{}{}",
            args.out.display(),
            to.name(),
            env.width,
            env.height,
            lights_json
                .as_ref()
                .and_then(|l| l.as_array())
                .map_or(String::new(), |l| format!(", {} lights", l.len()))
        );
    }
    Ok(())
}
