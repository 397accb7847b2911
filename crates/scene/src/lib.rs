//! inlay's scene: the schema (JSON or TOML, a superset of the benchmark interchange schema),
//! validation with errors that name the file and the key, and the resolved [`Scene`] artifact
//! with its loaded assets ([`LoadedScene`]).
//!
//! # Conventions
//! World +Z up, metres; cameras are OpenCV pinholes (`camera_from_world`); object transforms
//! scale, then rotate (R = Rz·Ry·Rx), then translate; relative paths are relative to the scene
//! file; `max_depth` has Mitsuba's meaning. See `shared/docs/CONVENTIONS.md`.
#![deny(missing_docs)]

pub mod animation;
mod ctx;
mod error;
mod load;
mod loaded;
pub mod local;
mod objects;
pub mod schema;
pub mod sequence;
mod settings;
mod strict;

pub use animation::{AnimationError, AnimationKey, AnimationSpec, Interpolation, KeyedAnimation, Motion};
pub use error::SceneError;
pub use load::{load_scene, load_scene_frame, load_scene_str};
pub use loaded::{Deformation, EnvironmentSource, LoadedScene, WorldMesh, WorldSphere};
pub use local::{resolve_local_ground, AlbedoSource, GroundPolygon, LocalSpec, PolygonError};
pub use schema::{
    AdaptiveSpec, Appearance, CameraSpec, EnvironmentSpec, Filter, GroundSpec, LightSpec, LightsField,
    MaterialSpec, ObjectKind, ObjectSpec, RenderSpec, SceneFile, DEFAULT_NOISE,
};
pub use sequence::{FrameRange, Sequence, SequenceSpec};
pub use settings::{RenderOverrides, SettingOrigin, MAX_SPLIT};
