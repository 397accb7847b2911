//! Keyframed object motion: the `animation` key of an object and the resolved [`Motion`] the
//! renderer evaluates at ray times (frame units, CONVENTIONS.md "Time (video)").
//!
//! ```json
//! "animation": {
//!   "interpolation": "bezier",
//!   "keys": [
//!     {"frame": 1,  "translate": [0, 0, 1]},
//!     {"frame": 12, "translate": [0, 0, 0], "rotate_deg": [0, 0, 90], "scale": 1.5},
//!     {"frame": 24, "translate": [0, 0, 1], "rotate_deg": [0, 0, 180]}
//!   ]
//! }
//! ```
//!
//! or `"animation": "gltf"`: the first animation of the object's `.gltf`/`.glb` file.
//!
//! A key holds the keys and forms of the static `transform` (`translate`, `rotate_deg`,
//! `scale` as a number or `[x, y, z]`; scale, then rotate R = Rz·Ry·Rx, then translate) plus
//! its `frame`. Between keys the decomposed transform is interpolated: translation and scale
//! per component, rotation as a unit quaternion along the shortest arc (so two consecutive
//! keys must differ by less than 180°; add keys for longer turns). Outside the keys' range the
//! first / last key holds.
//!
//! # Interpolations
//! * `linear`: piecewise linear translation and scale, slerp of the rotation.
//! * `bezier`: per segment a cubic Bézier in time and value whose handles lie at one third of
//!   the segment's duration (so time is linear in the curve parameter and the curve is a
//!   cubic Hermite spline of value against time). The handles are automatic and clamped like
//!   Blender's "auto clamped": a key's slope is the Catmull–Rom slope
//!   `(v[k+1] − v[k−1]) / (t[k+1] − t[k−1])`, zero at the first and last key and at every
//!   local extremum (a key not strictly between its neighbours), and limited to three times
//!   the smaller adjacent secant slope (Fritsch–Carlson), so each segment is monotone: a
//!   monotone key sequence never overshoots and no segment leaves its keys' value range. The
//!   curve passes through every key exactly. The rotation uses Shoemake's squad (spherical
//!   cubic through the keys) with inner control quaternions
//!   `s[k] = q[k]·exp(−(log(q[k]⁻¹q[k+1]) + log(q[k]⁻¹q[k−1]))/4)`, which gives Catmull–Rom
//!   like angular velocity at interior keys; at the first and last key the missing neighbour
//!   is mirrored, which makes the angular velocity zero there (flat like the translation).
//! * glTF channels keep the file's own interpolation: `LINEAR` (slerp for rotations), `STEP`
//!   and `CUBICSPLINE` (Hermite with the file's tangents; rotations are interpolated per
//!   component and normalised, glTF 2.0 Appendix C). Seconds become frames with `render.fps`.

use glam::{DMat4, DQuat, DVec3, DVec4};
use inlay_core::transform::Scale;
use inlay_core::ObjectTransform;
use inlay_io::gltf_anim::{GltfInterpolation, GltfNodeAnimation, GltfTrack};
use serde::de::{self, MapAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The string that selects a glTF file's own animation.
pub const GLTF_ANIMATION: &str = "gltf";

/// An object's `animation` key: the string `"gltf"` or keyframes.
#[derive(Clone, Debug, PartialEq)]
pub enum AnimationSpec {
    /// The first animation of the object's glTF file.
    Gltf,
    /// Keyframes in the scene file.
    Keys(KeyedAnimation),
}

/// Keyframes written in the scene file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KeyedAnimation {
    /// How the keys are joined.
    #[serde(default)]
    pub interpolation: Interpolation,
    /// The keys, in strictly increasing `frame` order.
    pub keys: Vec<AnimationKey>,
}

/// How keyframes written in the scene file are joined (the one name table:
/// `linear`, `bezier`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Piecewise linear (slerp for the rotation).
    #[default]
    Linear,
    /// Cubic Bézier with automatic clamped handles (squad for the rotation).
    Bezier,
}

/// One keyframe: a frame and the static transform's keys.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnimationKey {
    /// The frame (frame units; fractions allowed).
    pub frame: f64,
    /// Translation in metres.
    #[serde(default)]
    pub translate: [f64; 3],
    /// Rotations about X, Y, Z in degrees, applied in that order.
    #[serde(default)]
    pub rotate_deg: [f64; 3],
    /// Scale factor(s).
    #[serde(default)]
    pub scale: Scale,
}

impl AnimationKey {
    /// The key's transform.
    pub fn transform(&self) -> ObjectTransform {
        ObjectTransform { translate: self.translate, rotate_deg: self.rotate_deg, scale: self.scale }
    }
}

impl Serialize for AnimationSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            AnimationSpec::Gltf => s.serialize_str(GLTF_ANIMATION),
            AnimationSpec::Keys(k) => k.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for AnimationSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = AnimationSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                write!(f, "\"{GLTF_ANIMATION}\" or a table {{\"interpolation\", \"keys\"}}")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<AnimationSpec, E> {
                if v == GLTF_ANIMATION {
                    Ok(AnimationSpec::Gltf)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(v), &self))
                }
            }
            // A map is read by the derived `KeyedAnimation` through the same (path-tracking)
            // map access, so errors inside keep their key path.
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<AnimationSpec, A::Error> {
                KeyedAnimation::deserialize(de::value::MapAccessDeserializer::new(map))
                    .map(AnimationSpec::Keys)
            }
        }
        d.deserialize_any(V)
    }
}

/// A keyframe set that cannot become a [`Motion`]. [`AnimationError::key`] is the offending
/// key relative to the `animation` key (e.g. `keys[2].frame`).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AnimationError {
    /// No keys.
    #[error("needs at least one key")]
    NoKeys,
    /// A number is NaN or infinite.
    #[error("must be finite")]
    NotFinite {
        /// Index of the key.
        index: usize,
        /// The field (`frame`, `translate`, `rotate_deg`, `scale`).
        field: &'static str,
    },
    /// A frame is not after the previous key's.
    #[error("frames must increase strictly: {frame} follows {previous}")]
    NotIncreasing {
        /// Index of the key.
        index: usize,
        /// Its frame.
        frame: f64,
        /// The previous key's frame.
        previous: f64,
    },
    /// A scale component is zero, or changes sign from the first key (interpolation would
    /// pass through a singular transform).
    #[error("scale {scale:?}: every component must be non-zero and keep the sign it has in the first key")]
    DegenerateScale {
        /// Index of the key.
        index: usize,
        /// Its scale.
        scale: [f64; 3],
    },
    /// A glTF node animation that cannot be used (named in the message).
    #[error("{0}")]
    Gltf(String),
}

impl AnimationError {
    /// The offending key relative to the `animation` key (`keys`, `keys[2].frame`, or empty).
    pub fn key(&self) -> String {
        match self {
            AnimationError::NoKeys => "keys".into(),
            AnimationError::NotFinite { index, field } => format!("keys[{index}].{field}"),
            AnimationError::NotIncreasing { index, .. } => format!("keys[{index}].frame"),
            AnimationError::DegenerateScale { index, .. } => format!("keys[{index}].scale"),
            AnimationError::Gltf(_) => String::new(),
        }
    }
}

/// Checks keyframes: at least one, finite numbers, strictly increasing frames, non-degenerate
/// scales.
pub fn validate_keys(keys: &[AnimationKey]) -> Result<(), AnimationError> {
    if keys.is_empty() {
        return Err(AnimationError::NoKeys);
    }
    let first_scale = keys[0].scale.as_vec();
    for (index, k) in keys.iter().enumerate() {
        let fields: [(&'static str, bool); 4] = [
            ("frame", k.frame.is_finite()),
            ("translate", k.translate.iter().all(|v| v.is_finite())),
            ("rotate_deg", k.rotate_deg.iter().all(|v| v.is_finite())),
            ("scale", k.scale.as_vec().is_finite()),
        ];
        if let Some((field, _)) = fields.iter().find(|(_, ok)| !ok) {
            return Err(AnimationError::NotFinite { index, field });
        }
        if index > 0 && k.frame <= keys[index - 1].frame {
            return Err(AnimationError::NotIncreasing {
                index,
                frame: k.frame,
                previous: keys[index - 1].frame,
            });
        }
        let s = k.scale.as_vec();
        if s.to_array().iter().zip(first_scale.to_array()).any(|(c, f)| *c == 0.0 || c.signum() != f.signum())
        {
            return Err(AnimationError::DegenerateScale { index, scale: s.to_array() });
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Tracks
// ---------------------------------------------------------------------------------------------

/// Where a time falls in a key sequence.
enum Locus {
    /// At (or clamped to) key `k`.
    Key(usize),
    /// Inside segment `k` (between keys `k` and `k + 1`) at parameter `u` in (0, 1).
    Segment(usize, f64),
}

fn locate(times: &[f64], t: f64) -> Locus {
    let n = times.len();
    // `!(t > first)` also catches NaN.
    if n <= 1 || !(t > times[0]) {
        return Locus::Key(0);
    }
    if t >= times[n - 1] {
        return Locus::Key(n - 1);
    }
    let k = times.partition_point(|&x| x <= t) - 1;
    if t == times[k] {
        return Locus::Key(k);
    }
    Locus::Segment(k, (t - times[k]) / (times[k + 1] - times[k]))
}

fn bezier<T>(p0: T, c0: T, c1: T, p1: T, u: f64) -> T
where
    T: Copy + std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let v = 1.0 - u;
    p0 * (v * v * v) + c0 * (3.0 * v * v * u) + c1 * (3.0 * v * u * u) + p1 * (u * u * u)
}

#[derive(Clone, Debug)]
enum VecCurve {
    Linear,
    Step,
    /// The two inner Bézier control values of each segment.
    Cubic(Vec<[DVec3; 2]>),
}

/// A translation or scale track (one key and no times: constant).
#[derive(Clone, Debug)]
struct VecTrack {
    times: Vec<f64>,
    values: Vec<DVec3>,
    curve: VecCurve,
}

impl VecTrack {
    fn constant(v: DVec3) -> Self {
        Self { times: Vec::new(), values: vec![v], curve: VecCurve::Linear }
    }

    fn at(&self, t: f64) -> DVec3 {
        match locate(&self.times, t) {
            Locus::Key(k) => self.values[k],
            Locus::Segment(k, u) => {
                let (a, b) = (self.values[k], self.values[k + 1]);
                match &self.curve {
                    VecCurve::Linear => a.lerp(b, u),
                    VecCurve::Step => a,
                    VecCurve::Cubic(c) => bezier(a, c[k][0], c[k][1], b, u),
                }
            }
        }
    }
}

#[derive(Clone, Debug)]
enum RotCurve {
    /// Shortest-arc slerp.
    Slerp,
    Step,
    /// glTF CUBICSPLINE: per-component Bézier of the quaternion, normalised.
    Cubic(Vec<[DVec4; 2]>),
    /// Squad with the inner control quaternions of each segment (keys hemisphere-aligned).
    Squad(Vec<[DQuat; 2]>),
}

#[derive(Clone, Debug)]
struct RotTrack {
    times: Vec<f64>,
    values: Vec<DQuat>,
    curve: RotCurve,
}

impl RotTrack {
    fn constant(q: DQuat) -> Self {
        Self { times: Vec::new(), values: vec![q], curve: RotCurve::Slerp }
    }

    fn at(&self, t: f64) -> DQuat {
        match locate(&self.times, t) {
            Locus::Key(k) => self.values[k],
            Locus::Segment(k, u) => {
                let (a, b) = (self.values[k], self.values[k + 1]);
                match &self.curve {
                    RotCurve::Slerp => a.slerp(b, u),
                    RotCurve::Step => a,
                    RotCurve::Cubic(c) => {
                        let v = bezier(DVec4::from(a), c[k][0], c[k][1], DVec4::from(b), u);
                        let len = v.length();
                        if len > 1e-12 && len.is_finite() {
                            DQuat::from_vec4(v / len)
                        } else {
                            a
                        }
                    }
                    RotCurve::Squad(c) => {
                        let outer = a.slerp_long(b, u);
                        let inner = c[k][0].slerp_long(c[k][1], u);
                        outer.slerp_long(inner, 2.0 * u * (1.0 - u)).normalize()
                    }
                }
            }
        }
    }
}

/// Quaternion logarithm of a unit quaternion (half angle × axis), taken on the w ≥ 0 side.
fn qlog(q: DQuat) -> DVec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = DVec3::new(q.x, q.y, q.z);
    let s = v.length();
    if s < 1e-300 {
        DVec3::ZERO
    } else {
        v * (s.atan2(q.w) / s)
    }
}

/// Inverse of [`qlog`].
fn qexp(w: DVec3) -> DQuat {
    let a = w.length();
    if a < 1e-300 {
        DQuat::IDENTITY
    } else {
        let s = a.sin() / a;
        DQuat::from_xyzw(w.x * s, w.y * s, w.z * s, a.cos())
    }
}

/// Auto-clamped slopes (value per frame) of one component, see the module docs.
fn clamped_slopes(times: &[f64], v: &[f64]) -> Vec<f64> {
    let n = v.len();
    let mut m = vec![0.0; n];
    for k in 1..n.saturating_sub(1) {
        let d0 = (v[k] - v[k - 1]) / (times[k] - times[k - 1]);
        let d1 = (v[k + 1] - v[k]) / (times[k + 1] - times[k]);
        if d0 * d1 <= 0.0 {
            continue; // a local extremum (or a flat neighbour): flat handles
        }
        let cr = (v[k + 1] - v[k - 1]) / (times[k + 1] - times[k - 1]);
        let limit = 3.0 * d0.abs().min(d1.abs());
        m[k] = cr.clamp(-limit, limit);
    }
    m
}

/// Inner Bézier control values of auto-clamped segments.
fn auto_clamped_controls(times: &[f64], values: &[DVec3]) -> Vec<[DVec3; 2]> {
    let comp = |c: usize| clamped_slopes(times, &values.iter().map(|v| v[c]).collect::<Vec<_>>());
    let (mx, my, mz) = (comp(0), comp(1), comp(2));
    let slope = |k: usize| DVec3::new(mx[k], my[k], mz[k]);
    (0..values.len().saturating_sub(1))
        .map(|k| {
            let third = (times[k + 1] - times[k]) / 3.0;
            [values[k] + slope(k) * third, values[k + 1] - slope(k + 1) * third]
        })
        .collect()
}

/// Squad's inner control quaternions per segment for hemisphere-aligned keys.
fn squad_controls(q: &[DQuat]) -> Vec<[DQuat; 2]> {
    let n = q.len();
    let inner = |k: usize| -> DQuat {
        let inv = q[k].inverse();
        let (next, prev) = match (k.checked_sub(1), (k + 1 < n).then_some(k + 1)) {
            (Some(p), Some(x)) => (qlog(inv * q[x]), qlog(inv * q[p])),
            // Mirror the missing neighbour: zero angular velocity at the end keys.
            (None, Some(x)) => (qlog(inv * q[x]), qlog(inv * q[x])),
            (Some(p), None) => (qlog(inv * q[p]), qlog(inv * q[p])),
            (None, None) => (DVec3::ZERO, DVec3::ZERO),
        };
        (q[k] * qexp(-(next + prev) / 4.0)).normalize()
    };
    let s: Vec<DQuat> = (0..n).map(inner).collect();
    (0..n.saturating_sub(1)).map(|k| [s[k], s[k + 1]]).collect()
}

/// Flips quaternions onto the hemisphere of their predecessor (shortest arcs between keys).
fn align_hemispheres(q: &mut [DQuat]) {
    for k in 1..q.len() {
        if q[k].dot(q[k - 1]) < 0.0 {
            q[k] = -q[k];
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Motion
// ---------------------------------------------------------------------------------------------

/// An object's motion: `world_from_object(t) = world_from_parent · T(t) · R(t) · S(t)`, with
/// translation, rotation and scale tracks interpolated as the module docs describe, and a
/// static `world_from_parent` (identity for scene-file keys; for a glTF node the static object
/// transform times the node's non-animated ancestors).
#[derive(Clone, Debug)]
pub struct Motion {
    world_from_parent: DMat4,
    translation: VecTrack,
    rotation: RotTrack,
    scale: VecTrack,
}

impl Motion {
    /// The motion of scene-file keyframes (validated with [`validate_keys`]).
    pub fn from_keys(anim: &KeyedAnimation) -> Result<Motion, AnimationError> {
        validate_keys(&anim.keys)?;
        let times: Vec<f64> = anim.keys.iter().map(|k| k.frame).collect();
        let translations: Vec<DVec3> = anim.keys.iter().map(|k| DVec3::from_array(k.translate)).collect();
        let scales: Vec<DVec3> = anim.keys.iter().map(|k| k.scale.as_vec()).collect();
        let mut rotations: Vec<DQuat> =
            anim.keys.iter().map(|k| DQuat::from_mat3(&k.transform().rotation()).normalize()).collect();
        align_hemispheres(&mut rotations);
        let (tc, sc, rc) = match anim.interpolation {
            Interpolation::Linear => (VecCurve::Linear, VecCurve::Linear, RotCurve::Slerp),
            Interpolation::Bezier => (
                VecCurve::Cubic(auto_clamped_controls(&times, &translations)),
                VecCurve::Cubic(auto_clamped_controls(&times, &scales)),
                RotCurve::Squad(squad_controls(&rotations)),
            ),
        };
        Ok(Motion {
            world_from_parent: DMat4::IDENTITY,
            translation: VecTrack { times: times.clone(), values: translations, curve: tc },
            rotation: RotTrack { times: times.clone(), values: rotations, curve: rc },
            scale: VecTrack { times, values: scales, curve: sc },
        })
    }

    /// The motion of one animated glTF node (times in seconds become frames at `fps`); the
    /// node's rest transform fills the properties no channel animates. The result is relative
    /// to the node's parent: compose with [`Motion::with_parent`].
    pub fn from_gltf(node: &GltfNodeAnimation, fps: f64) -> Result<Motion, AnimationError> {
        let what = || match &node.name {
            Some(n) => format!("glTF node {} ({n:?})", node.node),
            None => format!("glTF node {}", node.node),
        };
        if !(fps.is_finite() && fps > 0.0) {
            return Err(AnimationError::Gltf(format!("fps must be positive, got {fps}")));
        }
        if node.translation.is_none() && node.rotation.is_none() && node.scale.is_none() {
            return Err(AnimationError::Gltf(format!(
                "{} has no translation, rotation or scale channel",
                what()
            )));
        }
        let vec_track = |tr: &Option<GltfTrack<[f64; 3]>>, rest: [f64; 3], prop: &str| match tr {
            None => Ok(VecTrack::constant(DVec3::from_array(rest))),
            Some(tr) => {
                check_track(tr, &format!("{} {prop}", what()))?;
                let times: Vec<f64> = tr.times.iter().map(|s| s * fps).collect();
                let values: Vec<DVec3> = tr.values.iter().copied().map(DVec3::from_array).collect();
                let curve = match tr.interpolation {
                    GltfInterpolation::Linear => VecCurve::Linear,
                    GltfInterpolation::Step => VecCurve::Step,
                    GltfInterpolation::CubicSpline => VecCurve::Cubic(
                        (0..values.len().saturating_sub(1))
                            .map(|k| {
                                let third = (tr.times[k + 1] - tr.times[k]) / 3.0; // seconds
                                let out = DVec3::from_array(tr.out_tangents[k]);
                                let inn = DVec3::from_array(tr.in_tangents[k + 1]);
                                [values[k] + out * third, values[k + 1] - inn * third]
                            })
                            .collect(),
                    ),
                };
                Ok(VecTrack { times, values, curve })
            }
        };
        let translation = vec_track(&node.translation, node.rest_translation, "translation")?;
        let scale = vec_track(&node.scale, node.rest_scale, "scale")?;
        let rotation = match &node.rotation {
            None => RotTrack::constant(DQuat::from_array(node.rest_rotation).normalize()),
            Some(tr) => {
                check_track(tr, &format!("{} rotation", what()))?;
                let times: Vec<f64> = tr.times.iter().map(|s| s * fps).collect();
                let values: Vec<DQuat> =
                    tr.values.iter().map(|q| DQuat::from_array(*q).normalize()).collect();
                if values.iter().any(|q| !q.is_finite()) {
                    return Err(AnimationError::Gltf(format!("{} rotation has a zero quaternion", what())));
                }
                let curve = match tr.interpolation {
                    GltfInterpolation::Linear => RotCurve::Slerp,
                    GltfInterpolation::Step => RotCurve::Step,
                    GltfInterpolation::CubicSpline => RotCurve::Cubic(
                        (0..values.len().saturating_sub(1))
                            .map(|k| {
                                let third = (tr.times[k + 1] - tr.times[k]) / 3.0;
                                let out = DVec4::from_array(tr.out_tangents[k]);
                                let inn = DVec4::from_array(tr.in_tangents[k + 1]);
                                [
                                    DVec4::from(values[k]) + out * third,
                                    DVec4::from(values[k + 1]) - inn * third,
                                ]
                            })
                            .collect(),
                    ),
                };
                RotTrack { times, values, curve }
            }
        };
        Ok(Motion { world_from_parent: DMat4::IDENTITY, translation, rotation, scale })
    }

    /// This motion placed under a static transform: `world_from_parent · self`.
    pub fn with_parent(mut self, world_from_parent: DMat4) -> Motion {
        self.world_from_parent = world_from_parent * self.world_from_parent;
        self
    }

    /// The static transform applied after the animated TRS.
    pub fn world_from_parent(&self) -> DMat4 {
        self.world_from_parent
    }

    /// The animated translation, rotation and scale at `time` (frames), before
    /// [`Motion::world_from_parent`].
    pub fn trs(&self, time: f64) -> (DVec3, DQuat, DVec3) {
        (self.translation.at(time), self.rotation.at(time), self.scale.at(time))
    }

    /// `world_from_object` at `time` (frame units); outside [`Motion::keys_time_range`] the
    /// first / last key holds.
    pub fn world_from_object(&self, time: f64) -> DMat4 {
        let (t, r, s) = self.trs(time);
        self.world_from_parent * DMat4::from_scale_rotation_translation(s, r, t)
    }

    /// The first and last key time (frames) over all tracks.
    pub fn keys_time_range(&self) -> (f64, f64) {
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for times in [&self.translation.times, &self.rotation.times, &self.scale.times] {
            if let (Some(a), Some(b)) = (times.first(), times.last()) {
                lo = lo.min(*a);
                hi = hi.max(*b);
            }
        }
        if lo > hi {
            (0.0, 0.0)
        } else {
            (lo, hi)
        }
    }

    /// Times for bounding the motion over `[t0, t1]`: `t0`, `t1`, every key time in between,
    /// and `per_segment` evenly spaced times inside each gap between consecutive ones; sorted,
    /// without duplicates. Bounds of the transformed geometry at these times are exact for
    /// piecewise-linear translation and scale only; pad them for rotation and curves.
    pub fn sample_times(&self, t0: f64, t1: f64, per_segment: usize) -> Vec<f64> {
        let (t0, t1) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
        let mut knots = vec![t0, t1];
        for times in [&self.translation.times, &self.rotation.times, &self.scale.times] {
            knots.extend(times.iter().copied().filter(|&k| k > t0 && k < t1));
        }
        knots.retain(|t| !t.is_nan());
        knots.sort_by(f64::total_cmp);
        knots.dedup();
        let mut out = Vec::with_capacity(knots.len() * (per_segment + 1));
        for w in knots.windows(2) {
            out.push(w[0]);
            for j in 1..=per_segment {
                out.push(w[0] + (w[1] - w[0]) * j as f64 / (per_segment + 1) as f64);
            }
        }
        out.extend(knots.last());
        out
    }

    /// A sphere of object-space `center` and `radius` at `time`: world centre and radius
    /// (the scale must be uniform, which the loader checks for animated spheres).
    pub fn sphere_at(&self, time: f64, center: DVec3, radius: f64) -> (DVec3, f64) {
        let m = self.world_from_object(time);
        (m.transform_point3(center), radius * m.x_axis.truncate().length())
    }
}

fn check_track<T: Copy + Into<Vec<f64>>>(tr: &GltfTrack<T>, what: &str) -> Result<(), AnimationError> {
    let n = tr.times.len();
    let bad = |m: String| Err(AnimationError::Gltf(format!("{what}: {m}")));
    if n == 0 {
        return bad("no keys".into());
    }
    if tr.values.len() != n {
        return bad(format!("{} values for {n} key times", tr.values.len()));
    }
    if tr.interpolation == GltfInterpolation::CubicSpline
        && (tr.in_tangents.len() != n || tr.out_tangents.len() != n)
    {
        return bad(format!("CUBICSPLINE needs {n} in- and out-tangents"));
    }
    if tr.times.iter().any(|t| !t.is_finite()) {
        return bad("non-finite key time".into());
    }
    if let Some(k) = tr.times.windows(2).position(|w| w[1] <= w[0]) {
        return bad(format!("key times must increase strictly: {} follows {}", tr.times[k + 1], tr.times[k]));
    }
    let finite = |vs: &[T]| vs.iter().all(|v| (*v).into().iter().all(|c| c.is_finite()));
    if !finite(&tr.values) || !finite(&tr.in_tangents) || !finite(&tr.out_tangents) {
        return bad("non-finite value or tangent".into());
    }
    Ok(())
}
