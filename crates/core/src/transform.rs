//! Object transforms of the scene schema: scale, then rotate (R = Rz·Ry·Rx), then translate.

use glam::{DMat3, DMat4, DVec3};
use serde::{Deserialize, Serialize};

/// A scale (uniform or per axis).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Scale {
    /// The same factor on every axis.
    Uniform(f64),
    /// Factors along x, y, z.
    PerAxis([f64; 3]),
}

impl Default for Scale {
    fn default() -> Self {
        Scale::Uniform(1.0)
    }
}

impl Scale {
    /// The per-axis factors.
    pub fn as_vec(&self) -> DVec3 {
        match *self {
            Scale::Uniform(s) => DVec3::splat(s),
            Scale::PerAxis(v) => DVec3::from_array(v),
        }
    }
}

/// `{translate, rotate_deg, scale}`: scale first, then rotate X, Y, Z (R = Rz·Ry·Rx), then
/// translate; the result is a `world_from_object` matrix. Unknown keys are refused (a typo
/// such as `rotate` would otherwise place the object unrotated).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectTransform {
    /// Translation in metres.
    #[serde(default)]
    pub translate: [f64; 3],
    /// Rotations about X, Y, Z in degrees, applied in that order.
    #[serde(default)]
    pub rotate_deg: [f64; 3],
    /// Scale factor(s).
    #[serde(default)]
    pub scale: Scale,
}

impl ObjectTransform {
    /// The rotation R = Rz·Ry·Rx.
    pub fn rotation(&self) -> DMat3 {
        let [rx, ry, rz] = self.rotate_deg.map(f64::to_radians);
        DMat3::from_rotation_z(rz) * DMat3::from_rotation_y(ry) * DMat3::from_rotation_x(rx)
    }

    /// The `world_from_object` matrix.
    pub fn world_from_object(&self) -> DMat4 {
        let m3 = self.rotation() * DMat3::from_diagonal(self.scale.as_vec());
        let mut m = DMat4::from_mat3(m3);
        m.w_axis = DVec3::from_array(self.translate).extend(1.0);
        m
    }
}

/// A 4×4 matrix from rows (the schema's row-major `to_world`).
pub fn mat4_from_rows(rows: &[[f64; 4]; 4]) -> DMat4 {
    DMat4::from_cols_array_2d(rows).transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_is_scale_rotate_translate() {
        let t = ObjectTransform {
            translate: [1.0, 2.0, 3.0],
            rotate_deg: [90.0, 0.0, 90.0],
            scale: Scale::Uniform(2.0),
        };
        let m = t.world_from_object();
        // +Y of the object: scaled to 2Y, Rx(90) -> 2Z, Rz(90) keeps Z; then translate.
        let p = m.transform_point3(DVec3::Y);
        assert!((p - DVec3::new(1.0, 2.0, 5.0)).length() < 1e-12);
        // +X: 2X, Rx keeps, Rz(90) -> 2Y.
        let p = m.transform_point3(DVec3::X);
        assert!((p - DVec3::new(1.0, 4.0, 3.0)).length() < 1e-12);
    }

    #[test]
    fn rows_are_row_major() {
        let rows = [[1.0, 0.0, 0.0, 5.0], [0.0, 1.0, 0.0, 6.0], [0.0, 0.0, 1.0, 7.0], [0.0, 0.0, 0.0, 1.0]];
        let m = mat4_from_rows(&rows);
        assert_eq!(m.transform_point3(DVec3::ZERO), DVec3::new(5.0, 6.0, 7.0));
    }
}
