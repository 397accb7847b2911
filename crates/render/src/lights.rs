//! Explicit lights besides the environment: emissive triangles and spheres (area lights) and
//! distant disk lights (a sun extracted from a probe).

use glam::{Vec2, Vec3};

use crate::math::Frame;
use crate::prim::Prim;
use crate::sampling::{uniform_cone, uniform_sphere, uniform_triangle, Distribution1D};

/// A sampled point on a light.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    /// Unit direction from the shading point towards the light.
    pub dir: Vec3,
    /// Distance to the light (∞ for distant lights).
    pub dist: f32,
    /// Radiance arriving along `dir`.
    pub radiance: Vec3,
    /// Density in solid angle at the shading point.
    pub pdf: f32,
    /// For environment samples: the map coordinates whose radiance is looked up only once
    /// the sample is known to matter (unoccluded, f > 0), saving the cache misses of a 4K
    /// map's texels for the rest; `radiance` is zero until then.
    pub env_st: Option<Vec2>,
}

/// What the area lights read of the scene's primitives. The render scene implements it, so
/// this module depends on no scene type while the scene owns its lights.
pub(crate) trait EmitterGeometry {
    /// Number of meshes.
    fn mesh_count(&self) -> usize;
    /// Number of spheres.
    fn sphere_count(&self) -> usize;
    /// Corners and material of triangle `tri` of mesh `mesh`.
    fn triangle(&self, mesh: u32, tri: u32) -> ([Vec3; 3], u32);
    /// Centre, radius and material of sphere `s`.
    fn sphere(&self, s: u32) -> (Vec3, f32, u32);
    /// Radiance emitted by material `m`.
    fn emission(&self, m: u32) -> Vec3;
}

/// One emissive primitive.
#[derive(Clone, Copy, Debug)]
pub enum EmitterRef {
    /// Triangle `tri` of mesh `mesh`.
    Triangle {
        /// Mesh index.
        mesh: u32,
        /// Triangle index within the mesh.
        tri: u32,
    },
    /// Sphere index.
    Sphere(u32),
}

/// All emissive primitives, chosen by power.
#[derive(Clone, Debug, Default)]
pub struct AreaLights {
    emitters: Vec<EmitterRef>,
    areas: Vec<f32>,
    dist: Option<Distribution1D>,
    mesh_offset: Vec<Option<u32>>,
    sphere_index: Vec<Option<u32>>,
    /// Centre and radius of every scene sphere (for cone sampling).
    spheres: Vec<(Vec3, f32)>,
}

impl AreaLights {
    pub(crate) fn new(scene: &impl EmitterGeometry, emitters: Vec<EmitterRef>) -> Self {
        let mut mesh_offset = vec![None; scene.mesh_count()];
        let mut sphere_index = vec![None; scene.sphere_count()];
        let mut areas = Vec::with_capacity(emitters.len());
        let mut power = Vec::with_capacity(emitters.len());
        for (i, e) in emitters.iter().enumerate() {
            let (area, material) = match *e {
                EmitterRef::Triangle { mesh, tri } => {
                    if tri == 0 {
                        mesh_offset[mesh as usize] = Some(i as u32);
                    }
                    let ([a, b, c], material) = scene.triangle(mesh, tri);
                    (0.5 * (b - a).cross(c - a).length(), material)
                }
                EmitterRef::Sphere(s) => {
                    sphere_index[s as usize] = Some(i as u32);
                    let (_, radius, material) = scene.sphere(s);
                    (4.0 * std::f32::consts::PI * radius * radius, material)
                }
            };
            areas.push(area);
            power.push(area * inlay_core::color::luminance(scene.emission(material)));
        }
        let dist = (!emitters.is_empty()).then(|| Distribution1D::new(&power));
        let spheres = (0..scene.sphere_count() as u32)
            .map(|s| {
                let (center, radius, _) = scene.sphere(s);
                (center, radius)
            })
            .collect();
        Self { emitters, areas, dist, mesh_offset, sphere_index, spheres }
    }

    /// True when there is no emitter.
    pub fn is_empty(&self) -> bool {
        self.emitters.is_empty()
    }

    /// Number of emissive primitives.
    pub fn len(&self) -> usize {
        self.emitters.len()
    }

    /// Samples a point on an emitter as seen from `p`.
    pub(crate) fn sample(
        &self,
        scene: &impl EmitterGeometry,
        p: Vec3,
        u_pick: f32,
        u: Vec2,
    ) -> Option<LightSample> {
        let dist = self.dist.as_ref()?;
        let (i, _, pmf) = dist.sample_discrete(u_pick);
        let (q, n, material) = match self.emitters[i] {
            EmitterRef::Triangle { mesh, tri } => {
                let ([a, b, c], material) = scene.triangle(mesh, tri);
                let (b0, b1) = uniform_triangle(u);
                let q = a * b0 + b * b1 + c * (1.0 - b0 - b1);
                (q, (b - a).cross(c - a).normalize_or_zero(), material)
            }
            EmitterRef::Sphere(s) => {
                let (center, radius, material) = scene.sphere(s);
                if let Some(ls) = sample_sphere_cone(center, radius, p, u) {
                    let radiance = scene.emission(material);
                    return Some(LightSample { radiance, pdf: ls.pdf * pmf, env_st: None, ..ls });
                }
                // Inside the sphere: sample its area.
                let n = uniform_sphere(u);
                (center + n * radius, n, material)
            }
        };
        let to = q - p;
        let d2 = to.length_squared();
        let d = d2.sqrt();
        if d == 0.0 {
            return None;
        }
        let dir = to / d;
        let cos_l = -dir.dot(n);
        if cos_l <= 0.0 {
            return None; // one-sided emitters: the back faces emit nothing
        }
        let pdf = pmf / self.areas[i] * d2 / cos_l;
        let radiance = scene.emission(material);
        Some(LightSample { dir, dist: d, radiance, pdf, env_st: None })
    }

    /// Density of [`AreaLights::sample`] for a ray from `p` that hit emitter point `q`.
    pub(crate) fn pdf(&self, prim: Prim, p: Vec3, q: Vec3, n: Vec3) -> f32 {
        let Some(dist) = &self.dist else { return 0.0 };
        let i = match prim {
            Prim::Triangle { mesh, tri, .. } => {
                match self.mesh_offset.get(mesh as usize).copied().flatten() {
                    Some(off) => off + tri,
                    None => return 0.0,
                }
            }
            Prim::Sphere(s) => match self.sphere_index.get(s as usize).copied().flatten() {
                Some(i) => {
                    if let EmitterRef::Sphere(si) = self.emitters[i as usize] {
                        let sp = &scene_sphere(self, si);
                        if let Some(pdf) = sphere_cone_pdf(sp.0, sp.1, p) {
                            return dist.pmf(i as usize) * pdf;
                        }
                    }
                    i
                }
                None => return 0.0,
            },
            Prim::Ground => return 0.0,
        } as usize;
        let to = q - p;
        let d2 = to.length_squared();
        let cos_l = (-to.normalize_or_zero().dot(n)).abs();
        if cos_l <= 0.0 {
            return 0.0;
        }
        dist.pmf(i) / self.areas[i] * d2 / cos_l
    }
}

/// Samples the cone of directions from `p` that sees the sphere (PBR 4th ed. §6.2.4): the
/// point returned is the nearest intersection, so a shadow ray towards it cannot clip the
/// sphere itself. `None` when `p` is inside or on the sphere.
fn sample_sphere_cone(c: Vec3, r: f32, p: Vec3, u: Vec2) -> Option<LightSample> {
    let to_c = c - p;
    let dc2 = to_c.length_squared();
    if dc2 <= r * r * (1.0 + 1e-4) {
        return None;
    }
    let dc = dc2.sqrt();
    let sin2_max = r * r / dc2;
    let cos_max = (1.0 - sin2_max).max(0.0).sqrt();
    let frame = Frame::from_normal(to_c / dc);
    let local = uniform_cone(u, cos_max);
    let dir = frame.to_world(local);
    // Nearest root of |p + t dir − c| = r; at the grazing edge the discriminant may round
    // below zero: use the tangent point then.
    let b = dir.dot(to_c);
    let disc = (r * r - (dc2 - b * b)).max(0.0);
    let t = b - disc.sqrt();
    let pdf = 1.0 / (std::f32::consts::TAU * (1.0 - cos_max));
    (t > 0.0 && pdf.is_finite()).then_some(LightSample {
        dir,
        dist: t,
        radiance: Vec3::ZERO,
        pdf,
        env_st: None,
    })
}

/// Solid-angle density of [`sample_sphere_cone`] (uniform over the cone), if `p` is outside.
fn sphere_cone_pdf(c: Vec3, r: f32, p: Vec3) -> Option<f32> {
    let dc2 = (c - p).length_squared();
    if dc2 <= r * r * (1.0 + 1e-4) {
        return None;
    }
    let cos_max = (1.0 - r * r / dc2).max(0.0).sqrt();
    let pdf = 1.0 / (std::f32::consts::TAU * (1.0 - cos_max));
    pdf.is_finite().then_some(pdf)
}

fn scene_sphere(lights: &AreaLights, s: u32) -> (Vec3, f32) {
    lights.spheres[s as usize]
}

/// A distant disk light: radiance `radiance` within a cone of solid angle Ω about `dir`.
#[derive(Clone, Copy, Debug)]
pub struct DistantLight {
    frame: Frame,
    cos_max: f32,
    solid_angle: f32,
    radiance: Vec3,
}

impl DistantLight {
    /// A light towards unit `dir` of solid angle `solid_angle` (sr).
    pub fn new(dir: Vec3, solid_angle: f32, radiance: Vec3) -> Self {
        Self {
            frame: Frame::from_normal(dir),
            cos_max: 1.0 - solid_angle / std::f32::consts::TAU,
            solid_angle,
            radiance,
        }
    }

    /// Radiance from direction `d`.
    #[inline]
    pub fn eval(&self, d: Vec3) -> Vec3 {
        if d.dot(self.frame.n) >= self.cos_max {
            self.radiance
        } else {
            Vec3::ZERO
        }
    }

    /// Density of [`DistantLight::sample`].
    #[inline]
    pub fn pdf(&self, d: Vec3) -> f32 {
        if d.dot(self.frame.n) >= self.cos_max {
            1.0 / self.solid_angle
        } else {
            0.0
        }
    }

    /// Uniform direction within the disk.
    #[inline]
    pub fn sample(&self, u: Vec2) -> LightSample {
        let dir = self.frame.to_world(uniform_cone(u, self.cos_max));
        LightSample {
            dir,
            dist: f32::INFINITY,
            radiance: self.radiance,
            pdf: 1.0 / self.solid_angle,
            env_st: None,
        }
    }
}
