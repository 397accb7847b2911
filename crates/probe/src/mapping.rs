//! Direction ↔ image-coordinate mappings of environment images.
//!
//! All functions take *continuous* pixel coordinates `(x, y)`: pixel (col, row) covers
//! `[col, col + 1) × [row, row + 1)`, its centre is `(col + 0.5, row + 0.5)`.

use glam::{Vec2, Vec3};
use inlay_core::NameTable;

use crate::error::ProbeError;

/// The environment-image mappings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mapping {
    /// Equirectangular, CONVENTIONS.md (Blender's Environment Texture).
    LatLong,
    /// Debevec's angular map: radius proportional to the angle from the view axis
    /// (`r = θ/π`), the whole sphere in the unit disc.
    Angular,
    /// An orthographic photo of a mirrored sphere filling the square image.
    MirrorBall,
    /// Six square faces in a horizontal strip, order +X, −X, +Y, −Y, +Z, −Z.
    Cube,
}

/// The one name table of [`Mapping`].
pub const MAPPING_NAMES: NameTable<Mapping> = NameTable::new(
    "mapping",
    &[
        ("latlong", Mapping::LatLong),
        ("angular", Mapping::Angular),
        ("mirrorball", Mapping::MirrorBall),
        ("cube", Mapping::Cube),
    ],
)
.ignore_case();

impl std::str::FromStr for Mapping {
    type Err = ProbeError;
    fn from_str(s: &str) -> Result<Self, ProbeError> {
        Ok(MAPPING_NAMES.lookup(s)?)
    }
}

/// Cube faces: (forward, right, up) in world coordinates, each seen from inside the cube
/// (`right = forward × up`). Face coordinates `(a, b) ∈ [−1, 1]²` map to
/// `forward + a·right + b·up`.
pub const CUBE_FACES: [([f32; 3], [f32; 3], [f32; 3]); 6] = [
    ([1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]),
    ([-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
    ([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
    ([0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
    ([0.0, 0.0, 1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]),
    ([0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0]),
];

/// Below this length the half vector of a mirror-ball reflection is undefined (the direction
/// straight behind the ball, seen only at the rim).
const BLIND_SPOT_EPS: f32 = 1e-6;

/// World → probe-camera frame (x right = +Y, y up = +Z, z towards the camera = +X).
#[inline]
fn to_cam(d: Vec3) -> Vec3 {
    Vec3::new(d.y, d.z, d.x)
}

/// Probe-camera frame → world.
#[inline]
fn from_cam(c: Vec3) -> Vec3 {
    Vec3::new(c.z, c.x, c.y)
}

impl Mapping {
    /// The mapping's name in the name table.
    pub fn name(self) -> &'static str {
        MAPPING_NAMES.name_of(self)
    }

    /// Checks that a `w × h` image can hold this mapping (disc maps square, cube 6:1).
    pub fn check_size(self, w: usize, h: usize) -> Result<(), ProbeError> {
        let bad = |expect| Err(ProbeError::BadSize { mapping: self.name(), expect, w, h });
        match self {
            _ if w == 0 || h == 0 => bad("non-empty"),
            Mapping::LatLong => Ok(()),
            Mapping::Angular | Mapping::MirrorBall if w != h => bad("square"),
            Mapping::Cube if w != 6 * h => bad("6 faces wide and 1 high (width = 6 × height)"),
            _ => Ok(()),
        }
    }

    /// The unit world direction seen at continuous pixel `(x, y)` of a `w × h` image; `None`
    /// outside the disc of the angular and mirror-ball maps.
    pub fn direction(self, x: f32, y: f32, w: usize, h: usize) -> Option<Vec3> {
        let (wf, hf) = (w as f32, h as f32);
        match self {
            Mapping::LatLong => Some(inlay_core::latlong::direction_from_st(x / wf, y / hf)),
            Mapping::Angular | Mapping::MirrorBall => {
                let a = 2.0 * x / wf - 1.0;
                let b = 1.0 - 2.0 * y / hf;
                let r2 = a * a + b * b;
                if r2 > 1.0 {
                    return None;
                }
                let c = if self == Mapping::Angular {
                    // r = θ/π, direction at angle θ from the view axis (+z towards the camera).
                    let r = r2.sqrt();
                    let theta = std::f32::consts::PI * r;
                    let (st, ct) = theta.sin_cos();
                    if r < 1e-12 {
                        Vec3::Z
                    } else {
                        Vec3::new(st * a / r, st * b / r, ct)
                    }
                } else {
                    // Normal n = (a, b, √(1 − a² − b²)); the view ray (0, 0, −1) reflects to
                    // r = v − 2 (v·n) n = 2 n_z n − (0, 0, 1).
                    let nz = (1.0 - r2).max(0.0).sqrt();
                    Vec3::new(2.0 * nz * a, 2.0 * nz * b, 2.0 * nz * nz - 1.0)
                };
                Some(from_cam(c).normalize())
            }
            Mapping::Cube => {
                let n = hf;
                let face = ((x / n).floor() as i64).clamp(0, 5) as usize;
                let a = 2.0 * (x - face as f32 * n) / n - 1.0;
                let b = 1.0 - 2.0 * y / n;
                let (f, r, u) = CUBE_FACES[face];
                Some((Vec3::from(f) + a * Vec3::from(r) + b * Vec3::from(u)).normalize())
            }
        }
    }

    /// The continuous pixel coordinates where direction `d` (need not be unit) appears in a
    /// `w × h` image; `None` for the mirror ball's blind spot (−X exactly).
    pub fn pixel(self, d: Vec3, w: usize, h: usize) -> Option<Vec2> {
        let (wf, hf) = (w as f32, h as f32);
        let d = d.normalize();
        let disc = |a: f32, b: f32| Vec2::new(0.5 * (a + 1.0) * wf, 0.5 * (1.0 - b) * hf);
        match self {
            Mapping::LatLong => {
                let st = inlay_core::latlong::st_from_direction(d);
                Some(Vec2::new(st.x * wf, st.y * hf))
            }
            Mapping::Angular => {
                let c = to_cam(d);
                let rho = (c.x * c.x + c.y * c.y).sqrt();
                let r = c.z.clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
                if rho < 1e-12 {
                    // On the axis: the centre, or (behind) any rim point; take the bottom.
                    return Some(if c.z > 0.0 { disc(0.0, 0.0) } else { disc(0.0, -1.0) });
                }
                Some(disc(r * c.x / rho, r * c.y / rho))
            }
            Mapping::MirrorBall => {
                // The normal that reflects the view ray into d is the half vector of d and the
                // direction to the camera.
                let hv = to_cam(d) + Vec3::Z;
                if hv.length() < BLIND_SPOT_EPS {
                    return None;
                }
                let n = hv.normalize();
                Some(disc(n.x, n.y))
            }
            Mapping::Cube => {
                let (face, dot) = CUBE_FACES
                    .iter()
                    .enumerate()
                    .map(|(i, (f, _, _))| (i, d.dot(Vec3::from(*f))))
                    .fold((0, f32::NEG_INFINITY), |best, c| if c.1 > best.1 { c } else { best });
                let (_, r, u) = CUBE_FACES[face];
                let a = d.dot(Vec3::from(r)) / dot;
                let b = d.dot(Vec3::from(u)) / dot;
                let n = hf;
                Some(Vec2::new(face as f32 * n + 0.5 * (a + 1.0) * n, 0.5 * (1.0 - b) * n))
            }
        }
    }

    /// Solid angle (sr) seen by pixel (col, row) of a `w × h` image, estimated from the
    /// mapping's Jacobian at the pixel centre (exact for lat-long); 0 outside the disc.
    pub fn pixel_solid_angle(self, col: usize, row: usize, w: usize, h: usize) -> f32 {
        let (x, y) = (col as f32 + 0.5, row as f32 + 0.5);
        if self == Mapping::LatLong {
            let theta = std::f32::consts::PI * y / h as f32;
            return (2.0 * std::f32::consts::PI / w as f32) * (std::f32::consts::PI / h as f32) * theta.sin();
        }
        const E: f32 = 0.25;
        let (Some(dx0), Some(dx1), Some(dy0), Some(dy1)) = (
            self.direction(x - E, y, w, h),
            self.direction(x + E, y, w, h),
            self.direction(x, y - E, w, h),
            self.direction(x, y + E, w, h),
        ) else {
            return 0.0;
        };
        ((dx1 - dx0) / (2.0 * E)).cross((dy1 - dy0) / (2.0 * E)).length()
    }
}
