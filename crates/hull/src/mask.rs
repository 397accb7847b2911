//! Silhouettes: 8-bit masks (white = object), or masks taken from the difference between a
//! photo and a clean plate of the same view (the same viewpoint without the object).
//!
//! From a clean plate: a pixel is the object's when its colour differs from the plate's by
//! more than [`CleanPlateParams::threshold`] (Euclidean distance of the 8-bit sRGB triples,
//! default 40 of 441); the raw difference is then opened (erosion then dilation, a disc of
//! [`CleanPlateParams::open_px`], removing noise specks) and closed (dilation then erosion, a
//! disc of [`CleanPlateParams::close_px`], filling pinholes where the object's colour matches
//! the plate), and only the largest 8-connected components are kept: the largest and any
//! other at least [`CleanPlateParams::keep_fraction`] of its area. A shadow the object casts
//! that darkens the plate by more than the threshold is taken as object; raise the threshold
//! or give masks when the shadows are strong.

use inlay_core::Image;
use rayon::prelude::*;

use crate::distance::squared_distance;

/// A silhouette: `true` where the object is.
#[derive(Clone, Debug, PartialEq)]
pub struct Mask {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major, `true` = object.
    pub inside: Vec<bool>,
}

impl Mask {
    /// A mask from an 8-bit grey image: object where the value is at least 128.
    pub fn from_luma(img: &Image<u8>) -> Self {
        Self { width: img.width, height: img.height, inside: img.data.iter().map(|&v| v >= 128).collect() }
    }

    /// The number of object pixels.
    pub fn area(&self) -> usize {
        self.inside.iter().filter(|&&b| b).count()
    }

    /// Whether (x, y) is inside (false beyond the image).
    pub fn at(&self, x: i64, y: i64) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.inside[y as usize * self.width + x as usize]
    }

    /// The bounding box of the object pixels, `[x0, y0, x1, y1]` inclusive; `None` when empty.
    pub fn bbox(&self) -> Option<[usize; 4]> {
        let mut b: Option<[usize; 4]> = None;
        for y in 0..self.height {
            for x in 0..self.width {
                if self.inside[y * self.width + x] {
                    let e = b.get_or_insert([x, y, x, y]);
                    e[0] = e[0].min(x);
                    e[1] = e[1].min(y);
                    e[2] = e[2].max(x);
                    e[3] = e[3].max(y);
                }
            }
        }
        b
    }

    /// The outline: object pixels with a 4-neighbour outside (the image's surround counts
    /// as outside).
    pub fn contour(&self) -> Vec<bool> {
        let (w, h) = (self.width as i64, self.height as i64);
        (0..w * h)
            .into_par_iter()
            .map(|i| {
                let (x, y) = (i % w, i / w);
                self.at(x, y)
                    && !(self.at(x - 1, y) && self.at(x + 1, y) && self.at(x, y - 1) && self.at(x, y + 1))
            })
            .collect()
    }

    /// Dilation by a disc of radius `r` px (a pixel within `r` of an object pixel).
    pub fn dilate(&self, r: f64) -> Self {
        let d = squared_distance(self.width, self.height, &self.inside);
        Self { inside: d.iter().map(|&v| v <= r * r).collect(), ..*self }
    }

    /// Erosion by a disc of radius `r` px (the image's surround counts as object, so a mask
    /// touching the border is not eaten from there).
    pub fn erode(&self, r: f64) -> Self {
        let outside: Vec<bool> = self.inside.iter().map(|&b| !b).collect();
        let d = squared_distance(self.width, self.height, &outside);
        Self { inside: d.iter().map(|&v| v > r * r).collect(), ..*self }
    }

    /// The 8-connected components: a label per pixel (0 = background, 1.. = component) and
    /// each component's area (index `label − 1`), labelled in raster order.
    pub fn components(&self) -> (Vec<u32>, Vec<usize>) {
        let (w, h) = (self.width, self.height);
        let mut label = vec![0u32; w * h];
        let mut areas = Vec::new();
        let mut stack = Vec::new();
        for start in 0..w * h {
            if !self.inside[start] || label[start] != 0 {
                continue;
            }
            let id = areas.len() as u32 + 1;
            let mut area = 0;
            label[start] = id;
            stack.push(start);
            while let Some(i) = stack.pop() {
                area += 1;
                let (x, y) = ((i % w) as i64, (i / w) as i64);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (nx, ny) = (x + dx, y + dy);
                        if self.at(nx, ny) {
                            let j = ny as usize * w + nx as usize;
                            if label[j] == 0 {
                                label[j] = id;
                                stack.push(j);
                            }
                        }
                    }
                }
            }
            areas.push(area);
        }
        (label, areas)
    }

    /// Keeps the largest component and those at least `fraction` of its area.
    pub fn keep_largest(&self, fraction: f64) -> Self {
        let (label, areas) = self.components();
        let Some(&largest) = areas.iter().max() else { return self.clone() };
        let keep: Vec<bool> =
            areas.iter().map(|&a| a == largest || a as f64 >= fraction * largest as f64).collect();
        Self { inside: label.iter().map(|&l| l > 0 && keep[l as usize - 1]).collect(), ..*self }
    }
}

/// How a mask is taken from a clean plate (see the module's documentation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CleanPlateParams {
    /// Colour difference (Euclidean, 8-bit sRGB units, 0–441) above which a pixel is object.
    pub threshold: f64,
    /// Radius of the opening disc (px); 0 skips it.
    pub open_px: f64,
    /// Radius of the closing disc (px); 0 skips it.
    pub close_px: f64,
    /// Components at least this fraction of the largest one's area are kept too.
    pub keep_fraction: f64,
}

impl Default for CleanPlateParams {
    fn default() -> Self {
        Self { threshold: 40.0, open_px: 1.5, close_px: 3.0, keep_fraction: 0.2 }
    }
}

/// The object's silhouette from a photo and the clean plate of the same view (same size;
/// the caller checks). See the module's documentation for the steps.
pub fn mask_from_clean_plate(photo: &Image<[u8; 3]>, plate: &Image<[u8; 3]>, p: &CleanPlateParams) -> Mask {
    let t2 = p.threshold * p.threshold;
    let inside = photo
        .data
        .par_iter()
        .zip(plate.data.par_iter())
        .map(|(a, b)| {
            let d: f64 = (0..3).map(|c| (a[c] as f64 - b[c] as f64).powi(2)).sum();
            d > t2
        })
        .collect();
    let mut m = Mask { width: photo.width, height: photo.height, inside };
    if p.open_px > 0.0 {
        m = m.erode(p.open_px).dilate(p.open_px);
    }
    if p.close_px > 0.0 {
        m = m.dilate(p.close_px).erode(p.close_px);
    }
    m.keep_largest(p.keep_fraction)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(w: usize, h: usize, cx: f64, cy: f64, r: f64) -> Mask {
        let inside = (0..w * h)
            .map(|i| ((i % w) as f64 - cx).powi(2) + ((i / w) as f64 - cy).powi(2) <= r * r)
            .collect();
        Mask { width: w, height: h, inside }
    }

    #[test]
    fn opening_removes_specks_and_closing_fills_pinholes() {
        let mut m = disc(60, 50, 30.0, 25.0, 12.0);
        m.inside[25 * 60 + 30] = false; // a pinhole
        m.inside[3 * 60 + 3] = true; // a speck
        let p = CleanPlateParams::default();
        let cleaned = m.erode(p.open_px).dilate(p.open_px).dilate(p.close_px).erode(p.close_px);
        assert!(cleaned.inside[25 * 60 + 30]);
        assert!(!cleaned.inside[3 * 60 + 3]);
        let truth = disc(60, 50, 30.0, 25.0, 12.0);
        let differ = cleaned.inside.iter().zip(&truth.inside).filter(|(a, b)| a != b).count();
        assert!(differ < 12, "{differ}");
    }

    #[test]
    fn small_components_are_dropped() {
        let mut m = disc(80, 40, 20.0, 20.0, 10.0);
        let small = disc(80, 40, 65.0, 20.0, 3.0);
        for (a, b) in m.inside.iter_mut().zip(&small.inside) {
            *a |= *b;
        }
        let (_, areas) = m.components();
        assert_eq!(areas.len(), 2);
        let kept = m.keep_largest(0.2);
        assert_eq!(kept.area(), disc(80, 40, 20.0, 20.0, 10.0).area());
        assert_eq!(m.keep_largest(0.05).area(), m.area());
    }
}
