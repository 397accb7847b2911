//! File formats for inlay: images (PNG, JPEG, TIFF, OpenEXR, Radiance HDR, PFM), EXIF exposure
//! data and triangle meshes (OBJ + MTL, PLY, glTF 2.0). The only crate that knows formats.
//!
//! Every writer writes to a temporary file beside the target and renames it into place, so a
//! failed or interrupted write never leaves a half-written output.
//!
//! # Conventions
//! 8-bit images are sRGB-encoded and are decoded to linear on reading (`read_rgb`); HDR formats
//! are linear. See `shared/docs/CONVENTIONS.md`.
#![deny(missing_docs)]

mod atomic;
pub mod camera;
mod error;
pub mod exif;
pub mod exr_io;
pub mod gltf_anim;
pub mod hdr;
pub mod image_io;
pub mod input;
pub mod insertion;
pub mod json;
mod layer;
pub mod mesh;
pub mod mesh_write;
pub mod output;
pub mod pfm;
mod ply_ascii;
pub mod points;
pub mod text;

pub use camera::{read_camera, CAMERA_FILE_KEYS};
pub use error::{IoError, IoErrorKind};
pub use image_io::{
    read_luma8, read_rgb, read_rgb8, write_atomic, write_rgb, write_rgb8, ImageFormat, Layer,
};
pub use input::{open_input, read_bytes};
pub use insertion::InsertionLayers;
pub use json::{check_finite, to_json_pretty};
pub use mesh::{load_mesh, MeshData, MeshFile, MeshMaterial};
pub use output::{check_output_dir, check_output_file};
pub use points::{read_point_cloud, write_ply, write_point_cloud, PlyOut, PointCloud};
pub use text::{read_text, write_text};
