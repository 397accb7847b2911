//! One- and two-sided materials: an object's back faces absorb, as Mitsuba's BSDFs do,
//! unless the object is `two_sided` (Mitsuba's `twosided`); proxies and glTF materials marked
//! `doubleSided` are two-sided unless told.

mod common;

use inlay_render::{render, RenderOptions, RenderScene, Visibility};

/// The centre pixel's value of a 1×1 m diffuse quad (albedo 0.5) that turns its back on the
/// camera, under a constant sky of 1.
fn centre_of_back_facing_quad(extra: &str) -> f32 {
    let dir = common::out_dir("sides");
    let obj = dir.join("quad.obj");
    // Wound so that its normal points +Y, away from the camera at −Y.
    std::fs::write(&obj, "v -1 0 -1\nv 1 0 -1\nv 1 0 1\nv -1 0 1\nf 1 4 3\nf 1 3 2\n").unwrap();
    centre_of_back_facing(&obj, r#", "material": {"type": "diffuse", "albedo": [0.5, 0.5, 0.5]}"#, extra)
}

/// The same quad as a glTF file whose material has `doubleSided` = `double_sided` (base
/// colour 0.5).
fn centre_of_back_facing_gltf_quad(double_sided: bool) -> f32 {
    let dir = common::out_dir("sides");
    let path = dir.join(format!("quad_{double_sided}.gltf"));
    let mut bytes = Vec::new();
    for p in [[-1.0f32, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]] {
        p.iter().for_each(|c| bytes.extend_from_slice(&c.to_le_bytes()));
    }
    for i in [0u16, 3, 2, 0, 2, 1] {
        bytes.extend_from_slice(&i.to_le_bytes());
    }
    std::fs::write(dir.join("quad.bin"), &bytes).unwrap();
    let gltf = format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}], "nodes": [{{"mesh": 0}}],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1, "material": 0}}]}}],
            "materials": [{{"doubleSided": {double_sided}, "pbrMetallicRoughness": {{"baseColorFactor": [0.5, 0.5, 0.5, 1]}}}}],
            "buffers": [{{"uri": "quad.bin", "byteLength": 60}}],
            "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}}, {{"buffer": 0, "byteOffset": 48, "byteLength": 12}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-1, 0, -1], "max": [1, 0, 1]}},
                          {{"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}}]}}"#
    );
    std::fs::write(&path, gltf).unwrap();
    centre_of_back_facing(&path, "", "")
}

/// The centre pixel of the mesh file `path`, seen from −Y under a constant sky of 1.
fn centre_of_back_facing(path: &std::path::Path, material: &str, extra: &str) -> f32 {
    let cam = common::camera_json(16, 16, 40.0);
    let s = common::scene(&format!(
        r#"{{"camera": {cam}, "environment": {{"radiance": [1, 1, 1]}}, "ground": null,
            "objects": [{{"type": "mesh", "path": "{}" {material} {extra}}}],
            "render": {{"max_depth": 8}}}}"#,
        path.display()
    ));
    let p =
        render(&RenderScene::build(&s, Visibility::All), &RenderOptions { spp: 64, ..Default::default() })
            .unwrap();
    p.beauty[8 * 16 + 8].element_sum() / 3.0
}

#[test]
fn back_faces_absorb_unless_two_sided() {
    let one = centre_of_back_facing_quad("");
    assert_eq!(one, 0.0, "one-sided back face");
    // Two-sided: the quad's lit side, a diffuse surface under a sky of 1 (half of it seen).
    let two = centre_of_back_facing_quad(r#", "two_sided": true"#);
    assert!((two - 0.5).abs() < 0.02, "two-sided back face {two}");
    let proxy = centre_of_back_facing_quad(r#", "proxy": true"#);
    assert!((proxy - 0.5).abs() < 0.02, "proxy back face {proxy}");
    let proxy_one = centre_of_back_facing_quad(r#", "proxy": true, "two_sided": false"#);
    assert_eq!(proxy_one, 0.0, "one-sided proxy back face");
}

#[test]
fn gltf_double_sided_materials_are_two_sided() {
    assert_eq!(centre_of_back_facing_gltf_quad(false), 0.0, "single-sided glTF back face");
    let two = centre_of_back_facing_gltf_quad(true);
    assert!((two - 0.5).abs() < 0.02, "doubleSided glTF back face {two}");
}
