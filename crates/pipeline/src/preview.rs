//! A picture beside every EXR a command writes (`NAME.exr` → `NAME.png`), and `inlay view`,
//! which makes one of any EXR.
//!
//! How a layer is shown follows from its name ([`Look::for_layer`]): radiance is exposed and
//! sRGB-encoded ([`inlay_composite::tone_map`]; the exposure given, e.g. the plate's scale for
//! an insertion's layers, or automatic, Reinhard et al. 2002's key 0.18), coverage (`mask`,
//! `alpha`) is grey, a signed difference is grey about mid-grey
//! ([`inlay_composite::difference_preview`]), depth is grey from near (white) to far (dark),
//! normals are `0.5 + 0.5·n` as colour.

use std::path::{Path, PathBuf};

use inlay_composite::{coverage_preview, difference_preview, tone_map, PreviewExposure};
use inlay_core::{Image, Rgb};

use crate::{bail, Context, Result};

/// How a layer is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Look {
    /// Radiance (or any colour), exposed and sRGB-encoded.
    Radiance(PreviewExposure),
    /// Coverage in [0, 1]: grey.
    Coverage,
    /// Signed values: mid-grey = 0.
    Difference,
    /// Distances: near white, far dark, over the finite range of the layer.
    Depth,
    /// Unit vectors: `0.5 + 0.5·n`.
    Normal,
}

impl Look {
    /// The look of a layer named `name` (an EXR layer prefix, or a pass file's stem); radiance
    /// layers take `exposure`.
    pub fn for_layer(name: &str, exposure: PreviewExposure) -> Self {
        match name {
            "mask" | "alpha" | "local_alpha" | "coverage" => Look::Coverage,
            "difference" | "change" => Look::Difference,
            "depth" => Look::Depth,
            "normal" => Look::Normal,
            _ => Look::Radiance(exposure),
        }
    }
}

/// The picture written beside `path` when it is an EXR: the same name with `.png`.
pub fn beside(path: &Path) -> Option<PathBuf> {
    let exr = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    exr.then(|| path.with_extension("png"))
}

/// A layer's values (`channels` per pixel, pixel-interleaved) as colours: one channel (or two)
/// as grey, else the first three.
fn as_rgb(width: usize, height: usize, channels: usize, data: &[f32]) -> Image<Rgb> {
    let px = |i: usize| -> Rgb {
        let v = &data[i * channels..(i + 1) * channels];
        match channels {
            1 | 2 => Rgb::splat(v[0]),
            _ => Rgb::new(v[0], v[1], v[2]),
        }
    };
    Image { width, height, data: (0..width * height).map(px).collect() }
}

/// A layer's picture: `channels` values per pixel, pixel-interleaved.
pub fn picture(
    width: usize,
    height: usize,
    channels: usize,
    data: &[f32],
    look: Look,
) -> Result<Image<[u8; 3]>> {
    if channels == 0 || data.len() != width * height * channels {
        bail!("a layer of {width}x{height} with {channels} channels has {} values", data.len());
    }
    let rgb = as_rgb(width, height, channels, data);
    Ok(match look {
        Look::Radiance(e) => tone_map(&rgb, e.scale_for(&rgb)),
        Look::Coverage => coverage_preview(&rgb.map(|c| c.x)),
        Look::Difference => difference_preview(&rgb),
        Look::Normal => rgb.map(|n| {
            n.to_array().map(|v| {
                if v.is_finite() {
                    ((0.5 + 0.5 * v).clamp(0.0, 1.0) * 255.0).round() as u8
                } else {
                    0
                }
            })
        }),
        Look::Depth => {
            let finite = rgb.data.iter().map(|c| c.x).filter(|d| d.is_finite() && *d > 0.0);
            let (lo, hi) = finite.fold((f32::INFINITY, 0.0f32), |(a, b), d| (a.min(d), b.max(d)));
            rgb.map(|c| {
                let d = c.x;
                if !(d.is_finite() && d > 0.0) {
                    return [0; 3];
                }
                let t = if hi > lo { (d - lo) / (hi - lo) } else { 0.0 };
                [(255.0 * (1.0 - 0.85 * t)).round() as u8; 3]
            })
        }
    })
}

/// Writes the picture of an RGB image beside `exr` (nothing for another extension); returns the
/// file written.
pub fn write_rgb_beside(exr: &Path, img: &Image<Rgb>, look: Look) -> Result<Option<PathBuf>> {
    let Some(png) = beside(exr) else { return Ok(None) };
    let data: Vec<f32> = img.data.iter().flat_map(|c| c.to_array()).collect();
    let pic = picture(img.width, img.height, 3, &data, look)?;
    inlay_io::write_rgb8(&png, &pic).with_context(|| format!("writing {}", png.display()))?;
    Ok(Some(png))
}

/// Writes an RGB image (any format by extension) and, for an EXR, its picture beside it;
/// returns the files written.
pub fn write_rgb_and_picture(path: &Path, img: &Image<Rgb>, look: Look) -> Result<Vec<PathBuf>> {
    inlay_io::write_rgb(path, img).with_context(|| format!("writing {}", path.display()))?;
    let mut written = vec![path.to_path_buf()];
    written.extend(write_rgb_beside(path, img, look)?);
    Ok(written)
}

/// Writes the picture of a one-channel image beside `exr`; returns the file written.
pub fn write_scalar_beside(exr: &Path, img: &Image<f32>, look: Look) -> Result<Option<PathBuf>> {
    let Some(png) = beside(exr) else { return Ok(None) };
    let pic = picture(img.width, img.height, 1, &img.data, look)?;
    inlay_io::write_rgb8(&png, &pic).with_context(|| format!("writing {}", png.display()))?;
    Ok(Some(png))
}

/// Writes the picture of a multi-layer EXR's first layer beside it (`beauty` when there is
/// one, as it is written first); returns the file written.
pub fn write_layers_beside(
    exr: &Path,
    layers: &[inlay_io::Layer],
    exposure: PreviewExposure,
) -> Result<Option<PathBuf>> {
    let Some(png) = beside(exr) else { return Ok(None) };
    let Some(l) = layers.iter().find(|l| l.name == "beauty").or(layers.first()) else { return Ok(None) };
    let pic = picture(l.width, l.height, l.channels.len(), &l.data, Look::for_layer(&l.name, exposure))?;
    inlay_io::write_rgb8(&png, &pic).with_context(|| format!("writing {}", png.display()))?;
    Ok(Some(png))
}

/// What `inlay view` makes.
#[derive(Clone, Debug)]
pub struct ViewSettings {
    /// The EXR.
    pub input: PathBuf,
    /// The picture (8-bit: .png, .jpg, .tif).
    pub out: PathBuf,
    /// The exposure of radiance layers.
    pub exposure: PreviewExposure,
    /// The layer to show (default: the unnamed beauty channels, else the first layer).
    pub layer: Option<String>,
}

/// What `inlay view` did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ViewReport {
    /// The layer shown (`beauty` for the unnamed channels).
    pub layer: String,
    /// Every layer of the file, with its channels.
    pub layers: Vec<(String, Vec<String>)>,
    /// The exposure multiplier used for radiance (None for other looks).
    pub exposure: Option<f32>,
    /// Size.
    pub width: usize,
    /// Size.
    pub height: usize,
}

/// A layer's name and its channels' names and values.
type LayerChannels<'a> = (String, Vec<(String, &'a Vec<f32>)>);

/// The channels of an EXR grouped by layer (the part of a name before its last `.`; unnamed
/// channels form `beauty`), in file order, with R, G, B (or X, Y, Z) put in that order.
fn group_layers(channels: &[(String, Vec<f32>)]) -> Vec<LayerChannels<'_>> {
    let mut groups: Vec<LayerChannels<'_>> = Vec::new();
    for (name, values) in channels {
        let (layer, ch) = match name.rsplit_once('.') {
            Some((l, c)) => (l.to_string(), c.to_string()),
            None => ("beauty".to_string(), name.clone()),
        };
        match groups.iter_mut().find(|(l, _)| *l == layer) {
            Some((_, v)) => v.push((ch, values)),
            None => groups.push((layer, vec![(ch, values)])),
        }
    }
    let rank = |c: &str| ["R", "G", "B", "X", "Y", "Z", "A"].iter().position(|n| *n == c).unwrap_or(7);
    for (_, chans) in &mut groups {
        chans.sort_by_key(|(c, _)| rank(c));
        // A colour layer's alpha is not part of its picture.
        if chans.len() > 3 {
            chans.retain(|(c, _)| c != "A");
        }
    }
    groups
}

/// `inlay view`: a picture of one layer of an EXR.
pub fn view(s: &ViewSettings) -> Result<ViewReport> {
    if beside(&s.input).is_none() {
        bail!("{}: `inlay view` reads an EXR (.exr)", s.input.display());
    }
    let format = inlay_io::ImageFormat::from_path(&s.out)?;
    if format.is_linear() {
        bail!("{}: the picture must be 8-bit (.png, .jpg, .tif)", s.out.display());
    }
    crate::check_outputs([s.out.as_path()], None)?;
    let (w, h, channels) = inlay_io::exr_io::read_exr_channels(&s.input)?;
    let groups = group_layers(&channels);
    let names: Vec<&str> = groups.iter().map(|(l, _)| l.as_str()).collect();
    let (layer, chans) = match &s.layer {
        Some(want) => groups.iter().find(|(l, _)| l == want).ok_or_else(|| {
            crate::Error::Invalid(format!(
                "{}: no layer {want:?} (layers: {})",
                s.input.display(),
                names.join(", ")
            ))
        })?,
        None => groups.iter().find(|(l, _)| l == "beauty").unwrap_or(&groups[0]),
    };
    let n = chans.len().min(3);
    let data: Vec<f32> = (0..w * h).flat_map(|i| chans[..n].iter().map(move |(_, v)| v[i])).collect();
    // An automatic exposure is found once, reported and drawn with.
    let look = match Look::for_layer(layer, s.exposure) {
        Look::Radiance(e) => Look::Radiance(PreviewExposure::Scale(e.scale_for(&as_rgb(w, h, n, &data)))),
        other => other,
    };
    let exposure = match look {
        Look::Radiance(PreviewExposure::Scale(s)) => Some(s),
        _ => None,
    };
    let pic = picture(w, h, n, &data, look)?;
    inlay_io::write_rgb8(&s.out, &pic).with_context(|| format!("writing {}", s.out.display()))?;
    Ok(ViewReport {
        layer: layer.clone(),
        layers: groups.iter().map(|(l, c)| (l.clone(), c.iter().map(|(n, _)| n.clone()).collect())).collect(),
        exposure,
        width: w,
        height: h,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn looks_follow_the_layer_names() {
        let e = PreviewExposure::Scale(2.0);
        assert_eq!(Look::for_layer("mask", e), Look::Coverage);
        assert_eq!(Look::for_layer("difference", e), Look::Difference);
        assert_eq!(Look::for_layer("depth", e), Look::Depth);
        assert_eq!(Look::for_layer("normal", e), Look::Normal);
        assert_eq!(Look::for_layer("beauty", e), Look::Radiance(e));
        assert_eq!(beside(Path::new("a/b.EXR")), Some(PathBuf::from("a/b.png")));
        assert_eq!(beside(Path::new("a/b.hdr")), None);
    }

    #[test]
    fn pictures_of_each_look() {
        let radiance =
            picture(2, 1, 3, &[0.25, 0.25, 0.25, 1.0, 0.0, 0.0], Look::Radiance(PreviewExposure::Scale(2.0)))
                .unwrap();
        assert_eq!(radiance.data[0], [inlay_core::color::linear_to_srgb8(0.5); 3]);
        assert_eq!(radiance.data[1], [255, 0, 0]);
        let depth = picture(3, 1, 1, &[1.0, 3.0, f32::INFINITY], Look::Depth).unwrap();
        assert_eq!(depth.data[0], [255; 3]);
        assert!(depth.data[1][0] < 60 && depth.data[2] == [0; 3]);
        let normal = picture(1, 1, 3, &[0.0, 0.0, 1.0], Look::Normal).unwrap();
        assert_eq!(normal.data[0], [128, 128, 255]);
        assert!(picture(2, 2, 3, &[0.0; 5], Look::Coverage).is_err());
    }
}
