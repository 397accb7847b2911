//! inlay's physically based path tracer: a SAH BVH over triangles plus analytic spheres and
//! the ground, one file per material under `bsdf/`, a lat-long environment light with
//! importance sampling and MIS, area and distant lights, Owen-scrambled Sobol sampling, and
//! the passes compositing needs.
//!
//! The per-sample kernel ([`RenderScene`]'s path tracing of one camera ray with one
//! [`sampler::PathSampler`]) is plain data in, radiance out, called through one tile loop
//! ([`render()`]): the seam for another backend.
//!
//! # Conventions
//! Ideal pinhole cameras with OpenCV's `K`, `camera_from_world`; lat-long maps as Blender's
//! Environment Texture; `max_depth` as Mitsuba's; linear Rec. 709 radiance. See
//! `shared/docs/CONVENTIONS.md`.
#![deny(missing_docs)]

mod adaptive;
pub mod bsdf;
mod build;
pub mod bvh;
pub mod checkpoint;
pub mod envlight;
pub mod geometry;
mod integrator;
pub mod lights;
pub mod math;
mod mem;
mod motion;
pub mod passes;
mod pixels;
pub mod plate;
mod prim;
mod render;
pub mod reuse;
pub mod sampler;
pub mod sampling;
pub mod split;

pub use adaptive::{
    dark_luminance, render_adaptive, render_differential_adaptive, AdaptiveOptions, MIN_OBJECT_SPP,
};
pub use checkpoint::{Checkpoint, PixelState, UnitData, WorkUnit};
pub use geometry::{DifferentialScene, RenderScene, Visibility};
pub use integrator::FirstHit;
pub use passes::{PassKind, Passes, PASS_NAMES};
pub use plate::{PlateError, PlateLookup};
pub use render::{render, render_differential, Region, RenderError, RenderOptions, TILE};

/// The largest f32 below 1.
pub const ONE_MINUS_EPSILON: f32 = inlay_core::sobol::ONE_MINUS_EPSILON;
