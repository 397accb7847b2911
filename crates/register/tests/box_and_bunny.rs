//! Registration against known truth: the box and the bunny scanned from two viewpoints at 20
//! random yaws, clean, with 2 mm noise and 30 % outliers, and resting on the ground.

mod common;

use common::*;
use glam::{DMat3, DVec3};
use inlay_register::RegisterSettings;

const TWO_VIEWS: &[f64] = &[-60.0, 20.0];

fn settings() -> RegisterSettings {
    RegisterSettings { model_samples: 20_000, icp_points: 15_000, ..Default::default() }
}

#[test]
fn box_global_clean() {
    let m = test_box();
    let sc = Scan { noise_m: 0.0, outliers: 0.0, table: false, views: TWO_VIEWS, width: 320 };
    let t = trials(
        &m,
        &box_symmetries(),
        &sc,
        &settings(),
        1,
        |r| random_truth(r, 20.0, DVec3::new(0.1, -0.2, 0.05)),
        false,
    );
    t.report("box, FPFH + RANSAC, clean");
    assert!(t.good(0.5, 2.0) >= 19);
}

#[test]
fn box_global_noise_and_outliers() {
    let m = test_box();
    let sc = Scan { noise_m: 0.002, outliers: 0.3, table: false, views: TWO_VIEWS, width: 320 };
    let t = trials(
        &m,
        &box_symmetries(),
        &sc,
        &settings(),
        2,
        |r| random_truth(r, 20.0, DVec3::new(0.1, -0.2, 0.05)),
        false,
    );
    t.report("box, FPFH + RANSAC, 2 mm noise + 30 % outliers");
    assert!(t.good(0.5, 2.0) >= 19);
}

#[test]
fn box_resting_on_table() {
    let m = test_box();
    let sc = Scan { noise_m: 0.002, outliers: 0.3, table: true, views: TWO_VIEWS, width: 320 };
    let s = RegisterSettings { resting: true, ..settings() };
    let t = trials(
        &m,
        &box_symmetries(),
        &sc,
        &s,
        3,
        |r| {
            let yaw = r.f64() * std::f64::consts::TAU;
            Pose::new(DMat3::from_rotation_z(yaw), DVec3::new(0.2 * r.f64(), 0.2 * r.f64(), 0.03))
        },
        true,
    );
    t.report("box, --resting on a table, 2 mm noise + 30 % outliers");
    assert!(t.good(0.5, 2.0) >= 19);
}

use inlay_register::Pose;

#[test]
fn bunny_global_clean_and_noisy() {
    let Some(m) = bunny("bun_zipper_res2.ply") else { return };
    let c = {
        let (lo, hi) = m.bounds();
        (lo + hi) * 0.5
    };
    let m = m.transformed(&Pose::new(DMat3::IDENTITY, -c));
    let id = [DMat3::IDENTITY];
    let sc = Scan { noise_m: 0.0, outliers: 0.0, table: false, views: TWO_VIEWS, width: 320 };
    let t =
        trials(&m, &id, &sc, &settings(), 4, |r| random_truth(r, 20.0, DVec3::new(-0.1, 0.1, 0.08)), false);
    t.report("bunny, FPFH + RANSAC, clean");
    assert!(t.good(0.5, 2.0) >= 19);
    let sc = Scan { noise_m: 0.002, outliers: 0.3, ..sc };
    let t =
        trials(&m, &id, &sc, &settings(), 5, |r| random_truth(r, 20.0, DVec3::new(-0.1, 0.1, 0.08)), false);
    t.report("bunny, FPFH + RANSAC, 2 mm noise + 30 % outliers");
    assert!(t.good(0.5, 2.0) >= 19);
}

#[test]
fn bunny_resting_on_table() {
    let Some(m) = bunny("bun_zipper_res2.ply") else { return };
    let zmin = m.bounds().0.z;
    let sc = Scan { noise_m: 0.002, outliers: 0.3, table: true, views: TWO_VIEWS, width: 320 };
    let s = RegisterSettings { resting: true, ..settings() };
    let t = trials(
        &m,
        &[DMat3::IDENTITY],
        &sc,
        &s,
        6,
        |r| {
            let yaw = r.f64() * std::f64::consts::TAU;
            Pose::new(DMat3::from_rotation_z(yaw), DVec3::new(0.2 * r.f64(), 0.2 * r.f64(), -zmin))
        },
        true,
    );
    t.report("bunny, --resting on a table, 2 mm noise + 30 % outliers");
    assert!(t.good(0.5, 2.0) >= 19);
}
