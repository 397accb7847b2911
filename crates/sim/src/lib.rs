//! Mass–spring cloth (Provot 1995) for animated inserts: a rectangular grid of particles
//! joined by structural, shear and bend springs, Provot's strain limit, a symplectic Euler
//! integrator at a fixed step, gravity, collisions and resting contact with Coulomb friction
//! (Bridson, Fedkiw, Anderson 2002) against spheres, planes and triangle meshes that may move
//! rigidly per frame, and particle–particle repulsion against self-interpenetration.
//!
//! The pipeline: a serde [`ClothSpec`] and a list of [`Collider`]s → [`simulate`] →
//! one [`ClothFrame`] (positions, normals, indices, UVs) per frame, which
//! [`ClothFrame::to_mesh_data`] turns into an [`inlay_io::MeshData`] for the renderer or for
//! `inlay_io::mesh_write::write_obj`.
//!
//! # Limits
//! * Explicit integration: the step must stay below the springs' stability bound
//!   ([`Cloth::stable_step`]; [`simulate`] checks it and names the fewest substeps).
//! * Collisions are discrete (tested at the predicted end of each step): a particle that
//!   travels more than the thickness plus the query margin into a thin object in one step can
//!   tunnel; mesh colliders only see triangles within that range, so a particle that starts
//!   deep inside a mesh is not pushed out.
//! * Self-collision is particle–particle repulsion (not edge–edge or point–triangle), which
//!   holds layers apart when the thickness is a fair fraction of the particle spacing (the
//!   demo cases use thickness ≈ spacing / 3).
//!
//! # Conventions
//! Everything follows `shared/docs/CONVENTIONS.md`: right-handed world, **+Z up**, metres,
//! kilograms, seconds; gravity defaults to `(0, 0, −9.81)` m/s². Time is measured in frames
//! (`frame_rate` per second); frame f is exposed over [f, f + shutter), and [`ClothFrame`] f
//! is the state at the *start* of that interval (time f), so a renderer sampling the shutter
//! interpolates between frames f and f + 1. Collider motions are `world_from_local` rigid
//! transforms given per frame. Camera data (`camera_from_world`) is not used here.
#![deny(missing_docs)]

pub mod cloth;
pub mod collider;
pub mod frame;
pub mod hash;
pub mod mesh;
pub mod spec;

pub use cloth::{simulate, Cloth};
pub use collider::{Collider, ColliderShape, RigidMotion, RigidPose};
pub use frame::ClothFrame;
pub use mesh::TriangleMesh;
pub use spec::{ClothSpec, Friction, SimError};
