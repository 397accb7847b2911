//! The range of 8-bit code values that carries information, shared by response recovery and
//! the merge (both give no weight outside it).

/// Code values at or below this are treated as black (no weight in the merge).
pub const MERGE_MIN_CODE: u8 = 3;
/// Code values at or above this are treated as clipped (no weight in the merge).
pub const MERGE_MAX_CODE: u8 = 252;
