//! Subcommands, one module each.
pub mod bench;
pub mod calibrate;
pub mod camera_match;
pub mod cloth;
pub mod demo;
pub mod hdr;
pub mod hull;
pub mod insert;
pub mod merge;
pub mod probe;
pub mod register;
pub mod render;
pub mod run;
pub mod stereo;
pub mod track;
pub mod undistort;
pub mod view;
