//! OpenEXR through the `exr` crate: any layer/channel layout in, float32 multi-layer out.

use std::path::Path;

use exr::prelude::*;
use inlay_core::{Image as CoreImage, Rgb};

use crate::error::IoError;
use crate::layer::Layer as InlayLayer;

/// Width, height and named float32 channels of an EXR file.
pub type ExrChannels = (usize, usize, Vec<(String, Vec<f32>)>);

/// All channels of every layer (part) of an EXR file, as float32, named `layer.channel` (or
/// `channel` for unnamed layers).
pub fn read_exr_channels(path: &Path) -> std::result::Result<ExrChannels, IoError> {
    let bytes = crate::input::read_bytes(path, inlay_core::FileKind::Image)?;
    let decode_error = |e: exr::error::Error| match e {
        exr::error::Error::Io(io) if io.kind() != std::io::ErrorKind::UnexpectedEof => IoError::new(path, io),
        other => IoError::decode(path, other),
    };
    // Every part's data window is checked against the limits before its pixels are allocated
    // (the header of a damaged file can declare any size).
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(&bytes[..]), false)
        .map_err(decode_error)?;
    for header in &meta.headers {
        let size = header.layer_size;
        let per_pixel = 4 * header.channels.list.len().max(1) as u64;
        crate::input::check_image_size(path, size.width() as u64, size.height() as u64, per_pixel)?;
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(decode_error)?;
    let first = image.layer_data.first().ok_or_else(|| IoError::decode(path, "no layers"))?;
    let (w, h) = (first.size.width(), first.size.height());
    if w == 0 || h == 0 {
        return Err(IoError::decode(path, "image has zero size"));
    }
    let mut out = Vec::new();
    for layer in &image.layer_data {
        if (layer.size.width(), layer.size.height()) != (w, h) {
            continue;
        }
        let prefix = layer.attributes.layer_name.as_ref().map(|n| format!("{n}.")).unwrap_or_default();
        for ch in &layer.channel_data.list {
            let values: Vec<f32> = ch.sample_data.values_as_f32().collect();
            if values.len() != w * h {
                return Err(IoError::decode(path, format!("channel {} has subsampling", ch.name)));
            }
            out.push((format!("{prefix}{}", ch.name), values));
        }
    }
    Ok((w, h, out))
}

/// Reads the beauty RGB of an EXR: channels `R`, `G`, `B` (or a luminance `Y`), preferring
/// unprefixed names, then any layer's.
pub fn read_exr_rgb(path: &Path) -> std::result::Result<CoreImage<Rgb>, IoError> {
    let (w, h, channels) = read_exr_channels(path)?;
    let find = |suffix: &str| -> Option<&Vec<f32>> {
        channels
            .iter()
            .find(|(n, _)| n == suffix)
            .or_else(|| channels.iter().find(|(n, _)| n.rsplit('.').next() == Some(suffix)))
            .map(|(_, v)| v)
    };
    let data = match (find("R"), find("G"), find("B"), find("Y")) {
        (Some(r), Some(g), Some(b), _) => (0..w * h).map(|i| Rgb::new(r[i], g[i], b[i])).collect(),
        (_, _, _, Some(y)) => y.iter().map(|&v| Rgb::splat(v)).collect(),
        _ => {
            let names: Vec<&str> = channels.iter().map(|(n, _)| n.as_str()).collect();
            return Err(IoError::decode(
                path,
                format!("no R, G, B or Y channels (found {})", names.join(", ")),
            ));
        }
    };
    Ok(CoreImage { width: w, height: h, data })
}

/// Writes float32 layers into one single-part EXR (ZIP compressed). The `beauty` layer's
/// channels keep their plain names (R, G, B, A); other layers are written as `layer.channel`,
/// the naming Blender, Nuke and Mitsuba read as layers.
pub fn write_exr_layers(path: &Path, layers: &[InlayLayer]) -> std::result::Result<(), IoError> {
    let first = layers.first().ok_or_else(|| IoError::invalid(path, "no layers to write"))?;
    let (w, h) = (first.width, first.height);
    if w == 0 || h == 0 {
        return Err(IoError::invalid(path, format!("image size {w}x{h} is empty")));
    }
    let mut list: SmallVec<[AnyChannel<FlatSamples>; 4]> = SmallVec::new();
    for layer in layers {
        let n = layer.channels.len();
        if (layer.width, layer.height) != (w, h) || layer.data.len() != w * h * n {
            return Err(IoError::invalid(path, format!("layer {} has the wrong size", layer.name)));
        }
        if let Some(msg) = crate::image_io::non_finite_at(layer.data.iter().copied(), w, n) {
            return Err(IoError::invalid(path, format!("layer {}: {msg}", layer.name)));
        }
        for (c, ch) in layer.channels.iter().enumerate() {
            let name = if layer.name == "beauty" { ch.clone() } else { format!("{}.{ch}", layer.name) };
            let samples: Vec<f32> = layer.data.iter().skip(c).step_by(n).copied().collect();
            list.push(AnyChannel::new(name.as_str(), FlatSamples::F32(samples)));
        }
    }
    let channels = AnyChannels::sort(list);
    let layer = exr::image::Layer::new(
        (w, h),
        LayerAttributes::default(),
        Encoding { compression: Compression::ZIP16, ..Encoding::default() },
        channels,
    );
    let image = exr::image::Image::from_layer(layer);
    crate::atomic::write_atomic(path, |out| {
        let mut cursor = std::io::Cursor::new(Vec::new());
        image.write().non_parallel().to_buffered(&mut cursor).map_err(|e| IoError::invalid(path, e))?;
        std::io::Write::write_all(out, cursor.get_ref()).map_err(|e| IoError::new(path, e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An EXR whose data window declares 10⁸×5·10⁷ pixels is refused from its header, before
    /// the reader allocates.
    #[test]
    fn a_huge_data_window_is_refused_from_the_header() {
        let dir = std::env::temp_dir().join(format!("inlay_exr_window_{}", std::process::id()));
        let p = dir.join("a.exr");
        let layer = InlayLayer {
            name: "beauty".into(),
            channels: vec!["Y".into()],
            width: 4,
            height: 2,
            data: vec![0.5; 8],
        };
        write_exr_layers(&p, &[layer]).unwrap();
        assert_eq!(read_exr_channels(&p).unwrap().0, 4);
        let mut bytes = std::fs::read(&p).unwrap();
        // dataWindow\0 box2i\0 <size 16> xmin ymin xmax ymax (i32, little-endian).
        let at = bytes.windows(17).position(|w| w == b"dataWindow\0box2i\0").unwrap() + 17 + 4;
        bytes[at + 8..at + 12].copy_from_slice(&(100_000_000i32 - 1).to_le_bytes());
        bytes[at + 12..at + 16].copy_from_slice(&(50_000_000i32 - 1).to_le_bytes());
        std::fs::write(&p, &bytes).unwrap();
        let e = read_exr_channels(&p).unwrap_err().to_string();
        assert!(e.contains("exceeds the limit") && e.contains("image-side"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
