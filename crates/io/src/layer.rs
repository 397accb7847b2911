//! A named layer of a multi-layer image: what the EXR writer takes and the readers return.

use inlay_core::{Image, Rgb};

/// A named layer of a multi-layer image (e.g. a render pass).
#[derive(Clone, Debug)]
pub struct Layer {
    /// Layer name (`beauty` is written as the plain R, G, B channels).
    pub name: String,
    /// Channel names within the layer, e.g. `["R", "G", "B"]` or `["Z"]`.
    pub channels: Vec<String>,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Samples, pixel-interleaved: `data[(y * width + x) * channels.len() + c]`.
    pub data: Vec<f32>,
}

impl Layer {
    /// An RGB layer (`beauty` is written as the plain R, G, B channels).
    pub fn rgb(name: &str, img: &Image<Rgb>) -> Self {
        Self {
            name: name.to_string(),
            channels: vec!["R".into(), "G".into(), "B".into()],
            width: img.width,
            height: img.height,
            data: img.data.iter().flat_map(|p| p.to_array()).collect(),
        }
    }

    /// The same layer under another name.
    pub fn named(&self, name: &str) -> Self {
        Self { name: name.to_string(), ..self.clone() }
    }

    /// A one-channel layer (channel `Y`).
    pub fn scalar(name: &str, img: &Image<f32>) -> Self {
        Self {
            name: name.to_string(),
            channels: vec!["Y".into()],
            width: img.width,
            height: img.height,
            data: img.data.clone(),
        }
    }
}
