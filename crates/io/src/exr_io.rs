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
    write_exr(path, layers, None)
}

/// Writes one tile of a render ([`write_exr_layers`]) with its [`TileTag`] in the header.
pub fn write_exr_tile(path: &Path, layers: &[InlayLayer], tag: &TileTag) -> std::result::Result<(), IoError> {
    if layers.first().is_some_and(|l| (l.width, l.height) != (tag.width, tag.height)) {
        return Err(IoError::invalid(path, "the tile's layers are not the frame's size"));
    }
    write_exr(path, layers, Some(tag))
}

/// What identifies one tile of a render, written in its EXR header (`inlay.tile.index`,
/// `inlay.tile.count`, `inlay.frame`, `inlay.width`, `inlay.height`, `inlay.render`), so that
/// `inlay merge` can refuse duplicates, gaps and tiles of different renders.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TileTag {
    /// The band, 1-based.
    pub index: u32,
    /// How many bands the frame was cut into.
    pub count: u32,
    /// The frame rendered.
    pub frame: u32,
    /// Width of the whole frame (a tile is full-size, zero outside its band).
    pub width: usize,
    /// Height of the whole frame.
    pub height: usize,
    /// What was rendered (command, scene fingerprint, settings; ASCII): tiles merge only when
    /// it is the same.
    pub render: String,
}

const TAG_INDEX: &str = "inlay.tile.index";
const TAG_COUNT: &str = "inlay.tile.count";
const TAG_FRAME: &str = "inlay.frame";
const TAG_WIDTH: &str = "inlay.width";
const TAG_HEIGHT: &str = "inlay.height";
const TAG_RENDER: &str = "inlay.render";

impl TileTag {
    /// A 64-bit FNV-1a fingerprint of some bytes (e.g. the scene file), as 16 hex digits.
    pub fn fingerprint(bytes: &[u8]) -> String {
        let h =
            bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
        format!("{h:016x}")
    }

    fn attributes(&self) -> Option<Vec<(Text, AttributeValue)>> {
        let int = |v: usize| i32::try_from(v).ok().map(AttributeValue::I32);
        let text = |s: &str| Text::new_or_none(s).map(AttributeValue::Text);
        Some(vec![
            (Text::from(TAG_INDEX), int(self.index as usize)?),
            (Text::from(TAG_COUNT), int(self.count as usize)?),
            (Text::from(TAG_FRAME), text(&self.frame.to_string())?),
            (Text::from(TAG_WIDTH), int(self.width)?),
            (Text::from(TAG_HEIGHT), int(self.height)?),
            (Text::from(TAG_RENDER), text(&self.render)?),
        ])
    }

    /// The tag among a header's attributes: `Ok(None)` when there is none, an error naming the
    /// attribute when it is partial or malformed.
    fn from_attributes(
        attrs: &std::collections::HashMap<Text, AttributeValue>,
    ) -> std::result::Result<Option<Self>, String> {
        if ![TAG_INDEX, TAG_COUNT, TAG_FRAME, TAG_WIDTH, TAG_HEIGHT, TAG_RENDER]
            .iter()
            .any(|k| attrs.contains_key(&Text::from(*k)))
        {
            return Ok(None);
        }
        let get = |k: &str| attrs.get(&Text::from(k)).ok_or_else(|| format!("attribute {k} is missing"));
        let int = |k: &str| -> std::result::Result<usize, String> {
            match get(k)? {
                AttributeValue::I32(v) if *v >= 0 => Ok(*v as usize),
                _ => Err(format!("attribute {k} is not a non-negative int")),
            }
        };
        let text = |k: &str| -> std::result::Result<String, String> {
            match get(k)? {
                AttributeValue::Text(t) => Ok(t.to_string()),
                _ => Err(format!("attribute {k} is not a string")),
            }
        };
        let (index, count) = (int(TAG_INDEX)?, int(TAG_COUNT)?);
        if index == 0 || index > count || count > u32::MAX as usize {
            return Err(format!("tile {index}/{count}: not a tile of 1..=N"));
        }
        let frame = text(TAG_FRAME)?
            .parse::<u32>()
            .map_err(|_| format!("attribute {TAG_FRAME} is not a frame number"))?;
        Ok(Some(Self {
            index: index as u32,
            count: count as u32,
            frame,
            width: int(TAG_WIDTH)?,
            height: int(TAG_HEIGHT)?,
            render: text(TAG_RENDER)?,
        }))
    }
}

/// The [`TileTag`] of an EXR (its header only is read): `None` for a file without one (not
/// written by a `--tile` render).
pub fn read_tile_tag(path: &Path) -> std::result::Result<Option<TileTag>, IoError> {
    let (file, _) = crate::input::open_input(path, inlay_core::FileKind::Image)?;
    let meta = exr::meta::MetaData::read_from_buffered(std::io::BufReader::new(file), false)
        .map_err(|e| IoError::decode(path, e))?;
    let header = meta.headers.first().ok_or_else(|| IoError::decode(path, "no layers"))?;
    let tag = match TileTag::from_attributes(&header.own_attributes.other) {
        Ok(None) => TileTag::from_attributes(&header.shared_attributes.other),
        other => other,
    };
    let tag = tag.map_err(|e| IoError::decode(path, e))?;
    if let Some(t) = &tag {
        let size = header.layer_size;
        if (size.width(), size.height()) != (t.width, t.height) {
            return Err(IoError::decode(
                path,
                format!(
                    "{}x{} pixels, but its tile attributes say {}x{}",
                    size.width(),
                    size.height(),
                    t.width,
                    t.height
                ),
            ));
        }
    }
    Ok(tag)
}

fn write_exr(path: &Path, layers: &[InlayLayer], tag: Option<&TileTag>) -> std::result::Result<(), IoError> {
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
        if let Some(kind) = crate::image_io::non_finite_at(layer.data.iter().copied(), w, n) {
            return Err(IoError::invalid(path, format!("layer {}: {kind} (not written)", layer.name)));
        }
        for (c, ch) in layer.channels.iter().enumerate() {
            let name = if layer.name == "beauty" { ch.clone() } else { format!("{}.{ch}", layer.name) };
            let samples: Vec<f32> = layer.data.iter().skip(c).step_by(n).copied().collect();
            list.push(AnyChannel::new(name.as_str(), FlatSamples::F32(samples)));
        }
    }
    let channels = AnyChannels::sort(list);
    let mut attributes = LayerAttributes::default();
    if let Some(tag) = tag {
        let attrs = tag.attributes().ok_or_else(|| {
            IoError::invalid(path, "tile attributes out of range (sizes below 2^31, ASCII render text)")
        })?;
        attributes.other.extend(attrs);
    }
    let layer = exr::image::Layer::new(
        (w, h),
        attributes,
        Encoding { compression: Compression::ZIP16, ..Encoding::default() },
        channels,
    );
    let image = exr::image::Image::from_layer(layer);
    crate::atomic::write_atomic(path, |out| {
        let mut cursor = std::io::Cursor::new(Vec::new());
        image.write().non_parallel().to_buffered(&mut cursor).map_err(|e| IoError::invalid(path, e))?;
        let mut bytes = cursor.into_inner();
        sort_header_attributes(&mut bytes);
        std::io::Write::write_all(out, &bytes).map_err(|e| IoError::new(path, e))
    })
}

/// Puts a single-part EXR's header attributes in name order, so that the same image gives
/// the same bytes in every process (the exr crate writes its custom attributes, such as the
/// tile tag's, in a hash map's random order). The header keeps its length, so the offset
/// table after it stays valid. Anything that does not parse as a single-part header is left
/// as it is.
fn sort_header_attributes(bytes: &mut [u8]) {
    // Magic number, then the version field whose bit 12 marks a multi-part file.
    if bytes.len() < 8 || bytes[..4] != [0x76, 0x2f, 0x31, 0x01] || bytes[5] & 0x10 != 0 {
        return;
    }
    let cstr_end = |from: usize| bytes[from..].iter().position(|&b| b == 0).map(|n| from + n);
    // Each attribute: name\0 type\0 size (i32, little-endian) value; a lone \0 ends the header.
    let mut spans: Vec<(usize, usize, usize)> = Vec::new(); // (start, name end, end)
    let mut at = 8;
    loop {
        if at >= bytes.len() {
            return;
        }
        if bytes[at] == 0 {
            break;
        }
        let Some(name_end) = cstr_end(at) else { return };
        let Some(type_end) = cstr_end(name_end + 1) else { return };
        let size_at = type_end + 1;
        let Some(size) = bytes.get(size_at..size_at + 4) else { return };
        let size = i32::from_le_bytes([size[0], size[1], size[2], size[3]]);
        let Ok(size) = usize::try_from(size) else { return };
        let end = size_at + 4 + size;
        if end > bytes.len() {
            return;
        }
        spans.push((at, name_end, end));
        at = end;
    }
    let (start, stop) = (8, at);
    let mut sorted = spans.clone();
    sorted.sort_by(|a, b| bytes[a.0..a.1].cmp(&bytes[b.0..b.1]));
    let header: Vec<u8> = sorted.iter().flat_map(|&(a, _, e)| bytes[a..e].iter().copied()).collect();
    bytes[start..stop].copy_from_slice(&header);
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

    /// The same tile written again (in a new hash map each time) gives the same bytes, its
    /// header attributes in name order, and reads back with its tag.
    #[test]
    fn a_tile_is_written_with_the_same_bytes_every_time() {
        let dir = std::env::temp_dir().join(format!("inlay_exr_same_{}", std::process::id()));
        let layer = InlayLayer {
            name: "objects".into(),
            channels: vec!["R".into(), "G".into(), "B".into()],
            width: 5,
            height: 3,
            data: (0..45).map(|i| i as f32 * 0.25).collect(),
        };
        let tag = TileTag { index: 2, count: 3, frame: 7, width: 5, height: 3, render: "r 0123".into() };
        let mut first: Option<Vec<u8>> = None;
        for i in 0..8 {
            let p = dir.join(format!("t{i}.exr"));
            write_exr_tile(&p, std::slice::from_ref(&layer), &tag).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            match &first {
                None => first = Some(bytes),
                Some(f) => assert!(*f == bytes, "write {i} differs from the first"),
            }
            assert_eq!(read_tile_tag(&p).unwrap(), Some(tag.clone()));
            assert_eq!(read_exr_channels(&p).unwrap().2.len(), 3);
        }
        let bytes = first.unwrap();
        let find = |name: &str| bytes.windows(name.len()).position(|w| w == name.as_bytes()).unwrap();
        let names = ["channels\0", "compression\0", "dataWindow\0", "inlay.frame\0", "inlay.tile.count\0"];
        let at: Vec<usize> = names.iter().map(|n| find(n)).collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{at:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
