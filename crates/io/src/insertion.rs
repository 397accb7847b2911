//! The layer set of an insertion: what a tile render writes, `inlay merge` sums and
//! compositing reads back.

use std::path::Path;

use inlay_core::{Image, Rgb};

use crate::exr_io::{read_exr_channels, write_exr_layers, write_exr_tile, TileTag};
use crate::{IoError, Layer};

/// The rendered layers of one frame of an insertion (full-size; zero outside a tile's band).
#[derive(Clone, Debug)]
pub struct InsertionLayers {
    /// Objects and local scene.
    pub objects: Image<Rgb>,
    /// The local scene alone.
    pub local: Image<Rgb>,
    /// The objects' coverage.
    pub mask: Image<f32>,
    /// The local scene's coverage.
    pub local_alpha: Image<f32>,
}

/// Names of the layers of [`InsertionLayers`] in its EXR.
pub const INSERTION_LAYER_NAMES: [&str; 4] = ["objects", "local", "mask", "local_alpha"];

impl InsertionLayers {
    /// Writes the layers as one EXR.
    pub fn write(&self, path: &Path) -> Result<(), IoError> {
        write_exr_layers(path, &self.layers())
    }

    /// Writes one tile's layers as one EXR with its [`TileTag`] (what `inlay merge` checks).
    pub fn write_tile(&self, path: &Path, tag: &TileTag) -> Result<(), IoError> {
        write_exr_tile(path, &self.layers(), tag)
    }

    fn layers(&self) -> [Layer; 4] {
        let [objects, local, mask, local_alpha] = INSERTION_LAYER_NAMES;
        [
            Layer::rgb(objects, &self.objects),
            Layer::rgb(local, &self.local),
            Layer::scalar(mask, &self.mask),
            Layer::scalar(local_alpha, &self.local_alpha),
        ]
    }

    /// Reads the layers (e.g. tiles summed by `inlay merge`); they must be `width`×`height`.
    pub fn read(path: &Path, width: usize, height: usize) -> Result<Self, IoError> {
        let (w, h, channels) = read_exr_channels(path)?;
        if (w, h) != (width, height) {
            return Err(IoError::invalid(
                path,
                format!("{w}x{h} layers, but the camera is {width}x{height}"),
            ));
        }
        let channel = |name: String| -> Result<&Vec<f32>, IoError> {
            channels.iter().find(|(n, _)| *n == name).map(|(_, v)| v).ok_or_else(|| {
                IoError::invalid(
                    path,
                    format!(
                        "no channel {name} (not the layers of `inlay insert --tile` merged by `inlay merge`)"
                    ),
                )
            })
        };
        let rgb = |layer: &str| -> Result<Image<Rgb>, IoError> {
            let (r, g, b) = (
                channel(format!("{layer}.R"))?,
                channel(format!("{layer}.G"))?,
                channel(format!("{layer}.B"))?,
            );
            Ok(Image { width: w, height: h, data: (0..w * h).map(|i| Rgb::new(r[i], g[i], b[i])).collect() })
        };
        let scalar = |layer: &str| -> Result<Image<f32>, IoError> {
            Ok(Image { width: w, height: h, data: channel(format!("{layer}.Y"))?.clone() })
        };
        let [objects, local, mask, local_alpha] = INSERTION_LAYER_NAMES;
        Ok(Self {
            objects: rgb(objects)?,
            local: rgb(local)?,
            mask: scalar(mask)?,
            local_alpha: scalar(local_alpha)?,
        })
    }
}
