//! The camera-match stage: a plate and a few clicked points (a rectangle of known size on the
//! floor, or two pairs of floor lines) → the plate's camera, written as the `camera.json` of
//! `inlay calibrate`, and a picture of the plate with the floor grid and the world axes.
//!
//! The solver is `inlay_calibrate::camera_match`; this stage reads the plate and its EXIF,
//! chooses the focal length (given, EXIF, or solved from the points), and writes.

use std::path::{Path, PathBuf};

use glam::{DVec2, DVec3};
use inlay_calibrate::camera_match::{
    self, attitude, auto_grid_spacing, Attitude, ClickSigma, Focal, Lines, Marks, Rectangle,
};
use inlay_calibrate::IntrinsicsStd;
use inlay_core::{Image, PinholeCamera};
use inlay_io::exif::{ExifLens, LensSource};
use serde::{Deserialize, Serialize};

use crate::{bail, Context, Observer, Result};

/// A match whose clicked points fit worse than this RMS (pixels) is reported with a warning.
pub const RMS_WARNING_PX: f64 = 2.0;

/// What was clicked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// Four corners of a rectangle of known size on the floor.
    Rectangle(Rectangle),
    /// Two pairs of floor lines, an origin and a scale segment.
    Lines(Lines),
}

/// Where the focal length comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FocalSetting {
    /// The photo's EXIF when it has a focal length, else solved from the points.
    Auto,
    /// Solved from the points whatever the EXIF says.
    Solve,
    /// Given in millimetres with the sensor width; either one missing is taken from EXIF.
    Lens {
        /// Focal length, mm.
        focal_mm: Option<f64>,
        /// Sensor width (along the image's width), mm.
        sensor_mm: Option<f64>,
    },
}

/// What the camera-match stage needs, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraMatchSettings {
    /// The plate (the photo whose camera is matched).
    pub plate: PathBuf,
    /// The clicked points.
    pub target: Target,
    /// The focal length's source.
    pub focal: FocalSetting,
    /// Grid spacing of the picture, metres (default: [`auto_grid_spacing`] of the rectangle's
    /// longer side or the scale segment's length).
    pub grid_m: Option<f64>,
}

fn positive(value: Option<f64>, key: &str, unit: &str) -> Result<()> {
    if let Some(v) = value {
        if !(v > 0.0 && v.is_finite()) {
            bail!("{key} {v}: must be a positive {unit}");
        }
    }
    Ok(())
}

impl CameraMatchSettings {
    /// Checks the settings (lengths positive and finite; the points are checked by the solver).
    pub fn new(plate: PathBuf, target: Target, focal: FocalSetting, grid_m: Option<f64>) -> Result<Self> {
        if let FocalSetting::Lens { focal_mm, sensor_mm } = focal {
            positive(focal_mm, "--focal-mm", "length in millimetres")?;
            positive(sensor_mm, "--sensor-mm", "width in millimetres")?;
        }
        positive(grid_m, "--grid", "spacing in metres")?;
        match &target {
            Target::Rectangle(r) => {
                let [w, h] = r.size_m;
                if !(w > 0.0 && w.is_finite() && h > 0.0 && h.is_finite()) {
                    bail!("--size {w},{h}: both sides must be positive lengths in metres");
                }
            }
            Target::Lines(l) => positive(Some(l.scale.length_m), "scale.length_m", "length in metres")?,
        }
        Ok(Self { plate, target, focal, grid_m })
    }
}

fn numbers<const N: usize>(text: &str, key: &str, what: &str) -> Result<[f64; N]> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .map_err(|_| crate::invalid!("{key} {text}: expected {what}"))?;
    let array: [f64; N] = values.try_into().map_err(|_| crate::invalid!("{key} {text}: expected {what}"))?;
    if array.iter().any(|v| !v.is_finite()) {
        bail!("{key} {text}: the numbers must be finite");
    }
    Ok(array)
}

/// Parses four corners `x,y;x,y;x,y;x,y` (pixels); `key` names the setting in messages.
pub fn parse_corners(text: &str, key: &str) -> Result<[[f64; 2]; 4]> {
    let expected = "four corners x,y;x,y;x,y;x,y in pixels";
    let corners: Vec<[f64; 2]> = text
        .split(';')
        .map(|p| numbers::<2>(p, key, expected))
        .collect::<Result<_>>()
        .map_err(|_| crate::invalid!("{key} {text}: expected {expected}"))?;
    corners.try_into().map_err(|_| crate::invalid!("{key} {text}: expected {expected}"))
}

/// Parses a size `W,H` in metres (both positive).
pub fn parse_size(text: &str, key: &str) -> Result<[f64; 2]> {
    let size = numbers::<2>(text, key, "W,H in metres (along the first edge, then the second)")?;
    if !(size[0] > 0.0 && size[1] > 0.0) {
        bail!("{key} {text}: both sides must be positive lengths in metres");
    }
    Ok(size)
}

/// Reads a `--lines` file: JSON `{"x_lines", "y_lines", "origin_px", "scale": {"from_px",
/// "to_px", "length_m"}}`, unknown keys refused.
pub fn read_lines(path: &Path) -> Result<Lines> {
    let text = inlay_io::read_text(path)?;
    serde_json::from_str(&text).map_err(|e| {
        crate::invalid!(
            "{}: not a lines file ({e}); expected {{\"x_lines\": [[[x,y],[x,y]], [[x,y],[x,y]]], \"y_lines\": …, \
             \"origin_px\": [x,y], \"scale\": {{\"from_px\": [x,y], \"to_px\": [x,y], \"length_m\": L}}}}",
            path.display()
        )
    })
}

/// How the match was made and how sure it is: the `camera_match` key of the camera file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MatchReport {
    /// `rectangle` or `lines`.
    pub method: String,
    /// Where the focal length came from.
    pub focal_source: String,
    /// The focal length in millimetres, when the sensor width is known.
    pub focal_mm: Option<f64>,
    /// The sensor width in millimetres, when known (given or from EXIF).
    pub sensor_width_mm: Option<f64>,
    /// The uncertainty from one pixel of clicking noise on every clicked coordinate.
    pub sigma: ClickSigma,
    /// The camera centre in the world, metres (its z is the height above the floor).
    pub position_m: [f64; 3],
    /// Tilt, roll and heading.
    pub attitude: Attitude,
    /// The clicked rectangle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rectangle: Option<Rectangle>,
    /// The clicked lines.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lines: Option<Lines>,
}

/// The camera file: `inlay calibrate`'s keys (`width`, `height`, `K`, `R`, `t`, `dist`,
/// `rms_px`, `std`; a scene `camera` as it is) and the match's report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraMatchFile {
    /// The matched camera.
    #[serde(flatten)]
    pub camera: PinholeCamera,
    /// RMS residual of the clicked points, pixels.
    pub rms_px: f64,
    /// σ of the intrinsics from clicking (`fx`, `fy` when the focal length was solved; `null`
    /// when held fixed).
    pub std: IntrinsicsStd,
    /// How the match was made.
    pub camera_match: MatchReport,
}

/// The stage's result: the camera file and the plate (for the picture).
#[derive(Clone, Debug)]
pub struct Matched {
    /// The camera file.
    pub file: CameraMatchFile,
    /// The plate as read.
    pub plate: Image<[u8; 3]>,
    /// Grid spacing for the picture, metres.
    pub grid_m: f64,
}

/// The focal length to use and a sentence saying where it came from.
fn choose_focal(
    setting: FocalSetting,
    lens: Option<&ExifLens>,
    width: u32,
    height: u32,
) -> Result<(Focal, String, Option<f64>)> {
    let sensor_exif = lens.and_then(|l| l.sensor_width_mm(width));
    match setting {
        FocalSetting::Solve => Ok((Focal::Solve, "solved from the points".into(), sensor_exif)),
        FocalSetting::Lens { focal_mm, sensor_mm } => {
            let f = focal_mm
                .or(lens.and_then(|l| l.focal_length_mm))
                .context("--sensor-mm needs --focal-mm: the photo's EXIF has no focal length")?;
            let sensor = sensor_mm.or(sensor_exif).context(
                "--focal-mm needs --sensor-mm (the sensor's width in mm): the photo's EXIF has no focal-plane \
                 resolution",
            )?;
            let source = match (focal_mm, sensor_mm) {
                (Some(_), Some(_)) => "--focal-mm and --sensor-mm",
                (Some(_), None) => "--focal-mm with the EXIF sensor width",
                _ => "--sensor-mm with the EXIF focal length",
            };
            Ok((Focal::Known(f / sensor * width as f64), source.into(), Some(sensor)))
        }
        FocalSetting::Auto => match lens.and_then(|l| l.focal_px(width, height)) {
            Some((f, LensSource::FocalPlane)) => {
                Ok((Focal::Known(f), "EXIF focal length and focal-plane resolution".into(), sensor_exif))
            }
            Some((f, LensSource::Equivalent35mm)) => Ok((
                Focal::Known(f),
                "EXIF 35 mm equivalent focal length (diagonal crop factor)".into(),
                sensor_exif,
            )),
            None => Ok((Focal::Solve, "solved from the points (no EXIF focal length)".into(), sensor_exif)),
        },
    }
}

/// Reads the plate and its EXIF, matches the camera and reports.
pub fn run(s: &CameraMatchSettings, observer: &dyn Observer) -> Result<Matched> {
    observer.progress("camera match", 0, 1);
    let plate = inlay_io::read_rgb8(&s.plate)?;
    let (width, height) = (plate.width as u32, plate.height as u32);
    let lens = inlay_io::exif::read_lens(&s.plate).ok();
    let (focal, focal_source, sensor) = choose_focal(s.focal, lens.as_ref(), width, height)?;
    let (result, method, reference_m) = match &s.target {
        Target::Rectangle(r) => (
            camera_match::match_rectangle(width, height, r, focal),
            "rectangle",
            r.size_m[0].max(r.size_m[1]),
        ),
        Target::Lines(l) => (camera_match::match_lines(width, height, l, focal), "lines", l.scale.length_m),
    };
    let m = result.with_context(|| format!("camera match on {}", s.plate.display()))?;
    if m.solved.rms_px > RMS_WARNING_PX {
        observer.note(&format!(
            "warning: the clicked points fit the camera only to {:.1} px RMS: check the {} (corner order, --size, \
             perpendicular pairs) and the focal length",
            m.solved.rms_px,
            if method == "rectangle" { "rectangle" } else { "lines" }
        ));
    }
    let camera = m.solved.camera.clone();
    let f = camera.k[0][0];
    let sf = m.sigma.focal_px;
    let report = MatchReport {
        method: method.into(),
        focal_source,
        focal_mm: sensor.map(|w| f * w / width as f64),
        sensor_width_mm: sensor,
        sigma: m.sigma,
        position_m: camera.center_world().to_array(),
        attitude: attitude(&camera),
        rectangle: match s.target {
            Target::Rectangle(r) => Some(r),
            Target::Lines(_) => None,
        },
        lines: match s.target {
            Target::Lines(l) => Some(l),
            Target::Rectangle(_) => None,
        },
    };
    let std = IntrinsicsStd { fx: sf, fy: sf, ..Default::default() };
    let grid_m = s.grid_m.unwrap_or_else(|| auto_grid_spacing(reference_m));
    observer.progress("camera match", 1, 1);
    Ok(Matched {
        file: CameraMatchFile { camera, rms_px: m.solved.rms_px, std, camera_match: report },
        plate,
        grid_m,
    })
}

/// Writes the camera file as JSON.
pub fn save(m: &Matched, path: &Path) -> Result<()> {
    crate::write_json(path, &m.file)
}

/// The picture's default path beside the camera file: `camera.json` → `camera.match.png`.
pub fn picture_path(out: &Path) -> PathBuf {
    let stem = out.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "camera".into());
    out.with_file_name(format!("{stem}.match.png"))
}

/// Draws the plate with the floor grid (yellow), the world axes (X red, Y green, Z blue; as
/// long as the rectangle's shorter side or the scale segment), the clicked points (cyan) and,
/// for a rectangle, its outline through the matched camera (magenta), and writes it as PNG.
pub fn write_picture(m: &Matched, path: &Path) -> Result<()> {
    let mut img = m.plate.clone();
    let report = &m.file.camera_match;
    let p = |q: [f64; 2]| DVec2::new(q[0], q[1]);
    let mut marks = Marks::default();
    let axis_m;
    if let Some(r) = &report.rectangle {
        marks.points = r.corners_px.iter().map(|c| p(*c)).collect();
        // The rectangle in the world: its corners through the camera's frame (the side of Y
        // it lies on is the solution's).
        let cam = &m.file.camera;
        let world: Vec<DVec3> =
            r.corners_px.iter().map(|c| floor_point(cam, p(*c)).unwrap_or(DVec3::ZERO)).collect();
        let y_sign = if world[3].y >= 0.0 { 1.0 } else { -1.0 };
        let [w, h] = r.size_m;
        marks.outline_world = vec![
            DVec3::ZERO,
            DVec3::new(w, 0.0, 0.0),
            DVec3::new(w, y_sign * h, 0.0),
            DVec3::new(0.0, y_sign * h, 0.0),
        ];
        axis_m = w.min(h);
    } else if let Some(l) = &report.lines {
        for seg in l.x_lines.iter().chain(&l.y_lines) {
            marks.segments.push([p(seg[0]), p(seg[1])]);
        }
        marks.segments.push([p(l.scale.from_px), p(l.scale.to_px)]);
        marks.points = vec![p(l.origin_px)];
        axis_m = l.scale.length_m;
    } else {
        axis_m = m.grid_m;
    }
    camera_match::draw_match(&mut img, &m.file.camera, m.grid_m, axis_m, &marks);
    Ok(inlay_io::write_rgb8(path, &img)?)
}

/// The floor point (Z = 0) seen through a pixel of the pinhole camera.
fn floor_point(cam: &PinholeCamera, px: DVec2) -> Option<DVec3> {
    let c = cam.center_world();
    let d = cam.ray_direction_world(px);
    (d.z < 0.0).then(|| c + d * (-c.z / d.z))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corners_and_size_parse_or_say_what_is_expected() {
        let c = parse_corners("1,2; 3.5,4;-5,6;7,8", "--rectangle").unwrap();
        assert_eq!(c, [[1.0, 2.0], [3.5, 4.0], [-5.0, 6.0], [7.0, 8.0]]);
        for bad in ["1,2;3,4;5,6", "1,2;3,4;5,6;7", "a,b;1,2;3,4;5,6", "1,2;3,4;5,6;7,inf"] {
            let e = parse_corners(bad, "--rectangle").unwrap_err().to_string();
            assert!(e.starts_with("--rectangle") && e.contains("four corners"), "{bad}: {e}");
        }
        assert_eq!(parse_size("0.297, 0.21", "--size").unwrap(), [0.297, 0.21]);
        assert!(parse_size("0.3", "--size").unwrap_err().to_string().contains("W,H"));
        assert!(parse_size("0.3,0", "--size").unwrap_err().to_string().contains("positive"));
    }

    #[test]
    fn focal_comes_from_flags_then_exif_then_the_points() {
        let lens = ExifLens {
            focal_length_mm: Some(19.8),
            focal_length_35mm: Some(30.0),
            focal_plane_x_resolution: Some(6000.0 / 2.35),
            focal_plane_unit_mm: 10.0,
            pixel_x_dimension: Some(6000.0),
        };
        let (f, src, sensor) = choose_focal(FocalSetting::Auto, Some(&lens), 1500, 1000).unwrap();
        assert_eq!(f, Focal::Known(19.8 / 23.5 * 1500.0));
        assert!(src.contains("focal-plane") && sensor == Some(23.5), "{src}");
        let only35 =
            ExifLens { focal_length_35mm: Some(30.0), focal_plane_unit_mm: 25.4, ..Default::default() };
        let (f, src, _) = choose_focal(FocalSetting::Auto, Some(&only35), 1500, 1000).unwrap();
        assert_eq!(f, Focal::Known(30.0 / 36.0 * 1500.0));
        assert!(src.contains("35 mm"), "{src}");
        assert_eq!(choose_focal(FocalSetting::Auto, None, 1500, 1000).unwrap().0, Focal::Solve);
        assert_eq!(choose_focal(FocalSetting::Solve, Some(&lens), 1500, 1000).unwrap().0, Focal::Solve);
        // A given focal length with the EXIF sensor; both given; one missing without EXIF.
        let given = FocalSetting::Lens { focal_mm: Some(35.0), sensor_mm: None };
        let (f, _, _) = choose_focal(given, Some(&lens), 1500, 1000).unwrap();
        assert_eq!(f, Focal::Known(35.0 / 23.5 * 1500.0));
        let both = FocalSetting::Lens { focal_mm: Some(35.0), sensor_mm: Some(36.0) };
        assert_eq!(choose_focal(both, None, 1500, 1000).unwrap().0, Focal::Known(35.0 / 36.0 * 1500.0));
        let e = choose_focal(given, None, 1500, 1000).unwrap_err().to_string();
        assert!(e.contains("--sensor-mm"), "{e}");
    }

    #[test]
    fn picture_sits_beside_the_camera() {
        assert_eq!(picture_path(Path::new("out/camera.json")), Path::new("out/camera.match.png"));
    }
}
