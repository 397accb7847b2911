//! glTF 2.0 animations: the samplers and channels that move nodes (translation, rotation,
//! scale), read into per-node keyframe tracks with times in seconds.
//!
//! Morph-target weight channels are not read (inlay has no morph targets). Interpolation is
//! left to the consumer: [`GltfInterpolation`] says how the keys are joined (glTF 2.0 §3.11
//! and Appendix C). For `CUBICSPLINE` the tangents are kept separately, in value units per
//! second, as the file stores them.

use std::path::Path;

use crate::error::IoError;

/// How a glTF sampler joins its keys.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GltfInterpolation {
    /// Linear (slerp for rotations).
    Linear,
    /// The value of a key holds until the next key.
    Step,
    /// Cubic Hermite spline with in- and out-tangents per key.
    CubicSpline,
}

/// One animated property of a node: key times (seconds), values and, for `CUBICSPLINE`,
/// tangents (value per second).
#[derive(Clone, Debug, PartialEq)]
pub struct GltfTrack<T> {
    /// How the keys are joined.
    pub interpolation: GltfInterpolation,
    /// Key times in seconds, strictly increasing.
    pub times: Vec<f64>,
    /// One value per key.
    pub values: Vec<T>,
    /// `CUBICSPLINE` in-tangents, one per key (empty otherwise).
    pub in_tangents: Vec<T>,
    /// `CUBICSPLINE` out-tangents, one per key (empty otherwise).
    pub out_tangents: Vec<T>,
}

/// The animated properties of one node in one animation, with the node's rest transform.
#[derive(Clone, Debug, PartialEq)]
pub struct GltfNodeAnimation {
    /// Index of the node in the file.
    pub node: usize,
    /// The node's name, if any.
    pub name: Option<String>,
    /// The node's own translation (used where no channel animates it).
    pub rest_translation: [f64; 3],
    /// The node's own rotation as a quaternion `[x, y, z, w]`.
    pub rest_rotation: [f64; 4],
    /// The node's own scale.
    pub rest_scale: [f64; 3],
    /// Translation channel.
    pub translation: Option<GltfTrack<[f64; 3]>>,
    /// Rotation channel, quaternions `[x, y, z, w]` (normalised integer encodings decoded).
    pub rotation: Option<GltfTrack<[f64; 4]>>,
    /// Scale channel.
    pub scale: Option<GltfTrack<[f64; 3]>>,
}

/// One glTF animation: its animated nodes, in order of first appearance in the channels.
#[derive(Clone, Debug, PartialEq)]
pub struct GltfAnimation {
    /// The animation's name, if any.
    pub name: Option<String>,
    /// The animated nodes.
    pub nodes: Vec<GltfNodeAnimation>,
}

/// Reads every animation of a glTF 2.0 file (`.gltf` or `.glb`): for each node a channel
/// targets, its translation, rotation and scale tracks. Checks that key times are finite and
/// strictly increasing, that samplers hold one value (three for `CUBICSPLINE`) per key, that
/// values are finite, and that no node property is targeted twice in one animation; every
/// error names the file, the animation and the channel.
pub fn read_gltf_animations(path: &Path) -> Result<Vec<GltfAnimation>, IoError> {
    let gltf = gltf::Gltf::open(path).map_err(|e| IoError::decode(path, e))?;
    let base = path.parent().unwrap_or(Path::new("."));
    let buffers = gltf::import_buffers(&gltf.document, Some(base), gltf.blob.clone())
        .map_err(|e| IoError::decode(path, e))?;
    let mut out = Vec::new();
    for anim in gltf.document.animations() {
        let mut nodes: Vec<GltfNodeAnimation> = Vec::new();
        for channel in anim.channels() {
            let where_ = format!("animation {} channel {}", anim.index(), channel.index());
            let bad = |m: String| IoError::invalid(path, format!("{where_}: {m}"));
            let target = channel.target();
            let node = target.node();
            let property = target.property();
            if property == gltf::animation::Property::MorphTargetWeights {
                continue;
            }
            let interpolation = match channel.sampler().interpolation() {
                gltf::animation::Interpolation::Linear => GltfInterpolation::Linear,
                gltf::animation::Interpolation::Step => GltfInterpolation::Step,
                gltf::animation::Interpolation::CubicSpline => GltfInterpolation::CubicSpline,
            };
            let reader = channel.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
            let times: Vec<f64> = reader
                .read_inputs()
                .ok_or_else(|| bad("the sampler has no input times".into()))?
                .map(f64::from)
                .collect();
            if times.is_empty() {
                return Err(bad("the sampler has no keys".into()));
            }
            if times.iter().any(|t| !t.is_finite()) {
                return Err(bad("a key time is not finite".into()));
            }
            if let Some(k) = times.windows(2).position(|w| w[1] <= w[0]) {
                return Err(bad(format!(
                    "key times must increase strictly: {} follows {}",
                    times[k + 1],
                    times[k]
                )));
            }
            let outputs =
                reader.read_outputs().ok_or_else(|| bad("the sampler has no output values".into()))?;
            let slot = match nodes.iter().position(|n| n.node == node.index()) {
                Some(i) => i,
                None => {
                    let (t, r, s) = node.transform().decomposed();
                    nodes.push(GltfNodeAnimation {
                        node: node.index(),
                        name: node.name().map(str::to_string),
                        rest_translation: t.map(f64::from),
                        rest_rotation: r.map(f64::from),
                        rest_scale: s.map(f64::from),
                        translation: None,
                        rotation: None,
                        scale: None,
                    });
                    nodes.len() - 1
                }
            };
            let entry = &mut nodes[slot];
            let twice = |name: &str| bad(format!("node {} {name} is animated twice", node.index()));
            use gltf::animation::util::ReadOutputs;
            match outputs {
                ReadOutputs::Translations(it) => {
                    if entry.translation.is_some() {
                        return Err(twice("translation"));
                    }
                    let v: Vec<[f64; 3]> = it.map(|p| p.map(f64::from)).collect();
                    entry.translation = Some(split_track(interpolation, times, v).map_err(bad)?);
                }
                ReadOutputs::Scales(it) => {
                    if entry.scale.is_some() {
                        return Err(twice("scale"));
                    }
                    let v: Vec<[f64; 3]> = it.map(|p| p.map(f64::from)).collect();
                    entry.scale = Some(split_track(interpolation, times, v).map_err(bad)?);
                }
                ReadOutputs::Rotations(it) => {
                    if entry.rotation.is_some() {
                        return Err(twice("rotation"));
                    }
                    let v: Vec<[f64; 4]> = it.into_f32().map(|q| q.map(f64::from)).collect();
                    entry.rotation = Some(split_track(interpolation, times, v).map_err(bad)?);
                }
                ReadOutputs::MorphTargetWeights(_) => {}
            }
        }
        out.push(GltfAnimation { name: anim.name().map(str::to_string), nodes });
    }
    Ok(out)
}

/// Splits a sampler's outputs into values (and tangents for `CUBICSPLINE`, stored
/// in-tangent, value, out-tangent per key) and checks counts and finiteness.
fn split_track<const N: usize>(
    interpolation: GltfInterpolation,
    times: Vec<f64>,
    outputs: Vec<[f64; N]>,
) -> Result<GltfTrack<[f64; N]>, String> {
    let n = times.len();
    let per_key = if interpolation == GltfInterpolation::CubicSpline { 3 } else { 1 };
    if outputs.len() != n * per_key {
        return Err(format!(
            "{} output values for {n} keys ({per_key} per key for {interpolation:?})",
            outputs.len()
        ));
    }
    if outputs.iter().any(|v| v.iter().any(|c| !c.is_finite())) {
        return Err("an output value is not finite".into());
    }
    let (values, in_tangents, out_tangents) = if per_key == 3 {
        let c = outputs.chunks_exact(3);
        (c.clone().map(|k| k[1]).collect(), c.clone().map(|k| k[0]).collect(), c.map(|k| k[2]).collect())
    } else {
        (outputs, Vec::new(), Vec::new())
    };
    Ok(GltfTrack { interpolation, times, values, in_tangents, out_tangents })
}
