//! The contact sheet: the intermediate images of a differential render side by side, each
//! downscaled and labelled, as one 8-bit sRGB image.
//!
//! Fixed layout (row-major, three tiles per row, [`SHEET_ORDER`]):
//! `LOCAL | OBJECTS | MASK` over `DIFFERENCE | PLATE | FINAL`. Radiance tiles are sRGB-encoded
//! and clipped at 1 (no exposure change); the mask is grey (white = covered); the difference
//! `objects − local` is shown by [`difference_preview`].

use inlay_core::color::{linear_to_srgb8, luminance};
use inlay_core::{Image, Rgb};

use crate::differential::CgLayers;
use crate::error::{check_same_size, CompositeError};
use crate::font::{ink, GLYPH_H, GLYPH_W};

/// Tiles are box-downscaled by the smallest integer factor that makes them at most this wide.
const MAX_TILE_WIDTH: usize = 320;
/// Tiles per row.
const COLUMNS: usize = 3;
/// Gap between tiles and around the sheet, pixels.
const GAP: usize = 4;
/// Font pixels are drawn as squares of this many image pixels.
const FONT_SCALE: usize = 2;
/// Height of the label band above each tile.
const LABEL_BAND: usize = GLYPH_H * FONT_SCALE + 6;
/// Background and label colours.
const BACKGROUND: [u8; 3] = [24, 24, 24];
const INK: [u8; 3] = [235, 235, 235];
/// The difference preview's full scale is this quantile of |Y(objects − local)| over the
/// changed pixels (so a few fireflies do not flatten the shadow).
const DIFFERENCE_QUANTILE: f64 = 0.99;

/// One tile of the contact sheet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SheetTile {
    /// The local scene alone.
    Local,
    /// Local scene + objects.
    Objects,
    /// Object coverage.
    Mask,
    /// `objects − local`.
    Difference,
    /// The photograph.
    Plate,
    /// The composite.
    Final,
}

/// The tiles in sheet order (left to right, top to bottom).
pub const SHEET_ORDER: [SheetTile; 6] = [
    SheetTile::Local,
    SheetTile::Objects,
    SheetTile::Mask,
    SheetTile::Difference,
    SheetTile::Plate,
    SheetTile::Final,
];

impl SheetTile {
    /// The label drawn above the tile.
    pub fn label(self) -> &'static str {
        match self {
            SheetTile::Local => "LOCAL",
            SheetTile::Objects => "OBJECTS",
            SheetTile::Mask => "MASK",
            SheetTile::Difference => "DIFFERENCE",
            SheetTile::Plate => "PLATE",
            SheetTile::Final => "FINAL",
        }
    }
}

/// Signed preview of a difference layer: mid grey (128) = no change, darker = the objects
/// darken the local scene (shadows), lighter = they brighten it (interreflections); full scale
/// is the 99th percentile of |luminance| over the pixels that change.
pub fn difference_preview(diff: &Image<Rgb>) -> Image<[u8; 3]> {
    let mut mags: Vec<f32> = diff.data.iter().map(|d| luminance(*d).abs()).filter(|m| *m > 0.0).collect();
    let range = if mags.is_empty() {
        1.0
    } else {
        let k = ((mags.len() - 1) as f64 * DIFFERENCE_QUANTILE) as usize;
        let (_, v, _) = mags.select_nth_unstable_by(k, f32::total_cmp);
        v.max(f32::MIN_POSITIVE)
    };
    diff.map(|d| {
        let v = (luminance(*d) / range).clamp(-1.0, 1.0);
        let g = if v.is_finite() { (127.5 + 127.5 * v).round() as u8 } else { 128 };
        [g; 3]
    })
}

/// Builds the contact sheet from the CG layers (render size), the plate and the final image
/// (both at the plate's size, which equals the render's).
pub fn contact_sheet(
    layers: &CgLayers,
    plate: &Image<Rgb>,
    final_image: &Image<Rgb>,
) -> Result<Image<[u8; 3]>, CompositeError> {
    layers.size()?;
    check_same_size("plate", plate, "objects render", &layers.objects)?;
    check_same_size("final image", final_image, "objects render", &layers.objects)?;
    let tone = |img: &Image<Rgb>| img.map(|c| c.to_array().map(linear_to_srgb8));
    let diff = Image {
        width: layers.objects.width,
        height: layers.objects.height,
        data: layers.objects.data.iter().zip(&layers.local.data).map(|(f, l)| *f - *l).collect(),
    };
    let tiles: Vec<(SheetTile, Image<[u8; 3]>)> = SHEET_ORDER
        .iter()
        .map(|t| {
            let img = match t {
                SheetTile::Local => tone(&layers.local),
                SheetTile::Objects => tone(&layers.objects),
                SheetTile::Mask => layers.mask.map(|m| [linear_to_srgb8(*m); 3]),
                SheetTile::Difference => difference_preview(&diff),
                SheetTile::Plate => tone(plate),
                SheetTile::Final => tone(final_image),
            };
            (*t, img)
        })
        .collect();

    // Layout: every tile downscaled by one integer factor.
    let factor = layers.objects.width.div_ceil(MAX_TILE_WIDTH).max(1);
    let tw = layers.objects.width.div_ceil(factor);
    let th = layers.objects.height.div_ceil(factor);
    let rows = SHEET_ORDER.len().div_ceil(COLUMNS);
    let width = GAP + COLUMNS * (tw + GAP);
    let height = GAP + rows * (LABEL_BAND + th + GAP);
    let mut sheet = Image::new(width, height, BACKGROUND);
    for (i, (tile, img)) in tiles.iter().enumerate() {
        let ox = GAP + (i % COLUMNS) * (tw + GAP);
        let oy = GAP + (i / COLUMNS) * (LABEL_BAND + th + GAP);
        draw_label(&mut sheet, ox, oy + (LABEL_BAND - GLYPH_H * FONT_SCALE) / 2, tile.label());
        let small = downscale(img, factor);
        for y in 0..small.height {
            for x in 0..small.width {
                *sheet.get_mut(ox + x, oy + LABEL_BAND + y) = *small.get(x, y);
            }
        }
    }
    Ok(sheet)
}

/// Box filter by an integer factor (in 8-bit code values; a preview, not radiometry).
fn downscale(img: &Image<[u8; 3]>, factor: usize) -> Image<[u8; 3]> {
    if factor <= 1 {
        return img.clone();
    }
    let (w, h) = (img.width.div_ceil(factor), img.height.div_ceil(factor));
    let mut out = Image::new(w, h, [0u8; 3]);
    for y in 0..h {
        for x in 0..w {
            let mut s = [0u32; 3];
            let mut n = 0u32;
            for yy in y * factor..((y + 1) * factor).min(img.height) {
                for xx in x * factor..((x + 1) * factor).min(img.width) {
                    let p = img.get(xx, yy);
                    for c in 0..3 {
                        s[c] += p[c] as u32;
                    }
                    n += 1;
                }
            }
            *out.get_mut(x, y) = s.map(|v| ((v + n / 2) / n.max(1)) as u8);
        }
    }
    out
}

/// Draws `text` with its top-left corner at (x0, y0), clipped to the sheet.
fn draw_label(sheet: &mut Image<[u8; 3]>, x0: usize, y0: usize, text: &str) {
    let advance = (GLYPH_W + 1) * FONT_SCALE;
    for (i, c) in text.chars().enumerate() {
        for row in 0..GLYPH_H {
            for col in 0..GLYPH_W {
                if !ink(c, col, row) {
                    continue;
                }
                for dy in 0..FONT_SCALE {
                    for dx in 0..FONT_SCALE {
                        let x = x0 + i * advance + col * FONT_SCALE + dx;
                        let y = y0 + row * FONT_SCALE + dy;
                        if x < sheet.width && y < sheet.height {
                            *sheet.get_mut(x, y) = INK;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sheet_layout_and_tiles() {
        let (w, h) = (640, 480);
        let local = Image::new(w, h, Rgb::splat(0.2));
        let mut objects = local.clone();
        *objects.get_mut(10, 10) = Rgb::ZERO;
        let layers = CgLayers { objects, local: local.clone(), mask: Image::new(w, h, 1.0) };
        let plate = Image::new(w, h, Rgb::splat(1.0));
        let sheet = contact_sheet(&layers, &plate, &local).unwrap();
        // 640 wide → factor 2 → 320×240 tiles, three per row, two rows.
        assert_eq!(sheet.width, GAP + 3 * (320 + GAP));
        assert_eq!(sheet.height, GAP + 2 * (LABEL_BAND + 240 + GAP));
        let tile_px = |i: usize, x: usize, y: usize| {
            *sheet.get(
                GAP + (i % 3) * (320 + GAP) + x,
                GAP + (i / 3) * (LABEL_BAND + 240 + GAP) + LABEL_BAND + y,
            )
        };
        assert_eq!(tile_px(0, 100, 100), [linear_to_srgb8(0.2); 3]); // local
        assert_eq!(tile_px(2, 100, 100), [255; 3]); // mask
        assert_eq!(tile_px(3, 100, 100), [128; 3]); // no difference = mid grey
        assert!(tile_px(3, 5, 5)[0] < 128); // the darkened pixel (averaged 2×2)
        assert_eq!(tile_px(4, 100, 100), [255; 3]); // plate
                                                    // A label is drawn in the first band.
        let band_ink = (0..LABEL_BAND)
            .flat_map(|y| (0..320).map(move |x| (x, y)))
            .filter(|(x, y)| *sheet.get(GAP + x, GAP + y) == INK)
            .count();
        assert!(band_ink > 50, "{band_ink}");
        let bad = contact_sheet(&layers, &Image::new(3, 3, Rgb::ZERO), &local).unwrap_err();
        assert!(bad.to_string().contains("plate"));
    }
}
