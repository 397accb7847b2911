//! The contact sheet: the intermediate images of a differential render side by side, each
//! downscaled and labelled, as one 8-bit sRGB image.
//!
//! Fixed layout (row-major, three tiles per row, [`SHEET_ORDER`]):
//! `LOCAL | OBJECTS | MASK` over `DIFFERENCE | PLATE | FINAL`. Radiance tiles are sRGB-encoded
//! and clipped at 1; the rendered layers (LOCAL, OBJECTS) are first multiplied by the plate's
//! exposure scale, so every tile is on the plate's scale; the mask is grey (white = covered);
//! the difference `objects − local` is shown by [`difference_preview`].

use inlay_core::color::luminance;
use inlay_core::{Image, Rgb};

use crate::differential::CgLayers;
use crate::error::{check_same_size, CompositeError};
use inlay_core::draw::{draw_text, text_width, GLYPH_H};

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

/// Builds the contact sheet from the CG layers (render size, in the light's units), the plate
/// and the final image (both at the plate's size, which equals the render's); `exposure` is the
/// scale from the light's units to the plate's (what the composite multiplied the change by).
pub fn contact_sheet(
    layers: &CgLayers,
    plate: &Image<Rgb>,
    final_image: &Image<Rgb>,
    exposure: f32,
) -> Result<Image<[u8; 3]>, CompositeError> {
    if !(exposure.is_finite() && exposure > 0.0) {
        return Err(CompositeError::InvalidParameter {
            name: "exposure",
            requirement: "finite and > 0",
            value: exposure as f64,
        });
    }
    layers.size()?;
    check_same_size("plate", plate, "objects render", &layers.objects)?;
    check_same_size("final image", final_image, "objects render", &layers.objects)?;
    let tone = |img: &Image<Rgb>, scale: f32| crate::preview::tone_map(img, scale);
    let diff = Image {
        width: layers.objects.width,
        height: layers.objects.height,
        data: layers.objects.data.iter().zip(&layers.local.data).map(|(f, l)| *f - *l).collect(),
    };
    let tiles: Vec<(SheetTile, Image<[u8; 3]>)> = SHEET_ORDER
        .iter()
        .map(|t| {
            let img = match t {
                SheetTile::Local => tone(&layers.local, exposure),
                SheetTile::Objects => tone(&layers.objects, exposure),
                SheetTile::Mask => crate::preview::coverage_preview(&layers.mask),
                SheetTile::Difference => difference_preview(&diff),
                SheetTile::Plate => tone(plate, 1.0),
                SheetTile::Final => tone(final_image, 1.0),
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
        draw_label(&mut sheet, ox, oy + (LABEL_BAND - GLYPH_H * FONT_SCALE) / 2, tile.label(), tw);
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

/// Draws a tile's label with its top-left corner at (x0, y0), at half size when it would be
/// wider than the tile (`width`).
fn draw_label(sheet: &mut Image<[u8; 3]>, x0: usize, y0: usize, text: &str, width: usize) {
    let scale = if text_width(text, FONT_SCALE) > width { 1 } else { FONT_SCALE };
    draw_text(sheet, x0 as i64, y0 as i64, text, scale, INK);
}

#[cfg(test)]
mod tests {
    use super::*;
    use inlay_core::color::linear_to_srgb8;

    #[test]
    fn sheet_layout_and_tiles() {
        let (w, h) = (640, 480);
        let local = Image::new(w, h, Rgb::splat(0.2));
        let mut objects = local.clone();
        *objects.get_mut(10, 10) = Rgb::ZERO;
        let layers = CgLayers { objects, local: local.clone(), mask: Image::new(w, h, 1.0) };
        let plate = Image::new(w, h, Rgb::splat(1.0));
        let sheet = contact_sheet(&layers, &plate, &local, 1.0).unwrap();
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
        let bad = contact_sheet(&layers, &Image::new(3, 3, Rgb::ZERO), &local, 1.0).unwrap_err();
        assert!(bad.to_string().contains("plate"));
        assert!(contact_sheet(&layers, &plate, &local, 0.0).is_err());
    }

    #[test]
    fn rendered_tiles_are_on_the_plates_scale() {
        // The light's units are 100× the plate's: at exposure 0.01 the local tile shows what
        // the plate shows; unscaled it would be white.
        let (w, h) = (32, 16);
        let local = Image::new(w, h, Rgb::splat(20.0));
        let layers = CgLayers { objects: local.clone(), local: local.clone(), mask: Image::new(w, h, 0.0) };
        let plate = Image::new(w, h, Rgb::splat(0.2));
        let sheet = contact_sheet(&layers, &plate, &plate, 0.01).unwrap();
        let px = |i: usize| {
            *sheet.get(GAP + (i % 3) * (w + GAP) + 5, GAP + (i / 3) * (LABEL_BAND + h + GAP) + LABEL_BAND + 5)
        };
        assert_eq!(px(0), [linear_to_srgb8(0.2); 3]);
        assert_eq!(px(1), [linear_to_srgb8(0.2); 3]);
        assert_eq!(px(4), [linear_to_srgb8(0.2); 3]);
    }
}
