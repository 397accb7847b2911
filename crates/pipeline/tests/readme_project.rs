//! The `project.toml` shown in README.md ("Projects") is a valid project, and the keys it
//! documents are refused by name when their values are bad.

use std::path::Path;

use inlay_pipeline::project::Project;

fn readme_project() -> String {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md")).unwrap();
    let section = &readme[readme.find("## Projects").expect("README has a Projects section")..];
    let start = section.find("```toml\n").expect("a toml block") + "```toml\n".len();
    let end = start + section[start..].find("```").unwrap();
    section[start..end].to_string()
}

/// The error and its sources as the CLI prints them: `outer: inner: …`.
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cur = c.source();
    }
    text
}

#[test]
fn readme_project_parses_and_bad_values_name_their_key() {
    let text = readme_project();
    let p = Project::parse(&text, Path::new("README.md")).unwrap();
    assert_eq!(p.calibrate.board, "9x6");
    assert_eq!(p.ball.len(), 1);
    assert_eq!(p.real.len(), 1);
    assert_eq!(p.real[0].appearance, inlay_scene::Appearance::Plate);
    for (from, to, key) in [
        ("spp = 64", "spp = 0", "scene.spp"),
        ("board = \"9x6\"", "board = \"2x6\"", "calibrate.board"),
        ("width = 256", "width = 0", "probe.width"),
        ("exposure = \"board\"", "exposure = \"bright\"", "scene.exposure"),
        ("board_reflectance = 0.85", "board_reflectance = 1.5", "scene.board_reflectance"),
        ("units = \"m\"", "units = \"feet\"", "real[0].units: unknown unit \"feet\" (valid: m, cm, mm)"),
        ("disparities = 128", "disparities = 100", "real[0].disparities = 100: must be a multiple of 8"),
        ("name = \"box\"", "name = \"a box\"", "real[0].name"),
        (
            "stereo = [\"capture/real/key_0.png\", \"capture/real/key_1.png\"]",
            "stereo = [\"capture/real/key_0.png\"]",
            "real[0].stereo: give two photos (left, right), got 1",
        ),
        ("appearance = \"plate\"", "appearance = \"photo\"", "real[0].appearance"),
    ] {
        assert!(text.contains(from), "{from}");
        let e = chain(&Project::parse(&text.replacen(from, to, 1), Path::new("README.md")).unwrap_err());
        assert!(e.contains(key), "{to}: {e}");
    }
    let e = chain(
        &Project::parse(&text.replacen("[probe]", "[probe]\nbogus = 1", 1), Path::new("README.md"))
            .unwrap_err(),
    );
    assert!(e.contains("bogus"), "{e}");
    // A typo inside an object is caught by the project's validation, before any stage runs.
    let typo = text.replacen("radius = 0.05", "radius = 0.05, albdo = 1", 1);
    assert_ne!(typo, text);
    let e = chain(&Project::parse(&typo, Path::new("README.md")).unwrap_err());
    assert!(e.contains("scene.objects[0].albdo: unknown key (valid: "), "{e}");
}

#[test]
fn unknown_keys_are_refused_at_every_level_on_one_line() {
    let text = readme_project();
    for (after, inserted, want) in [
        (
            "out = \"out\"",
            "plates = 1",
            "plates: unknown key (valid: out, plate, calibrate, ball, probe, scene, real)",
        ),
        ("[calibrate]", "boards = 1", "calibrate.boards: unknown key (valid: images, reference, board"),
        ("[probe]", "bogus = 1", "probe.bogus: unknown key (valid: circle, rotate, second_angle, width"),
        ("[scene]", "spp_max = 1", "scene.spp_max: unknown key (valid:"),
        ("[[ball]]", "time = 1", "ball[0].time: unknown key (valid: images, times"),
        ("[[real]]", "modle = 1", "real[0].modle: unknown key (valid: name, model, units, stereo"),
    ] {
        let bad = text.replacen(after, &format!("{after}\n{inserted}"), 1);
        assert_ne!(bad, text, "{after}");
        let e = chain(&Project::parse(&bad, Path::new("project.toml")).unwrap_err());
        assert!(e.starts_with("project.toml: ") && e.contains(want), "{want:?} not in {e}");
        assert!(e.contains("(line ") && !e.contains('\n'), "{e}");
    }
}
