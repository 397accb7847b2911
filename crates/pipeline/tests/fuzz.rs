//! Mutation fuzzing of every reader, on stable Rust: deterministic, bounded, in-process.
//!
//! For each format a small valid sample is made by code; seeded mutations of it (truncations,
//! bit flips, inserted, deleted and repeated bytes, binary length fields set to extreme
//! values, numbers in the text replaced by huge ones, 0, -1, nan, …) are fed to the reader.
//! Each reader must return `Ok` or its typed error: no panic (`catch_unwind`), no abort and
//! bounded memory. The mutations of one format run in a child process (this test binary run
//! again with `INLAY_FUZZ_CHILD=<format>`) under `ulimit -v` and lowered inlay limits, so an
//! abort, an allocation the limits should have refused, or a hang is a failure the parent
//! reports with the input that caused it.
//!
//! Every input that once failed is kept under `tests/fuzz_regressions/<format>/` and replayed
//! first on every run. `INLAY_FUZZ_SECONDS` (per format, default 2) and `INLAY_FUZZ_ITERS`
//! (per format, default 2000) bound a run; `INLAY_FUZZ_FORMATS=obj,ply` picks formats;
//! `INLAY_FUZZ_SEED` shifts the sequence.

use std::io::Read;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use inlay_core::limits::{self, Limits};
use inlay_core::{Image, Rgb};

/// Virtual memory of a child, KiB: the lowered limits' allocations plus the runtime's threads.
const CHILD_VMEM_KIB: u64 = 2 << 20;

/// The limits a child runs under: any allocation a reader makes beyond these without asking
/// (`check_alloc`, `check_image`, …) shows as an abort under `CHILD_VMEM_KIB`.
fn child_limits() -> Limits {
    Limits {
        image_side: 8192,
        image_pixels: 1 << 22,
        alloc: 256 << 20,
        text: 16 << 20,
        image_file: 64 << 20,
        mesh_file: 64 << 20,
        threads: 64,
        samples: 1 << 16,
        particles: 1 << 20,
    }
}

/// One reader under test: the file mutated, how to make the sample (companion files written
/// into the folder) and how to read it.
struct Format {
    name: &'static str,
    file: &'static str,
    sample: fn(&Path) -> Vec<u8>,
    read: fn(&Path) -> Result<(), String>,
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

const FORMATS: &[Format] = &[
    Format { name: "scene_json", file: "s.json", sample: scene_json, read: read_scene_json },
    Format { name: "scene_toml", file: "s.toml", sample: scene_toml, read: read_scene_toml },
    Format { name: "camera", file: "cam.json", sample: camera_json, read: read_camera },
    Format { name: "project", file: "project.toml", sample: project_toml, read: read_project },
    Format { name: "obj", file: "a.obj", sample: obj, read: read_obj },
    Format { name: "mtl", file: "m.mtl", sample: mtl, read: read_obj },
    Format { name: "ply_ascii", file: "a.ply", sample: ply_ascii, read: read_ply },
    Format { name: "ply_binary", file: "a.ply", sample: ply_binary, read: read_ply },
    Format { name: "gltf", file: "a.gltf", sample: gltf, read: read_gltf },
    Format { name: "glb", file: "a.glb", sample: glb, read: read_glb },
    Format {
        name: "hdr",
        file: "a.hdr",
        sample: |d| image_sample(d, "a.hdr"),
        read: |d| read_image(d, "a.hdr"),
    },
    Format { name: "hdr_rle", file: "a.hdr", sample: hdr_rle, read: |d| read_image(d, "a.hdr") },
    Format {
        name: "pfm",
        file: "a.pfm",
        sample: |d| image_sample(d, "a.pfm"),
        read: |d| read_image(d, "a.pfm"),
    },
    Format {
        name: "exr",
        file: "a.exr",
        sample: |d| image_sample(d, "a.exr"),
        read: |d| read_image(d, "a.exr"),
    },
    Format {
        name: "png",
        file: "a.png",
        sample: |d| image_sample(d, "a.png"),
        read: |d| read_image(d, "a.png"),
    },
    Format {
        name: "jpeg",
        file: "a.jpg",
        sample: |d| image_sample(d, "a.jpg"),
        read: |d| read_image(d, "a.jpg"),
    },
    Format {
        name: "tiff",
        file: "a.tif",
        sample: |d| image_sample(d, "a.tif"),
        read: |d| read_image(d, "a.tif"),
    },
    Format { name: "cloth", file: "cloth.json", sample: cloth_json, read: read_cloth },
    Format { name: "times", file: "times.txt", sample: times, read: read_times },
];

// ------------------------------------------------------------------------------ samples

const CAMERA: &str = r#"{"width": 64, "height": 48, "K": [[60, 0, 31.5], [0, 60, 23.5], [0, 0, 1]],
 "dist": [0.01, -0.02, 0.001, 0.0, 0.003], "R": [[1, 0, 0], [0, 0, -1], [0, 1, 0]], "t": [0, 0.5, 4]}"#;

fn tri_obj(dir: &Path) {
    std::fs::write(dir.join("tri.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
}

fn scene_json(dir: &Path) -> Vec<u8> {
    tri_obj(dir);
    format!(
        r#"{{"camera": {CAMERA},
 "render": {{"spp": 4, "max_depth": 3, "seed": 7}},
 "environment": {{"radiance": [0.5, 0.6, 0.7], "rotation_deg": 30, "intensity": 1.5}},
 "ground": {{"size": 4, "albedo": [0.5, 0.5, 0.5], "z": 0}},
 "objects": [{{"type": "sphere", "center": [0, 0, 0.5], "radius": 0.5,
               "material": {{"type": "diffuse", "albedo": [0.8, 0.2, 0.1]}}}},
             {{"type": "mesh", "path": "tri.obj",
               "transform": {{"translate": [1, 0, 0], "rotate_deg": [0, 0, 45], "scale": [1, 2, 1]}}}}]}}"#
    )
    .into_bytes()
}

fn read_scene_json(dir: &Path) -> Result<(), String> {
    inlay_scene::load_scene(&dir.join("s.json")).map(drop).map_err(err)
}

fn scene_toml(dir: &Path) -> Vec<u8> {
    tri_obj(dir);
    r#"[camera]
width = 64
height = 48
K = [[60, 0, 31.5], [0, 60, 23.5], [0, 0, 1]]
dist = [0.01, -0.02, 0.0, 0.0, 0.0]
R = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
t = [0, 0.5, 4]

[render]
spp = 4
max_depth = 3

[environment]
radiance = [0.5, 0.6, 0.7]

[[objects]]
type = "sphere"
center = [0, 0, 0.5]
radius = 0.5

[[objects]]
type = "mesh"
path = "tri.obj"
"#
    .as_bytes()
    .to_vec()
}

fn read_scene_toml(dir: &Path) -> Result<(), String> {
    inlay_scene::load_scene(&dir.join("s.toml")).map(drop).map_err(err)
}

fn camera_json(_: &Path) -> Vec<u8> {
    CAMERA.as_bytes().to_vec()
}

fn read_camera(dir: &Path) -> Result<(), String> {
    inlay_io::read_camera(&dir.join("cam.json")).map(drop).map_err(err)
}

fn project_toml(_: &Path) -> Vec<u8> {
    r#"plate = "plate.jpg"

[calibrate]
images = ["board1.jpg", "board2.jpg", "board3.jpg"]
reference = "board1.jpg"
board = "9x6"
square = 0.025

[[ball]]
images = ["ball_a.jpg", "ball_b.jpg"]
times = "ball_times.txt"

[probe]
circle = "320,240,100"
rotate = 15.0
second_angle = 90.0
width = 256

[scene]
ground_size = 4.0
ground_albedo = [0.5, 0.5, 0.5]
spp = 16
exposure = "auto"

[[scene.objects]]
type = "sphere"
center = [0.0, 0.0, 0.05]
radius = 0.05
"#
    .as_bytes()
    .to_vec()
}

fn read_project(dir: &Path) -> Result<(), String> {
    inlay_pipeline::project::Project::load(dir).map(drop).map_err(err)
}

fn tex_png(dir: &Path) {
    let tex = Image::from_vec(2, 2, vec![[255u8, 0, 0], [0, 255, 0], [0, 0, 255], [9, 9, 9]]).unwrap();
    inlay_io::write_rgb8(&dir.join("tex.png"), &tex).unwrap();
}

const OBJ: &str = "mtllib m.mtl\n# a quad and a triangle\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\n\
    vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nvn 1 0 0\n\
    o quad\nusemtl red\nf 1/1/1 2/2/1 3/3/1 4/4/1\no tri\nusemtl textured\nf 1/1/2 2/2/2 -1/3/2\n\
    g empty\nl 1 2\n";
const MTL: &str = "newmtl red\nKd 0.8 0.1 0.05\nKs 0.1 0.1 0.1\nNs 10\nd 1\nillum 2\n\
    newmtl textured\nKd 1 1 1\nmap_Kd tex.png\n";

fn obj(dir: &Path) -> Vec<u8> {
    tex_png(dir);
    std::fs::write(dir.join("m.mtl"), MTL).unwrap();
    OBJ.as_bytes().to_vec()
}

fn mtl(dir: &Path) -> Vec<u8> {
    tex_png(dir);
    std::fs::write(dir.join("a.obj"), OBJ).unwrap();
    MTL.as_bytes().to_vec()
}

fn read_obj(dir: &Path) -> Result<(), String> {
    inlay_io::load_mesh(&dir.join("a.obj")).map(drop).map_err(err)
}

fn ply_ascii(_: &Path) -> Vec<u8> {
    "ply\nformat ascii 1.0\ncomment fuzz\nelement vertex 5\nproperty float x\nproperty float y\n\
     property float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty float s\n\
     property float t\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n\
     0 0 0 0 0 1 0 0\n1 0 0 0 0 1 1 0\n1 1 0 0 0 1 1 1\n0 1 0 0 0 1 0 1\n0.5 0.5 2 1 0 0 0.5 0.5\n\
     4 0 1 2 3\n3 0 1 4\n"
        .as_bytes()
        .to_vec()
}

fn ply_binary(_: &Path) -> Vec<u8> {
    let mut out = "ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty double x\n\
        property double y\nproperty double z\nproperty float u\nproperty float v\nelement face 2\n\
        property list uchar uint vertex_index\nend_header\n"
        .as_bytes()
        .to_vec();
    for (i, v) in [[0.0f64, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 3.0, 0.0], [0.0, 3.0, 1.5]].iter().enumerate() {
        v.iter().for_each(|c| out.extend(c.to_le_bytes()));
        [i as f32 * 0.25, 1.0 - i as f32 * 0.25].iter().for_each(|c| out.extend(c.to_le_bytes()));
    }
    for face in [&[0u32, 1, 2, 3][..], &[0, 2, 1]] {
        out.push(face.len() as u8);
        face.iter().for_each(|i| out.extend(i.to_le_bytes()));
    }
    out
}

fn read_ply(dir: &Path) -> Result<(), String> {
    inlay_io::load_mesh(&dir.join("a.ply")).map(drop).map_err(err)
}

/// A triangle with normals, uvs and indices, an animation (translation, two keys) and a
/// texture: the buffer's bytes and the JSON (`uri` empty: the GLB chunk; else as given).
fn gltf_parts(buffer_uri: Option<&str>, image: &str) -> (String, Vec<u8>) {
    let mut bin = Vec::new();
    let floats = [
        0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, // positions
        0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, // normals
        0.0, 0.0, 1.0, 0.0, 0.0, 1.0, // uvs
        0.0, 1.0, // key times
        0.0, 0.0, 0.0, 1.0, 2.0, 3.0, // key translations
    ];
    floats.iter().for_each(|f| bin.extend(f.to_le_bytes()));
    [0u16, 1, 2, 0].iter().for_each(|i| bin.extend(i.to_le_bytes()));
    let uri = buffer_uri.map_or(String::new(), |u| format!(r#","uri":"{u}""#));
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],
 "nodes":[{{"name":"parent","translation":[1,0,0],"children":[1]}},{{"name":"child","mesh":0,"scale":[2,1,1]}}],
 "meshes":[{{"name":"tri","primitives":[{{"attributes":{{"POSITION":0,"NORMAL":1,"TEXCOORD_0":2}},"indices":3,"material":0}}]}}],
 "materials":[{{"pbrMetallicRoughness":{{"baseColorFactor":[0.5,0.25,0.125,1],"baseColorTexture":{{"index":0}}}}}}],
 "textures":[{{"source":0}}],"images":[{{{image}}}],
 "buffers":[{{"byteLength":{len}{uri}}}],
 "bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":72}},{{"buffer":0,"byteOffset":72,"byteLength":24}},
                {{"buffer":0,"byteOffset":96,"byteLength":8}},{{"buffer":0,"byteOffset":104,"byteLength":24}},
                {{"buffer":0,"byteOffset":128,"byteLength":8}}],
 "accessors":[{{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]}},
              {{"bufferView":0,"byteOffset":36,"componentType":5126,"count":3,"type":"VEC3"}},
              {{"bufferView":1,"componentType":5126,"count":3,"type":"VEC2"}},
              {{"bufferView":4,"componentType":5123,"count":3,"type":"SCALAR"}},
              {{"bufferView":2,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[1]}},
              {{"bufferView":3,"componentType":5126,"count":2,"type":"VEC3"}}],
 "animations":[{{"samplers":[{{"input":4,"output":5,"interpolation":"LINEAR"}}],
                 "channels":[{{"sampler":0,"target":{{"node":1,"path":"translation"}}}}]}}]}}"#,
        len = bin.len()
    );
    (json, bin)
}

fn gltf(dir: &Path) -> Vec<u8> {
    tex_png(dir);
    let (_, bin) = gltf_parts(None, "");
    let uri = format!("data:application/octet-stream;base64,{}", base64::encode(&bin));
    gltf_parts(Some(&uri), r#""uri":"tex.png""#).0.into_bytes()
}

fn glb(dir: &Path) -> Vec<u8> {
    tex_png(dir);
    // The texture inside the binary chunk, after the geometry.
    let png = std::fs::read(dir.join("tex.png")).unwrap();
    let (_, mut bin) = gltf_parts(None, "");
    let png_at = bin.len();
    bin.extend(&png);
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let (json, _) = gltf_parts(None, r#""bufferView":5,"mimeType":"image/png""#);
    let json = json
        .replacen(&format!(r#""byteLength":{png_at}}}"#), &format!(r#""byteLength":{}}}"#, bin.len()), 1)
        .replacen(
            r#"{"buffer":0,"byteOffset":128,"byteLength":8}]"#,
            &format!(
                r#"{{"buffer":0,"byteOffset":128,"byteLength":8}},{{"buffer":0,"byteOffset":{png_at},"byteLength":{}}}]"#,
                png.len()
            ),
            1,
        );
    let mut jb = json.into_bytes();
    while jb.len() % 4 != 0 {
        jb.push(b' ');
    }
    let mut out = Vec::new();
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend(((12 + 8 + jb.len() + 8 + bin.len()) as u32).to_le_bytes());
    out.extend((jb.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&jb);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(&bin);
    out
}

fn read_gltf_file(p: &Path) -> Result<(), String> {
    inlay_io::load_mesh(p).map_err(err)?;
    let anims = inlay_io::gltf_anim::read_gltf_animations(p).map_err(err)?;
    let animated: Vec<usize> = anims.iter().flat_map(|a| a.nodes.iter().map(|n| n.node)).collect();
    inlay_io::mesh::load_gltf_anchored(p, &animated).map(drop).map_err(err)
}

fn read_gltf(dir: &Path) -> Result<(), String> {
    read_gltf_file(&dir.join("a.gltf"))
}

fn read_glb(dir: &Path) -> Result<(), String> {
    read_gltf_file(&dir.join("a.glb"))
}

fn image_sample(dir: &Path, name: &str) -> Vec<u8> {
    let (w, h) = (13, 7);
    let data = (0..w * h).map(|i| Rgb::new(i as f32 / 91.0, 0.5, 1.0 - i as f32 / 200.0)).collect();
    let img = Image::from_vec(w, h, data).unwrap();
    let p = dir.join(format!("sample_{name}"));
    inlay_io::write_rgb(&p, &img).unwrap();
    std::fs::read(&p).unwrap()
}

/// A Radiance file with run-length encoded scanlines (the writer's are flat): per line the
/// 2 2 W/256 W%256 marker, then each of R, G, B, E as a run and a literal stretch.
fn hdr_rle(_: &Path) -> Vec<u8> {
    let (w, h) = (13u8, 4u8);
    let mut out = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=1.5\n\n-Y {h} +X {w}\n").into_bytes();
    for y in 0..h {
        out.extend([2, 2, 0, w]);
        for c in 0..4u8 {
            out.extend([128 + 5, 100 + c + y]);
            out.push(w - 5);
            out.extend((0..w - 5).map(|x| if c == 3 { 128 } else { x * 20 + c }));
        }
    }
    out
}

fn read_image(dir: &Path, name: &str) -> Result<(), String> {
    let p = dir.join(name);
    let img = inlay_io::read_rgb(&p).map_err(err)?;
    if img.data.len() != img.width * img.height {
        return Err(format!("BUG: {} pixels for {}x{}", img.data.len(), img.width, img.height));
    }
    if !name.ends_with(".exr") && !name.ends_with(".hdr") && !name.ends_with(".pfm") {
        inlay_io::read_rgb8(&p).map_err(err)?;
        inlay_io::read_luma8(&p).map_err(err)?;
    }
    Ok(())
}

fn cloth_json(_: &Path) -> Vec<u8> {
    let spec = inlay_sim::ClothSpec { resolution: [4, 3], pinned: vec![0, 3], ..Default::default() };
    serde_json::to_vec_pretty(&spec).unwrap()
}

/// The cloth spec as `inlay cloth` reads it: JSON into the spec, then its checks.
fn read_cloth(dir: &Path) -> Result<(), String> {
    let text = inlay_io::read_text(&dir.join("cloth.json")).map_err(err)?;
    let spec: inlay_sim::ClothSpec = serde_json::from_str(&text).map_err(err)?;
    spec.validate().map_err(err)
}

fn times(_: &Path) -> Vec<u8> {
    b"# exposure times\nball_a.jpg 1/60\nball_b.jpg 0.125  # seconds\nball_c.jpg, 2\n".to_vec()
}

fn read_times(dir: &Path) -> Result<(), String> {
    let text = inlay_io::read_text(&dir.join("times.txt")).map_err(err)?;
    let t = inlay_hdr::exposure::parse_times(&text).map_err(err)?;
    let names: Vec<String> = ["ball_a.jpg", "ball_b.jpg", "ball_c.jpg"].map(String::from).to_vec();
    t.for_images(&names).map(drop).map_err(err)
}

// ---------------------------------------------------------------------------- mutations

/// SplitMix64: a small, seedable generator.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

/// Numbers a header or a text field may be changed to.
const NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1",
    "2",
    "65535",
    "65536",
    "2147483647",
    "2147483648",
    "4294967295",
    "4294967296",
    "9223372036854775807",
    "18446744073709551615",
    "18446744073709551616",
    "99999999999999999999999",
    "4000000000",
    "200000",
    "1e308",
    "1e309",
    "-1e308",
    "1e-320",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "-0",
    "0.5",
    "",
];

/// Binary values a length or count field may be set to.
const WORDS: &[u64] =
    &[0, 1, 2, 3, 0x7f, 0x80, 0xff, 0xffff, 0x7fff_ffff, 0x8000_0000, 0xffff_ffff, u64::MAX];

fn mutate_once(rng: &mut Rng, data: &mut Vec<u8>) {
    let n = data.len();
    match rng.below(9) {
        0 => data.truncate(rng.below(n)),
        1 => {
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(n.max(1));
                if let Some(b) = data.get_mut(i) {
                    *b ^= 1 << rng.below(8);
                }
            }
        }
        2 => {
            let i = rng.below(n + 1);
            let bytes: Vec<u8> = (0..1 + rng.below(8)).map(|_| rng.next() as u8).collect();
            data.splice(i..i, bytes);
        }
        3 => {
            let i = rng.below(n);
            let len = (1 + rng.below(16)).min(n - i.min(n));
            data.drain(i..i + len);
        }
        4 => {
            // Repeat a range (a duplicated line, element or chunk).
            let i = rng.below(n);
            let len = (1 + rng.below(64)).min(n - i.min(n));
            let copy = data[i..i + len].to_vec();
            let at = rng.below(n + 1);
            data.splice(at..at, copy);
        }
        5 | 6 => {
            // A number in the text: replace one run of digits (with its sign and fraction).
            let runs = digit_runs(data);
            if runs.is_empty() {
                return mutate_once(rng, data);
            }
            let (a, b) = runs[rng.below(runs.len())];
            let with = NUMBERS[rng.below(NUMBERS.len())].as_bytes().to_vec();
            data.splice(a..b, with);
        }
        7 => {
            // A binary length/count field: 1, 2, 4 or 8 bytes, either endianness.
            let width = [1, 2, 4, 8][rng.below(4)];
            if n < width {
                return;
            }
            let i = rng.below(n - width + 1);
            let v = if rng.below(4) == 0 {
                n as u64 + rng.below(3) as u64
            } else {
                WORDS[rng.below(WORDS.len())]
            };
            let bytes = if rng.below(2) == 0 { v.to_le_bytes() } else { v.to_be_bytes() };
            let src = if bytes[0] == 0 && width < 8 && rng.below(2) == 0 {
                &bytes[8 - width..]
            } else {
                &bytes[..width]
            };
            data[i..i + width].copy_from_slice(src);
        }
        _ => {
            let i = rng.below(n.max(1));
            if let Some(b) = data.get_mut(i) {
                *b = [0, 0xff, 0x7f, 0x80, b'\n', b'"', b'[', b'{', b'-', b'9'][rng.below(10)];
            }
        }
    }
}

/// Byte ranges of the numbers in `data` (digits with an optional sign, point and exponent).
fn digit_runs(data: &[u8]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut i = 0;
    while i < data.len() {
        if data[i].is_ascii_digit() {
            let mut a = i;
            if a > 0 && data[a - 1] == b'-' {
                a -= 1;
            }
            let mut b = i;
            while b < data.len() && (data[b].is_ascii_digit() || matches!(data[b], b'.' | b'e' | b'E')) {
                b += 1;
            }
            runs.push((a, b));
            i = b;
        } else {
            i += 1;
        }
    }
    runs
}

fn mutate(sample: &[u8], seed: u64) -> Vec<u8> {
    let mut rng = Rng(seed);
    let mut data = sample.to_vec();
    for _ in 0..1 + rng.below(3) {
        mutate_once(&mut rng, &mut data);
    }
    data
}

// ------------------------------------------------------------------------------ running

fn env_u64(key: &str, default: u64) -> u64 {
    std::env::var(key).ok().and_then(|v| v.parse().ok()).unwrap_or(default)
}

/// Where the regression inputs live (`INLAY_FUZZ_REGRESSIONS` moves them, for the harness's
/// own test).
fn regressions_dir(format: &str) -> PathBuf {
    let root = std::env::var_os("INLAY_FUZZ_REGRESSIONS")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions"));
    root.join(format)
}

fn work_dir(format: &str) -> PathBuf {
    std::env::temp_dir().join(format!("inlay-fuzz-{format}-{}", std::process::id()))
}

/// The input being read, saved before each call so the parent can keep it if the child dies.
fn current_path(format: &str, parent_pid: &str) -> PathBuf {
    std::env::temp_dir().join(format!("inlay-fuzz-{format}-{parent_pid}.current"))
}

/// Feeds one input to the reader: Ok(true) read, Ok(false) refused with an error, Err on a
/// panic or an empty error message.
fn feed(f: &Format, dir: &Path, input: &[u8], current: &Path) -> Result<bool, String> {
    std::fs::write(current, input).unwrap();
    std::fs::write(dir.join(f.file), input).unwrap();
    match catch_unwind(AssertUnwindSafe(|| (f.read)(dir))) {
        Ok(Ok(())) => Ok(true),
        Ok(Err(e)) if e.trim().is_empty() => Err("an error with an empty message".into()),
        Ok(Err(_)) => Ok(false),
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
            Err(format!("panic: {}", msg.unwrap_or_default()))
        }
    }
}

/// The child: replays the regressions, then the seeded mutations, until the budget ends.
/// Exits with status 3 (after printing why) at the first failure; the input is in `current`.
fn run_child(name: &str) {
    assert!(limits::install(child_limits()));
    let f = FORMATS.iter().chain(SELF_TEST).find(|f| f.name == name).expect("known format");
    let parent = std::env::var("INLAY_FUZZ_PARENT").unwrap_or_default();
    let current = current_path(name, &parent);
    let dir = work_dir(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let sample = (f.sample)(&dir);
    let fail = |what: String| -> ! {
        eprintln!("FUZZ FAILURE {name}: {what}");
        std::process::exit(3);
    };
    match feed(f, &dir, &sample, &current) {
        Ok(true) => {}
        Ok(false) => fail(format!("the valid sample is refused: {:?}", (f.read)(&dir).err())),
        Err(e) => fail(e),
    }
    let mut replayed = 0;
    if let Ok(entries) = std::fs::read_dir(regressions_dir(name)) {
        let mut files: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
        files.sort();
        for p in files {
            let input = std::fs::read(&p).unwrap();
            if let Err(e) = feed(f, &dir, &input, &current) {
                fail(format!("regression {} fails again: {e}", p.display()));
            }
            replayed += 1;
        }
    }
    let seconds = std::env::var("INLAY_FUZZ_SECONDS").ok().and_then(|v| v.parse::<f64>().ok()).unwrap_or(2.0);
    let iters = env_u64("INLAY_FUZZ_ITERS", 2000);
    let seed = env_u64("INLAY_FUZZ_SEED", 0) ^ fnv(name.as_bytes());
    let t0 = Instant::now();
    let (mut n, mut ok) = (0u64, 0u64);
    while n < iters && t0.elapsed().as_secs_f64() < seconds {
        let input = mutate(&sample, seed.wrapping_add(n));
        match feed(f, &dir, &input, &current) {
            Ok(read) => ok += read as u64,
            Err(e) => fail(format!("input {n} (seed {seed}): {e}")),
        }
        n += 1;
    }
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&current);
    eprintln!(
        "fuzz {name}: {replayed} regressions, {n} mutations ({ok} read, {} refused) in {:.1} s",
        n - ok,
        t0.elapsed().as_secs_f64()
    );
}

/// Entry point of a child (does nothing in a normal test run).
#[test]
fn fuzz_child() {
    if let Ok(name) = std::env::var("INLAY_FUZZ_CHILD") {
        run_child(&name);
    }
}

/// Runs one format's child under `ulimit -v`; Err with what happened and the saved input.
/// `regressions`: where to keep a failing input (None: the default folder).
fn run_format(f: &Format, regressions: Option<&Path>) -> Result<String, String> {
    let exe = std::env::current_exe().unwrap();
    let pid = std::process::id().to_string();
    let current = current_path(f.name, &pid);
    let _ = std::fs::remove_file(&current);
    let seconds = std::env::var("INLAY_FUZZ_SECONDS").ok().and_then(|v| v.parse::<f64>().ok()).unwrap_or(2.0);
    let cpu = seconds.ceil() as u64 * 4 + 60;
    let script = format!("ulimit -v {CHILD_VMEM_KIB} && ulimit -t {cpu} && exec \"$0\" --exact fuzz_child --nocapture --test-threads 1");
    let mut child = Command::new("sh")
        .arg("-c")
        .arg(script)
        .arg(&exe)
        .env("INLAY_FUZZ_CHILD", f.name)
        .env("INLAY_FUZZ_PARENT", &pid)
        .env("RUST_BACKTRACE", "0")
        .envs(regressions.map(|r| ("INLAY_FUZZ_REGRESSIONS", r)))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn the fuzz child");
    let mut stderr = child.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let deadline = Instant::now() + Duration::from_secs_f64(seconds + 120.0);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let log = reader.join().unwrap();
    let tail: Vec<&str> = log.lines().rev().take(6).collect::<Vec<_>>().into_iter().rev().collect();
    let summary = log.lines().find(|l| l.starts_with("fuzz ")).unwrap_or("").to_string();
    match status {
        Some(s) if s.success() && !summary.is_empty() => return Ok(summary),
        _ => {}
    }
    let what = match status {
        None => "hung (killed after the deadline)".to_string(),
        Some(s) => format!("child exited with {s}"),
    };
    // Keep the input that failed as a regression, unless it is already one.
    let saved = match std::fs::read(&current) {
        Ok(input) if !log.contains("regression ") => {
            let dir = regressions.map_or_else(|| regressions_dir(f.name), |r| r.join(f.name));
            std::fs::create_dir_all(&dir).unwrap();
            let ext = Path::new(f.file).extension().and_then(|e| e.to_str()).unwrap_or("bin");
            let p = dir.join(format!("{:016x}.{ext}", fnv(&input)));
            std::fs::write(&p, &input).unwrap();
            format!("saved as {}", p.display())
        }
        Ok(_) => "an existing regression".to_string(),
        Err(_) => "no input recorded".to_string(),
    };
    let _ = std::fs::remove_file(&current);
    Err(format!("{}: {what}; {saved}\n    {}", f.name, tail.join("\n    ")))
}

#[test]
fn every_reader_survives_mutations() {
    if std::env::var("INLAY_FUZZ_CHILD").is_ok() {
        return;
    }
    if !cfg!(unix) {
        println!("skipped: the child processes need sh and ulimit");
        return;
    }
    let only: Option<Vec<String>> = std::env::var("INLAY_FUZZ_FORMATS")
        .ok()
        .map(|s| s.split(',').map(|x| x.trim().to_string()).collect());
    let mut failures = Vec::new();
    for f in FORMATS.iter().filter(|f| only.as_ref().is_none_or(|o| o.iter().any(|x| x == f.name))) {
        match run_format(f, None) {
            Ok(summary) => println!("{summary}"),
            Err(e) => failures.push(e),
        }
    }
    assert!(failures.is_empty(), "{} format(s) failed:\n{}", failures.len(), failures.join("\n"));
}

#[test]
fn mutations_are_deterministic_and_varied() {
    let sample = b"ply\nelement vertex 12\nend_header\n0 0 0\n".to_vec();
    assert_eq!(mutate(&sample, 42), mutate(&sample, 42));
    let distinct: std::collections::HashSet<Vec<u8>> = (0..200).map(|s| mutate(&sample, s)).collect();
    assert!(distinct.len() > 150, "{}", distinct.len());
    assert!((0..200).any(|s| mutate(&sample, s).windows(4).any(|w| w == b"nan\n" || w == b"nan ")));
}

/// Readers that fail on purpose, to show the harness catches each kind of failure.
const SELF_TEST: &[Format] = &[
    Format {
        name: "selftest_panic",
        file: "x.txt",
        sample: |_| b"ok".to_vec(),
        read: |d| {
            if std::fs::read(d.join("x.txt")).unwrap() != b"ok" {
                panic!("a reader bug");
            }
            Ok(())
        },
    },
    Format {
        name: "selftest_alloc",
        file: "x.txt",
        sample: |_| b"ok".to_vec(),
        read: |d| {
            if std::fs::read(d.join("x.txt")).unwrap() != b"ok" {
                // A size taken on trust: more than the child's address space.
                let v = vec![1u8; 8 << 30];
                return Err(format!("{}", v[v.len() - 1]));
            }
            Ok(())
        },
    },
];

#[test]
fn the_harness_reports_panics_and_aborts_with_the_input() {
    if std::env::var("INLAY_FUZZ_CHILD").is_ok() || !cfg!(unix) {
        return;
    }
    let root = std::env::temp_dir().join(format!("inlay-fuzz-selftest-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    for (f, want) in SELF_TEST.iter().zip(["panic: a reader bug", "signal"]) {
        let e = run_format(f, Some(&root)).unwrap_err();
        assert!(e.contains(want) && e.contains("saved as"), "{}: {e}", f.name);
        let saved: Vec<_> = std::fs::read_dir(root.join(f.name)).unwrap().collect();
        assert_eq!(saved.len(), 1, "{}: the failing input is kept", f.name);
    }
    let _ = std::fs::remove_dir_all(&root);
}
