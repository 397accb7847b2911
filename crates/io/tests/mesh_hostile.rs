//! Hostile mesh inputs: devices, FIFOs, sparse giants and header counts the file cannot hold,
//! for OBJ (+ MTL), PLY, glTF and GLB. Every test here runs under the same lowered limits
//! (installed first, so no test sees the defaults): 1 GiB mesh files, 64 MiB allocations.

use std::path::{Path, PathBuf};

use inlay_core::limits::{self, Limits};
use inlay_io::load_mesh;

fn setup(name: &str) -> PathBuf {
    let lowered = Limits { mesh_file: 1 << 30, alloc: 64 << 20, ..Limits::default() };
    assert!(limits::install(lowered), "every test of this file installs the same limits");
    let d = std::env::temp_dir().join(format!("inlay-io-hostile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn err(p: &Path) -> String {
    load_mesh(p).map(|f| format!("loaded {} meshes", f.meshes.len())).unwrap_or_else(|e| e.to_string())
}

/// A FIFO at `p`, or None where `mkfifo` is missing.
#[cfg(unix)]
fn fifo(p: &Path) -> Option<()> {
    std::process::Command::new("mkfifo").arg(p).status().ok()?.success().then_some(())
}

#[cfg(unix)]
#[test]
fn devices_fifos_and_sparse_giants_are_refused_at_once() {
    let d = setup("devices");
    for ext in ["obj", "ply", "gltf", "glb"] {
        // A symlink to /dev/zero: the old readers read (and allocated) until the process died.
        let p = d.join(format!("zero.{ext}"));
        std::os::unix::fs::symlink("/dev/zero", &p).unwrap();
        let e = err(&p);
        assert!(e.contains("not a regular file") && e.contains(&format!("zero.{ext}")), "{ext}: {e}");
        // A FIFO nobody writes to: refused without blocking in `open`.
        let p = d.join(format!("pipe.{ext}"));
        if fifo(&p).is_some() {
            let e = err(&p);
            assert!(e.contains("not a regular file"), "{ext}: {e}");
        }
        // A 2 GiB sparse file over the 1 GiB limit: refused from its length, nothing read.
        let p = d.join(format!("big.{ext}"));
        std::fs::File::create(&p).unwrap().set_len(2 << 30).unwrap();
        let t = std::time::Instant::now();
        let e = err(&p);
        assert!(e.contains("exceeds the limit") && e.contains("mesh-file"), "{ext}: {e}");
        assert!(t.elapsed().as_secs_f64() < 1.0, "{ext}: the length alone refuses it");
        std::fs::remove_file(&p).unwrap();
    }
}

#[cfg(unix)]
#[test]
fn obj_mtl_and_gltf_buffers_and_images_go_through_the_bounded_reader() {
    let d = setup("companions");
    std::os::unix::fs::symlink("/dev/zero", d.join("zero.mtl")).unwrap();
    std::fs::write(d.join("a.obj"), "mtllib zero.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let e = err(&d.join("a.obj"));
    assert!(e.contains("zero.mtl") && e.contains("not a regular file"), "{e}");

    std::os::unix::fs::symlink("/dev/zero", d.join("zero.bin")).unwrap();
    std::os::unix::fs::symlink("/dev/zero", d.join("zero.png")).unwrap();
    let tri: Vec<u8> =
        [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0].iter().flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(d.join("tri.bin"), &tri).unwrap();
    let gltf = |buffer: &str, length: u64, count: u64, extra: &str| {
        format!(
            r#"{{"asset": {{"version": "2.0"}}, "scenes": [{{"nodes": [0]}}], "nodes": [{{"mesh": 0}}],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "material": 0}}]}}],
            "materials": [{{"pbrMetallicRoughness": {{"baseColorTexture": {{"index": 0}}}}}}],
            "textures": [{{"source": 0}}], "images": [{{"uri": "{extra}"}}],
            "buffers": [{{"uri": "{buffer}", "byteLength": {length}}}],
            "bufferViews": [{{"buffer": 0, "byteLength": 36}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": {count}, "type": "VEC3",
                            "min": [0, 0, 0], "max": [1, 1, 0]}}]}}"#
        )
    };
    let write = |name: &str, text: String| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let e = err(&write("zero_buffer.gltf", gltf("zero.bin", 36, 3, "none.png")));
    assert!(e.contains("zero.bin") && e.contains("not a regular file"), "{e}");
    // A declared byteLength over the allocation limit is refused before anything is read.
    let e = err(&write("huge_length.gltf", gltf("zero.bin", 1 << 40, 3, "none.png")));
    assert!(e.contains("byteLength") && e.contains("INLAY_LIMITS=alloc=N"), "{e}");
    let e = err(&write("zero_image.gltf", gltf("tri.bin", 36, 3, "zero.png")));
    assert!(e.contains("zero.png") && e.contains("not a regular file"), "{e}");
    // An accessor count the buffer view cannot hold is an error, not a short read.
    let e = err(&write("count.gltf", gltf("tri.bin", 36, 4000000000, "none.png")));
    assert!(e.contains("accessor 0") && (e.contains("overrun") || e.contains("limit")), "{e}");
}

#[test]
fn ply_counts_the_file_cannot_hold_are_refused_before_parsing() {
    let d = setup("ply");
    let head = |n: &str, format: &str| {
        format!(
            "ply\nformat {format} 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n\
             element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        )
    };
    for format in ["ascii", "binary_little_endian"] {
        for n in ["4000000000", "18446744073709551615", "100000"] {
            let p = d.join(format!("{format}_{n}.ply"));
            std::fs::write(&p, format!("{}0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", head(n, format))).unwrap();
            let e = err(&p);
            assert!(e.contains("cannot hold") && e.contains(n), "{format} {n}: {e}");
        }
    }
    // A payload that holds its elements, but whose parsed form exceeds the allocation limit.
    let n = 500_000;
    let mut bytes = head(&n.to_string(), "binary_little_endian").into_bytes();
    bytes.extend(std::iter::repeat_n(0u8, n * 12));
    bytes.extend([3, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0]);
    let p = d.join("parsed_size.ply");
    std::fs::write(&p, bytes).unwrap();
    let e = err(&p);
    assert!(e.contains("parsed size") && e.contains("INLAY_LIMITS=alloc=N"), "{e}");
}

#[test]
fn gltf_position_accessor_out_of_range_is_an_error() {
    // gltf-json's validation panicked on it ("index out of bounds"; found by the fuzzer).
    let d = setup("position");
    let p = d.join("a.gltf");
    std::fs::write(
        &p,
        r#"{"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 4294967295}}]}]}"#,
    )
    .unwrap();
    let e = err(&p);
    assert!(e.contains("POSITION accessor 4294967295 does not exist"), "{e}");
}

#[test]
fn gltf_image_without_a_source_is_an_error() {
    // gltf's `Image::source` unwrapped a missing `uri` (found by the fuzzer).
    let d = setup("image");
    let tri: Vec<u8> =
        [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0].iter().flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(d.join("tri.bin"), tri).unwrap();
    for image in [r#"{"name": "no source"}"#, r#"{"bufferView": 0}"#] {
        let p = d.join("a.gltf");
        std::fs::write(
            &p,
            format!(
                r#"{{"asset": {{"version": "2.0"}}, "scenes": [{{"nodes": [0]}}], "nodes": [{{"mesh": 0}}],
                "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "material": 0}}]}}],
                "materials": [{{"pbrMetallicRoughness": {{"baseColorTexture": {{"index": 0}}}}}}],
                "textures": [{{"source": 0}}], "images": [{image}],
                "buffers": [{{"uri": "tri.bin", "byteLength": 36}}], "bufferViews": [{{"buffer": 0, "byteLength": 36}}],
                "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                                "min": [0, 0, 0], "max": [1, 1, 0]}}]}}"#
            ),
        )
        .unwrap();
        let e = err(&p);
        assert!(e.contains("images[0] needs a `uri`"), "{image}: {e}");
    }
}

#[test]
fn gltf_accessors_of_the_wrong_type_and_invalid_enumerations_are_errors() {
    // Each made gltf's reader panic (`unreachable!`, "unwrap an invalid item"; found by the
    // fuzzer): indices read from a float accessor, an unknown animation path.
    let d = setup("types");
    let floats: Vec<u8> = [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    std::fs::write(d.join("f.bin"), floats).unwrap();
    let doc = |indices: &str, path: &str| {
        format!(
            r#"{{"asset": {{"version": "2.0"}}, "scenes": [{{"nodes": [0]}}], "nodes": [{{"mesh": 0}}],
            "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": {indices}}}]}}],
            "buffers": [{{"uri": "f.bin", "byteLength": 44}}],
            "bufferViews": [{{"buffer": 0, "byteLength": 36}}, {{"buffer": 0, "byteOffset": 36, "byteLength": 8}}],
            "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                            "min": [0, 0, 0], "max": [1, 1, 0]}},
                          {{"bufferView": 1, "componentType": 5126, "count": 2, "type": "SCALAR"}}],
            "animations": [{{"samplers": [{{"input": 1, "output": 1}}],
                             "channels": [{{"sampler": 0, "target": {{"node": 0, "path": "{path}"}}}}]}}]}}"#
        )
    };
    let p = d.join("a.gltf");
    std::fs::write(&p, doc("0", "scale")).unwrap();
    let e = err(&p);
    assert!(e.contains("indices (accessor 0)") && e.contains("cannot be read here"), "{e}");
    std::fs::write(&p, doc("1", "uranslation")).unwrap();
    let e = inlay_io::gltf_anim::read_gltf_animations(&p).unwrap_err().to_string();
    assert!(e.contains("target.path"), "{e}");
    std::fs::write(&p, doc("1", "scale").replace(r#""node": 0, "path""#, r#""node": 7, "path""#)).unwrap();
    let e = inlay_io::gltf_anim::read_gltf_animations(&p).unwrap_err().to_string();
    assert!(e.contains("target.node 7 does not exist"), "{e}");
    // The animation's output (key times reused as scale values) has the wrong shape.
    std::fs::write(&p, doc("1", "scale")).unwrap();
    let e = inlay_io::gltf_anim::read_gltf_animations(&p).unwrap_err().to_string();
    assert!(e.contains("output (accessor 1)") && e.contains("cannot be read here"), "{e}");
}
