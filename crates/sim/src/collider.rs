//! Colliders: spheres, planes and triangle meshes, each optionally moving rigidly with a
//! `world_from_local` pose given per frame (real-object proxies are static, synthetic objects
//! may move).

use glam::{DQuat, DVec3};
use serde::{Deserialize, Serialize};

use crate::mesh::TriangleMesh;
use crate::spec::{Friction, SimError};

/// A rigid `world_from_local` pose: `x_world = rotation · x_local + translation`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigidPose {
    /// Unit quaternion.
    pub rotation: DQuat,
    /// Metres.
    pub translation: DVec3,
}

impl Default for RigidPose {
    fn default() -> Self {
        Self { rotation: DQuat::IDENTITY, translation: DVec3::ZERO }
    }
}

impl RigidPose {
    /// Maps a local point to the world.
    pub fn world_from_local(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// Maps a world point to the local frame.
    pub fn local_from_world(&self, p: DVec3) -> DVec3 {
        self.rotation.inverse() * (p - self.translation)
    }
}

/// Poses at frames 0, 1, 2, …: linear translation and slerped rotation in between, held
/// constant beyond the last frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RigidMotion {
    /// `world_from_local` at each integer frame.
    pub poses: Vec<RigidPose>,
}

impl RigidMotion {
    /// The pose at time `t` (frames).
    pub fn at(&self, t: f64) -> RigidPose {
        let Some(last) = self.poses.len().checked_sub(1) else { return RigidPose::default() };
        if !(t > 0.0) {
            return self.poses[0];
        }
        let i = (t.floor() as usize).min(last);
        if i == last {
            return self.poses[last];
        }
        let s = t - i as f64;
        let (a, b) = (self.poses[i], self.poses[i + 1]);
        RigidPose {
            rotation: a.rotation.slerp(b.rotation, s),
            translation: a.translation.lerp(b.translation, s),
        }
    }
}

/// The shape of a collider, in its local frame.
#[derive(Clone, Debug)]
pub enum ColliderShape {
    /// A solid sphere.
    Sphere {
        /// Centre, metres.
        center: DVec3,
        /// Radius, metres.
        radius: f64,
    },
    /// A half-space bounded by a plane; `normal` points to the free side.
    Plane {
        /// A point on the plane.
        point: DVec3,
        /// Unit normal towards the free side.
        normal: DVec3,
    },
    /// A closed triangle mesh (the solid inside it collides).
    Mesh(TriangleMesh),
}

/// A collider: a shape, its optional per-frame rigid motion and an optional friction that
/// overrides the cloth's.
#[derive(Clone, Debug)]
pub struct Collider {
    /// The shape in local coordinates.
    pub shape: ColliderShape,
    /// `world_from_local` per frame; `None` = static, local = world.
    pub motion: Option<RigidMotion>,
    /// Friction against this collider; `None` uses the cloth's.
    pub friction: Option<Friction>,
}

/// A contact found by a collider query, in world coordinates.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Contact {
    /// Signed distance of the query point to the surface (positive outside).
    pub distance: f64,
    /// Unit outward normal.
    pub normal: DVec3,
    /// Velocity of the collider's material point at the query position.
    pub velocity: DVec3,
}

impl Collider {
    /// A static sphere.
    pub fn sphere(center: DVec3, radius: f64) -> Self {
        Self { shape: ColliderShape::Sphere { center, radius }, motion: None, friction: None }
    }

    /// A static plane (normal is normalised).
    pub fn plane(point: DVec3, normal: DVec3) -> Self {
        Self {
            shape: ColliderShape::Plane { point, normal: normal.normalize_or(DVec3::Z) },
            motion: None,
            friction: None,
        }
    }

    /// A static mesh.
    pub fn mesh(mesh: TriangleMesh) -> Self {
        Self { shape: ColliderShape::Mesh(mesh), motion: None, friction: None }
    }

    /// With a per-frame motion.
    pub fn with_motion(mut self, motion: RigidMotion) -> Self {
        self.motion = Some(motion);
        self
    }

    /// With its own friction.
    pub fn with_friction(mut self, friction: Friction) -> Self {
        self.friction = Some(friction);
        self
    }

    pub(crate) fn validate(&self, index: usize) -> Result<(), SimError> {
        let bad = |reason: &str| Err(SimError::InvalidCollider { index, reason: reason.into() });
        match &self.shape {
            ColliderShape::Sphere { center, radius } => {
                if !center.is_finite() || !radius.is_finite() || *radius <= 0.0 {
                    return bad("sphere needs a finite centre and a positive radius");
                }
            }
            ColliderShape::Plane { point, normal } => {
                if !point.is_finite() || !normal.is_finite() || (normal.length() - 1.0).abs() > 1e-6 {
                    return bad("plane needs a finite point and a unit normal");
                }
            }
            ColliderShape::Mesh(_) => {}
        }
        if let Some(m) = &self.motion {
            if m.poses.iter().any(|p| !p.translation.is_finite() || !p.rotation.is_finite()) {
                return bad("motion poses must be finite");
            }
            if m.poses.iter().any(|p| (p.rotation.length() - 1.0).abs() > 1e-6) {
                return bad("motion rotations must be unit quaternions");
            }
        }
        Ok(())
    }

    /// The contact at world point `p` at time `t` (frames) if the surface is closer than
    /// `range`; `dt_frames` is used for the collider's velocity, `frame_seconds` converts it
    /// to m/s.
    pub(crate) fn query(
        &self,
        p: DVec3,
        t: f64,
        dt_frames: f64,
        frame_seconds: f64,
        range: f64,
    ) -> Option<Contact> {
        let pose = self.motion.as_ref().map(|m| m.at(t));
        let local = pose.map_or(p, |q| q.local_from_world(p));
        let (distance, normal_local) = match &self.shape {
            ColliderShape::Sphere { center, radius } => {
                let d = local - *center;
                let len = d.length();
                let n = if len > 1e-12 { d / len } else { DVec3::Z };
                (len - radius, n)
            }
            ColliderShape::Plane { point, normal } => ((local - *point).dot(*normal), *normal),
            ColliderShape::Mesh(mesh) => {
                let c = mesh.closest(local, range)?;
                (c.distance, c.normal)
            }
        };
        if distance >= range {
            return None;
        }
        let (normal, velocity) = match (pose, &self.motion) {
            (Some(q), Some(m)) => {
                // The material point under `p` now, and where the motion carries it next.
                let next = m.at(t + dt_frames).world_from_local(local);
                let v = (next - p) / (dt_frames * frame_seconds);
                (q.rotation * normal_local, v)
            }
            _ => (normal_local, DVec3::ZERO),
        };
        Some(Contact { distance, normal, velocity })
    }
}
