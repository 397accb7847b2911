//! The captures, light and mesh routes refuse what they must: a mesh path outside the project
//! (`..`, absolute, a symlink that leaves it) or not a mesh, a circle off the photo, an angle
//! out of range, an unknown stage; and the captures list says what is missing.

mod common;

use common::send;
use inlay_studio::{Studio, StudioSettings};

#[test]
fn mesh_paths_outside_the_project_or_not_meshes_are_refused() {
    let dir = common::project("panels_meshes");
    std::fs::create_dir_all(dir.join("objects/deep")).unwrap();
    let tri = "v 0 0 0\nv 0.1 0 0\nv 0 0.1 0.05\nf 1 2 3\n";
    std::fs::write(dir.join("objects/deep/tri.obj"), tri).unwrap();
    std::fs::write(dir.join("objects/broken.ply"), "not a ply\n").unwrap();
    std::fs::write(dir.join("out/artifact.obj"), tri).unwrap();
    let outside = dir.parent().unwrap().join("panels_meshes_outside.obj");
    std::fs::write(&outside, tri).unwrap();
    let _ = std::fs::remove_file(dir.join("objects/escape.obj"));
    #[cfg(unix)]
    std::os::unix::fs::symlink(&outside, dir.join("objects/escape.obj")).unwrap();
    let st = Studio::start(&StudioSettings::new(dir.clone(), 0).unwrap()).unwrap();
    let (port, t) = (st.port, st.token.clone());

    // The list: the project's mesh files, not the artifacts' nor a symlink's.
    let (s, list) = send(port, &t, "GET", "/api/meshes", "");
    assert_eq!(s, 200);
    assert_eq!(list["meshes"], serde_json::json!(["objects/broken.ply", "objects/deep/tri.obj"]), "{list}");

    let add = |body: &str| send(port, &t, "POST", "/api/objects", body);
    let outside_abs = format!(r#"{{"kind": "mesh", "path": {:?}}}"#, outside.display().to_string());
    for (body, want) in [
        (r#"{"kind": "mesh", "path": "../panels_meshes_outside.obj"}"#, 403),
        (r#"{"kind": "mesh", "path": "objects/../../panels_meshes_outside.obj"}"#, 403),
        (outside_abs.as_str(), 403),
        (r#"{"kind": "mesh", "path": "objects/escape.obj"}"#, 403),
        (r#"{"kind": "mesh", "path": "objects/none.obj"}"#, 403),
        (r#"{"kind": "mesh", "path": "capture/plate.png"}"#, 400),
        (r#"{"kind": "mesh", "path": "objects/broken.ply"}"#, 400),
        (r#"{"kind": "mesh"}"#, 400),
        (r#"{"kind": "sphere", "path": "objects/deep/tri.obj"}"#, 400),
    ] {
        let (s, reply) = add(body);
        println!("{body} -> {s} {reply}");
        assert_eq!(s, want, "{body}: {reply}");
        assert!(reply["error"].as_str().is_some_and(|e| !e.is_empty()), "{reply}");
    }
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    assert!(p.scene.objects.is_empty(), "nothing refused was added");
    // A mesh inside is added standing on the table at the origin, at its own scale.
    let (s, reply) = add(r#"{"kind": "mesh", "path": "objects/deep/tri.obj"}"#);
    assert_eq!(s, 200, "{reply}");
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    let o = &p.scene.objects[0];
    assert_eq!(o.get("path").and_then(|v| v.as_str()), Some("objects/deep/tri.obj"));
    let tr = o.get("transform").unwrap();
    assert_eq!(tr.get("scale").and_then(|v| v.as_float()), Some(1.0));
    let at: Vec<f64> =
        tr.get("translate").unwrap().as_array().unwrap().iter().map(|v| v.as_float().unwrap()).collect();
    assert!((at[0] + 0.05).abs() < 1e-6 && (at[1] + 0.05).abs() < 1e-6 && at[2].abs() < 1e-12, "{at:?}");
    st.stop().unwrap();
}

#[test]
fn circles_angles_stages_and_views_out_of_range_are_refused() {
    let dir = common::project("panels_refusals");
    // The project's ball photo (160 × 120).
    std::fs::create_dir_all(dir.join("capture/ball")).unwrap();
    inlay_io::write_rgb8(&dir.join("capture/ball/ev_0.png"), &inlay_core::Image::new(160, 120, [90u8; 3]))
        .unwrap();
    let st = Studio::start(&StudioSettings::new(dir.clone(), 0).unwrap()).unwrap();
    let (port, t) = (st.port, st.token.clone());
    let put = |path: &str, body: &str| send(port, &t, "PUT", path, body);
    for (body, want) in [
        (r#"{"cx": 170, "cy": 60, "r": 40}"#, 400),
        (r#"{"cx": 80, "cy": -3, "r": 40}"#, 400),
        (r#"{"cx": 80, "cy": 60, "r": 0}"#, 400),
        (r#"{"cx": 80, "cy": 60, "r": 1e6}"#, 400),
        (r#"{"cx": 80, "cy": 60}"#, 422),
        (r#"{"cx": 80, "cy": 60, "r": 40, "extra": 1}"#, 422),
        ("not json", 400),
    ] {
        let (s, reply) = put("/api/light/circle", body);
        println!("circle {body} -> {s} {reply}");
        assert_eq!(s, want, "{body}: {reply}");
    }
    let p = inlay_pipeline::project::Project::load(&dir).unwrap();
    assert_eq!(p.probe.circle, "80,80,70", "unchanged");
    let (s, reply) = put("/api/light/circle", r#"{"cx": 81.25, "cy": 59.5, "r": 40.004}"#);
    assert_eq!((s, reply["circle"].as_str()), (200, Some("81.25,59.5,40")), "{reply}");
    assert_eq!(inlay_pipeline::project::Project::load(&dir).unwrap().probe.circle, "81.25,59.5,40");

    for (body, want) in [(r#"{"deg": 1e9}"#, 400), (r#"{"deg": "north"}"#, 422), (r#"{}"#, 422)] {
        let (s, reply) = put("/api/light/rotation", body);
        println!("rotation {body} -> {s} {reply}");
        assert_eq!(s, want, "{body}: {reply}");
    }
    let (s, _) = put("/api/light/rotation", r#"{"deg": -42.5}"#);
    assert_eq!(s, 200);
    assert_eq!(inlay_pipeline::project::Project::load(&dir).unwrap().probe.rotate, -42.5);

    let (s, reply) = send(port, &t, "POST", "/api/run", r#"{"until": "calibrat"}"#);
    println!("run until calibrat -> {s} {reply}");
    assert_eq!(s, 400);
    assert!(reply["error"].as_str().unwrap().contains("valid: calibrate, hdr, probe"), "{reply}");
    assert_eq!(send(port, &t, "POST", "/api/run", r#"{"until": "track"}"#).0, 400);
    assert_eq!(send(port, &t, "POST", "/api/run", r#"{"stage": "probe"}"#).0, 400);

    // The captures: the board photo is missing, the times file too (said on one line).
    let (s, c) = send(port, &t, "GET", "/api/captures", "");
    assert_eq!(s, 200, "{c}");
    assert_eq!(c["calibration"]["views"][0]["status"], "missing", "{c}");
    let why = c["brackets"][0]["error"].as_str().unwrap();
    assert!(why.starts_with("error: ") && why.contains("times.txt") && !why.contains('\n'), "{why}");
    let (s, _) = send(port, &t, "GET", "/api/captures/board/7", "");
    assert_eq!(s, 404);
    let (s, v) = send(port, &t, "GET", "/api/captures/board/0", "");
    assert_eq!(s, 200);
    assert!(v["detect_error"].as_str().is_some_and(|e| e.starts_with("error: ")), "{v}");
    st.stop().unwrap();
}
