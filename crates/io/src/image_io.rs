//! Reading and writing images by file extension.

use std::io::Write;
use std::path::Path;

use inlay_core::color::{linear_to_srgb8, srgb8_to_linear_table};
use inlay_core::{Image, NameTable, Rgb};

pub use crate::atomic::write_atomic;
use crate::error::{IoError, IoErrorKind};
pub use crate::layer::Layer;

/// The image formats inlay reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// PNG, 8-bit sRGB (16-bit read).
    Png,
    /// JPEG, 8-bit sRGB.
    Jpeg,
    /// TIFF, 8 or 16 bit.
    Tiff,
    /// OpenEXR, linear float.
    Exr,
    /// Radiance RGBE, linear.
    Hdr,
    /// Portable float map, linear.
    Pfm,
}

/// The one name table of [`ImageFormat`]: extensions, lower case.
const FORMAT_NAMES: NameTable<ImageFormat> = NameTable::new(
    "format",
    &[
        ("png", ImageFormat::Png),
        ("jpg", ImageFormat::Jpeg),
        ("jpeg", ImageFormat::Jpeg),
        ("tif", ImageFormat::Tiff),
        ("tiff", ImageFormat::Tiff),
        ("exr", ImageFormat::Exr),
        ("hdr", ImageFormat::Hdr),
        ("pic", ImageFormat::Hdr),
        ("pfm", ImageFormat::Pfm),
    ],
);

impl ImageFormat {
    /// The format named by a path's extension.
    pub fn from_path(path: &Path) -> Result<Self, IoError> {
        crate::error::format_from_path(&FORMAT_NAMES, path)
    }

    /// True for the linear floating-point formats (EXR, HDR, PFM).
    pub fn is_linear(self) -> bool {
        matches!(self, ImageFormat::Exr | ImageFormat::Hdr | ImageFormat::Pfm)
    }
}

/// How far from its end a JPEG's end-of-image marker may sit (some cameras append data).
const JPEG_TRAILER_WINDOW: usize = 64 * 1024;

fn decode_8bit(path: &Path) -> Result<image::DynamicImage, IoError> {
    let bytes = crate::input::read_bytes(path, inlay_core::FileKind::Image)?;
    decode_8bit_bytes(path, &bytes)
}

/// Decodes an encoded PNG/JPEG/TIFF held in memory (`path` names it in errors), its header's
/// size checked against the limits before any pixel is decoded.
pub(crate) fn decode_8bit_bytes(path: &Path, bytes: &[u8]) -> Result<image::DynamicImage, IoError> {
    // The JPEG decoder returns the rows it has for a file cut short; a missing end-of-image
    // marker (FF D9) near the end is how a truncated JPEG shows.
    if bytes.starts_with(&[0xFF, 0xD8]) {
        let tail = &bytes[bytes.len().saturating_sub(JPEG_TRAILER_WINDOW)..];
        if !tail.windows(2).any(|w| w == [0xFF, 0xD9]) {
            return Err(IoError::decode(path, "truncated JPEG (no end-of-image marker)"));
        }
    }
    let open = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| IoError::new(path, e))
    };
    // The header's size is checked against the limits before any pixel is decoded (the float
    // copy made by `read_rgb` is 12 bytes a pixel).
    let (w, h) = open()?.into_dimensions().map_err(|e| IoError::decode(path, e))?;
    crate::input::check_image_size(path, w as u64, h as u64, 12)?;
    let mut reader = open()?;
    let mut decoder_limits = image::Limits::default();
    decoder_limits.max_alloc = Some(inlay_core::limits::current().alloc);
    reader.limits(decoder_limits);
    let img = reader.decode().map_err(|e| IoError::decode(path, e))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(IoError::decode(path, "image has zero size"));
    }
    Ok(img)
}

/// Reads any supported image as linear RGB: 8/16-bit files are sRGB-decoded, HDR formats are
/// returned as stored. A NaN or an infinity in the file is refused, naming the pixel.
pub fn read_rgb(path: &Path) -> Result<Image<Rgb>, IoError> {
    let img = match ImageFormat::from_path(path)? {
        ImageFormat::Exr => crate::exr_io::read_exr_rgb(path)?,
        ImageFormat::Hdr => crate::hdr::read_hdr(path)?,
        ImageFormat::Pfm => crate::pfm::read_pfm(path)?,
        _ => srgb_to_linear_image(&decode_8bit(path)?),
    };
    if img.width == 0 || img.height == 0 {
        return Err(IoError::decode(path, "image has zero size"));
    }
    check_finite_rgb(path, &img)?;
    Ok(img)
}

/// An sRGB-encoded (8- or 16-bit) image decoded to linear RGB.
pub(crate) fn srgb_to_linear_image(img: &image::DynamicImage) -> Image<Rgb> {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if img.color().bytes_per_pixel() / img.color().channel_count().max(1) > 1 {
        let rgb = img.to_rgb32f();
        let data =
            rgb.pixels().map(|p| Rgb::from_array(p.0.map(inlay_core::color::srgb_to_linear))).collect();
        Image { width: w, height: h, data }
    } else {
        let table = srgb8_to_linear_table();
        let rgb = img.to_rgb8();
        let data = rgb.pixels().map(|p| Rgb::from_array(p.0.map(|v| table[v as usize]))).collect();
        Image { width: w, height: h, data }
    }
}

/// Reads an 8-bit image's raw RGB code values (no transfer function applied).
pub fn read_rgb8(path: &Path) -> Result<Image<[u8; 3]>, IoError> {
    let img = decode_8bit(path)?.to_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(Image { width: w, height: h, data: img.pixels().map(|p| p.0).collect() })
}

/// Reads an image as 8-bit luma code values (for detection on photos).
pub fn read_luma8(path: &Path) -> Result<Image<u8>, IoError> {
    let img = decode_8bit(path)?.to_luma8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(Image { width: w, height: h, data: img.into_raw() })
}

fn check_size(path: &Path, w: usize, h: usize, n: usize) -> Result<(), IoError> {
    if w == 0 || h == 0 {
        return Err(IoError::invalid(path, format!("image size {w}x{h} is empty")));
    }
    if n != w * h {
        return Err(IoError::invalid(path, format!("{n} pixels for a {w}x{h} image")));
    }
    Ok(())
}

/// Where the first NaN or infinity of `values` sits (`channels` interleaved values a pixel,
/// `width` pixels a row).
pub(crate) fn non_finite_at(
    values: impl Iterator<Item = f32>,
    width: usize,
    channels: usize,
) -> Option<IoErrorKind> {
    let (i, value) = values.enumerate().find(|(_, v)| !v.is_finite())?;
    let (p, channel) = (i / channels.max(1), i % channels.max(1));
    Some(IoErrorKind::NonFinite { x: p % width.max(1), y: p / width.max(1), channel, value })
}

/// Refuses an RGB image holding a non-finite value (on reading and on writing).
pub(crate) fn check_finite_rgb(path: &Path, img: &Image<Rgb>) -> Result<(), IoError> {
    match non_finite_at(img.data.iter().flat_map(|p| p.to_array()), img.width, 3) {
        Some(kind) => Err(IoError::new(path, kind)),
        None => Ok(()),
    }
}

/// Writes a linear RGB image; the format follows the extension. 8-bit formats are
/// sRGB-encoded and clipped. An image with a non-finite value is refused.
pub fn write_rgb(path: &Path, img: &Image<Rgb>) -> Result<(), IoError> {
    check_size(path, img.width, img.height, img.data.len())?;
    check_finite_rgb(path, img)?;
    match ImageFormat::from_path(path)? {
        ImageFormat::Exr => crate::exr_io::write_exr_layers(
            path,
            &[Layer {
                name: "beauty".into(),
                channels: vec!["R".into(), "G".into(), "B".into()],
                width: img.width,
                height: img.height,
                data: img.data.iter().flat_map(|p| p.to_array()).collect(),
            }],
        ),
        ImageFormat::Hdr => crate::hdr::write_hdr(path, img),
        ImageFormat::Pfm => crate::pfm::write_pfm(path, img),
        _ => write_rgb8(path, &img.map(|p| p.to_array().map(linear_to_srgb8))),
    }
}

/// Writes 8-bit RGB code values as PNG, JPEG or TIFF.
pub fn write_rgb8(path: &Path, img: &Image<[u8; 3]>) -> Result<(), IoError> {
    check_size(path, img.width, img.height, img.data.len())?;
    let format = match ImageFormat::from_path(path)? {
        ImageFormat::Png => image::ImageFormat::Png,
        ImageFormat::Jpeg => image::ImageFormat::Jpeg,
        ImageFormat::Tiff => image::ImageFormat::Tiff,
        other => return Err(IoError::invalid(path, format!("{other:?} is not an 8-bit format"))),
    };
    let raw: Vec<u8> = img.data.iter().flatten().copied().collect();
    let buf = image::RgbImage::from_raw(img.width as u32, img.height as u32, raw)
        .ok_or_else(|| IoError::invalid(path, "pixel buffer size"))?;
    write_atomic(path, |w| {
        let mut cursor = std::io::Cursor::new(Vec::new());
        buf.write_to(&mut cursor, format).map_err(|e| IoError::invalid(path, e))?;
        w.write_all(cursor.get_ref()).map_err(|e| IoError::new(path, e))
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn non_finite_pixels_are_not_written_in_any_format() {
        let dir = std::env::temp_dir().join(format!("inlay_nan_write_{}", std::process::id()));
        let mut img = Image { width: 3, height: 2, data: vec![Rgb::splat(0.5); 6] };
        img.data[4].y = f32::NAN;
        for ext in ["exr", "hdr", "pfm", "png"] {
            let path = dir.join(format!("a.{ext}"));
            let e = write_rgb(&path, &img).unwrap_err().to_string();
            assert!(e.contains("pixel (1, 1) channel 1 is NaN"), "{ext}: {e}");
            assert!(!path.exists(), "{ext}");
        }
        let e = crate::hdr::write_hdr(&dir.join("b.hdr"), &img).unwrap_err().to_string();
        assert!(e.contains("NaN"), "{e}");
        let layer = Layer {
            name: "depth".into(),
            channels: vec!["Z".into()],
            width: 2,
            height: 1,
            data: vec![1.0, f32::INFINITY],
        };
        let e = crate::exr_io::write_exr_layers(&dir.join("c.exr"), &[layer]).unwrap_err().to_string();
        assert!(e.contains("layer depth: pixel (1, 0) channel 0 is inf"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    use super::*;

    fn tmpdir(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("inlay-io-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn test_image() -> Image<Rgb> {
        let (w, h) = (7, 5);
        let data =
            (0..w * h).map(|i| Rgb::new(i as f32 * 0.37, 1.0 / (1.0 + i as f32), 0.01 * i as f32)).collect();
        Image { width: w, height: h, data }
    }

    #[test]
    fn format_from_extension_ignores_case_and_lists_valid() {
        assert_eq!(ImageFormat::from_path(Path::new("a.JPEG")).unwrap(), ImageFormat::Jpeg);
        let e = ImageFormat::from_path(Path::new("a.Gif")).unwrap_err().to_string();
        assert_eq!(e, "a.Gif: unknown format \"gif\" (valid: png, jpg, jpeg, tif, tiff, exr, hdr, pic, pfm)");
    }

    #[test]
    fn linear_formats_round_trip() {
        let d = tmpdir("rt");
        let img = test_image();
        for (ext, tol) in [("exr", 0.0), ("pfm", 0.0), ("hdr", 0.01)] {
            let p = d.join(format!("a.{ext}"));
            write_rgb(&p, &img).unwrap();
            let back = read_rgb(&p).unwrap();
            assert_eq!((back.width, back.height), (img.width, img.height), "{ext}");
            for (a, b) in img.data.iter().zip(&back.data) {
                let err = (*a - *b).abs().max_element();
                assert!(err <= tol * a.max_element().max(1e-3) + 1e-7, "{ext}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn png_round_trip_is_srgb() {
        let d = tmpdir("png");
        let img = Image::new(3, 2, Rgb::new(0.2159, 0.5, 1.0));
        let p = d.join("a.png");
        write_rgb(&p, &img).unwrap();
        let raw = read_rgb8(&p).unwrap();
        assert_eq!(raw.data[0], [128, 188, 255]);
        let back = read_rgb(&p).unwrap();
        assert!((back.data[0] - img.data[0]).abs().max_element() < 0.004);
    }

    #[test]
    fn truncated_jpeg_is_an_error() {
        let d = tmpdir("jpg");
        let p = d.join("a.jpg");
        let img = Image::new(64, 48, Rgb::new(0.3, 0.5, 0.7));
        write_rgb(&p, &img).unwrap();
        assert!(read_rgb(&p).is_ok());
        let bytes = std::fs::read(&p).unwrap();
        std::fs::write(&p, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let e = read_rgb(&p).unwrap_err().to_string();
        assert!(e.contains("a.jpg") && e.contains("truncated"), "{e}");
    }

    #[test]
    fn unknown_extension_lists_valid_ones() {
        let e = write_rgb(Path::new("/tmp/x.bmp"), &test_image()).unwrap_err().to_string();
        assert!(e.contains("bmp") && e.contains("exr") && e.contains("png"), "{e}");
    }

    #[test]
    fn truncated_and_empty_files_are_errors() {
        let d = tmpdir("trunc");
        let img = test_image();
        for ext in ["exr", "hdr", "pfm", "png"] {
            let p = d.join(format!("t.{ext}"));
            write_rgb(&p, &img).unwrap();
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
            let err = read_rgb(&p).expect_err(ext);
            assert!(err.to_string().contains("t."), "{err}");
            std::fs::write(&p, b"").unwrap();
            assert!(read_rgb(&p).is_err());
        }
        let p = d.join("z.exr");
        assert!(write_rgb(&p, &Image { width: 0, height: 0, data: vec![] }).is_err());
        assert!(!p.exists(), "no partial output");
    }
}
