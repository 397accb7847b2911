//! Frames and tiles rendered as separate processes equal one run: `inlay render --tile I/N`
//! then `inlay merge` is identical to the whole frame, and `--frame F` alone is identical
//! every time (the sample streams depend only on seed, pixel, sample index and frame).

use std::path::PathBuf;
use std::process::Command;

fn inlay(args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_inlay")).args(args).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("inlay-tiles-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn scene(d: &std::path::Path) -> PathBuf {
    let p = d.join("scene.json");
    std::fs::write(
        &p,
        r#"{"camera": {"width": 70, "height": 50, "K": [[60, 0, 34.5], [0, 60, 24.5], [0, 0, 1]],
            "R": [[1, 0, 0], [0, -0.6, -0.8], [0, 0.8, -0.6]], "t": [0, 0.3, 3]},
            "environment": {"radiance": [0.7, 0.8, 1.0]},
            "objects": [{"type": "sphere", "center": [0, 0, 0.4], "radius": 0.4,
                         "material": {"type": "roughplastic", "albedo": [0.6, 0.3, 0.2], "alpha": 0.2}}],
            "render": {"spp": 8}}"#,
    )
    .unwrap();
    p
}

fn channels(p: &std::path::Path) -> Vec<(String, Vec<f32>)> {
    inlay_io::exr_io::read_exr_channels(p).unwrap().2
}

#[test]
fn merged_tiles_equal_the_whole_frame() {
    let d = dir();
    let s = scene(&d);
    let s = s.to_str().unwrap();
    let whole = d.join("whole.exr");
    inlay(&["render", s, "--out", whole.to_str().unwrap(), "--passes", "alpha,depth", "--frame", "3"]);
    let mut tiles = Vec::new();
    for i in 1..=3 {
        let t = d.join(format!("tile{i}.exr"));
        inlay(&[
            "render",
            s,
            "--out",
            t.to_str().unwrap(),
            "--passes",
            "alpha,depth",
            "--frame",
            "3",
            "--tile",
            &format!("{i}/3"),
        ]);
        tiles.push(t.to_str().unwrap().to_string());
    }
    let merged = d.join("merged.exr");
    let mut args = vec!["merge".to_string()];
    args.extend(tiles.iter().cloned());
    args.extend(["--out".to_string(), merged.to_str().unwrap().to_string()]);
    inlay(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let (a, b) = (channels(&whole), channels(&merged));
    assert_eq!(a.iter().map(|c| &c.0).collect::<Vec<_>>(), b.iter().map(|c| &c.0).collect::<Vec<_>>());
    for ((n, x), (_, y)) in a.iter().zip(&b) {
        assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()), "channel {n} differs");
    }
    // A single tile alone is not the frame.
    let one = channels(std::path::Path::new(&tiles[0]));
    assert!(one[0].1.iter().zip(&a[0].1).any(|(p, q)| p != q));
}

#[test]
fn a_frame_rendered_alone_is_reproducible_and_frames_differ() {
    let d = dir();
    let s = scene(&d);
    let s = s.to_str().unwrap();
    let f7a = d.join("f7a.exr");
    let f7b = d.join("f7b.exr");
    let f6 = d.join("f6.exr");
    inlay(&["render", s, "--out", f7a.to_str().unwrap(), "--frame", "7", "--threads", "1"]);
    inlay(&["render", s, "--out", f7b.to_str().unwrap(), "--frame", "7", "--threads", "2"]);
    inlay(&["render", s, "--out", f6.to_str().unwrap(), "--frame", "6"]);
    let (a, b, c) = (channels(&f7a), channels(&f7b), channels(&f6));
    assert!(a[0].1.iter().zip(&b[0].1).all(|(p, q)| p.to_bits() == q.to_bits()));
    assert!(a[0].1.iter().zip(&c[0].1).any(|(p, q)| p != q), "frames must draw different samples");
}

#[test]
fn bad_tile_specs_are_refused() {
    let d = dir();
    let s = scene(&d);
    for spec in ["0/3", "4/3", "x", "1/100"] {
        let out = Command::new(env!("CARGO_BIN_EXE_inlay"))
            .args(["render", s.to_str().unwrap(), "--out", d.join("t.exr").to_str().unwrap(), "--tile", spec])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{spec}");
        assert!(String::from_utf8_lossy(&out.stderr).contains("--tile"), "{spec}");
    }
}

fn merge(d: &std::path::Path, tiles: &[&std::path::Path]) -> std::process::Output {
    let mut args = vec!["merge".to_string()];
    args.extend(tiles.iter().map(|t| t.to_str().unwrap().to_string()));
    args.extend(["--out".to_string(), d.join("m.exr").to_str().unwrap().to_string()]);
    Command::new(env!("CARGO_BIN_EXE_inlay")).args(&args).output().unwrap()
}

/// One `error:` line (exit 2) containing `what`.
fn refused(out: &std::process::Output, what: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("error: ") && err.contains(what), "{err}");
}

#[test]
fn merge_refuses_duplicate_missing_and_mixed_tiles() {
    let d = dir().join("refuse");
    std::fs::create_dir_all(&d).unwrap();
    let s = scene(&d);
    let s = s.to_str().unwrap();
    let tile = |name: &str, spec: &str, extra: &[&str]| -> PathBuf {
        let t = d.join(name);
        let mut args = vec!["render", s, "--out", t.to_str().unwrap(), "--tile", spec];
        args.extend_from_slice(extra);
        inlay(&args);
        t
    };
    let t1 = tile("t1.exr", "1/3", &["--frame", "2"]);
    let t2 = tile("t2.exr", "2/3", &["--frame", "2"]);
    let t3 = tile("t3.exr", "3/3", &["--frame", "2"]);
    let ok = merge(&d, &[&t1, &t2, &t3]);
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    // The same file twice, or a copy of it.
    refused(&merge(&d, &[&t1, &t1]), "given twice");
    let copy = d.join("t1copy.exr");
    std::fs::copy(&t1, &copy).unwrap();
    refused(&merge(&d, &[&t1, &copy, &t2, &t3]), "are both tile 1/3");
    // A gap.
    refused(&merge(&d, &[&t1, &t3]), "missing tile 2 of 3");
    // Mixtures: another frame, another count, another render (spp), another size.
    refused(&merge(&d, &[&t1, &tile("f3.exr", "2/3", &["--frame", "3"]), &t3]), "frame 3");
    refused(&merge(&d, &[&t1, &tile("n2.exr", "2/2", &["--frame", "2"])]), "tile 2/2");
    refused(
        &merge(&d, &[&t1, &tile("spp.exr", "2/3", &["--frame", "2", "--spp", "2"]), &t3]),
        "another render",
    );
    let size = tile("size.exr", "2/3", &["--frame", "2", "--width", "64", "--height", "48"]);
    refused(&merge(&d, &[&t1, &size, &t3]), "64x48");
    // A file without tile attributes (a whole render, or a merged frame).
    let whole = d.join("whole.exr");
    inlay(&["render", s, "--out", whole.to_str().unwrap(), "--frame", "2"]);
    refused(&merge(&d, &[&t1, &whole]), "no tile attributes");
    refused(&merge(&d, &[&d.join("m.exr")]), "no tile attributes");
    // A tile is an EXR (the header carries the tag).
    let png = d.join("t.png");
    let out = Command::new(env!("CARGO_BIN_EXE_inlay"))
        .args(["render", s, "--out", png.to_str().unwrap(), "--tile", "1/3"])
        .output()
        .unwrap();
    refused(&out, ".exr");
    assert!(!png.exists());
}
