//! The scene files the project shows or ships still load under the strict schema: the
//! README's example and every benchmark scene of `../shared/bench/scenes/`.

use std::path::Path;

use inlay_scene::{load_scene, SceneFile};

#[test]
fn readme_scene_example_fits_the_schema() {
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../README.md")).unwrap();
    let section = &readme[readme.find("## Scene files").expect("README has a Scene files section")..];
    let start = section.find("```json\n").expect("a JSON example") + "```json\n".len();
    let json = &section[start..start + section[start..].find("```").unwrap()];
    // Its files are not at hand: the schema alone (unknown keys included) is checked.
    let mut de = serde_json::Deserializer::from_str(json);
    let scene: SceneFile = serde_path_to_error::deserialize(&mut de).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(scene.objects.len(), 2);
    // The lights are a file's (an unresolved path lists none); the local scene a polygon.
    assert!(scene.lights.list().is_empty());
    assert_eq!(scene.local.as_ref().and_then(|l| l.ground_pixels.as_ref()).map(Vec::len), Some(4));
}

#[test]
fn benchmark_scenes_load() {
    let dir = match inlay_testkit::shared::shared_path("bench/scenes") {
        Ok(d) => d,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "json") {
            // Assets from `../data/` may be absent: only a schema error fails the test.
            match load_scene(&p) {
                Ok(_) => {}
                Err(e @ inlay_scene::SceneError::Asset { .. }) => {
                    eprintln!("{}: asset missing: {e}", p.display())
                }
                Err(e) => panic!("{}: {e}", p.display()),
            }
            n += 1;
        }
    }
    assert!(n >= 4, "expected the four benchmark scenes in {}", dir.display());
}
