//! Mesh loading: fixtures written by the tests themselves, plus the real meshes in
//! `shared/data/meshes` when that folder is present ([`inlay_testkit::shared`]).

use std::path::{Path, PathBuf};

use inlay_core::{Image, Rgb};
use inlay_io::{load_mesh, MeshData};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay-io-mesh-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn close3(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
    a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
}

// ------------------------------------------------------------------------------------- OBJ

#[test]
fn obj_with_mtl_colour_texture_normals_uvs() {
    let d = tmpdir("obj");
    let tex = Image::from_vec(2, 1, vec![[255u8, 0, 0], [0, 0, 128]]).unwrap();
    inlay_io::write_rgb8(&d.join("tex.png"), &tex).unwrap();
    std::fs::write(
        d.join("m.mtl"),
        "newmtl red\nKd 0.8 0.1 0.05\nnewmtl textured\nKd 1 1 1\nmap_Kd tex.png\n",
    )
    .unwrap();
    // A quad (fan-triangulated into two triangles) and a triangle in a second object.
    std::fs::write(
        d.join("a.obj"),
        "mtllib m.mtl\n\
         v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\n\
         vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
         vn 0 0 1\nvn 1 0 0\n\
         o quad\nusemtl red\nf 1/1/1 2/2/1 3/3/1 4/4/1\n\
         o tri\nusemtl textured\nf 1/1/2 2/2/2 5/3/2\n",
    )
    .unwrap();
    let meshes = load_mesh(&d.join("a.obj")).unwrap().meshes;
    assert_eq!(meshes.len(), 2);
    let quad = &meshes[0];
    assert_eq!(quad.indices.len(), 2);
    assert_eq!(quad.positions.len(), 4);
    let n = quad.normals.as_ref().unwrap();
    assert!(n.iter().all(|v| close3(*v, [0.0, 0.0, 1.0], 0.0)));
    let uv = quad.uvs.as_ref().unwrap();
    // Each vertex keeps the uv it was given (single index: attributes aligned per vertex).
    for (p, t) in quad.positions.iter().zip(uv) {
        assert_eq!([p[0], p[1]], *t, "position {p:?} uv {t:?}");
    }
    let mat = quad.material.as_ref().unwrap();
    assert_eq!(mat.base_color, Some(Rgb::new(0.8, 0.1, 0.05)));
    assert!(mat.base_color_texture.is_none());

    let tri = &meshes[1];
    assert_eq!(tri.indices.len(), 1);
    let tex = tri.material.as_ref().unwrap().base_color_texture.as_ref().unwrap();
    assert_eq!((tex.width, tex.height), (2, 1));
    assert!((tex.data[0] - Rgb::new(1.0, 0.0, 0.0)).abs().max_element() < 1e-6);
    // sRGB 128 decodes to linear ≈ 0.2159.
    assert!((tex.data[1].z - 0.2159).abs() < 1e-3, "{}", tex.data[1]);
}

#[test]
fn obj_missing_mtl_loads_without_colours_and_says_so() {
    let d = tmpdir("obj-nomtl");
    std::fs::write(d.join("a.obj"), "mtllib nowhere.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl x\nf 1 2 3\n")
        .unwrap();
    let file = load_mesh(&d.join("a.obj")).unwrap();
    let meshes = &file.meshes;
    assert_eq!(meshes.len(), 1);
    assert!(meshes[0].material.as_ref().and_then(|m| m.base_color).is_none());
    assert!(meshes[0].normals.is_none() && meshes[0].uvs.is_none());
    let [note] = &file.notes[..] else { panic!("one note expected: {:?}", file.notes) };
    assert!(note.contains("a.obj") && note.contains("nowhere.mtl") && note.contains("not found"), "{note}");
    // A file without `mtllib` has nothing to say.
    std::fs::write(d.join("b.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    assert!(load_mesh(&d.join("b.obj")).unwrap().notes.is_empty());
}

#[test]
fn obj_broken_or_hostile_mtl_is_an_error() {
    let d = tmpdir("obj-badmtl");
    let obj = "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl x\nf 1 2 3\n";
    std::fs::write(d.join("a.obj"), obj).unwrap();
    std::fs::write(d.join("m.mtl"), "newmtl x\nKd 1 oops\n").unwrap();
    let e = load_mesh(&d.join("a.obj")).unwrap_err().to_string();
    assert!(e.contains("m.mtl"), "{e}");
    // A colour of two numbers made tobj panic (found by tests/fuzz.rs of inlay-pipeline).
    std::fs::write(d.join("m.mtl"), "newmtl x\nKs 0.1 0.1\n").unwrap();
    let e = load_mesh(&d.join("a.obj")).unwrap_err().to_string();
    assert!(e.contains("m.mtl") && e.contains("line 2") && e.contains("three numbers"), "{e}");
    #[cfg(unix)]
    {
        std::fs::remove_file(d.join("m.mtl")).unwrap();
        std::os::unix::fs::symlink("/dev/zero", d.join("m.mtl")).unwrap();
        let e = load_mesh(&d.join("a.obj")).unwrap_err().to_string();
        assert!(e.contains("m.mtl") && e.contains("not a regular file"), "{e}");
    }
}

#[test]
fn missing_file_names_the_path() {
    let p = Path::new("/nonexistent/inlay/nothing_here.obj");
    let e = load_mesh(p).unwrap_err().to_string();
    assert!(e.contains("nothing_here.obj"), "{e}");
}

#[test]
fn unknown_extension_lists_valid_ones() {
    let d = tmpdir("ext");
    std::fs::write(d.join("a.stl"), "solid").unwrap();
    let e = load_mesh(&d.join("a.stl")).unwrap_err().to_string();
    assert!(e.contains("stl") && e.contains("obj") && e.contains("glb"), "{e}");
}

#[test]
fn obj_nan_vertex_and_bad_index_are_errors() {
    let d = tmpdir("obj-nan");
    std::fs::write(d.join("nan.obj"), "v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let e = load_mesh(&d.join("nan.obj")).unwrap_err().to_string();
    assert!(e.contains("nan.obj") && e.contains("vertex 1"), "{e}");
    std::fs::write(d.join("idx.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap();
    assert!(load_mesh(&d.join("idx.obj")).is_err());
    std::fs::write(d.join("empty.obj"), "# nothing\n").unwrap();
    let e = load_mesh(&d.join("empty.obj")).unwrap_err().to_string();
    assert!(e.contains("empty.obj"), "{e}");
}

// ------------------------------------------------------------------------------------- PLY

const PLY_HEADER_TAIL: &str = "property float x\nproperty float y\nproperty float z\n\
    property float nx\nproperty float ny\nproperty float nz\nproperty float s\nproperty float t\n\
    element face 2\nproperty list uchar int vertex_indices\nend_header\n";

#[test]
fn ascii_ply_quad_and_triangle() {
    let d = tmpdir("ply-ascii");
    let text = format!(
        "ply\nformat ascii 1.0\ncomment test\nelement vertex 5\n{PLY_HEADER_TAIL}\
         0 0 0 0 0 1 0 0\n1 0 0 0 0 1 1 0\n1 1 0 0 0 1 1 1\n0 1 0 0 0 1 0 1\n0.5 0.5 2 1 0 0 0.5 0.5\n\
         4 0 1 2 3\n3 0 1 4\n"
    );
    std::fs::write(d.join("a.ply"), text).unwrap();
    let m = &load_mesh(&d.join("a.ply")).unwrap().meshes[0];
    assert_eq!(m.positions.len(), 5);
    assert_eq!(m.indices, vec![[0, 1, 2], [0, 2, 3], [0, 1, 4]]);
    assert_eq!(m.normals.as_ref().unwrap()[4], [1.0, 0.0, 0.0]);
    assert_eq!(m.uvs.as_ref().unwrap()[2], [1.0, 1.0]);
    assert_eq!(m.positions[4], [0.5, 0.5, 2.0]);
}

fn binary_ply(big_endian: bool, nan: bool) -> Vec<u8> {
    // Doubles for positions, uchar-counted ushort index lists, `vertex_index` spelling.
    let fmt = if big_endian { "binary_big_endian" } else { "binary_little_endian" };
    let mut out = format!(
        "ply\nformat {fmt} 1.0\nelement vertex 4\nproperty double x\nproperty double y\n\
         property double z\nproperty float u\nproperty float v\nelement face 1\n\
         property list uchar ushort vertex_index\nend_header\n"
    )
    .into_bytes();
    let verts =
        [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 3.0, 0.0], [0.0, 3.0, if nan { f64::NAN } else { 1.5 }]];
    for (i, v) in verts.iter().enumerate() {
        for c in v {
            out.extend(if big_endian { c.to_be_bytes() } else { c.to_le_bytes() });
        }
        for c in [i as f32 * 0.25, 1.0 - i as f32 * 0.25] {
            out.extend(if big_endian { c.to_be_bytes() } else { c.to_le_bytes() });
        }
    }
    out.push(4);
    for i in 0..4u16 {
        out.extend(if big_endian { i.to_be_bytes() } else { i.to_le_bytes() });
    }
    out
}

#[test]
fn binary_ply_both_endiannesses() {
    let d = tmpdir("ply-bin");
    for be in [false, true] {
        let p = d.join(format!("b{be}.ply"));
        std::fs::write(&p, binary_ply(be, false)).unwrap();
        let m = &load_mesh(&p).unwrap().meshes[0];
        assert_eq!(
            m.positions,
            vec![[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 3.0, 0.0], [0.0, 3.0, 1.5]],
            "be={be}"
        );
        assert_eq!(m.indices, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.uvs.as_ref().unwrap()[3], [0.75, 0.25]);
        assert!(m.normals.is_none());
    }
}

#[test]
fn ply_nan_truncated_and_bad_index_are_errors() {
    let d = tmpdir("ply-bad");
    let p = d.join("nan.ply");
    std::fs::write(&p, binary_ply(false, true)).unwrap();
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains("nan.ply") && e.contains("vertex 3"), "{e}");

    let full = binary_ply(true, false);
    let p = d.join("trunc.ply");
    std::fs::write(&p, &full[..full.len() - 5]).unwrap();
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains("trunc.ply"), "{e}");

    let p = d.join("trunc_ascii.ply");
    let text = format!(
        "ply\nformat ascii 1.0\nelement vertex 5\n{PLY_HEADER_TAIL}0 0 0 0 0 1 0 0\n1 0 0 0 0 1 1 0\n"
    );
    std::fs::write(&p, text).unwrap();
    assert!(load_mesh(&p).is_err());

    let p = d.join("idx.ply");
    let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n";
    std::fs::write(&p, text).unwrap();
    let e = load_mesh(&p).unwrap_err().to_string();
    assert!(e.contains("index 3"), "{e}");
}

#[test]
fn stanford_bunny() {
    let Some(p) = inlay_testkit::shared::find_or_skip("data/meshes/stanford_bunny/bun_zipper.ply") else {
        return;
    };
    let meshes = load_mesh(&p).unwrap().meshes;
    assert_eq!(meshes.len(), 1);
    assert_eq!(meshes[0].positions.len(), 35_947);
    assert_eq!(meshes[0].indices.len(), 69_451);
}

#[test]
fn shared_objs() {
    let Some(meshes) = inlay_testkit::shared::find_or_skip("data/meshes") else { return };
    let teapot = meshes.join("utah_teapot/teapot.obj");
    if teapot.is_file() {
        let m = load_mesh(&teapot).unwrap().meshes;
        let tris: usize = m.iter().map(|m| m.indices.len()).sum();
        assert_eq!(tris, 6_320);
        let verts: usize = m.iter().map(|m| m.positions.len()).sum();
        assert!(verts >= 3_644, "{verts}");
    } else {
        println!("skipped: {} is absent", teapot.display());
    }
    let cornell = meshes.join("cornell_box/CornellBox-Original.obj");
    if cornell.is_file() {
        let m = load_mesh(&cornell).unwrap().meshes;
        assert!(m.len() >= 5);
        assert!(m.iter().all(|m| m.material.as_ref().and_then(|x| x.base_color).is_some()));
    } else {
        println!("skipped: {} is absent", cornell.display());
    }
}

// ------------------------------------------------------------------------------------ glTF

/// One triangle with normals and uvs, and the glTF JSON describing it: a parent node
/// translating by (10, 0, 0) with a child scaled by (2, 1, 1) and rotated 90° about +Z.
fn gltf_fixture(buffer_uri: &str, texture: bool) -> (String, Vec<u8>) {
    let mut bin = Vec::new();
    let pos = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let nrm = [[1.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    let uv = [[0.0f32, 0.0], [1.0, 0.0], [0.0, 0.25]];
    for v in pos.iter().chain(&nrm) {
        v.iter().for_each(|c| bin.extend(c.to_le_bytes()));
    }
    for v in &uv {
        v.iter().for_each(|c| bin.extend(c.to_le_bytes()));
    }
    for i in [0u16, 1, 2] {
        bin.extend(i.to_le_bytes());
    }
    bin.extend([0, 0]); // pad to 4 bytes
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let (tex_mat, tex_decl) = if texture {
        (r#","baseColorTexture":{"index":0}"#, r#""textures":[{"source":0}],"images":[{"uri":"tex.png"}],"#)
    } else {
        ("", "")
    };
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
  "nodes":[{{"name":"parent","translation":[10,0,0],"children":[1]}},
           {{"name":"child","mesh":0,"rotation":[0,0,{s},{s}],"scale":[2,1,1]}}],
  "meshes":[{{"name":"tri","primitives":[{{"attributes":{{"POSITION":0,"NORMAL":1,"TEXCOORD_0":2}},"indices":3,"material":0}},
                             {{"attributes":{{"POSITION":0}},"mode":1}}]}}],
  "materials":[{{"pbrMetallicRoughness":{{"baseColorFactor":[0.5,0.25,0.125,1]{tex_mat}}}}}],
  {tex_decl}
  "buffers":[{{"byteLength":{len},"uri":"{buffer_uri}"}}],
  "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":72}},{{"buffer":0,"byteOffset":72,"byteLength":24}},
                 {{"buffer":0,"byteOffset":96,"byteLength":6}}],
  "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
               {{"bufferView":0,"byteOffset":36,"componentType":5126,"count":3,"type":"VEC3"}},
               {{"bufferView":1,"componentType":5126,"count":3,"type":"VEC2"}},
               {{"bufferView":2,"componentType":5123,"count":3,"type":"SCALAR"}}]}}"#,
        len = bin.len()
    );
    (json, bin)
}

fn check_gltf_triangle(m: &MeshData) {
    // world = T(10,0,0) · R_z(90°) · S(2,1,1): (x, y, z) → (10 − y, 2x, z).
    let want = [[10.0, 0.0, 0.0], [10.0, 2.0, 0.0], [9.0, 0.0, 0.0]];
    for (p, w) in m.positions.iter().zip(&want) {
        assert!(close3(*p, *w, 1e-5), "{p:?} vs {w:?}");
    }
    assert_eq!(m.indices, vec![[0, 1, 2]]);
    // Normal (1,0,0): inverse transpose of R·S maps it to R·(1/2,0,0) → (0, 1, 0) normalised.
    let n = m.normals.as_ref().unwrap();
    assert!(close3(n[0], [0.0, 1.0, 0.0], 1e-5), "{:?}", n[0]);
    assert!(close3(n[2], [0.0, 0.0, 1.0], 1e-5), "{:?}", n[2]);
    let uv = m.uvs.as_ref().unwrap();
    assert_eq!(uv[2], [0.0, 0.75], "v flipped to point up");
    let mat = m.material.as_ref().unwrap();
    assert_eq!(mat.base_color, Some(Rgb::new(0.5, 0.25, 0.125)));
    assert_eq!(m.name.as_deref(), Some("tri"));
}

#[test]
fn gltf_embedded_buffer_node_transform_and_texture() {
    let d = tmpdir("gltf");
    let tex = Image::from_vec(1, 2, vec![[128u8, 255, 0], [0, 0, 0]]).unwrap();
    inlay_io::write_rgb8(&d.join("tex.png"), &tex).unwrap();
    let (_, bin) = gltf_fixture("", true);
    let uri = format!("data:application/octet-stream;base64,{}", base64::encode(&bin));
    let (json, _) = gltf_fixture(&uri, true);
    std::fs::write(d.join("a.gltf"), json).unwrap();
    let meshes = load_mesh(&d.join("a.gltf")).unwrap().meshes;
    assert_eq!(meshes.len(), 1, "the LINES primitive is skipped");
    check_gltf_triangle(&meshes[0]);
    let t = meshes[0].material.as_ref().unwrap().base_color_texture.as_ref().unwrap();
    assert_eq!((t.width, t.height), (1, 2));
    assert!((t.data[0] - Rgb::new(0.2159, 1.0, 0.0)).abs().max_element() < 1e-3, "{}", t.data[0]);
}

#[test]
fn glb_binary_chunk() {
    let d = tmpdir("glb");
    let (json, bin) = gltf_fixture("", false);
    // GLB buffers without a uri refer to the BIN chunk.
    let json = json.replace(r#","uri":"""#, "");
    let mut jb = json.into_bytes();
    while jb.len() % 4 != 0 {
        jb.push(b' ');
    }
    let total = 12 + 8 + jb.len() + 8 + bin.len();
    let mut glb = Vec::new();
    glb.extend(b"glTF");
    glb.extend(2u32.to_le_bytes());
    glb.extend((total as u32).to_le_bytes());
    glb.extend((jb.len() as u32).to_le_bytes());
    glb.extend(b"JSON");
    glb.extend(&jb);
    glb.extend((bin.len() as u32).to_le_bytes());
    glb.extend(b"BIN\0");
    glb.extend(&bin);
    std::fs::write(d.join("a.glb"), &glb).unwrap();
    let meshes = load_mesh(&d.join("a.glb")).unwrap().meshes;
    assert_eq!(meshes.len(), 1);
    check_gltf_triangle(&meshes[0]);

    std::fs::write(d.join("t.glb"), &glb[..glb.len() - 10]).unwrap();
    let e = load_mesh(&d.join("t.glb")).unwrap_err().to_string();
    assert!(e.contains("t.glb"), "{e}");
}
