//! Light probes: the direction mappings of environment images (lat-long, angular map, mirror
//! ball, cube map), filtered resampling between them, and extraction of bright sources as
//! explicit lights.
//!
//! # Conventions
//! See `shared/docs/CONVENTIONS.md`. Lat-long follows it exactly (`inlay_core::latlong`). The
//! angular map and the mirror ball are images of the sphere of directions as seen by a camera
//! placed on **+X** looking back at the probe towards −X, image up = +Z: the image centre shows
//! +X (towards the camera), image right is +Y (a mirror image of the world, as in any photo of
//! a mirrored ball), the rim (angular map) or the rim of the ball shows −X. The cube map is a
//! horizontal strip of six square faces in the order +X, −X, +Y, −Y, +Z, −Z, each seen from
//! inside the cube (see [`mapping::CUBE_FACES`]). Pixel centres are at `(col + 0.5, row + 0.5)`
//! in continuous coordinates, row 0 at the top. Values are linear radiance.
#![deny(missing_docs)]

pub mod ball;
pub mod detect;
mod error;
pub mod lights;
pub mod mapping;
pub mod perspective;
pub mod resample;
pub mod twoview;

pub use ball::{unwrap_ball, BallCircle};
pub use detect::{detect_ball, Detection, MirrorStats};
pub use error::ProbeError;
pub use lights::{extract_lights, ExtractedLight, LightOptions};
pub use mapping::Mapping;
pub use resample::{convert, sample};
pub use twoview::{merge_two_views, TwoViewMerge};
