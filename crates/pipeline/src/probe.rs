//! The probe stage: a mirror-ball photo (one or two views) or an environment map → an
//! environment map in the world frame, with bright sources extracted as distant lights.
//!
//! With a ball, the circle (given, or found by [`detect_ball`] with a mirror confidence) is drawn
//! on the photo in [`CIRCLE_PNG`] (and [`SECOND_CIRCLE_PNG`]) in the folder
//! [`ProbeSettings::picture_dir`], before anything else is done, so that it can be checked
//! even when the detection is refused. Without a ball, the input's shape must fit its mapping
//! (a lat-long map is 2:1), so that a photo is not silently read as a map.

use std::path::{Path, PathBuf};

use glam::DMat3;
use inlay_core::Intrinsics;
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_probe::detect::score_circle;
use inlay_probe::lights::MAX_LIGHTS;
use inlay_probe::perspective::{unwrap_ball_oriented, PerspectiveBall};
use inlay_probe::resample::{DEFAULT_SUPERSAMPLE, MAX_SUPERSAMPLE};
use inlay_probe::{
    convert, detect_ball, extract_lights, merge_two_views, unwrap_ball, BallCircle, LightOptions, Mapping,
    MirrorStats, ProbeError,
};

use crate::{bail, Context, Observer, Result};

/// Largest angle `--rotate` and `--second-angle` take, degrees (a hundred turns: beyond it a
/// value is a mistake, and its sine and cosine lose precision).
pub const MAX_ANGLE_DEG: f64 = 36_000.0;

/// An angle flag: finite and within ±[`MAX_ANGLE_DEG`].
fn check_angle(flag: &str, deg: f64) -> Result<()> {
    if !(deg.is_finite() && deg.abs() <= MAX_ANGLE_DEG) {
        bail!("{flag} {deg:?}: must be a finite angle in degrees, within ±{MAX_ANGLE_DEG}");
    }
    Ok(())
}

/// Where the ball is in a photo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Circle {
    /// Found by [`detect_ball`].
    Auto,
    /// Given.
    Given(BallCircle),
}

impl Circle {
    /// Parses `auto` or `CX,CY,R`.
    pub fn parse(text: &str) -> Result<Self> {
        if text.trim() == "auto" {
            return Ok(Self::Auto);
        }
        Ok(Self::Given(text.parse()?))
    }

    /// Checks a given circle's numbers (finite, radius positive); `flag` names it.
    fn check(&self, flag: &str) -> Result<()> {
        if let Self::Given(c) = self {
            if !(c.cx.is_finite() && c.cy.is_finite() && c.radius.is_finite() && c.radius > 0.0) {
                bail!("{flag} {},{},{}: CX, CY and R must be finite and R positive", c.cx, c.cy, c.radius);
            }
        }
        Ok(())
    }

    /// The circle in `img` (the photo at `photo`): given, or found. A refused detection is
    /// returned as the error, with the best candidate (if any) for the picture.
    fn resolve(&self, img: &Image<Rgb>) -> std::result::Result<BallReport, ProbeError> {
        match self {
            Self::Given(c) => {
                Ok(BallReport { circle: *c, stats: score_circle(img, *c), found: false, runner_up: None })
            }
            Self::Auto => {
                let d = detect_ball(img)?;
                Ok(BallReport {
                    circle: d.circle,
                    stats: d.stats,
                    found: true,
                    runner_up: Some(d.runner_up_confidence),
                })
            }
        }
    }
}

/// The ball's circle in one photo and how much it looks like a mirror ball.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct BallReport {
    /// The circle.
    pub circle: BallCircle,
    /// Its mirror statistics; `stats.confidence` in [0, 1] (informative for a given circle).
    pub stats: MirrorStats,
    /// Found by `--circle auto` (false: given).
    pub found: bool,
    /// The next best candidate's confidence (found circles).
    pub runner_up: Option<f64>,
}

/// File name of the picture of the first photo's circle.
pub const CIRCLE_PNG: &str = "circle.png";
/// File name of the picture of the second photo's circle.
pub const SECOND_CIRCLE_PNG: &str = "circle_second.png";
/// Colour of an accepted circle in the picture.
const CIRCLE_COLOUR: [u8; 3] = [0, 255, 64];
/// Colour of a refused candidate.
const REFUSED_COLOUR: [u8; 3] = [255, 32, 32];
/// A linear photo is shown with its median luminance at this value (18 % grey), clipped.
const PICTURE_MEDIAN: f32 = 0.18;

/// The picture files written for `s` (the second only with a second view), for checking them
/// up front.
pub fn circle_pictures(s: &ProbeSettings) -> Vec<PathBuf> {
    let Some(dir) = &s.picture_dir else { return Vec::new() };
    if s.circle.is_none() {
        return Vec::new();
    }
    let mut v = vec![dir.join(CIRCLE_PNG)];
    if s.second.is_some() {
        v.push(dir.join(SECOND_CIRCLE_PNG));
    }
    v
}

/// The photo as 8-bit sRGB with `circle` drawn in its colour (an outline about 1/300 of the
/// short side thick, at least 2 px, and a cross at the centre). A linear (HDR) photo is scaled
/// so that its median luminance shows as 18 % grey, and clipped; an 8-bit photo is shown as it
/// is.
pub fn circle_picture(
    img: &Image<Rgb>,
    linear: bool,
    circle: Option<(BallCircle, [u8; 3])>,
) -> Image<[u8; 3]> {
    let scale = if linear {
        let mut lum: Vec<f32> = img.data.iter().map(|p| inlay_core::color::luminance(*p).max(0.0)).collect();
        let mid = lum.len() / 2;
        let median = *lum.select_nth_unstable_by(mid, f32::total_cmp).1;
        if median > 0.0 {
            PICTURE_MEDIAN / median
        } else {
            1.0
        }
    } else {
        1.0
    };
    let mut out = img.map(|p| (*p * scale).to_array().map(inlay_core::color::linear_to_srgb8));
    let Some((circle, colour)) = circle else { return out };
    let half = (img.width.min(img.height) as f64 / 600.0).max(1.0);
    let (c, r) = ((circle.cx, circle.cy), circle.radius);
    let cross = (0.08 * r).clamp(3.0, 20.0);
    let reach = r + half + 1.0;
    let (x0, x1) =
        ((c.0 - reach).floor().max(0.0) as usize, ((c.0 + reach).ceil().max(0.0) as usize).min(img.width));
    let (y0, y1) =
        ((c.1 - reach).floor().max(0.0) as usize, ((c.1 + reach).ceil().max(0.0) as usize).min(img.height));
    for y in y0..y1 {
        for x in x0..x1 {
            let (dx, dy) = (x as f64 - c.0, y as f64 - c.1);
            let on_ring = ((dx * dx + dy * dy).sqrt() - r).abs() <= half;
            let on_cross = (dx.abs() <= half && dy.abs() <= cross) || (dy.abs() <= half && dx.abs() <= cross);
            if on_ring || on_cross {
                *out.get_mut(x, y) = colour;
            }
        }
    }
    out
}

/// Resolves the circle of `photo` and writes its picture to `picture` (when set): green when
/// accepted, the refused best candidate in red (then the error).
fn resolve_and_draw(
    circle: &Circle,
    photo: &Path,
    picture: Option<&Path>,
) -> Result<(BallReport, Image<Rgb>)> {
    let img = inlay_io::read_rgb(photo)?;
    let linear = inlay_io::ImageFormat::from_path(photo).is_ok_and(|f| f.is_linear());
    let found = circle.resolve(&img);
    if let Some(pic) = picture {
        let drawn = match &found {
            Ok(r) => Some((r.circle, CIRCLE_COLOUR)),
            Err(ProbeError::NoBall { best: Some((c, _)) }) => Some((*c, REFUSED_COLOUR)),
            Err(_) => None,
        };
        // With nothing to draw, the photo alone: the picture is always there.
        inlay_io::write_rgb8(pic, &circle_picture(&img, linear, drawn))?;
    }
    let report = found.with_context(|| match picture {
        Some(p) => format!("{}: finding the ball (see {})", photo.display(), p.display()),
        None => format!("{}: finding the ball", photo.display()),
    })?;
    Ok((report, img))
}

/// The ball's circle in `photo` as the stage takes it: given, or found by [`detect_ball`]
/// (a refused detection is the error).
pub fn find_circle(circle: &Circle, photo: &Path) -> Result<BallReport> {
    let img = inlay_io::read_rgb(photo)?;
    circle.resolve(&img).with_context(|| format!("{}: finding the ball", photo.display()))
}

/// The bright sources of a lat-long environment as distant lights (the `--lights` defaults,
/// the map left as it is), most energetic first.
pub fn lights_of(env: &Image<Rgb>) -> Result<Vec<inlay_probe::ExtractedLight>> {
    let opts = LightOptions { remove: false, ..Default::default() };
    Ok(extract_lights(env, &opts)?.0)
}

/// Checks that a map's size fits its mapping `from` (a photo is not a map); `path` names it.
fn check_map_shape(path: &Path, from: Mapping, w: usize, h: usize) -> Result<()> {
    let need = match from {
        Mapping::LatLong if w.abs_diff(2 * h) > 1 || h == 0 => "a 2:1 image (width = 2 × height)",
        Mapping::Angular | Mapping::MirrorBall if w != h => "a square image",
        Mapping::Cube if w != 6 * h => "a 6:1 strip of cube faces (width = 6 × height)",
        _ => return Ok(()),
    };
    let default = if from == Mapping::LatLong { ", the default," } else { "" };
    bail!(
        "{}: a {w}x{h} image is not a {} map (--from {}{default} needs {need}); for a photo of a \
         mirror ball give --circle CX,CY,R (or --circle auto)",
        path.display(),
        from.name(),
        from.name()
    )
}

/// How the ball photo was taken, for the exact perspective reflection model.
#[derive(Clone, Debug)]
pub enum BallCamera {
    /// Seen orthographically (a long lens).
    Orthographic,
    /// A focal length in pixels, principal point at the image centre.
    FocalPx(f64),
    /// A calibrated camera (distortion already removed): its pose orients the probe.
    Calibrated(Box<PinholeCamera>),
}

/// The second mirror-ball view.
#[derive(Clone, Debug)]
pub struct SecondView {
    /// The photo (an HDR radiance map).
    pub photo: PathBuf,
    /// Its circle (None: the first view's).
    pub circle: Option<Circle>,
    /// Nominal angle further round (counter-clockwise from above), degrees; refined.
    pub angle_deg: f64,
}

/// What the probe stage needs, validated.
#[derive(Clone, Debug)]
pub struct ProbeSettings {
    /// A mirror-ball photo (with `circle`) or an environment map (mapping `from`).
    pub input: PathBuf,
    /// The ball's circle; None: the input is a map.
    pub circle: Option<Circle>,
    /// The second ball view.
    pub second: Option<SecondView>,
    /// The ball photo's camera.
    pub camera: BallCamera,
    /// Mapping of an input map.
    pub from: Mapping,
    /// Mapping of the output.
    pub to: Mapping,
    /// Output width (None: the mapping's default).
    pub width: Option<usize>,
    /// Rotation about +Z, degrees.
    pub rotate_deg: f64,
    /// Sub-pixel samples per axis.
    pub supersample: usize,
    /// Extract lights (and with `remove`, take their energy out of the map).
    pub lights: Option<LightOptions>,
    /// Folder for the picture of the ball's circle ([`CIRCLE_PNG`], [`SECOND_CIRCLE_PNG`]);
    /// None: no picture.
    pub picture_dir: Option<PathBuf>,
    /// Rescale the brightest light to this illuminance (map units × sr).
    pub sun_illuminance: Option<f64>,
}

impl ProbeSettings {
    /// A lat-long probe of `width` from one ball photo with defaults elsewhere.
    pub fn ball(input: PathBuf, circle: Circle, width: usize) -> Self {
        Self {
            input,
            circle: Some(circle),
            second: None,
            camera: BallCamera::Orthographic,
            from: Mapping::LatLong,
            to: Mapping::LatLong,
            width: Some(width),
            rotate_deg: 0.0,
            supersample: DEFAULT_SUPERSAMPLE,
            lights: None,
            picture_dir: None,
            sun_illuminance: None,
        }
    }

    /// Checks the combination of settings and every number.
    pub fn validate(&self) -> Result<()> {
        if self.sun_illuminance.is_some() && self.lights.is_none() {
            bail!("--sun-illuminance needs --lights FILE");
        }
        if let Some(l) = &self.lights {
            let t = l.peak_fraction;
            if !(t.is_finite() && t > 0.0 && t <= 1.0) {
                bail!(
                    "--lights-threshold {t}: must be in (0, 1] (a fraction of the brightest pixel's \
                     luminance)"
                );
            }
            if !(1..=MAX_LIGHTS).contains(&l.max_lights) {
                bail!("--max-lights {}: must be in 1..={MAX_LIGHTS}", l.max_lights);
            }
        }
        if self.second.is_some() && self.circle.is_none() {
            bail!("--second needs --circle (the ball's circle in the first photo)");
        }
        check_angle("--rotate", self.rotate_deg)?;
        if let Some(c) = &self.circle {
            c.check("--circle")?;
        }
        if let Some(s) = &self.second {
            check_angle("--second-angle", s.angle_deg)?;
            if let Some(c) = &s.circle {
                c.check("--second-circle")?;
            }
        }
        if let BallCamera::FocalPx(f) = self.camera {
            if !(f.is_finite() && f > 0.0) {
                bail!("--focal-px {f}: must be a positive number of pixels");
            }
        }
        if let Some(e) = self.sun_illuminance {
            if !(e.is_finite() && e > 0.0) {
                bail!("--sun-illuminance {e}: must be a positive illuminance");
            }
        }
        if !(1..=MAX_SUPERSAMPLE).contains(&self.supersample) {
            bail!("--supersample {}: must be in 1..={MAX_SUPERSAMPLE}", self.supersample);
        }
        if self.circle.is_none() && self.rotate_deg != 0.0 {
            bail!("--rotate applies to --circle (ball) input; rotate a map with the scene's rotation_deg");
        }
        let (w, h) = out_size(self.to, self.width);
        self.to.check_size(w, h).context("--width")?;
        // The map (and the lat-long it may be made from) within the image limits, before any
        // buffer is made.
        let limits = inlay_core::limits::current();
        let pixel = std::mem::size_of::<Rgb>() as u64;
        limits
            .check_image(w as u64, h as u64, pixel)
            .map_err(|e| crate::Error::Invalid(format!("--width: {e}")))?;
        Ok(())
    }
}

/// The probe stage's artifact.
pub struct ProbeOutput {
    /// The environment map.
    pub env: Image<Rgb>,
    /// The ball's circle in the first photo (ball input).
    pub circle: Option<BallCircle>,
    /// The first photo's circle with its mirror confidence (ball input).
    pub ball: Option<BallReport>,
    /// The second photo's (with a second view).
    pub second_ball: Option<BallReport>,
    /// The pictures of the circles written.
    pub pictures: Vec<PathBuf>,
    /// The extracted lights.
    pub lights: Option<Vec<inlay_probe::ExtractedLight>>,
    /// The two views' registration: refined second angle and residual, degrees.
    pub registration: Option<(f64, f64)>,
}

/// The output size of mapping `m` at `width` (default 1024 lat-long, 512 disc maps, 6·256 cube).
pub fn out_size(m: Mapping, width: Option<usize>) -> (usize, usize) {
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

/// The photo's intrinsics and, from a calibrated camera, its camera_from_world rotation.
fn intrinsics(camera: &BallCamera, img: &Image<Rgb>) -> Result<Option<(Intrinsics, Option<DMat3>)>> {
    match camera {
        BallCamera::Orthographic => Ok(None),
        BallCamera::FocalPx(f) => {
            let (cx, cy) = ((img.width as f64 - 1.0) / 2.0, (img.height as f64 - 1.0) / 2.0);
            let k = Intrinsics::pinhole(img.width as u32, img.height as u32, *f, *f, cx, cy);
            Ok(Some((k, None)))
        }
        BallCamera::Calibrated(cam) => {
            if (cam.width as usize, cam.height as usize) != (img.width, img.height) {
                bail!("camera is {}x{} but the photo is {}x{}", cam.width, cam.height, img.width, img.height);
            }
            let k = Intrinsics::of(cam);
            Ok(Some((k, Some(cam.camera_from_world_rotation()))))
        }
    }
}

/// Makes the environment map.
pub fn run(s: &ProbeSettings, observer: &dyn Observer) -> Result<ProbeOutput> {
    s.validate()?;
    let to = s.to;
    // The circles first (and their pictures), so that a refused detection costs no more.
    let pictures = circle_pictures(s);
    let mut ball = None;
    let input = match &s.circle {
        Some(c) => {
            let (report, img) = resolve_and_draw(c, &s.input, pictures.first().map(PathBuf::as_path))?;
            ball = Some(report);
            img
        }
        None => {
            let img = inlay_io::read_rgb(&s.input)?;
            check_map_shape(&s.input, s.from, img.width, img.height)?;
            img
        }
    };
    let circle = ball.map(|b| b.circle);
    let mut second = None;
    if let (Some(v), Some(first)) = (&s.second, &ball) {
        // The second photo's own circle, or the first's (drawn on the second photo to check).
        let own = v.circle.unwrap_or(Circle::Given(first.circle));
        second = Some(resolve_and_draw(&own, &v.photo, pictures.get(1).map(PathBuf::as_path))?);
    }
    let second_ball = second.as_ref().map(|b| b.0);
    let (w, h) = out_size(to, s.width);
    observer.progress("probe", 1, 3);
    // Build the lat-long first when lights are wanted (extraction works on lat-long) or two
    // views are merged.
    let work_map = if s.lights.is_some() || s.second.is_some() { Mapping::LatLong } else { to };
    let (ww, wh) = if work_map == to { (w, h) } else { out_size(Mapping::LatLong, None) };
    // With a calibrated camera the probe is oriented by the camera's pose (then turned by
    // `rotate` about world +Z); otherwise `rotate` alone orients it.
    let unwrap = |img: &Image<Rgb>, c: BallCircle, rotate: f64| -> Result<Image<Rgb>> {
        Ok(match intrinsics(&s.camera, img)? {
            Some((k, pose)) => {
                let ball = PerspectiveBall::new(&k, c)?;
                let turn = DMat3::from_rotation_z(rotate.to_radians());
                let world_from_probe = match pose {
                    Some(r) => turn * ball.world_from_probe(r),
                    None => turn,
                };
                unwrap_ball_oriented(img, &ball, world_from_probe, work_map, ww, wh, s.supersample)?
            }
            None => unwrap_ball(img, c, work_map, ww, wh, rotate, s.supersample)?,
        })
    };
    let mut env = match circle {
        Some(c) => unwrap(&input, c, s.rotate_deg).with_context(|| s.input.display().to_string())?,
        None => convert(&input, s.from, work_map, ww, wh, s.supersample)
            .with_context(|| s.input.display().to_string())?,
    };
    observer.progress("probe", 2, 3);
    let mut registration = None;
    if let (Some(second), Some((b2, photo2))) = (&s.second, &second) {
        let v2 = unwrap_ball(
            photo2,
            b2.circle,
            Mapping::LatLong,
            ww,
            wh,
            s.rotate_deg + second.angle_deg,
            s.supersample,
        )
        .with_context(|| second.photo.display().to_string())?;
        let m = merge_two_views(&env, &v2, second.angle_deg)?;
        env = m.env;
        registration = Some((m.second_angle_deg, m.residual_deg));
        if s.lights.is_none() && to != Mapping::LatLong {
            env = convert(&env, Mapping::LatLong, to, w, h, s.supersample)?;
        }
    }
    let mut lights = None;
    if let Some(opts) = &s.lights {
        let (mut found, rest) = extract_lights(&env, opts)?;
        if let Some(e) = s.sun_illuminance {
            let sun = found.first_mut().context("--sun-illuminance: no light was extracted")?;
            sun.rescale_to_illuminance(e)?;
        }
        env = rest;
        lights = Some(found);
        if to != Mapping::LatLong {
            env = convert(&env, Mapping::LatLong, to, w, h, s.supersample)?;
        }
    }
    if env.data.iter().any(|c| !c.is_finite()) {
        bail!("{}: the environment map has non-finite pixels (is the input finite?)", s.input.display());
    }
    observer.progress("probe", 3, 3);
    Ok(ProbeOutput { env, circle, ball, second_ball, pictures, lights, registration })
}
