//! Portable float map (`PF` colour / `Pf` grey), bottom row first, endianness from the scale.

use std::io::Write;
use std::path::Path;

use inlay_core::{Image, Rgb};

use crate::error::IoError;

/// Reads a PFM file.
pub fn read_pfm(path: &Path) -> Result<Image<Rgb>, IoError> {
    let bytes = crate::input::read_bytes(path, inlay_core::FileKind::Image)?;
    let mut pos = 0;
    let mut token = || -> Result<String, IoError> {
        while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        if start == pos {
            return Err(IoError::decode(path, "truncated header"));
        }
        Ok(String::from_utf8_lossy(&bytes[start..pos]).into_owned())
    };
    let channels = match token()?.as_str() {
        "PF" => 3,
        "Pf" => 1,
        other => return Err(IoError::decode(path, format!("not a PFM file (magic {other:?})"))),
    };
    let parse =
        |s: String| s.parse::<f64>().map_err(|_| IoError::decode(path, format!("bad header value {s:?}")));
    let size =
        |s: String| s.parse::<u64>().map_err(|_| IoError::decode(path, format!("bad image size {s:?}")));
    let (w, h) = (size(token()?)?, size(token()?)?);
    let scale = parse(token()?)?;
    pos += 1; // the single whitespace byte after the scale
    if w == 0 || h == 0 {
        return Err(IoError::decode(path, "image has zero size"));
    }
    crate::input::check_image_size(path, w, h, 12)?;
    let (w, h) = (w as usize, h as usize);
    if !scale.is_finite() || scale == 0.0 {
        return Err(IoError::decode(path, format!("bad scale {scale}")));
    }
    let need = w
        .checked_mul(h)
        .and_then(|n| n.checked_mul(channels * 4))
        .ok_or_else(|| IoError::decode(path, "image too large"))?;
    let body = bytes.get(pos..pos + need).ok_or_else(|| IoError::decode(path, "truncated pixel data"))?;
    let little = scale < 0.0;
    let val = |i: usize| {
        let b = [body[4 * i], body[4 * i + 1], body[4 * i + 2], body[4 * i + 3]];
        if little {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        }
    };
    let mut data = vec![Rgb::ZERO; w * h];
    for row in 0..h {
        let y = h - 1 - row;
        for x in 0..w {
            let i = (row * w + x) * channels;
            data[y * w + x] =
                if channels == 3 { Rgb::new(val(i), val(i + 1), val(i + 2)) } else { Rgb::splat(val(i)) };
        }
    }
    Ok(Image { width: w, height: h, data })
}

/// Writes a colour PFM (little-endian).
pub fn write_pfm(path: &Path, img: &Image<Rgb>) -> Result<(), IoError> {
    crate::image_io::check_finite_rgb(path, img)?;
    crate::atomic::write_atomic(path, |w| {
        let mut buf = format!("PF\n{} {}\n-1.0\n", img.width, img.height).into_bytes();
        buf.reserve(img.width * img.height * 12);
        for y in (0..img.height).rev() {
            for x in 0..img.width {
                for v in img.get(x, y).to_array() {
                    buf.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        w.write_all(&buf).map_err(|e| IoError::new(path, e))
    })
}
