//! Visual hulls (Laurentini 1994) from silhouettes in N calibrated views: the largest shape
//! consistent with every view's silhouette, used as a proxy for a real object with no model.
//!
//! Steps: silhouettes ([`mask`]: given, or from the difference with a clean plate), their
//! signed distance transforms ([`distance`], Felzenszwalb & Huttenlocher 2012), the starting
//! box ([`bounds`]: the intersection of the silhouettes' bounding cones with Z ≥ 0, or given),
//! octree carving ([`carve`]: a cell is out when its projected footprint lies entirely outside a
//! silhouette in any view), marching cubes on the finest boundary cells ([`march`], Lorensen &
//! Cline 1987) with the vertices placed on the zero of the per-view signed distance, and the
//! hull's reprojection against the masks ([`report`]).
//!
//! # Conventions
//! World +Z up, metres; OpenCV cameras (`X_cam = R·X_world + t`, pixel centres at integers):
//! `shared/docs/CONVENTIONS.md`. A point projecting outside a view's image, or behind its
//! camera, is outside that view's silhouette (the object must be wholly in every view).
#![deny(missing_docs)]

pub mod bounds;
pub mod carve;
pub mod distance;
mod error;
pub mod march;
pub mod mask;
pub mod mesh;
pub mod report;

pub use bounds::Aabb;
pub use carve::{visual_hull, Hull, HullParams, View};
pub use error::HullError;
pub use mask::{CleanPlateParams, Mask};
pub use mesh::HullMesh;
pub use report::{reproject, ViewReprojection};
