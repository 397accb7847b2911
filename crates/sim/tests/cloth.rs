//! Known-answer tests of the cloth simulator. All deterministic (seeded PCG32).

use inlay_core::glam::DVec3;
use inlay_core::rng::Pcg32;
use inlay_core::ObjectTransform;
use inlay_sim::{
    simulate, Cloth, ClothSpec, Collider, Friction, RigidMotion, RigidPose, SimError, TriangleMesh,
};

/// Steps `cloth` for `seconds` at `substeps` per 24 fps frame.
fn run(cloth: &mut Cloth, colliders: &[Collider], frames: usize, substeps: u32) {
    let dt = 1.0 / (24.0 * substeps as f64);
    for f in 0..frames {
        for s in 0..substeps {
            let t = f as f64 + s as f64 / substeps as f64;
            cloth.step(colliders, t, dt).expect("step");
        }
    }
}

/// The smallest distance between particles that are not grid neighbours (brute force).
fn min_non_neighbour_distance(x: &[DVec3], nx: usize) -> f64 {
    let mut best = f64::INFINITY;
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            let (di, dj) = ((i % nx).abs_diff(j % nx), (i / nx).abs_diff(j / nx));
            if di <= 1 && dj <= 1 {
                continue;
            }
            best = best.min((x[i] - x[j]).length());
        }
    }
    best
}

fn drape_spec() -> ClothSpec {
    ClothSpec {
        size: [1.0, 1.0],
        resolution: [24, 24],
        mass: 0.1,
        stretch_stiffness: 20.0,
        shear_stiffness: 4.0,
        bend_stiffness: 0.5,
        spring_damping: 0.002,
        air_damping: 1.0,
        friction: Friction { static_coefficient: 0.8, kinetic_coefficient: 0.6 },
        thickness: 0.01,
        initial_transform: ObjectTransform { translate: [0.0, 0.0, 0.8], ..Default::default() },
        ..ClothSpec::default()
    }
}

#[test]
fn cloth_dropped_on_a_sphere_comes_to_rest_draped_over_it() {
    let spec = drape_spec();
    let (centre, radius) = (DVec3::new(0.0, 0.0, 0.3), 0.3);
    let colliders = [Collider::sphere(centre, radius)];
    let mut cloth = Cloth::new(&spec).expect("spec");
    let substeps = 40;
    assert!(1.0 / (24.0 * substeps as f64) < cloth.stable_step());
    run(&mut cloth, &colliders, 96, substeps); // 4 s
    let x = cloth.positions();
    let min_clearance = x.iter().map(|p| (*p - centre).length() - radius).fold(f64::INFINITY, f64::min);
    let strain = cloth.max_strain();
    let ke_per_kg = cloth.kinetic_energy() / spec.mass;
    let (nx, ny) = cloth.resolution();
    let middle = x[(ny / 2) * nx + nx / 2];
    let corner_z = [0, nx - 1, (ny - 1) * nx, ny * nx - 1].map(|i| x[i].z);
    println!(
        "drape: min clearance {min_clearance:.5} m (thickness {}), max strain {strain:.4}, KE/M {ke_per_kg:.2e} J/kg, \
         middle z {:.4}, corners z {corner_z:.3?}",
        spec.thickness, middle.z
    );
    assert!(min_clearance > 0.5 * spec.thickness, "a vertex is inside the sphere's thickness shell");
    let self_gap = min_non_neighbour_distance(x, nx);
    println!("drape: closest non-neighbouring particles {self_gap:.5} m");
    assert!(self_gap > 0.5 * spec.thickness, "cloth passes through itself: {self_gap}");
    assert!(strain < 0.10 + 0.005, "strain {strain} beyond Provot's 10 % limit");
    assert!(ke_per_kg < 1e-4, "still moving: KE/M {ke_per_kg}");
    // Draped: the middle rests on top of the sphere, the corners hang well below it.
    assert!((middle.z - (centre.z + radius + spec.thickness)).abs() < 0.01, "middle at {}", middle.z);
    assert!(corner_z.iter().all(|&z| z < centre.z), "corners {corner_z:?} not hanging");
}

#[test]
fn energy_stays_bounded_without_damping_or_collisions() {
    let spec = ClothSpec {
        resolution: [16, 16],
        spring_damping: 0.0,
        air_damping: 0.0,
        strain_limit: None,
        self_collision: false,
        gravity: [0.0; 3],
        ..drape_spec()
    };
    let mut cloth = Cloth::new(&spec).expect("spec");
    let mut rng = Pcg32::new(17, 3);
    for v in cloth.velocities_mut() {
        *v = DVec3::new(rng.next_gaussian(), rng.next_gaussian(), rng.next_gaussian()) * 0.05;
    }
    // A quarter of the stability bound: the highest modes then have ω·dt ≤ 0.5.
    let dt = 0.25 * cloth.stable_step();
    let e0 = cloth.kinetic_energy() + cloth.potential_energy();
    let steps = 40_000;
    let quarter = steps / 4;
    let mut first = (e0, e0);
    let mut last = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..steps {
        cloth.step(&[], k as f64 * dt * 24.0, dt).expect("step");
        let e = cloth.kinetic_energy() + cloth.potential_energy();
        if k < quarter {
            first = (first.0.min(e), first.1.max(e));
        }
        if k >= steps - quarter {
            last = (last.0.min(e), last.1.max(e));
        }
    }
    println!(
        "energy: E0 {e0:.4e} J; first quarter [{:.4e}, {:.4e}], last quarter [{:.4e}, {:.4e}] \
         over {steps} steps of {dt:.2e} s",
        first.0, first.1, last.0, last.1
    );
    // Bounded: within ±10 % of E0 throughout, and no growth from the first to the last quarter.
    assert!(last.1 < 1.10 * e0 && last.0 > 0.90 * e0, "energy left ±10 %: {last:?} vs {e0}");
    assert!(first.1 < 1.10 * e0 && first.0 > 0.90 * e0, "energy left ±10 %: {first:?} vs {e0}");
    assert!(last.1 < first.1 * 1.02, "energy grows: {first:?} -> {last:?}");
}

#[test]
fn momentum_is_conserved_without_external_forces() {
    let spec = ClothSpec { resolution: [16, 16], air_damping: 0.0, gravity: [0.0; 3], ..drape_spec() };
    let mut cloth = Cloth::new(&spec).expect("spec");
    let mut rng = Pcg32::new(5, 8);
    for v in cloth.velocities_mut() {
        *v = DVec3::new(rng.next_gaussian(), rng.next_gaussian(), rng.next_gaussian()) * 0.5;
    }
    let p0 = cloth.momentum();
    run(&mut cloth, &[], 24, 40);
    let p1 = cloth.momentum();
    let scale = spec.mass * 0.5;
    println!("momentum: {p0:?} -> {p1:?} (|Δp| {:.2e} kg·m/s)", (p1 - p0).length());
    assert!((p1 - p0).length() < 1e-9 * scale.max(1.0), "momentum changed by {}", (p1 - p0).length());
}

/// A small cloth resting on a plane tilted by `slope_deg`; returns the downhill distance its
/// centroid travels in one second.
fn slide(slope_deg: f64, mu: f64) -> f64 {
    let theta = slope_deg.to_radians();
    // Rx(θ) turns the cloth's +Z into the plane normal (0, −sin θ, cos θ).
    let normal = DVec3::new(0.0, -theta.sin(), theta.cos());
    let spec = ClothSpec {
        size: [0.2, 0.2],
        resolution: [8, 8],
        mass: 0.02,
        air_damping: 0.0,
        friction: Friction { static_coefficient: mu, kinetic_coefficient: mu },
        thickness: 0.005,
        self_collision: false,
        initial_transform: ObjectTransform {
            translate: (normal * 0.005).to_array(),
            rotate_deg: [slope_deg, 0.0, 0.0],
            ..Default::default()
        },
        ..ClothSpec::default()
    };
    let plane = Collider::plane(DVec3::ZERO, normal);
    let mut cloth = Cloth::new(&spec).expect("spec");
    let start: DVec3 = cloth.positions().iter().copied().sum::<DVec3>() / cloth.positions().len() as f64;
    run(&mut cloth, &[plane], 24, 20);
    let end: DVec3 = cloth.positions().iter().copied().sum::<DVec3>() / cloth.positions().len() as f64;
    let g = DVec3::new(0.0, 0.0, -9.81);
    let downhill = (g - normal * g.dot(normal)).normalize();
    (end - start).dot(downhill)
}

#[test]
fn friction_holds_below_the_friction_angle_and_slides_above() {
    let mu: f64 = 0.5; // friction angle atan(0.5) = 26.57°
    for slope in [10.0, 20.0, 25.0] {
        let d = slide(slope, mu);
        println!("slope {slope}°: moved {d:.2e} m");
        assert!(d.abs() < 1e-3, "slid {d} m at {slope}° below the friction angle");
    }
    for slope in [30.0, 40.0] {
        let d = slide(slope, mu);
        let theta = f64::to_radians(slope);
        let analytic = 0.5 * 9.81 * (theta.sin() - mu * theta.cos()); // ½ a t², t = 1 s
        println!("slope {slope}°: moved {d:.4} m, Coulomb ½at² {analytic:.4} m");
        assert!((d - analytic).abs() < 0.05 * analytic, "slid {d} m at {slope}°, expected {analytic}");
    }
}

#[test]
fn cloth_stays_outside_a_box_mesh() {
    let spec = ClothSpec {
        resolution: [20, 20],
        initial_transform: ObjectTransform { translate: [0.0, 0.0, 0.6], ..Default::default() },
        ..drape_spec()
    };
    let boxed = TriangleMesh::cuboid(DVec3::new(-0.2, -0.2, 0.0), DVec3::new(0.2, 0.2, 0.4)).expect("box");
    let probe = boxed.clone();
    let colliders = [Collider::mesh(boxed), Collider::plane(DVec3::ZERO, DVec3::Z)];
    let mut cloth = Cloth::new(&spec).expect("spec");
    run(&mut cloth, &colliders, 48, 40);
    let min = cloth
        .positions()
        .iter()
        .filter_map(|p| probe.closest(*p, 1.0).map(|c| c.distance))
        .fold(f64::INFINITY, f64::min);
    println!("box: min signed distance {min:.5} m");
    assert!(min > 0.5 * spec.thickness);
}

#[test]
fn a_moving_plane_carries_the_cloth_by_friction() {
    // A horizontal plane moving +X at 0.5 m/s (poses per frame): static friction drags the
    // resting cloth along.
    let speed = 0.5;
    let poses = (0..=48)
        .map(|f| RigidPose {
            translation: DVec3::new(speed * f as f64 / 24.0, 0.0, 0.0),
            ..Default::default()
        })
        .collect();
    let plane = Collider::plane(DVec3::ZERO, DVec3::Z).with_motion(RigidMotion { poses });
    let spec = ClothSpec {
        size: [0.2, 0.2],
        resolution: [8, 8],
        mass: 0.02,
        friction: Friction { static_coefficient: 0.8, kinetic_coefficient: 0.8 },
        air_damping: 0.0,
        thickness: 0.005,
        initial_transform: ObjectTransform { translate: [0.0, 0.0, 0.005], ..Default::default() },
        ..ClothSpec::default()
    };
    let mut cloth = Cloth::new(&spec).expect("spec");
    run(&mut cloth, &[plane], 24, 20);
    let mean_vx = cloth.velocities().iter().map(|v| v.x).sum::<f64>() / cloth.velocities().len() as f64;
    println!("moving plane: cloth vx {mean_vx:.4} m/s (plane {speed})");
    assert!((mean_vx - speed).abs() < 0.02);
}

#[test]
fn simulate_returns_frames_and_typed_errors() {
    let spec = ClothSpec { resolution: [8, 8], ..drape_spec() };
    let frames = simulate(&spec, &[Collider::sphere(DVec3::new(0.0, 0.0, 0.3), 0.3)], 5, 40).expect("sim");
    assert_eq!(frames.len(), 5);
    assert_eq!(frames[0].positions.len(), 64);
    assert_eq!(frames[0].indices.len(), 2 * 7 * 7);
    assert!(frames[4].positions[0][2] < frames[0].positions[0][2]); // falling
    assert!(matches!(simulate(&spec, &[], 2, 1), Err(SimError::StepTooLarge { .. })));
    let bad = ClothSpec { pinned: vec![64], ..spec.clone() };
    assert!(
        matches!(simulate(&bad, &[], 2, 40), Err(SimError::InvalidSpec { ref key, .. }) if key == "pinned")
    );
    let bad_sphere = Collider::sphere(DVec3::ZERO, -1.0);
    assert!(matches!(simulate(&spec, &[bad_sphere], 2, 40), Err(SimError::InvalidCollider { index: 0, .. })));
    // The spec round-trips through JSON, and defaults fill omitted keys.
    let json = serde_json::to_string(&spec).expect("json");
    let back: ClothSpec = serde_json::from_str(&json).expect("parse");
    assert_eq!(back, spec);
    let minimal: ClothSpec = serde_json::from_str(
        r#"{"size": [1, 1], "resolution": [4, 4], "mass": 0.1, "stretch_stiffness": 10,
            "shear_stiffness": 2, "bend_stiffness": 0.1, "thickness": 0.01, "pinned": [0, 3]}"#,
    )
    .expect("minimal");
    assert_eq!(minimal.strain_limit, Some(0.1));
}

#[test]
fn pinned_corners_stay_put_and_the_cloth_hangs() {
    let spec = ClothSpec { resolution: [12, 12], pinned: vec![132, 143], ..drape_spec() };
    let start = Cloth::new(&spec).expect("spec").positions().to_vec();
    let frames = simulate(&spec, &[], 48, 40).expect("sim");
    let last = frames.last().expect("frames");
    for &p in &spec.pinned {
        let s = start[p as usize].as_vec3().to_array();
        assert_eq!(last.positions[p as usize], s);
    }
    // The free edge swung down below the pins.
    assert!(last.positions[0][2] < 0.8 - 0.5);
}

/// A vertical cloth standing on its lower edge collapses onto the ground and piles up in
/// folds. Returns the closest approach of non-neighbouring particles over 2 s and the final
/// pile height.
fn fold(self_collision: bool) -> (f64, f64) {
    let spec = ClothSpec {
        size: [0.5, 0.5],
        resolution: [16, 16],
        mass: 0.05,
        thickness: 0.01,
        air_damping: 0.5,
        self_collision,
        initial_transform: ObjectTransform {
            translate: [0.0, 0.0, 0.27],
            rotate_deg: [80.0, 0.0, 0.0],
            ..Default::default()
        },
        ..drape_spec()
    };
    let colliders = [Collider::plane(DVec3::ZERO, DVec3::Z)];
    let mut cloth = Cloth::new(&spec).expect("spec");
    let mut worst = f64::INFINITY;
    for f in 0..48 {
        run_from(&mut cloth, &colliders, f, 1, 40);
        worst = worst.min(min_non_neighbour_distance(cloth.positions(), 16));
    }
    let top = cloth.positions().iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    (worst, top)
}

#[test]
fn a_cloth_folding_onto_itself_does_not_pass_through_itself() {
    let thickness = 0.01;
    let (worst, top) = fold(true);
    let (worst_off, _) = fold(false);
    println!(
        "fold: closest non-neighbouring particles over 2 s {worst:.5} m with self-collision, {worst_off:.5} m \
         without (thickness {thickness}); pile height {top:.3} m"
    );
    assert!(top < 0.1, "did not collapse: top at {top}");
    assert!(worst > 0.5 * thickness, "layers interpenetrate: {worst}");
    // The case needs the repulsion: without it the layers meet.
    assert!(worst_off < 0.5 * thickness);
}

/// Steps `frames` frames starting at frame `first`.
fn run_from(cloth: &mut Cloth, colliders: &[Collider], first: usize, frames: usize, substeps: u32) {
    let dt = 1.0 / (24.0 * substeps as f64);
    for f in first..first + frames {
        for s in 0..substeps {
            cloth.step(colliders, f as f64 + s as f64 / substeps as f64, dt).expect("step");
        }
    }
}
