//! Time of the visual hull of a sphere seen by 8 cameras (640×480 masks) at resolutions 128
//! and 256: `cargo bench -p inlay-hull --bench hull_timing`. Prints the load average, since the
//! machine may be shared.

use std::time::Instant;

use inlay_core::glam::{DVec2, DVec3};
use inlay_core::PinholeCamera;
use inlay_hull::{visual_hull, HullParams, Mask, View};

fn main() {
    let (c, r) = (DVec3::new(0.0, 0.0, 0.35), 0.3);
    let views: Vec<View> = (0..8)
        .map(|k| {
            let a = k as f64 * std::f64::consts::FRAC_PI_4 + 0.2;
            let z = if k % 2 == 0 { 0.8 } else { 1.7 };
            let eye = DVec3::new(2.4 * a.cos(), 2.4 * a.sin(), z);
            let cam = PinholeCamera::look_at(640, 480, 800.0, eye, c, DVec3::Z);
            let o = cam.center_world();
            let inside = (0..640 * 480)
                .map(|i| {
                    let d = cam.ray_direction_world(DVec2::new((i % 640) as f64, (i / 640) as f64));
                    let t = (c - o).dot(d);
                    t > 0.0 && (o + d * t).distance(c) <= r
                })
                .collect();
            View { name: format!("view{k}"), camera: cam, mask: Mask { width: 640, height: 480, inside } }
        })
        .collect();
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("threads {}  load average {}", rayon::current_num_threads(), load.trim());
    for res in [128, 256] {
        let mut best = f64::INFINITY;
        let mut tris = 0;
        for _ in 0..3 {
            let t = Instant::now();
            let hull = visual_hull(&views, &HullParams { resolution: res, bounds: None }).unwrap();
            best = best.min(t.elapsed().as_secs_f64());
            tris = hull.mesh.triangles.len();
        }
        println!("resolution {res}: {best:.3} s (best of 3), {tris} triangles");
    }
}
