//! `inlay cloth`: a cloth dropped on a sphere over a floor writes one OBJ per frame and comes to
//! rest on top of the sphere, outside it; bad colliders are one clear error.

use std::process::Command;

#[test]
fn cloth_drapes_over_a_sphere_and_writes_every_frame() {
    let d = std::env::temp_dir().join(format!("inlay-cloth-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let spec = d.join("cloth.json");
    std::fs::write(
        &spec,
        r#"{"size": [1, 1], "resolution": [20, 20], "initial_transform": {"translate": [0, 0, 0.8]}}"#,
    )
    .unwrap();
    let out = d.join("frames");
    let o = Command::new(env!("CARGO_BIN_EXE_inlay"))
        .args([
            "cloth",
            spec.to_str().unwrap(),
            "--collider",
            "sphere:0,0,0.3,0.3",
            "--collider",
            "plane:0,0,0,0,0,1",
        ])
        .args(["--frames", "30", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let last = out.join("cloth_0029.obj");
    assert!(out.join("cloth_0000.obj").is_file() && last.is_file());
    let mesh = &inlay_io::load_mesh(&last).unwrap().meshes[0];
    let centre = glam::Vec3::new(0.0, 0.0, 0.3);
    let inside = mesh
        .positions
        .iter()
        .filter(|p| (glam::Vec3::from_array(**p) - centre).length() < 0.3 - 1e-3)
        .count();
    assert_eq!(inside, 0, "vertices inside the sphere");
    let top = mesh.positions.iter().map(|p| p[2]).fold(f32::MIN, f32::max);
    assert!(top > 0.58 && top < 0.65, "the cloth should rest on the sphere's top (z {top})");
    assert!(mesh.positions.iter().all(|p| p[2] > -1e-3), "nothing below the floor");
    let bad = Command::new(env!("CARGO_BIN_EXE_inlay"))
        .args(["cloth", spec.to_str().unwrap(), "--collider", "sphere:0,0", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--collider sphere:0,0"));
}

fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("inlay-cloth-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `inlay cloth SPEC --out DIR/frames ARGS` on the spec `json`; returns the output and
/// the frames folder.
fn cloth(name: &str, json: &str, args: &[&str]) -> (std::process::Output, std::path::PathBuf) {
    let d = temp_dir(name);
    let spec = d.join("cloth.json");
    std::fs::write(&spec, json).unwrap();
    let out = d.join("frames");
    let o = Command::new(env!("CARGO_BIN_EXE_inlay"))
        .args(["cloth", spec.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(args)
        .output()
        .unwrap();
    (o, out)
}

/// Exit 2, one `error:` line holding every needle, and no frame written.
fn refused(o: &std::process::Output, out: &std::path::Path, needles: &[&str]) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.starts_with("error:"), "{e}");
    for n in needles {
        assert!(e.contains(n), "{n:?} not in {e:?}");
    }
    assert!(!out.join("cloth_0000.obj").exists(), "a frame was written");
}

#[test]
fn a_cloth_of_46000_squared_particles_is_refused_before_allocating() {
    // Aborted (exit 134) asking for ~200 GB.
    let (o, out) = cloth("huge", r#"{"resolution": [46000, 46000]}"#, &["--frames", "2"]);
    refused(&o, &out, &["resolution", "2116000000", "INLAY_LIMITS=particles=N"]);
}

#[test]
fn gravity_of_minus_1e300_is_refused_naming_the_key() {
    // Wrote `-inf` vertices with exit 0.
    let (o, out) =
        cloth("gravity", r#"{"resolution": [4, 4], "gravity": [0, 0, -1e300]}"#, &["--frames", "3"]);
    refused(&o, &out, &["`gravity`"]);
}

#[test]
fn unknown_and_out_of_range_spec_keys_are_refused() {
    let (o, out) =
        cloth("typo", r#"{"resolution": [4, 4], "initial_transform": {"rotate": [90, 0, 0]}}"#, &[]);
    refused(&o, &out, &["`initial_transform.rotate`: unknown key (valid: translate, rotate_deg, scale)"]);
    let (o, out) = cloth("nan", r#"{"friction": {"static": 1e999, "kinetic": 0.1}}"#, &[]);
    refused(&o, &out, &["`friction.static`"]);
}

#[test]
fn frame_and_substep_counts_are_bounded() {
    let small = r#"{"resolution": [4, 4]}"#;
    let (o, out) = cloth("frames", small, &["--frames", "4000000000"]);
    refused(&o, &out, &["--frames 4000000000: ", "INLAY_LIMITS=alloc=N"]);
    let (o, out) = cloth("frames0", small, &["--frames", "0"]);
    refused(&o, &out, &["--frames"]);
    let (o, out) = cloth("substeps", small, &["--substeps", "4000000000"]);
    refused(&o, &out, &["--substeps"]);
}
