//! Radiance RGBE (`.hdr`) reading and writing (Ward 1991), written here because real files
//! vary: lines before `#?RADIANCE` (e.g. `VIEW=`), `EXPOSURE=` (applied on reading), flat or
//! run-length encoded scanlines, and the `-Y H +X W` orientation.

use std::io::Write;
use std::path::Path;

use inlay_core::{Image, Rgb};

use crate::error::IoError;

fn rgbe_to_rgb(p: [u8; 4], exposure: f32) -> Rgb {
    if p[3] == 0 {
        return Rgb::ZERO;
    }
    let f = (2.0f32).powi(p[3] as i32 - 136) / exposure;
    Rgb::new(p[0] as f32 * f, p[1] as f32 * f, p[2] as f32 * f)
}

fn rgb_to_rgbe(c: Rgb) -> [u8; 4] {
    let m = c.max_element();
    if !(m > 1e-32) || !m.is_finite() {
        return [0, 0, 0, 0];
    }
    // m = mant * 2^e with mant in [0.5, 1): store v * 256 / 2^e.
    let e = m.log2().floor() as i32 + 1;
    let scale = 256.0 / (2.0f32).powi(e);
    let q = |v: f32| (v.max(0.0) * scale).min(255.0) as u8;
    [q(c.x), q(c.y), q(c.z), (e + 128).clamp(0, 255) as u8]
}

/// Reads a Radiance `.hdr` file as linear RGB.
pub fn read_hdr(path: &Path) -> Result<Image<Rgb>, IoError> {
    let bytes = crate::input::read_bytes(path, inlay_core::FileKind::Image)?;
    let mut pos = 0;
    let mut saw_magic = false;
    let mut exposure = 1.0f32;
    // Header: lines until an empty one; the magic may follow other lines.
    loop {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|i| pos + i)
            .ok_or_else(|| IoError::decode(path, "truncated header"))?;
        let line = String::from_utf8_lossy(&bytes[pos..end]).trim_end_matches('\r').to_string();
        pos = end + 1;
        if line.starts_with("#?") {
            saw_magic = true;
        } else if let Some(v) = line.strip_prefix("EXPOSURE=") {
            exposure *=
                v.trim().parse::<f32>().map_err(|_| IoError::decode(path, format!("bad {line:?}")))?;
        } else if let Some(v) = line.strip_prefix("FORMAT=") {
            if v.trim() != "32-bit_rle_rgbe" {
                return Err(IoError::decode(path, format!("unsupported {line:?} (only 32-bit_rle_rgbe)")));
            }
        } else if line.is_empty() && saw_magic {
            break;
        }
        if pos > 65536 {
            return Err(IoError::decode(path, "no Radiance header found"));
        }
    }
    if !(exposure > 0.0) {
        exposure = 1.0;
    }
    let end = bytes[pos..]
        .iter()
        .position(|&b| b == b'\n')
        .map(|i| pos + i)
        .ok_or_else(|| IoError::decode(path, "missing resolution line"))?;
    let res = String::from_utf8_lossy(&bytes[pos..end]).to_string();
    pos = end + 1;
    let parts: Vec<&str> = res.split_whitespace().collect();
    let (w, h, flip_y, flip_x) = match parts.as_slice() {
        [ya, hs, xa, ws] if ya.ends_with('Y') && xa.ends_with('X') => {
            let h: usize =
                hs.parse().map_err(|_| IoError::decode(path, format!("bad resolution {res:?}")))?;
            let w: usize =
                ws.parse().map_err(|_| IoError::decode(path, format!("bad resolution {res:?}")))?;
            (w, h, ya.starts_with('+'), xa.starts_with('-'))
        }
        _ => return Err(IoError::decode(path, format!("unsupported resolution line {res:?}"))),
    };
    if w == 0 || h == 0 {
        return Err(IoError::decode(path, "image has zero size"));
    }
    crate::input::check_image_size(path, w as u64, h as u64, 12)?;
    let truncated = || IoError::decode(path, "truncated pixel data");
    // Every scanline takes at least 4 bytes (an RLE header or one pixel), so a header that
    // declares more rows than the file can hold is refused before the pixels are allocated.
    if ((bytes.len() - pos) as u64) < 4 * h as u64 {
        return Err(truncated());
    }
    let mut data = vec![Rgb::ZERO; w * h];
    let mut scan = vec![[0u8; 4]; w];
    for row in 0..h {
        let head = bytes.get(pos..pos + 4).ok_or_else(truncated)?;
        if (8..0x8000).contains(&w) && head[0] == 2 && head[1] == 2 && head[2] & 0x80 == 0 {
            // New-style RLE: four component planes, each as runs and literals.
            if ((head[2] as usize) << 8 | head[3] as usize) != w {
                return Err(IoError::decode(path, "scanline width mismatch"));
            }
            pos += 4;
            for c in 0..4 {
                let mut x = 0;
                while x < w {
                    let n = *bytes.get(pos).ok_or_else(truncated)? as usize;
                    pos += 1;
                    if n > 128 {
                        let count = n - 128;
                        let v = *bytes.get(pos).ok_or_else(truncated)?;
                        pos += 1;
                        if x + count > w {
                            return Err(IoError::decode(path, "run overflows scanline"));
                        }
                        for s in &mut scan[x..x + count] {
                            s[c] = v;
                        }
                        x += count;
                    } else {
                        if n == 0 || x + n > w {
                            return Err(IoError::decode(path, "bad literal run"));
                        }
                        let src = bytes.get(pos..pos + n).ok_or_else(truncated)?;
                        for (s, &v) in scan[x..x + n].iter_mut().zip(src) {
                            s[c] = v;
                        }
                        pos += n;
                        x += n;
                    }
                }
            }
        } else {
            // Flat (or old-style RLE, with repeat pixels 1,1,1,n).
            let mut x = 0;
            let mut shift = 0;
            while x < w {
                let p = bytes.get(pos..pos + 4).ok_or_else(truncated)?;
                pos += 4;
                if p[0] == 1 && p[1] == 1 && p[2] == 1 && x > 0 {
                    let count = (p[3] as usize) << shift;
                    let prev = scan[x - 1];
                    if x + count > w {
                        return Err(IoError::decode(path, "run overflows scanline"));
                    }
                    for s in &mut scan[x..x + count] {
                        *s = prev;
                    }
                    x += count;
                    shift += 8;
                } else {
                    scan[x] = [p[0], p[1], p[2], p[3]];
                    x += 1;
                    shift = 0;
                }
            }
        }
        let y = if flip_y { h - 1 - row } else { row };
        for (x, s) in scan.iter().enumerate() {
            let xx = if flip_x { w - 1 - x } else { x };
            data[y * w + xx] = rgbe_to_rgb(*s, exposure);
        }
    }
    Ok(Image { width: w, height: h, data })
}

/// Writes a Radiance `.hdr` file (flat RGBE scanlines, `-Y H +X W`).
pub fn write_hdr(path: &Path, img: &Image<Rgb>) -> Result<(), IoError> {
    crate::image_io::check_finite_rgb(path, img)?;
    crate::atomic::write_atomic(path, |w| {
        let mut buf = format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {} +X {}\n", img.height, img.width)
            .into_bytes();
        for p in &img.data {
            buf.extend_from_slice(&rgb_to_rgbe(*p));
        }
        w.write_all(&buf).map_err(|e| IoError::new(path, e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgbe_round_trip_within_quantisation() {
        for v in [1e-3f32, 0.3, 1.0, 7.5, 3351.0] {
            let c = Rgb::new(v, v * 0.5, v * 0.25);
            let back = rgbe_to_rgb(rgb_to_rgbe(c), 1.0);
            assert!(((back - c).abs() / v).max_element() < 0.01, "{c} -> {back}");
        }
    }

    #[test]
    fn reads_header_with_line_before_magic() {
        let dir = std::env::temp_dir().join(format!("inlay-hdr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("view.hdr");
        let mut bytes =
            b"VIEW= -vta -vp 0 0 0\n#?RADIANCE\nFORMAT=32-bit_rle_rgbe\nEXPOSURE=2\n\n-Y 1 +X 2\n".to_vec();
        bytes.extend_from_slice(&rgb_to_rgbe(Rgb::splat(1.0)));
        bytes.extend_from_slice(&rgb_to_rgbe(Rgb::splat(4.0)));
        std::fs::write(&p, bytes).unwrap();
        let img = read_hdr(&p).unwrap();
        assert_eq!((img.width, img.height), (2, 1));
        assert!((img.data[0].x - 0.5).abs() < 1e-6 && (img.data[1].x - 2.0).abs() < 1e-6);
    }
}
