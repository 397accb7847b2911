//! The scene file schema. Every benchmark scene of the interchange schema loads unchanged;
//! inlay adds keys (textures, more materials, explicit lights, constant environments).

use inlay_core::{ObjectTransform, PinholeCamera};
use serde::{Deserialize, Serialize};

/// A whole scene file. Every table of the schema refuses keys it does not know.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Schema version (1).
    #[serde(default = "one")]
    pub version: u32,
    /// The camera, inline or as the path of a JSON file holding one (e.g. `inlay calibrate`'s).
    pub camera: CameraSpec,
    /// The distant light (lat-long map or constant radiance); absent means black.
    #[serde(default)]
    pub environment: Option<EnvironmentSpec>,
    /// The ground plane; absent means the default 100 m plane of albedo 0.5, `null` means none.
    #[serde(default = "default_ground")]
    pub ground: Option<GroundSpec>,
    /// Synthetic objects.
    #[serde(default)]
    pub objects: Vec<ObjectSpec>,
    /// Explicit lights (e.g. extracted from a probe): a list, or the path of a JSON file
    /// holding one (what `inlay probe --lights` writes).
    #[serde(default)]
    pub lights: LightsField,
    /// Render settings.
    #[serde(default)]
    pub render: RenderSpec,
    /// The background plate of an insertion scene.
    #[serde(default)]
    pub plate: Option<String>,
    /// The local scene of an insertion: a ground polygon clicked on the plate (or world
    /// points) and where its albedo comes from ([`crate::local`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local: Option<LocalSpec>,
    /// A video insert's frames, plates and per-frame cameras ([`crate::sequence`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequence: Option<crate::sequence::SequenceSpec>,
}

fn one() -> u32 {
    1
}

fn default_ground() -> Option<GroundSpec> {
    Some(GroundSpec::default())
}

/// A camera: inline, or the path of a camera JSON file. An inline camera takes only the
/// camera's keys; a camera file may carry more (`inlay calibrate`'s report).
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum CameraSpec {
    /// Path of a JSON file with the camera's keys.
    Path(String),
    /// The camera itself.
    Inline(PinholeCamera),
}

/// The distant scene: a lat-long radiance map, or a constant radiance.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvironmentSpec {
    /// Lat-long map (`.hdr`, `.exr`, `.pfm`); exclusive with `radiance`.
    #[serde(default)]
    pub path: Option<String>,
    /// Constant radiance in every direction; exclusive with `path`.
    #[serde(default)]
    pub radiance: Option<[f32; 3]>,
    /// Turn about +Z in degrees, counter-clockwise seen from above.
    #[serde(default)]
    pub rotation_deg: f64,
    /// Radiance multiplier.
    #[serde(default = "unit")]
    pub intensity: f64,
}

fn unit() -> f64 {
    1.0
}

/// A square Lambertian ground plane centred on the origin.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundSpec {
    /// Height of the plane.
    #[serde(default)]
    pub z: f64,
    /// Edge length in metres.
    #[serde(default = "hundred")]
    pub size: f64,
    /// Diffuse albedo.
    #[serde(default = "half")]
    pub albedo: [f32; 3],
    /// Marks the plane as the local scene that receives shadows when compositing.
    #[serde(default = "yes")]
    pub shadow_catcher: bool,
    /// Optional albedo texture over the square (u along +X, v along +Y).
    #[serde(default)]
    pub texture: Option<String>,
}

impl Default for GroundSpec {
    fn default() -> Self {
        Self { z: 0.0, size: 100.0, albedo: [0.5; 3], shadow_catcher: true, texture: None }
    }
}

fn hundred() -> f64 {
    100.0
}
fn half() -> [f32; 3] {
    [0.5; 3]
}
fn yes() -> bool {
    true
}

/// The kinds of object (the one name table of `objects[].type`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectKind {
    /// An analytic sphere (`center`, `radius`).
    Sphere,
    /// A triangle mesh file (`path`, `transform` or `to_world`).
    Mesh,
}

/// A synthetic object: a sphere or a mesh file, with its material.
///
/// One flat record (rather than a tagged enum) so that errors inside it keep their key path.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectSpec {
    /// `sphere` or `mesh`.
    #[serde(rename = "type")]
    pub kind: ObjectKind,
    /// Sphere centre in world coordinates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    /// Sphere radius in metres.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Mesh file (OBJ, PLY, glTF).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    /// Scale, rotate, translate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transform: Option<ObjectTransform>,
    /// Row-major 4×4 `world_from_object`; wins over `transform`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to_world: Option<[[f64; 4]; 4]>,
    /// Material; absent means diffuse 0.8 for spheres and the file's own (MTL / glTF base
    /// colour) as diffuse for meshes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<MaterialSpec>,
    /// Flat shading even when the file has normals.
    #[serde(default)]
    pub face_normals: bool,
    /// Shade back faces like front faces (Mitsuba's `twosided`). By default an object's
    /// material is one-sided, as Mitsuba's BSDFs are: a ray that meets the back of a face
    /// (against its winding) is absorbed. Proxies default to two-sided (scans of real
    /// objects seldom have consistent winding), and so do glTF materials marked
    /// `doubleSided`; open sheets such as cloth should say so.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub two_sided: Option<bool>,
    /// A proxy of a real object: part of the local scene (rendered in the local pass, hides
    /// synthetic objects behind it, receives and casts shadows), not of the object mask.
    #[serde(default)]
    pub proxy: bool,
    /// How a proxy looks where the camera does not see it directly (in a synthetic mirror or
    /// glossy object, in interreflections): `material` (its own material), or `plate`: the
    /// plate's colours projected from the plate's camera onto it, where that camera sees it
    /// (elsewhere its material). Only for proxies; needs the plate's exposure before rendering.
    #[serde(default, skip_serializing_if = "Appearance::is_material")]
    pub appearance: Appearance,
    /// Optional name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Keyframed motion ([`crate::animation`]): `"gltf"` (the mesh file's first animation) or
    /// `{interpolation, keys}`. Scene-file keys exclude `transform` / `to_world` (the keys are
    /// the transform); a glTF animation composes with them (they place the file in the world).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub animation: Option<crate::animation::AnimationSpec>,
}

/// A surface material. The `type` names are the one table of valid materials.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum MaterialSpec {
    /// Lambertian reflector.
    Diffuse {
        /// Reflectance.
        #[serde(default = "grey")]
        albedo: [f32; 3],
        /// Albedo texture (sampled with the mesh's UVs), overrides `albedo`.
        #[serde(default)]
        texture: Option<String>,
    },
    /// Mitsuba's `roughplastic`: a diffuse base under a GGX dielectric coating.
    Roughplastic {
        /// Diffuse reflectance of the base.
        #[serde(default = "grey")]
        albedo: [f32; 3],
        /// GGX roughness α.
        #[serde(default = "default_alpha")]
        alpha: f32,
        /// Interior index of refraction (exterior 1).
        #[serde(default = "default_ior")]
        ior: f32,
        /// Albedo texture, overrides `albedo`.
        #[serde(default)]
        texture: Option<String>,
    },
    /// Ideal specular reflection tinted by `albedo`.
    Mirror {
        /// Specular tint.
        #[serde(default = "white")]
        albedo: [f32; 3],
    },
    /// Rough conductor: GGX with Schlick Fresnel of normal-incidence reflectance `albedo`.
    Conductor {
        /// Reflectance at normal incidence.
        #[serde(default = "white")]
        albedo: [f32; 3],
        /// GGX roughness α (0 = mirror).
        #[serde(default = "default_alpha")]
        alpha: f32,
    },
    /// Smooth glass: Fresnel reflection and refraction.
    Dielectric {
        /// Interior index of refraction (exterior 1).
        #[serde(default = "default_ior")]
        ior: f32,
        /// Transmission tint.
        #[serde(default = "white")]
        tint: [f32; 3],
    },
    /// A diffuse area light (one-sided, front faces) that reflects nothing.
    Emitter {
        /// Emitted radiance.
        radiance: [f32; 3],
    },
}

impl Default for MaterialSpec {
    fn default() -> Self {
        MaterialSpec::Diffuse { albedo: grey(), texture: None }
    }
}

fn grey() -> [f32; 3] {
    [0.8; 3]
}
fn white() -> [f32; 3] {
    [1.0; 3]
}
fn default_alpha() -> f32 {
    0.1
}
fn default_ior() -> f32 {
    1.5
}

/// The `lights` key: inline, or a file.
#[derive(Clone, Debug, Serialize)]
#[serde(untagged)]
pub enum LightsField {
    /// A JSON file with a list of lights.
    Path(String),
    /// The lights themselves.
    List(Vec<LightSpec>),
}

impl Default for LightsField {
    fn default() -> Self {
        LightsField::List(Vec::new())
    }
}

impl LightsField {
    /// The lights (empty for an unresolved path).
    pub fn list(&self) -> &[LightSpec] {
        match self {
            LightsField::List(l) => l,
            LightsField::Path(_) => &[],
        }
    }
}

/// An explicit light. Read strictly; the `pixels` count `inlay probe --lights` writes is
/// accepted and dropped.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", from = "crate::strict::LightIn")]
pub enum LightSpec {
    /// A distant disk source (a sun): uniform radiance within a cone about `direction`.
    Distant {
        /// Direction from the scene towards the light (need not be unit).
        direction: [f64; 3],
        /// Solid angle of the disk in steradians.
        solid_angle_sr: f64,
        /// Radiance inside the disk.
        radiance: [f32; 3],
    },
}

/// The pixel reconstruction filter (the one name table).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Filter {
    /// A 1-pixel box: a sample counts only for the pixel it lands in.
    #[default]
    Box,
}

/// Render settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderSpec {
    /// Samples per pixel.
    #[serde(default = "default_spp")]
    pub spp: u32,
    /// Longest path in segments (Mitsuba's meaning: 1 = emitters only, 2 = direct light).
    #[serde(default = "default_depth")]
    pub max_depth: u32,
    /// Seed of every sample stream.
    #[serde(default)]
    pub seed: u64,
    /// Pixel filter.
    #[serde(default)]
    pub filter: Filter,
    /// Shutter interval in frame units: frame f is exposed over [f, f + shutter)
    /// (CONVENTIONS.md "Time (video)"); 0 = no motion blur. 0 ≤ shutter ≤ 1.
    #[serde(default)]
    pub shutter: f64,
    /// Frames per second of the sequence (converts glTF animation seconds to frames).
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Noise target of adaptive sampling: a pixel stops once the estimated error of its
    /// luminance is at most this fraction of that luminance (of the composite, in an
    /// insertion; dark pixels against a floor, see `inlay_render::adaptive`), taking `min_spp`
    /// samples first and at most `spp`. 0 = no target: every pixel takes `spp`.
    #[serde(default = "default_noise")]
    pub noise: f64,
    /// Samples every pixel takes before the noise target is measured.
    #[serde(default = "default_min_spp")]
    pub min_spp: u32,
    /// Continuations traced from each path's first diffuse or glossy vertex (path
    /// splitting, 1 = none, at most 8; one light sample there); absent = chosen per 16×16
    /// block from a pilot estimate of the direct and indirect variance and their costs, with
    /// the light samples taken there (1–4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<u32>,
}

/// Adaptive sampling as a render uses it (`render.noise` > 0, see [`RenderSpec::adaptive`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdaptiveSpec {
    /// Samples every pixel takes first.
    pub min_spp: u32,
    /// Estimated error of a pixel's luminance, relative to it, at which the pixel stops.
    pub noise: f64,
}

/// The noise target when a scene or command sets none: 5 % estimated relative error, which
/// measures 1.3–1.5 % mean relative error against the bench references (64 spp at most).
pub const DEFAULT_NOISE: f64 = 0.05;

fn default_noise() -> f64 {
    DEFAULT_NOISE
}

fn default_min_spp() -> u32 {
    4
}

impl RenderSpec {
    /// The adaptive sampling of these settings; None when every pixel takes `spp`.
    pub fn adaptive(&self) -> Option<AdaptiveSpec> {
        (self.noise > 0.0).then_some(AdaptiveSpec { min_spp: self.min_spp, noise: self.noise })
    }
}

impl Default for RenderSpec {
    fn default() -> Self {
        Self {
            spp: default_spp(),
            max_depth: default_depth(),
            seed: 0,
            filter: Filter::Box,
            shutter: 0.0,
            fps: default_fps(),
            noise: default_noise(),
            min_spp: default_min_spp(),
            split: None,
        }
    }
}

fn default_fps() -> f64 {
    24.0
}

fn default_spp() -> u32 {
    64
}
fn default_depth() -> u32 {
    8
}

/// How a proxy is seen indirectly (the one name table is the serde names).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Appearance {
    /// Its own material.
    #[default]
    Material,
    /// The plate's radiance, projected from the plate's camera (Debevec 1998 §3: the local
    /// scene's reflectance taken from the photograph).
    Plate,
}

impl Appearance {
    /// True for the default (serde skips it).
    pub fn is_material(&self) -> bool {
        *self == Appearance::Material
    }
}

/// Where the local scene's albedo comes from (the one name table is the serde names).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AlbedoSource {
    /// The ground's own `albedo` (and `texture`, if any).
    #[default]
    Uniform,
    /// Per pixel from the plate: albedo = plate radiance / rendered radiance of a unit-albedo
    /// ground (= irradiance / π), so that rendering the local scene reproduces the plate.
    Plate,
}

/// The `local` key of a scene file.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LocalSpec {
    /// The ground's outline as pixels clicked on the plate, in order around the polygon.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_pixels: Option<Vec<[f64; 2]>>,
    /// The ground's outline as world points on the plane, in order around the polygon.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_points: Option<Vec<[f64; 3]>>,
    /// Where the ground's albedo comes from.
    #[serde(default)]
    pub albedo: AlbedoSource,
}
