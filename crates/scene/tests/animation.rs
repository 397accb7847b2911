//! Keyframed motion: interpolation known answers, loader contracts (object space, frame
//! substitution, errors naming keys) and a glTF animation written by the test.

use std::path::{Path, PathBuf};

use glam::{DMat4, DQuat, DVec3};
use inlay_scene::{
    load_scene, load_scene_frame, load_scene_str, AnimationKey, Interpolation, KeyedAnimation, Motion,
};

const CAMERA: &str = r#""camera": {"width": 64, "height": 48, "K": [[60,0,31.5],[0,60,23.5],[0,0,1]],
    "R": [[1,0,0],[0,0,-1],[0,1,0]], "t": [0, 0.5, 4]}"#;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay-anim-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn key(frame: f64, translate: [f64; 3], rotate_deg: [f64; 3], scale: [f64; 3]) -> AnimationKey {
    AnimationKey { frame, translate, rotate_deg, scale: inlay_core::transform::Scale::PerAxis(scale) }
}

fn motion(interpolation: Interpolation, keys: Vec<AnimationKey>) -> Motion {
    Motion::from_keys(&KeyedAnimation { interpolation, keys }).unwrap()
}

fn close(a: DMat4, b: DMat4, tol: f64) -> bool {
    a.to_cols_array().iter().zip(b.to_cols_array()).all(|(x, y)| (x - y).abs() <= tol)
}

fn z_track(interpolation: Interpolation, keys: &[(f64, f64)]) -> Motion {
    motion(interpolation, keys.iter().map(|&(f, z)| key(f, [0.0, 0.0, z], [0.0; 3], [1.0; 3])).collect())
}

fn z_at(m: &Motion, t: f64) -> f64 {
    m.world_from_object(t).w_axis.z
}

#[test]
fn linear_midpoint_is_the_hand_computed_transform() {
    let m = motion(
        Interpolation::Linear,
        vec![key(0.0, [0.0; 3], [0.0; 3], [1.0; 3]), key(10.0, [2.0, 4.0, -6.0], [0.0; 3], [1.0, 2.0, 3.0])],
    );
    // Frame 5: translation (1, 2, -3), scale (1, 1.5, 2); (1, 1, 1) -> (2, 3.5, -1).
    let p = m.world_from_object(5.0).transform_point3(DVec3::ONE);
    assert!((p - DVec3::new(2.0, 3.5, -1.0)).length() < 1e-12, "{p}");
    // A quarter: translation (0.5, 1, -1.5), scale (1, 1.25, 1.5).
    let p = m.world_from_object(2.5).transform_point3(DVec3::ONE);
    assert!((p - DVec3::new(1.5, 2.25, 0.0)).length() < 1e-12, "{p}");
    assert_eq!(m.keys_time_range(), (0.0, 10.0));
}

#[test]
fn outside_the_keys_the_end_keys_hold() {
    let m = motion(
        Interpolation::Bezier,
        vec![
            key(2.0, [1.0, 0.0, 0.0], [0.0; 3], [1.0; 3]),
            key(8.0, [3.0, 1.0, 0.0], [0.0, 0.0, 30.0], [2.0; 3]),
        ],
    );
    assert_eq!(m.world_from_object(-5.0), m.world_from_object(2.0));
    assert_eq!(m.world_from_object(f64::NAN), m.world_from_object(2.0));
    assert_eq!(m.world_from_object(100.0), m.world_from_object(8.0));
    assert!(m.world_from_object(5.0) != m.world_from_object(2.0));
}

#[test]
fn slerp_halfway_from_0_to_90_degrees_about_z_is_45() {
    let m = motion(
        Interpolation::Linear,
        vec![key(0.0, [0.0; 3], [0.0; 3], [1.0; 3]), key(10.0, [0.0; 3], [0.0, 0.0, 90.0], [1.0; 3])],
    );
    let x = m.world_from_object(5.0).transform_vector3(DVec3::X);
    let h = std::f64::consts::FRAC_1_SQRT_2;
    assert!((x - DVec3::new(h, h, 0.0)).length() < 1e-12, "{x}");
    // Slerp has constant angular speed: a quarter of the way is 22.5°.
    let x = m.world_from_object(2.5).transform_vector3(DVec3::X);
    let a = 22.5f64.to_radians();
    assert!((x - DVec3::new(a.cos(), a.sin(), 0.0)).length() < 1e-12, "{x}");
}

#[test]
fn bezier_passes_through_every_key() {
    let keys = vec![
        key(0.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]),
        key(3.0, [1.0, -2.0, 0.5], [10.0, 20.0, 30.0], [1.5, 1.0, 0.5]),
        key(4.0, [4.0, -1.0, 0.2], [-30.0, 5.0, 100.0], [2.0, 1.2, 0.7]),
        key(10.0, [2.0, 3.0, 1.0], [0.0, 45.0, 170.0], [1.0, 3.0, 0.6]),
        key(11.5, [2.5, 3.0, 0.0], [90.0, 0.0, 200.0], [1.0, 1.0, 1.0]),
    ];
    let m = motion(Interpolation::Bezier, keys.clone());
    for k in &keys {
        let got = m.world_from_object(k.frame);
        let want = k.transform().world_from_object();
        assert!(close(got, want, 1e-12), "frame {}: {got} vs {want}", k.frame);
    }
    // Between keys it differs from the linear motion (the curve really is a curve).
    let lin = motion(Interpolation::Linear, keys);
    assert!(!close(m.world_from_object(7.0), lin.world_from_object(7.0), 1e-3));
}

#[test]
fn bezier_does_not_overshoot_a_monotone_sequence() {
    // Uneven steps: an unclamped Catmull-Rom slope at frame 1 ((5 - 0) / 2 = 2.5 per frame)
    // would dip below 0 in the first segment (slope > 3 × its secant 0.1).
    let keys = [(0.0, 0.0), (1.0, 0.1), (2.0, 5.0), (5.0, 5.2), (6.0, 10.0)];
    let m = z_track(Interpolation::Bezier, &keys);
    let mut prev = f64::NEG_INFINITY;
    for i in 0..=6000 {
        let z = z_at(&m, i as f64 * 0.001);
        assert!(z >= prev - 1e-12, "not monotone at frame {}: {z} after {prev}", i as f64 * 0.001);
        assert!((0.0..=10.0).contains(&z), "{z}");
        prev = z;
    }
    // No segment leaves its keys' range.
    for w in keys.windows(2) {
        for j in 0..=100 {
            let t = w[0].0 + (w[1].0 - w[0].0) * j as f64 / 100.0;
            let z = z_at(&m, t);
            assert!(z >= w[0].1 - 1e-12 && z <= w[1].1 + 1e-12, "frame {t}: {z} outside {w:?}");
        }
    }
}

#[test]
fn bezier_bounce_has_flat_extreme_keys() {
    let m = z_track(Interpolation::Bezier, &[(0.0, 1.0), (10.0, 0.0), (20.0, 1.0)]);
    // One-sided differences over h err by ~3h/100 for z = 1 − 3(t/10)²: keep h small.
    let h = 1e-6;
    let v_mid = (z_at(&m, 10.0 + h) - z_at(&m, 10.0 - h)) / (2.0 * h);
    let v_start = (z_at(&m, h) - z_at(&m, 0.0)) / h;
    let v_end = (z_at(&m, 20.0) - z_at(&m, 20.0 - h)) / h;
    for v in [v_mid, v_start, v_end] {
        assert!(v.abs() < 1e-6, "vertical velocity {v} at an extreme key");
    }
    // Flat handles at both ends of a segment: z = 1 − (3u² − 2u³).
    assert!((z_at(&m, 5.0) - 0.5).abs() < 1e-12);
    assert!((z_at(&m, 2.5) - (1.0 - 0.15625)).abs() < 1e-12);
    assert_eq!(z_at(&m, 10.0), 0.0);
    // Linear keys have a kink there instead.
    let lin = z_track(Interpolation::Linear, &[(0.0, 1.0), (10.0, 0.0), (20.0, 1.0)]);
    assert!(((z_at(&lin, 10.0 + h) - z_at(&lin, 10.0 - h)) / (2.0 * h)).abs() < 1e-9);
    assert!(((z_at(&lin, 10.0) - z_at(&lin, 10.0 - h)) / h + 0.1).abs() < 1e-9);
}

#[test]
fn bezier_rotation_passes_through_keys_and_rests_at_the_ends() {
    let keys = vec![
        key(0.0, [0.0; 3], [0.0, 0.0, 0.0], [1.0; 3]),
        key(10.0, [0.0; 3], [0.0, 0.0, 90.0], [1.0; 3]),
        key(15.0, [0.0; 3], [0.0, 0.0, 120.0], [1.0; 3]),
    ];
    let m = motion(Interpolation::Bezier, keys);
    let angle = |t: f64| {
        let x = m.world_from_object(t).transform_vector3(DVec3::X);
        x.y.atan2(x.x).to_degrees()
    };
    assert!((angle(10.0) - 90.0).abs() < 1e-9 && (angle(15.0) - 120.0).abs() < 1e-9);
    let h = 1e-4;
    assert!(((angle(h) - angle(0.0)) / h).abs() < 1e-3, "start angular velocity");
    assert!(((angle(15.0) - angle(15.0 - h)) / h).abs() < 1e-3, "end angular velocity");
    // A monotone turn keeps turning one way.
    let mut prev = -1.0;
    for i in 0..=150 {
        let a = angle(i as f64 * 0.1);
        assert!(a >= prev - 1e-9, "{a} after {prev}");
        prev = a;
    }
}

#[test]
fn sample_times_cover_interval_and_keys() {
    let m = z_track(Interpolation::Linear, &[(0.0, 0.0), (1.5, 1.0), (3.0, 0.0)]);
    assert_eq!(m.sample_times(1.0, 2.0, 1), vec![1.0, 1.25, 1.5, 1.75, 2.0]);
    assert_eq!(m.sample_times(0.2, 0.4, 0), vec![0.2, 0.4]);
}

const TETRA_OBJ: &str =
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvn 0 0 1\nvn 1 0 0\nvn 0 1 0\nvn 0.577 0.577 0.577\n\
f 1//1 3//3 2//2\nf 1//1 2//2 4//4\nf 1//1 4//4 3//3\nf 2//2 3//3 4//4\n";

#[test]
fn animated_mesh_is_in_object_space_and_matches_static_keys() {
    let d = dir("mesh");
    std::fs::write(d.join("tetra.obj"), TETRA_OBJ).unwrap();
    let keys = r#"[{"frame": 0, "translate": [1, 2, 0], "rotate_deg": [0, 0, 0], "scale": 1},
                  {"frame": 12, "translate": [-1, 0, 3], "rotate_deg": [20, -35, 70], "scale": [1, 2, 0.5]}]"#;
    let animated = format!(
        r#"{{{CAMERA}, "objects": [{{"type": "mesh", "path": "tetra.obj",
            "animation": {{"interpolation": "bezier", "keys": {keys}}}}}]}}"#
    );
    let s = load_scene_str(&animated, false, &d).unwrap();
    let [mesh] = &s.meshes[..] else { panic!("one mesh expected") };
    let motion = mesh.motion.clone().expect("animated mesh has a motion");
    assert!(s.camera_keys.is_empty());
    // Object space: the file's own coordinates.
    assert_eq!(mesh.positions.len(), 4);
    for v in [glam::Vec3::ZERO, glam::Vec3::X, glam::Vec3::Y, glam::Vec3::Z] {
        assert!(mesh.positions.contains(&v), "{v} missing from {:?}", mesh.positions);
    }
    for (frame, transform) in [
        (0.0, r#"{"translate": [1, 2, 0]}"#),
        (12.0, r#"{"translate": [-1, 0, 3], "rotate_deg": [20, -35, 70], "scale": [1, 2, 0.5]}"#),
    ] {
        let fixed = format!(
            r#"{{{CAMERA}, "objects": [{{"type": "mesh", "path": "tetra.obj", "transform": {transform}}}]}}"#
        );
        let st = load_scene_str(&fixed, false, &d).unwrap();
        assert!(st.meshes[0].motion.is_none());
        let m = motion.world_from_object(frame);
        let normal_m = glam::DMat3::from_mat4(m).inverse().transpose();
        for (i, (p, q)) in mesh.positions.iter().zip(st.meshes[0].positions.iter()).enumerate() {
            let w = m.transform_point3(p.as_dvec3());
            assert!((w - q.as_dvec3()).length() < 1e-5, "frame {frame} vertex {i}: {w} vs {q}");
        }
        let (ns, nw) = (mesh.normals.as_ref().unwrap(), st.meshes[0].normals.as_ref().unwrap());
        for (n, w) in ns.iter().zip(nw.iter()) {
            let got = (normal_m * n.as_dvec3()).normalize();
            assert!((got - w.as_dvec3()).length() < 1e-5, "frame {frame}: normal {got} vs {w}");
        }
    }
}

#[test]
fn keys_with_a_static_transform_are_rejected_and_spheres_need_uniform_scale() {
    let d = dir("reject");
    std::fs::write(d.join("tetra.obj"), TETRA_OBJ).unwrap();
    let text = format!(
        r#"{{{CAMERA}, "objects": [{{"type": "mesh", "path": "tetra.obj", "transform": {{"translate": [1, 0, 0]}},
            "animation": {{"keys": [{{"frame": 0}}]}}}}]}}"#
    );
    let e = load_scene_str(&text, false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[0].transform") && e.contains("keys"), "{e}");

    let sphere = |scale: &str| {
        format!(
            r#"{{{CAMERA}, "objects": [{{"type": "sphere", "center": [0, 0, 1], "radius": 0.5,
                "animation": {{"keys": [{{"frame": 0}}, {{"frame": 10, "translate": [2, 0, 0], "scale": {scale}}}]}}}}]}}"#
        )
    };
    let e = load_scene_str(&sphere("[1, 2, 1]"), false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[0].animation.keys[1].scale") && e.contains("uniform"), "{e}");
    let s = load_scene_str(&sphere("3"), false, &d).unwrap();
    let sp = &s.spheres[0];
    let (c, r) = sp.motion.as_ref().unwrap().sphere_at(5.0, sp.center.as_dvec3(), sp.radius as f64);
    // Frame 5: translation (1, 0, 0), scale 2 -> centre (1, 0, 2), radius 1.
    assert!((c - DVec3::new(1.0, 0.0, 2.0)).length() < 1e-12 && (r - 1.0).abs() < 1e-12, "{c} {r}");
}

#[test]
fn bad_animations_name_the_key() {
    let d = dir("bad");
    let with = |anim: &str| {
        format!(
            r#"{{{CAMERA}, "objects": [{{"type": "sphere", "center": [0, 0, 1], "radius": 1}},
                {{"type": "sphere", "center": [0, 0, 1], "radius": 1, "animation": {anim}}}]}}"#
        )
    };
    let e = load_scene_str(&with(r#"{"keys": [{"frame": 0}, {"frame": 2}, {"frame": 2}]}"#), false, &d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("objects[1].animation.keys[2].frame") && e.contains("increase"), "{e}");
    let e = load_scene_str(&with(r#"{"interpolation": "cubic", "keys": [{"frame": 0}]}"#), false, &d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("objects[1].animation.interpolation"), "{e}");
    assert!(e.contains("cubic") && e.contains("linear") && e.contains("bezier"), "{e}");
    let e = load_scene_str(&with(r#"{"keys": []}"#), false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[1].animation.keys") && e.contains("at least one"), "{e}");
    let e = load_scene_str(&with(r#"{"keys": [{"frame": "x"}]}"#), false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[1].animation.keys[0].frame"), "{e}");
    let e = load_scene_str(&with(r#"{"keys": [{"frame": 0}, {"frame": 1, "scale": 0}]}"#), false, &d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("objects[1].animation.keys[1].scale"), "{e}");
    let e = load_scene_str(&with(r#""blender""#), false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[1].animation") && e.contains("gltf"), "{e}");
    let e = load_scene_str(&with(r#""gltf""#), false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[1].animation") && e.contains("mesh"), "{e}");

    let e = load_scene_str(&format!(r#"{{{CAMERA}, "render": {{"shutter": 2}}}}"#), false, &d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("render.shutter") && e.contains("[0, 1]"), "{e}");
    let e = load_scene_str(&format!(r#"{{{CAMERA}, "render": {{"fps": 0}}}}"#), false, &d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("render.fps"), "{e}");
    let s = load_scene_str(&format!(r#"{{{CAMERA}, "render": {{"shutter": 0.5}}}}"#), false, &d).unwrap();
    assert_eq!((s.file.render.shutter, s.file.render.fps), (0.5, 24.0));
}

/// `render.split` takes 1 to 8 continuations; absent means the renderer's choice.
#[test]
fn render_split_is_checked() {
    let d = dir("split");
    for bad in ["0", "9"] {
        let e = load_scene_str(&format!(r#"{{{CAMERA}, "render": {{"split": {bad}}}}}"#), false, &d)
            .unwrap_err()
            .to_string();
        assert!(e.contains("render.split") && e.contains("1 to 8"), "{e}");
    }
    let s = load_scene_str(&format!(r#"{{{CAMERA}, "render": {{"split": 3}}}}"#), false, &d).unwrap();
    assert_eq!(s.file.render.split, Some(3));
    let s = load_scene_str(&format!(r#"{{{CAMERA}}}"#), false, &d).unwrap();
    assert_eq!(s.file.render.split, None);
}

#[test]
fn scene_frame_substitutes_the_frame_pattern() {
    let d = dir("frames");
    std::fs::create_dir_all(d.join("cloth")).unwrap();
    std::fs::write(d.join("cloth/frame_0007.obj"), TETRA_OBJ).unwrap();
    // Frame 8 is the same mesh moved up by 1.
    let moved = TETRA_OBJ.replace("v 0 0 0\n", "v 0 0 1\n");
    std::fs::write(d.join("cloth/frame_0008.obj"), moved).unwrap();
    let scene = d.join("scene.json");
    std::fs::write(
        &scene,
        format!(r#"{{{CAMERA}, "objects": [{{"type": "mesh", "path": "cloth/frame_%04d.obj"}}]}}"#),
    )
    .unwrap();
    let s7 = load_scene_frame(&scene, 7).unwrap();
    assert!(s7.file.objects[0].path.as_deref().unwrap().ends_with("cloth/frame_0007.obj"));
    assert_eq!(s7.meshes[0].positions[0], glam::Vec3::ZERO);
    let s8 = load_scene_frame(&scene, 8).unwrap();
    assert_eq!(s8.meshes[0].positions[0], glam::Vec3::Z);
    let e = load_scene_frame(&scene, 9).unwrap_err().to_string();
    assert!(e.contains("objects[0].path") && e.contains("frame_0009.obj"), "{e}");
    let e = load_scene(&scene).unwrap_err().to_string();
    assert!(e.contains("objects[0].path") && e.contains("%04d") && e.contains("load_scene_frame"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// glTF
// ---------------------------------------------------------------------------------------------

/// Appends f32s to the buffer and returns (byte offset, byte length).
fn push_f32(buf: &mut Vec<u8>, v: &[f32]) -> (usize, usize) {
    let off = buf.len();
    for x in v {
        buf.extend_from_slice(&x.to_le_bytes());
    }
    (off, buf.len() - off)
}

/// A glTF with three nodes: `root` (static, translation (0, 0, 1)) → `mover` (animated, a
/// triangle) → `child` (static translation (0, 3, 0), the same triangle). `mover`'s
/// translation is LINEAR (0 → (2, 0, 0) over 1 s), its rotation STEP (identity, then 90°
/// about Z from 0.5 s) and its scale CUBICSPLINE (1 → 2 over 1 s, out-tangent 3/s at the
/// first key, in-tangent 0 at the second).
fn write_gltf(d: &Path) -> PathBuf {
    let mut buf = Vec::new();
    let tri = push_f32(&mut buf, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let t_lin = push_f32(&mut buf, &[0.0, 1.0]);
    let v_lin = push_f32(&mut buf, &[0.0, 0.0, 0.0, 2.0, 0.0, 0.0]);
    let t_step = push_f32(&mut buf, &[0.0, 0.5]);
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let v_step = push_f32(&mut buf, &[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, s, s]);
    let v_cub = push_f32(
        &mut buf,
        &[0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 3.0, 3.0, 3.0, 0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 0.0, 0.0, 0.0],
    );
    std::fs::write(d.join("anim.bin"), &buf).unwrap();
    let views: Vec<String> = [tri, t_lin, v_lin, t_step, v_step, v_cub]
        .iter()
        .map(|(o, l)| format!(r#"{{"buffer": 0, "byteOffset": {o}, "byteLength": {l}}}"#))
        .collect();
    let json = format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}],
        "nodes": [{{"name": "root", "translation": [0, 0, 1], "children": [1]}},
                  {{"name": "mover", "mesh": 0, "children": [2]}},
                  {{"name": "child", "mesh": 0, "translation": [0, 3, 0]}}],
        "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}}}]}}],
        "buffers": [{{"uri": "anim.bin", "byteLength": {len}}}],
        "bufferViews": [{views}],
        "accessors": [
          {{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
          {{"bufferView": 1, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [1]}},
          {{"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC3"}},
          {{"bufferView": 3, "componentType": 5126, "count": 2, "type": "SCALAR", "min": [0], "max": [0.5]}},
          {{"bufferView": 4, "componentType": 5126, "count": 2, "type": "VEC4"}},
          {{"bufferView": 5, "componentType": 5126, "count": 6, "type": "VEC3"}}],
        "animations": [{{"name": "go",
          "samplers": [{{"input": 1, "output": 2, "interpolation": "LINEAR"}},
                       {{"input": 3, "output": 4, "interpolation": "STEP"}},
                       {{"input": 1, "output": 5, "interpolation": "CUBICSPLINE"}}],
          "channels": [{{"sampler": 0, "target": {{"node": 1, "path": "translation"}}}},
                       {{"sampler": 1, "target": {{"node": 1, "path": "rotation"}}}},
                       {{"sampler": 2, "target": {{"node": 1, "path": "scale"}}}}]}}]}}"#,
        len = buf.len(),
        views = views.join(", ")
    );
    let p = d.join("anim.gltf");
    std::fs::write(&p, json).unwrap();
    p
}

#[test]
fn gltf_animation_loads_and_reproduces_its_keys() {
    let d = dir("gltf");
    write_gltf(&d);
    let text = format!(
        r#"{{{CAMERA}, "render": {{"fps": 24}}, "objects": [{{"type": "mesh", "path": "anim.gltf",
            "transform": {{"translate": [10, 0, 0]}}, "animation": "gltf"}}]}}"#
    );
    let s = load_scene_str(&text, false, &d).unwrap();
    assert_eq!(s.meshes.len(), 2);
    let m = s.meshes[0].motion.clone().unwrap();
    assert!(std::sync::Arc::ptr_eq(&m, s.meshes[1].motion.as_ref().unwrap()), "one motion per node");
    assert_eq!(m.keys_time_range(), (0.0, 24.0));
    // The child's static translation is baked into object space; the mover's is not.
    assert_eq!(s.meshes[0].positions[1], glam::Vec3::X);
    assert_eq!(s.meshes[1].positions[1], glam::Vec3::new(1.0, 3.0, 0.0));

    // Hand model: world = T(10, 0, 0) · T(0, 0, 1) · T(t) · R(t) · S(t).
    let place = DMat4::from_translation(DVec3::new(10.0, 0.0, 1.0));
    let quarter = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
    // (frame, translation x, rotation, uniform scale); scale at 0.5 s by Hermite:
    // h00·1 + h10·3 + h01·2 + h11·0 at u = 0.5 = 0.5 + 0.375 + 1 = 1.875; at 0.25 s:
    // 0.84375·1 + 0.140625·3 + 0.15625·2 = 1.578125.
    let cases = [
        (0.0, 0.0, DQuat::IDENTITY, 1.0),
        (6.0, 0.5, DQuat::IDENTITY, 1.578125),
        (11.9, 2.0 * 11.9 / 24.0, DQuat::IDENTITY, f64::NAN),
        (12.0, 1.0, quarter, 1.875),
        (24.0, 2.0, quarter, 2.0),
        (30.0, 2.0, quarter, 2.0),
    ];
    for (frame, tx, rot, scale) in cases {
        let (t, r, sc) = m.trs(frame);
        assert!((t - DVec3::new(tx, 0.0, 0.0)).length() < 1e-6, "frame {frame}: translation {t}");
        assert!(r.dot(rot).abs() > 1.0 - 1e-9, "frame {frame}: rotation {r}");
        if scale.is_finite() {
            assert!((sc - DVec3::splat(scale)).length() < 1e-6, "frame {frame}: scale {sc}");
            let want = place
                * DMat4::from_scale_rotation_translation(DVec3::splat(scale), rot, DVec3::new(tx, 0.0, 0.0));
            assert!(close(m.world_from_object(frame), want, 1e-6), "frame {frame}");
        }
    }
    // At frame 12 (0.5 s): vertex (1, 0, 0) of the child → scale 1.875, turn 90°, move.
    let p = m.world_from_object(12.0).transform_point3(s.meshes[1].positions[1].as_dvec3());
    let want = DVec3::new(10.0 + 1.0 - 3.0 * 1.875, 1.875, 1.0);
    assert!((p - want).length() < 1e-5, "{p} vs {want}");
}

#[test]
fn gltf_animation_errors_are_clear() {
    let d = dir("gltf-bad");
    std::fs::write(d.join("tetra.obj"), TETRA_OBJ).unwrap();
    let with = |path: &str| {
        format!(r#"{{{CAMERA}, "objects": [{{"type": "mesh", "path": "{path}", "animation": "gltf"}}]}}"#)
    };
    let e = load_scene_str(&with("tetra.obj"), false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[0].animation") && e.contains(".glb"), "{e}");
    // A glTF without animations.
    let gltf = write_gltf(&d);
    let text = std::fs::read_to_string(&gltf).unwrap();
    let cut = text.find(",\n        \"animations\"").unwrap();
    std::fs::write(d.join("still.gltf"), format!("{}}}", &text[..cut])).unwrap();
    let e = load_scene_str(&with("still.gltf"), false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[0].animation") && e.contains("no animation"), "{e}");
    // Both root and mover animated: the meshes hang under two animated nodes.
    std::fs::write(
        d.join("nested.gltf"),
        text.replace(r#""node": 1, "path": "scale""#, r#""node": 0, "path": "scale""#),
    )
    .unwrap();
    let e = load_scene_str(&with("nested.gltf"), false, &d).unwrap_err().to_string();
    assert!(e.contains("objects[0].path") && e.contains("only one animated node"), "{e}");
}

#[test]
fn toml_keys_and_serde_round_trip() {
    fn send_sync<T: Send + Sync>() {}
    send_sync::<Motion>();
    let text = r#"
        [camera]
        width = 32
        height = 24
        K = [[30.0, 0.0, 15.5], [0.0, 30.0, 11.5], [0.0, 0.0, 1.0]]
        R = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
        t = [0.0, 0.5, 4.0]
        [[objects]]
        type = "sphere"
        center = [0.0, 0.0, 0.5]
        radius = 0.5
        [objects.animation]
        interpolation = "bezier"
        keys = [{ frame = 0.0 }, { frame = 4.0, translate = [0.0, 0.0, 2.0] }]
    "#;
    let s = load_scene_str(text, true, &dir("toml")).unwrap();
    let m = s.spheres[0].motion.as_ref().unwrap();
    assert!((m.world_from_object(2.0).w_axis.z - 1.0).abs() < 1e-12);
    let spec = s.file.objects[0].animation.clone().unwrap();
    let json = serde_json::to_string(&spec).unwrap();
    assert!(json.contains("\"bezier\""), "{json}");
    let back: inlay_scene::AnimationSpec = serde_json::from_str(&json).unwrap();
    assert_eq!(back, spec);
    let gltf: inlay_scene::AnimationSpec = serde_json::from_str("\"gltf\"").unwrap();
    assert_eq!(serde_json::to_string(&gltf).unwrap(), "\"gltf\"");
}
