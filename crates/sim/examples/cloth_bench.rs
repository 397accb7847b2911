//! Cloth benchmark of issue 6's "must reach": 64 × 64 particles, 1000 steps with collisions
//! against a sphere, a ground plane and a box mesh. Prints the wall time; with an argument,
//! writes the last frame as OBJ there.
//!
//! `cargo run --release -p inlay-sim --example cloth_bench [-- out.obj]`

use std::time::Instant;

use inlay_core::glam::DVec3;
use inlay_core::ObjectTransform;
use inlay_sim::{simulate, ClothSpec, Collider, TriangleMesh};

/// Issue 6's must-reach time for this case on 2 cores.
const BUDGET_SECONDS: f64 = 5.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = ClothSpec {
        size: [1.0, 1.0],
        resolution: [64, 64],
        mass: 0.2,
        stretch_stiffness: 20.0,
        shear_stiffness: 4.0,
        bend_stiffness: 0.5,
        spring_damping: 0.0005,
        air_damping: 0.2,
        thickness: 0.008,
        initial_transform: ObjectTransform { translate: [0.0, 0.0, 0.45], ..Default::default() },
        ..ClothSpec::default()
    };
    let boxed = TriangleMesh::cuboid(DVec3::new(0.05, -0.2, 0.0), DVec3::new(0.45, 0.2, 0.3)).ok_or("box")?;
    let colliders = [
        Collider::plane(DVec3::ZERO, DVec3::Z),
        Collider::sphere(DVec3::new(-0.25, 0.0, 0.2), 0.2),
        Collider::mesh(boxed),
    ];
    let substeps = 50;
    let frames = 21; // frame 0 is the initial state: 20 × 50 = 1000 steps
    let start = Instant::now();
    let out = simulate(&spec, &colliders, frames, substeps)?;
    let seconds = start.elapsed().as_secs_f64();
    let steps = (frames - 1) * substeps as usize;
    println!(
        "cloth_bench: {}x{} particles, {steps} steps (dt {:.3e} s), sphere + plane + box mesh: {seconds:.3} s \
         ({:.3} ms/step)",
        spec.resolution[0],
        spec.resolution[1],
        1.0 / (spec.frame_rate * substeps as f64),
        1e3 * seconds / steps as f64
    );
    let last = out.last().ok_or("no frames")?;
    let min_z = last.positions.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min);
    println!("last frame: min z {min_z:.4} m");
    // Like OpenCV's perf tests, the benchmark also checks its result and its budget.
    if min_z < 0.5 * spec.thickness as f32 {
        return Err(format!("cloth went through the ground (min z {min_z})").into());
    }
    if seconds > BUDGET_SECONDS {
        return Err(format!("{seconds:.2} s is over the {BUDGET_SECONDS} s budget of issue 6").into());
    }
    if let Some(path) = std::env::args().nth(1) {
        inlay_io::mesh_write::write_obj(std::path::Path::new(&path), &last.to_mesh_data())?;
        println!("wrote {path}");
    }
    Ok(())
}
