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
    let src = crate::mesh::read_gltf(path)?;
    let buffers = &src.buffers;
    let mut out = Vec::new();
    for anim in src.doc.animations() {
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
            let sampler = channel.sampler();
            use crate::mesh::{accessor_types as types, check_accessor};
            check_accessor(path, &src, &sampler.input(), &format!("{where_}: input"), types::SCALAR_F32)?;
            let output_types = match property {
                gltf::animation::Property::Translation | gltf::animation::Property::Scale => types::VEC3_F32,
                gltf::animation::Property::Rotation => types::ROTATIONS,
                gltf::animation::Property::MorphTargetWeights => types::WEIGHTS,
            };
            check_accessor(path, &src, &sampler.output(), &format!("{where_}: output"), output_types)?;
            let reader = channel.reader(|b| buffers.get(b.index()).map(|d| &d[..]));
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    /// A glTF file with one node (translation (0, 0, 5), a triangle) animated by `sampler`
    /// (a JSON sampler over accessors 1 = input times and 2 = outputs) on `path`. The buffer
    /// holds the triangle, then `times`, then `outputs` as raw bytes.
    fn gltf(
        dir: &str,
        times: &[f32],
        outputs: &[u8],
        out_accessor: &str,
        sampler: &str,
        path: &str,
    ) -> PathBuf {
        let d = std::env::temp_dir().join(format!("inlay-gltf-anim-{}-{dir}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let tri: [f32; 9] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let mut buf: Vec<u8> = tri.iter().chain(times).flat_map(|x| x.to_le_bytes()).collect();
        buf.extend_from_slice(outputs);
        std::fs::write(d.join("a.bin"), &buf).unwrap();
        let (t0, tl, ol) = (36, times.len() * 4, outputs.len());
        let json = format!(
            r#"{{"asset": {{"version": "2.0"}}, "scenes": [{{"nodes": [0]}}],
            "nodes": [{{"name": "n", "mesh": 0, "translation": [0, 0, 5]}}],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
            "buffers": [{{"uri": "a.bin", "byteLength": {}}}],
            "bufferViews": [{{"buffer": 0, "byteLength": 36}},
                            {{"buffer": 0, "byteOffset": {t0}, "byteLength": {tl}}},
                            {{"buffer": 0, "byteOffset": {}, "byteLength": {ol}}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                            "min": [0, 0, 0], "max": [1, 1, 0]}},
                          {{"bufferView": 1, "componentType": 5126, "count": {}, "type": "SCALAR"}},
                          {{"bufferView": 2, {out_accessor}}}],
            "animations": [{{"samplers": [{sampler}],
                             "channels": [{{"sampler": 0, "target": {{"node": 0, "path": "{path}"}}}}]}}]}}"#,
            buf.len(),
            t0 + tl,
            times.len()
        );
        let p = d.join("a.gltf");
        std::fs::write(&p, json).unwrap();
        p
    }

    fn f32_bytes(v: &[f32]) -> Vec<u8> {
        v.iter().flat_map(|x| x.to_le_bytes()).collect()
    }

    #[test]
    fn cubic_spline_tangents_and_values_are_split() {
        // Two keys, each in-tangent, value, out-tangent.
        let out = f32_bytes(&[
            0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, -1.0, -2.0, -3.0, 0.5, 0.5, 0.5,
        ]);
        let p = gltf(
            "cubic",
            &[0.5, 2.0],
            &out,
            r#""componentType": 5126, "count": 6, "type": "VEC3""#,
            r#"{"input": 1, "output": 2, "interpolation": "CUBICSPLINE"}"#,
            "translation",
        );
        let anims = read_gltf_animations(&p).unwrap();
        let [a] = &anims[..] else { panic!("{anims:?}") };
        let [n] = &a.nodes[..] else { panic!() };
        assert_eq!((n.node, n.name.as_deref(), n.rest_translation), (0, Some("n"), [0.0, 0.0, 5.0]));
        assert_eq!((n.rest_rotation, n.rest_scale), ([0.0, 0.0, 0.0, 1.0], [1.0; 3]));
        let t = n.translation.as_ref().unwrap();
        assert_eq!(t.interpolation, GltfInterpolation::CubicSpline);
        assert_eq!(t.times, vec![0.5, 2.0]);
        assert_eq!(t.values, vec![[1.0, 2.0, 3.0], [-1.0, -2.0, -3.0]]);
        assert_eq!(t.in_tangents, vec![[0.0; 3], [7.0, 8.0, 9.0]]);
        assert_eq!(t.out_tangents, vec![[4.0, 5.0, 6.0], [0.5; 3]]);
        assert!(n.rotation.is_none() && n.scale.is_none());
    }

    #[test]
    fn normalised_short_rotations_decode_and_anchoring_keeps_node_space() {
        // Rotation keys as normalised i16: identity, then 180° about Z.
        let out: Vec<u8> = [0i16, 0, 0, 32767, 0, 0, 32767, 0].iter().flat_map(|x| x.to_le_bytes()).collect();
        let p = gltf(
            "short",
            &[0.0, 1.0],
            &out,
            r#""componentType": 5122, "normalized": true, "count": 2, "type": "VEC4""#,
            r#"{"input": 1, "output": 2, "interpolation": "STEP"}"#,
            "rotation",
        );
        let anims = read_gltf_animations(&p).unwrap();
        let r = anims[0].nodes[0].rotation.as_ref().unwrap();
        assert_eq!(r.interpolation, GltfInterpolation::Step);
        assert_eq!(r.values, vec![[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0]]);
        // Anchored at the animated node: positions stay in its coordinates; unanchored they
        // are baked like load_mesh.
        let anchored = crate::mesh::load_gltf_anchored(&p, &[0]).unwrap();
        assert_eq!(anchored[0].anchor, Some(0));
        assert_eq!(anchored[0].mesh.positions[1], [1.0, 0.0, 0.0]);
        assert_eq!(anchored[0].scene_from_anchor_parent, glam::Mat4::IDENTITY);
        let plain = crate::mesh::load_gltf_anchored(&p, &[]).unwrap();
        assert_eq!(plain[0].anchor, None);
        assert_eq!(plain[0].mesh.positions, crate::load_mesh(&p).unwrap().meshes[0].positions);
        assert_eq!(plain[0].mesh.positions[1], [1.0, 0.0, 5.0]);
    }

    #[test]
    fn bad_samplers_name_animation_and_channel() {
        let lin = r#"{"input": 1, "output": 2, "interpolation": "LINEAR"}"#;
        let vec3 = |n: usize| format!(r#""componentType": 5126, "count": {n}, "type": "VEC3""#);
        let p = gltf("order", &[0.0, 1.0, 1.0], &f32_bytes(&[0.0; 9]), &vec3(3), lin, "scale");
        let e = read_gltf_animations(&p).unwrap_err().to_string();
        assert!(e.contains("animation 0 channel 0") && e.contains("increase strictly"), "{e}");
        let cub = r#"{"input": 1, "output": 2, "interpolation": "CUBICSPLINE"}"#;
        let p = gltf("count", &[0.0, 1.0], &f32_bytes(&[0.0; 6]), &vec3(2), cub, "scale");
        let e = read_gltf_animations(&p).unwrap_err().to_string();
        assert!(e.contains("2 output values for 2 keys") && e.contains("3 per key"), "{e}");
        let p = gltf(
            "nan",
            &[0.0, 1.0],
            &f32_bytes(&[0.0, 0.0, f32::NAN, 1.0, 1.0, 1.0]),
            &vec3(2),
            lin,
            "scale",
        );
        let e = read_gltf_animations(&p).unwrap_err().to_string();
        assert!(e.contains("not finite"), "{e}");
    }
}
