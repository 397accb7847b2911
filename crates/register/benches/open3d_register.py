#!/usr/bin/env python3
"""Open3D's global registration (FPFH + RANSAC) followed by point-to-plane ICP on the same
points as inlay's bench (`cargo run --release -p inlay-register --example bench_register`,
which writes target/bench_register/points.ply and truth.json), for comparison of accuracy and
time.

Usage (the venv of ../shared/peers, `bash ../shared/peers/setup.sh`):
    ../shared/peers/.venv/bin/python crates/register/benches/open3d_register.py [DIR]

The voxel size, feature radii and RANSAC settings follow Open3D's global-registration tutorial,
scaled like inlay's (voxel = model size / 25, features 5 voxels, inliers 1.5 voxels).
"""
import json
import sys
import time

import numpy as np
import open3d as o3d

d = sys.argv[1] if len(sys.argv) > 1 else "target/bench_register"
truth = json.load(open(f"{d}/truth.json"))
T_true = np.array(truth["world_from_model"])
mesh = o3d.io.read_triangle_mesh(truth["model"])
scene = o3d.io.read_point_cloud(f"{d}/points.ply")
print(f"model {len(mesh.triangles)} triangles, {len(scene.points)} points, threads: open3d default")

t0 = time.perf_counter()
model = mesh.sample_points_uniformly(number_of_points=40000, use_triangle_normal=True)
size = np.linalg.norm(np.asarray(mesh.get_max_bound()) - np.asarray(mesh.get_min_bound()))
voxel = size / 25.0


def prep(pcd):
    down = pcd.voxel_down_sample(voxel)
    if not down.has_normals():
        down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * voxel, max_nn=30))
    feat = o3d.pipelines.registration.compute_fpfh_feature(
        down, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * voxel, max_nn=100))
    return down, feat


src, fs = prep(model)
dst, fd = prep(scene)
dist = 1.5 * voxel
ransac = o3d.pipelines.registration.registration_ransac_based_on_feature_matching(
    src, dst, fs, fd, True, dist,
    o3d.pipelines.registration.TransformationEstimationPointToPoint(False), 3,
    [o3d.pipelines.registration.CorrespondenceCheckerBasedOnEdgeLength(0.9),
     o3d.pipelines.registration.CorrespondenceCheckerBasedOnDistance(dist)],
    o3d.pipelines.registration.RANSACConvergenceCriteria(100000, 0.999))
t1 = time.perf_counter()
# Point-to-plane ICP, model samples (with normals) as the target, as inlay matches points to
# the model's tangent planes; a robust (Tukey) kernel for the outliers.
loss = o3d.pipelines.registration.TukeyLoss(k=3 * 0.002)
icp = o3d.pipelines.registration.registration_icp(
    scene, model, 3 * voxel / 2, np.linalg.inv(ransac.transformation),
    o3d.pipelines.registration.TransformationEstimationPointToPlane(loss),
    o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=60))
t2 = time.perf_counter()
T = np.linalg.inv(icp.transformation)

dR = T_true[:3, :3].T @ T[:3, :3]
deg = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
mm = 1000 * np.linalg.norm(T_true[:3, 3] - T[:3, 3])
print(f"open3d: error {deg:.4f} deg {mm:.3f} mm; fitness {icp.fitness:.3f} rmse {1000 * icp.inlier_rmse:.3f} mm")
print(f"time: total {t2 - t0:.3f} s (sampling + features + RANSAC {t1 - t0:.3f} s, ICP {t2 - t1:.3f} s)")
