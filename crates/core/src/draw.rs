//! Drawing on 8-bit pictures (labels, plots, overlays): a 5×7 block-letter font drawn here
//! glyph by glyph (capitals, digits and the punctuation of numbers and axis labels; lower case
//! is drawn as upper case, anything else as a blank), text and 2-pixel lines.

use crate::Image;

/// Glyph width in font pixels.
pub const GLYPH_W: usize = 5;
/// Glyph height in font pixels.
pub const GLYPH_H: usize = 7;

/// The glyph table: a letter and its seven rows, `#` = ink.
const GLYPHS: &[(char, [&str; GLYPH_H])] = &[
    ('A', [".###.", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"]),
    ('B', ["####.", "#...#", "#...#", "####.", "#...#", "#...#", "####."]),
    ('C', [".###.", "#...#", "#....", "#....", "#....", "#...#", ".###."]),
    ('D', ["####.", "#...#", "#...#", "#...#", "#...#", "#...#", "####."]),
    ('E', ["#####", "#....", "#....", "####.", "#....", "#....", "#####"]),
    ('F', ["#####", "#....", "#....", "####.", "#....", "#....", "#...."]),
    ('G', [".###.", "#...#", "#....", "#.###", "#...#", "#...#", ".####"]),
    ('H', ["#...#", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"]),
    ('I', [".###.", "..#..", "..#..", "..#..", "..#..", "..#..", ".###."]),
    ('J', ["..###", "...#.", "...#.", "...#.", "...#.", "#..#.", ".##.."]),
    ('K', ["#...#", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "#...#"]),
    ('L', ["#....", "#....", "#....", "#....", "#....", "#....", "#####"]),
    ('M', ["#...#", "##.##", "#.#.#", "#.#.#", "#...#", "#...#", "#...#"]),
    ('N', ["#...#", "##..#", "#.#.#", "#..##", "#...#", "#...#", "#...#"]),
    ('O', [".###.", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."]),
    ('P', ["####.", "#...#", "#...#", "####.", "#....", "#....", "#...."]),
    ('Q', [".###.", "#...#", "#...#", "#...#", "#.#.#", "#..#.", ".##.#"]),
    ('R', ["####.", "#...#", "#...#", "####.", "#.#..", "#..#.", "#...#"]),
    ('S', [".####", "#....", "#....", ".###.", "....#", "....#", "####."]),
    ('T', ["#####", "..#..", "..#..", "..#..", "..#..", "..#..", "..#.."]),
    ('U', ["#...#", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."]),
    ('V', ["#...#", "#...#", "#...#", "#...#", "#...#", ".#.#.", "..#.."]),
    ('W', ["#...#", "#...#", "#...#", "#.#.#", "#.#.#", "#.#.#", ".#.#."]),
    ('X', ["#...#", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "#...#"]),
    ('Y', ["#...#", "#...#", ".#.#.", "..#..", "..#..", "..#..", "..#.."]),
    ('Z', ["#####", "....#", "...#.", "..#..", ".#...", "#....", "#####"]),
    ('0', [".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###."]),
    ('1', ["..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."]),
    ('2', [".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####"]),
    ('3', ["####.", "....#", "....#", ".###.", "....#", "....#", "####."]),
    ('4', ["...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#."]),
    ('5', ["#####", "#....", "####.", "....#", "....#", "#...#", ".###."]),
    ('6', [".###.", "#....", "#....", "####.", "#...#", "#...#", ".###."]),
    ('7', ["#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#..."]),
    ('8', [".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###."]),
    ('9', [".###.", "#...#", "#...#", ".####", "....#", "....#", ".###."]),
    ('-', [".....", ".....", ".....", "#####", ".....", ".....", "....."]),
    ('+', [".....", "..#..", "..#..", "#####", "..#..", "..#..", "....."]),
    ('.', [".....", ".....", ".....", ".....", ".....", ".##..", ".##.."]),
    (',', [".....", ".....", ".....", ".....", ".##..", "..#..", ".#..."]),
    (':', [".....", ".##..", ".##..", ".....", ".##..", ".##..", "....."]),
    ('=', [".....", ".....", "#####", ".....", "#####", ".....", "....."]),
    ('/', ["....#", "....#", "...#.", "..#..", ".#...", "#....", "#...."]),
    ('(', ["...#.", "..#..", ".#...", ".#...", ".#...", "..#..", "...#."]),
    (')', [".#...", "..#..", "...#.", "...#.", "...#.", "..#..", ".#..."]),
    ('%', ["##..#", "##..#", "...#.", "..#..", ".#...", "#..##", "#..##"]),
    ('_', [".....", ".....", ".....", ".....", ".....", ".....", "#####"]),
];

/// True when font pixel (col, row) of `c` is inked (unknown characters are blank).
pub fn ink(c: char, col: usize, row: usize) -> bool {
    let c = c.to_ascii_uppercase();
    GLYPHS
        .iter()
        .find(|(g, _)| *g == c)
        .and_then(|(_, rows)| rows.get(row))
        .and_then(|r| r.as_bytes().get(col))
        .is_some_and(|b| *b == b'#')
}

/// Horizontal advance of one character at `scale`, pixels.
pub fn char_advance(scale: usize) -> usize {
    (GLYPH_W + 1) * scale
}

/// Width of `text` drawn at `scale`, pixels.
pub fn text_width(text: &str, scale: usize) -> usize {
    text.chars().count() * char_advance(scale)
}

/// Calls `ink_at(u, v)` for every inked image pixel of `text` at `scale`, in text coordinates
/// (u along the line from its start, v down from its top).
fn for_each_ink(text: &str, scale: usize, mut ink_at: impl FnMut(i64, i64)) {
    let advance = char_advance(scale) as i64;
    for (i, c) in text.chars().enumerate() {
        for row in 0..GLYPH_H {
            for col in 0..GLYPH_W {
                if !ink(c, col, row) {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        ink_at(i as i64 * advance + (col * scale + dx) as i64, (row * scale + dy) as i64);
                    }
                }
            }
        }
    }
}

/// Draws `text` with its top-left corner at (x0, y0), each font pixel a `scale`×`scale` square,
/// clipped to the image.
pub fn draw_text(img: &mut Image<[u8; 3]>, x0: i64, y0: i64, text: &str, scale: usize, colour: [u8; 3]) {
    for_each_ink(text, scale, |u, v| put(img, x0 + u, y0 + v, colour));
}

/// Draws `text` turned a quarter counter-clockwise (reading bottom to top, as a vertical axis
/// label), its glyphs' top-left corner at (x0, y0) before the turn: the text occupies
/// `x0 .. x0 + GLYPH_H·scale` and `y0 − text_width .. y0`.
pub fn draw_text_vertical(
    img: &mut Image<[u8; 3]>,
    x0: i64,
    y0: i64,
    text: &str,
    scale: usize,
    colour: [u8; 3],
) {
    // (u, v) in the unturned text → (x0 + v, y0 − u).
    for_each_ink(text, scale, |u, v| put(img, x0 + v, y0 - u, colour));
}

/// Sets one pixel, ignoring coordinates outside the image.
pub fn put(img: &mut Image<[u8; 3]>, x: i64, y: i64, colour: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as usize) < img.width && (y as usize) < img.height {
        *img.get_mut(x as usize, y as usize) = colour;
    }
}

/// A line `thickness` pixels thick from (x0, y0) to (x1, y1) (DDA).
pub fn line(
    img: &mut Image<[u8; 3]>,
    (x0, y0): (f64, f64),
    (x1, y1): (f64, f64),
    thickness: usize,
    colour: [u8; 3],
) {
    if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
        return;
    }
    let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().clamp(1.0, 1e6) as usize;
    let t = thickness.max(1) as i64;
    for s in 0..=steps {
        let f = s as f64 / steps as f64;
        let (x, y) = (x0 + (x1 - x0) * f, y0 + (y1 - y0) * f);
        let (xi, yi) = (x.round() as i64 - (t - 1) / 2, y.round() as i64 - (t - 1) / 2);
        for dy in 0..t {
            for dx in 0..t {
                put(img, xi + dx, yi + dy, colour);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glyphs_are_well_formed() {
        for (c, rows) in GLYPHS {
            assert!(
                rows.iter().all(|r| r.len() == GLYPH_W && r.bytes().all(|b| b == b'#' || b == b'.')),
                "{c}"
            );
        }
        assert!(ink('L', 0, 0) && ink('l', 4, 6) && !ink('L', 4, 0));
        assert!(!ink('?', 0, 0) && !ink(' ', 2, 3));
        let chars: Vec<char> = GLYPHS.iter().map(|(c, _)| *c).collect();
        let mut unique = chars.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), chars.len(), "a character has two glyphs");
    }

    #[test]
    fn text_and_lines_land_where_asked() {
        let mut img = Image::new(40, 20, [0u8; 3]);
        draw_text(&mut img, 1, 1, "L1", 1, [255; 3]);
        // L's stem at column 1, its foot on row 7; '1' starts at 1 + 6.
        assert_eq!(*img.get(1, 1), [255; 3]);
        assert_eq!(*img.get(5, 7), [255; 3]);
        assert_eq!(*img.get(5, 1), [0; 3]);
        assert_eq!(*img.get(9, 1), [255; 3]);
        assert_eq!(text_width("L1", 1), 12);
        let mut v = Image::new(20, 40, [0u8; 3]);
        draw_text_vertical(&mut v, 2, 30, "L", 1, [255; 3]);
        // The stem of L (its first column) becomes the row y0; its foot the column x0 + 6.
        assert_eq!(*v.get(2, 30), [255; 3]);
        assert_eq!(*v.get(8, 26), [255; 3]);
        let mut l = Image::new(10, 10, [0u8; 3]);
        line(&mut l, (0.0, 0.0), (9.0, 9.0), 1, [9; 3]);
        assert!((0..10).all(|i| *l.get(i, i) == [9; 3]));
        line(&mut l, (f64::NAN, 0.0), (9.0, 9.0), 1, [1; 3]);
    }
}
