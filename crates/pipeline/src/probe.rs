//! The probe stage: a mirror-ball photo (one or two views) or an environment map → an
//! environment map in the world frame, with bright sources extracted as distant lights.

use std::path::{Path, PathBuf};

use glam::DMat3;
use inlay_core::Intrinsics;
use inlay_core::{Image, PinholeCamera, Rgb};
use inlay_probe::perspective::{unwrap_ball_oriented, PerspectiveBall};
use inlay_probe::resample::{DEFAULT_SUPERSAMPLE, MAX_SUPERSAMPLE};
use inlay_probe::{
    convert, detect_ball, extract_lights, merge_two_views, unwrap_ball, BallCircle, LightOptions, Mapping,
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

    fn resolve(&self, photo: &Path) -> Result<BallCircle> {
        match self {
            Self::Given(c) => Ok(*c),
            Self::Auto => {
                let img = inlay_io::read_rgb(photo)?;
                Ok(detect_ball(&img).with_context(|| format!("{}: finding the ball", photo.display()))?)
            }
        }
    }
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
            sun_illuminance: None,
        }
    }

    /// Checks the combination of settings and every number.
    pub fn validate(&self) -> Result<()> {
        if self.sun_illuminance.is_some() && self.lights.is_none() {
            bail!("--sun-illuminance needs --lights FILE");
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
    let circle = s.circle.map(|c| c.resolve(&s.input)).transpose()?;
    let second_circle = match &s.second {
        Some(v) => v.circle.map(|c| c.resolve(&v.photo)).transpose()?,
        None => None,
    };
    let (w, h) = out_size(to, s.width);
    let input = inlay_io::read_rgb(&s.input)?;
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
    if let (Some(second), Some(c1)) = (&s.second, circle) {
        let photo2 = inlay_io::read_rgb(&second.photo)?;
        let c2 = second_circle.unwrap_or(c1);
        let v2 = unwrap_ball(
            &photo2,
            c2,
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
    Ok(ProbeOutput { env, circle, lights, registration })
}
