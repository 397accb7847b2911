//! Strict reading of the scene schema: every table refuses keys it does not know, and the
//! error names the key path as written and lists the valid keys.
//!
//! The schema's own structs carry `deny_unknown_fields` (so does `inlay_core`'s object
//! transform). The `camera` and `lights` keys (a path or a value) are read by visitors that
//! keep the key path; an inline camera through a strict mirror of [`PinholeCamera`] (a camera
//! *file* may be `inlay calibrate`'s report, which has more keys).

use inlay_core::{Distortion, PinholeCamera};
use serde::de::{self, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer};

use crate::schema::{CameraSpec, LightSpec, LightsField};

/// An inline camera: the keys of [`PinholeCamera`] and no others.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InlineCamera {
    width: u32,
    height: u32,
    #[serde(rename = "K")]
    k: [[f64; 3]; 3],
    #[serde(rename = "R")]
    r: [[f64; 3]; 3],
    t: [f64; 3],
    #[serde(default)]
    dist: Distortion,
}

impl From<InlineCamera> for PinholeCamera {
    fn from(c: InlineCamera) -> Self {
        PinholeCamera { width: c.width, height: c.height, k: c.k, r: c.r, t: c.t, dist: c.dist }
    }
}

impl<'de> Deserialize<'de> for CameraSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = CameraSpec;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("the path of a camera JSON file or a table {width, height, K, R, t, dist}")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<CameraSpec, E> {
                Ok(CameraSpec::Path(v.to_string()))
            }
            // The same (path-tracking) map access: errors inside keep their key path.
            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<CameraSpec, A::Error> {
                InlineCamera::deserialize(de::value::MapAccessDeserializer::new(map))
                    .map(|c| CameraSpec::Inline(c.into()))
            }
        }
        d.deserialize_any(V)
    }
}

impl<'de> Deserialize<'de> for LightsField {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = LightsField;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("the path of a lights JSON file or a list of lights")
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<LightsField, E> {
                Ok(LightsField::Path(v.to_string()))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<LightsField, A::Error> {
                Vec::<LightSpec>::deserialize(de::value::SeqAccessDeserializer::new(seq))
                    .map(LightsField::List)
            }
        }
        d.deserialize_any(V)
    }
}

/// A light as written: [`LightSpec`]'s keys, plus the `pixels` count `inlay probe --lights`
/// records (informational, dropped).
#[derive(Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub(crate) enum LightIn {
    Distant {
        direction: [f64; 3],
        solid_angle_sr: f64,
        radiance: [f32; 3],
        #[serde(default)]
        #[allow(dead_code)]
        pixels: Option<u64>,
    },
}

impl From<LightIn> for LightSpec {
    fn from(l: LightIn) -> Self {
        let LightIn::Distant { direction, solid_angle_sr, radiance, .. } = l;
        LightSpec::Distant { direction, solid_angle_sr, radiance }
    }
}
