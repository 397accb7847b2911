//! `inlay probe`: unwrap a mirror-ball photo or convert an environment map; extract lights.

use std::path::PathBuf;

use anyhow::{bail, Result};
use inlay_pipeline::probe::{BallCamera, BallReport, Circle, ProbeSettings, SecondView};
use inlay_probe::lights::{DEFAULT_MAX_LIGHTS, DEFAULT_PEAK_FRACTION};
use inlay_probe::resample::DEFAULT_SUPERSAMPLE;
use inlay_probe::{LightOptions, Mapping};

/// Turn a light probe into an environment map in the world frame.
///
/// With `--circle CX,CY,R` the input is a photo of a mirrored ball (an HDR radiance map from
/// `inlay hdr`, or any image) and the ball inside that circle is unwrapped (orthographic
/// mirror-sphere model; pixel centres at integers, top-left pixel (0, 0)); `--circle auto` finds
/// the ball among other round things by how much each looks like a mirror ball, and refuses
/// (asking for `--circle CX,CY,R`) when none does with confidence 0.5 or more. Either way the
/// photo with the circle drawn is written as `circle.png` (`circle_second.png` for --second) in
/// the output's folder: green when accepted, the refused best candidate in red. Without
/// --circle the input is an environment map in mapping `--from` and is converted; its shape must
/// fit (a lat-long map is 2:1), so a photo given without --circle is an error. `--rotate DEG`
/// turns the map about +Z (counter-clockwise seen from above). `--lights FILE` extracts bright
/// sources as distant lights (the scene's `lights` JSON shape) and removes their energy from the
/// map unless `--keep-lights`; `--lights-threshold F` (a fraction of the brightest pixel, default
/// 0.05) and `--max-lights N` (default 4) choose which bright regions become lights.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Mirror-ball photo (with --circle) or environment map (mapping --from).
    pub input: PathBuf,
    /// Output environment map (.exr, .hdr, .pfm).
    #[arg(long)]
    pub out: PathBuf,
    /// The ball's circle in the photo: CX,CY,R in pixels, or `auto` to find it (refused below
    /// confidence 0.5). Writes circle.png in the output's folder.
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
    /// Light threshold, a fraction of the brightest pixel's luminance in (0, 1]: pixels above
    /// it (and above 20 × the median) form lights, each holding the energy above the threshold.
    /// Lower finds dimmer lamps; needs --lights.
    #[arg(long, default_value_t = DEFAULT_PEAK_FRACTION, requires = "lights")]
    pub lights_threshold: f32,
    /// At most this many lights, the most energetic (1..=64; regions holding under 1 % of the
    /// extracted energy are dropped); needs --lights.
    #[arg(long, default_value_t = DEFAULT_MAX_LIGHTS, requires = "lights")]
    pub max_lights: usize,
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

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    let fmt = inlay_io::ImageFormat::from_path(&args.out)?;
    if !fmt.is_linear() {
        bail!("{}: the environment map must be .exr, .hdr or .pfm (linear)", args.out.display());
    }
    if let Some(l) = &args.lights {
        inlay_pipeline::check_json_name(l, "--lights")?;
    }
    let to: Mapping = args.format.parse()?;
    let from: Mapping = args.from.parse()?;
    let camera = match (&args.camera, args.focal_px) {
        (Some(p), _) => BallCamera::Calibrated(Box::new(inlay_io::read_camera(p)?)),
        (None, Some(f)) => BallCamera::FocalPx(f),
        (None, None) => BallCamera::Orthographic,
    };
    let s = ProbeSettings {
        input: args.input.clone(),
        circle: args.circle.as_deref().map(Circle::parse).transpose()?,
        second: match &args.second {
            Some(photo) => Some(SecondView {
                photo: photo.clone(),
                circle: args.second_circle.as_deref().map(Circle::parse).transpose()?,
                angle_deg: args.second_angle,
            }),
            None => None,
        },
        camera,
        from,
        to,
        width: args.width,
        rotate_deg: args.rotate,
        supersample: args.supersample,
        lights: args.lights.as_ref().map(|_| LightOptions {
            peak_fraction: args.lights_threshold,
            max_lights: args.max_lights,
            remove: !args.keep_lights,
            ..Default::default()
        }),
        // The circle pictures go beside the output map.
        picture_dir: Some(
            args.out
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(std::path::Path::new("."))
                .to_path_buf(),
        ),
        sun_illuminance: args.sun_illuminance,
    };
    let pictures = inlay_pipeline::probe::circle_pictures(&s);
    inlay_pipeline::check_outputs(
        [args.out.as_path()]
            .into_iter()
            .chain(args.lights.as_deref())
            .chain(pictures.iter().map(PathBuf::as_path)),
        None,
    )?;
    let observer = crate::util::Terminal::new();
    let made = inlay_pipeline::probe::run(&s, &observer)?;
    drop(observer);
    let env = &made.env;
    let mut lights_json = None;
    if let (Some(path), Some(lights)) = (&args.lights, &made.lights) {
        inlay_pipeline::write_json(path, lights)?;
        lights_json = Some(serde_json::to_value(lights)?);
    }
    inlay_io::write_rgb(&args.out, env)?;
    let auto = inlay_pipeline::preview::Look::Radiance(inlay_composite::PreviewExposure::Auto);
    let picture = inlay_pipeline::preview::write_rgb_beside(&args.out, env, auto)?;
    if args.json {
        let registration =
            made.registration.map(|(a, r)| serde_json::json!({"second_angle_deg": a, "residual_deg": r}));
        let summary = serde_json::json!({
            "out": args.out,
            "format": to.name(),
            "width": env.width,
            "height": env.height,
            "source": if made.circle.is_some() { "mirrorball photo" } else { from.name() },
            "circle": made.circle,
            "ball": made.ball,
            "second_ball": made.second_ball,
            "circle_pictures": made.pictures,
            "rotate_deg": args.rotate,
            "lights": lights_json,
            "two_view_registration": registration,
            "picture": picture,
        });
        println!("{summary}");
    } else {
        let ball = |b: &BallReport| {
            format!(
                "{} ({:.1}, {:.1}) r {:.1}, mirror confidence {:.2}",
                if b.found { "found" } else { "given" },
                b.circle.cx,
                b.circle.cy,
                b.circle.radius,
                b.stats.confidence
            )
        };
        let mut extra = String::new();
        if let Some(b) = &made.ball {
            extra += &format!(", ball {}", ball(b));
        }
        if let Some(b) = &made.second_ball {
            extra += &format!(", second ball {}", ball(b));
        }
        if let Some(n) = lights_json.as_ref().and_then(|l| l.as_array()).map(Vec::len) {
            extra += &format!(", {n} lights");
        }
        for p in &made.pictures {
            extra += &format!("; {}", p.display());
        }
        println!("{}: {} {}x{}{extra}", args.out.display(), to.name(), env.width, env.height);
    }
    Ok(())
}
