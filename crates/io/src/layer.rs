//! A named layer of a multi-layer image: what the EXR writer takes and the readers return.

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
