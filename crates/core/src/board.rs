//! The chessboard: its grid of inner corners and its square side, the one type every stage
//! uses (calibration, tracking, the board exposure, scene sequences, test fixtures).

use glam::DVec3;
use serde::{Deserialize, Serialize};

/// The number of inner corners of a chessboard: `cols` per row, `rows` per column.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BoardSize {
    /// Inner corners along a row (OpenCV's pattern width).
    pub cols: usize,
    /// Inner corners along a column (OpenCV's pattern height).
    pub rows: usize,
}

impl std::fmt::Display for BoardSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.cols, self.rows)
    }
}

impl BoardSize {
    /// Parses `COLSxROWS` (e.g. `9x6`), at least 3×3.
    pub fn parse(text: &str) -> Result<Self, String> {
        let parsed = text
            .to_ascii_lowercase()
            .split_once('x')
            .and_then(|(c, r)| Some(Self { cols: c.trim().parse().ok()?, rows: r.trim().parse().ok()? }));
        match parsed {
            Some(b) if b.cols >= 3 && b.rows >= 3 => Ok(b),
            Some(_) => Err(format!("{text}: need at least 3x3 inner corners")),
            None => Err(format!("{text}: expected COLSxROWS inner corners, e.g. 9x6")),
        }
    }
}

/// A chessboard: inner corners per row (`cols`) and per column (`rows`), and the side of a
/// square in metres. Its frame is the world's when it defines it (CONVENTIONS.md): origin at
/// the first inner corner, X along a row, Y against the columns, Z out of the board.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Chessboard {
    /// Inner corners along a row.
    pub cols: usize,
    /// Inner corners along a column.
    pub rows: usize,
    /// Side of a square, metres.
    #[serde(alias = "square_m")]
    pub square: f64,
}

impl Chessboard {
    /// A board of `size` inner corners and squares of side `square` metres.
    pub const fn of(size: BoardSize, square: f64) -> Self {
        Self { cols: size.cols, rows: size.rows, square }
    }

    /// Parses `COLSxROWS` with a square side in metres (positive and finite).
    pub fn parse(text: &str, square: f64) -> Result<Self, String> {
        let size = BoardSize::parse(text)?;
        if !(square > 0.0 && square.is_finite()) {
            return Err(format!("square {square}: must be a positive length in metres"));
        }
        Ok(Self::of(size, square))
    }

    /// The grid of inner corners.
    pub const fn size(&self) -> BoardSize {
        BoardSize { cols: self.cols, rows: self.rows }
    }

    /// World coordinates of the inner corners in detection order (row by row): corner (i, j)
    /// is at `(i·s, −j·s, 0)`. OpenCV's object points are `(i·s, j·s, 0)` with Z into the
    /// board; a 180° turn about X gives CONVENTIONS.md's frame with Z out of the board towards
    /// the camera, hence the minus sign on Y.
    pub fn world_points(&self) -> Vec<DVec3> {
        let s = self.square;
        (0..self.rows)
            .flat_map(|j| (0..self.cols).map(move |i| DVec3::new(i as f64 * s, -(j as f64) * s, 0.0)))
            .collect()
    }

    /// The centre of the inner-corner grid (world).
    pub fn centre(&self) -> DVec3 {
        DVec3::new(
            (self.cols - 1) as f64 * self.square / 2.0,
            -((self.rows - 1) as f64) * self.square / 2.0,
            0.0,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_corners() {
        let b = Chessboard::parse("9X6", 0.025).unwrap();
        assert_eq!((b.cols, b.rows, b.square), (9, 6, 0.025));
        assert_eq!(b.size().to_string(), "9x6");
        let p = b.world_points();
        assert_eq!(p.len(), 54);
        assert_eq!(p[10], DVec3::new(0.025, -0.025, 0.0));
        assert_eq!(b.centre(), DVec3::new(0.1, -0.0625, 0.0));
        assert!(Chessboard::parse("2x6", 0.025).unwrap_err().contains("3x3"));
        assert!(Chessboard::parse("nine", 0.025).unwrap_err().contains("COLSxROWS"));
        assert!(Chessboard::parse("9x6", -1.0).unwrap_err().contains("positive"));
        let old: Chessboard = serde_json::from_str(r#"{"cols": 9, "rows": 6, "square_m": 0.03}"#).unwrap();
        assert_eq!(old.square, 0.03);
    }
}
