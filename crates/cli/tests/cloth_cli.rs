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
