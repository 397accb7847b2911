//! Hostile cloth specs and runs: sizes over the limits are refused before allocating, absurd
//! or unknown keys are refused naming their key, and a run that leaves the finite range is an
//! error rather than a mesh with `inf` in it.

use inlay_core::glam::DVec3;
use inlay_sim::{simulate, Cloth, ClothSpec, SimError};

#[test]
fn a_cloth_over_the_particle_limit_is_refused_before_allocating() {
    // 46000² particles asked for ~200 GB and aborted.
    let e = ClothSpec::from_json(r#"{"resolution": [46000, 46000]}"#).unwrap_err();
    assert!(matches!(&e, SimError::Limit { key, .. } if key == "resolution"), "{e:?}");
    let m = e.to_string();
    assert!(m.contains("2116000000") && m.contains("particles=N"), "{m}");
}

#[test]
fn frames_beyond_the_memory_limit_are_refused() {
    let spec = ClothSpec { resolution: [4, 4], ..ClothSpec::default() };
    let e = simulate(&spec, &[], usize::MAX / 2, 1).unwrap_err();
    assert!(matches!(&e, SimError::TooManyFrames(l) if l.key == "alloc"), "{e:?}");
    let e = simulate(&spec, &[], 2, u32::MAX).unwrap_err();
    assert!(e.to_string().contains("`substeps`"), "{e}");
}

#[test]
fn absurd_numbers_are_refused_naming_their_key() {
    for (json, key) in [
        (r#"{"gravity": [0, 0, -1e300]}"#, "gravity"),
        (r#"{"gravity": [0, 0, -2e4]}"#, "gravity"),
        (r#"{"size": [1e300, 1]}"#, "size"),
        (r#"{"thickness": 1e9}"#, "thickness"),
        (r#"{"frame_rate": 1e300}"#, "frame_rate"),
        (r#"{"strain_iterations": 4000000000}"#, "strain_iterations"),
        (r#"{"initial_transform": {"translate": [0, 0, 1e300]}}"#, "initial_transform"),
        (r#"{"initial_transform": {"scale": 1e200}}"#, "initial_transform"),
        (r#"{"friction": {"static": 1e400, "kinetic": 0}}"#, "friction.static"),
    ] {
        let e = ClothSpec::from_json(json).unwrap_err().to_string();
        assert!(e.contains(&format!("`{key}`")), "{json}: {e}");
    }
}

#[test]
fn unknown_keys_are_refused_with_their_path_and_the_valid_keys() {
    for (json, key, valid) in [
        (r#"{"gravty": [0, 0, -9.81]}"#, "gravty", "gravity"),
        (r#"{"friction": {"static": 0.5, "kinetik": 0.4}}"#, "friction.kinetik", "kinetic"),
        (r#"{"initial_transform": {"rotate": [90, 0, 0]}}"#, "initial_transform.rotate", "rotate_deg"),
    ] {
        let e = ClothSpec::from_json(json).unwrap_err().to_string();
        assert!(e.contains(&format!("`{key}`: unknown key (valid: ")) && e.contains(valid), "{json}: {e}");
    }
}

#[test]
fn a_state_beyond_the_f32_range_is_an_error_not_a_mesh() {
    let spec = ClothSpec { resolution: [4, 4], self_collision: false, ..ClothSpec::default() };
    let mut cloth = Cloth::new(&spec).unwrap();
    assert!(cloth.checked_frame(0.0).is_ok());
    // A uniform velocity far beyond anything physical: finite in f64, infinite as f32.
    cloth.velocities_mut().iter_mut().for_each(|v| *v = DVec3::new(0.0, 0.0, -1e300));
    let step = cloth.step(&[], 0.0, 1e-3);
    let frame = step.and_then(|()| cloth.checked_frame(1e-3 * 24.0));
    assert!(matches!(frame, Err(SimError::Diverged { .. })), "{:?}", frame.map(|f| f.positions[0]));
}
