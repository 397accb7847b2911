//! A mesh's warnings reach the loaded scene: an OBJ whose `mtllib` does not exist loads
//! without colours, and the scene's `notes` say so, naming the scene file, the key and the
//! missing library.

#[test]
fn missing_mtllib_is_a_note_naming_the_scene_key_and_file() {
    let d = std::env::temp_dir().join(format!("inlay-scene-notes-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    std::fs::write(d.join("a.obj"), "mtllib nowhere.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl x\nf 1 2 3\n")
        .unwrap();
    std::fs::write(d.join("b.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let camera = r#""camera": {"width": 64, "height": 48, "K": [[60,0,31.5],[0,60,23.5],[0,0,1]],
        "R": [[1,0,0],[0,0,-1],[0,1,0]], "t": [0, 0.5, 4]}"#;
    let scene = d.join("s.json");
    let objects = r#""objects": [{"type": "mesh", "path": "b.obj"}, {"type": "mesh", "path": "a.obj"}]"#;
    std::fs::write(&scene, format!("{{{camera}, {objects}}}")).unwrap();
    let s = inlay_scene::load_scene(&scene).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.meshes.len(), 2);
    let [note] = &s.notes[..] else { panic!("one note expected: {:?}", s.notes) };
    assert!(
        note.contains("s.json") && note.contains("objects[1].path") && note.contains("nowhere.mtl"),
        "{note}"
    );
}
