//! The serialisable description of a cloth and the crate's error type.

use inlay_core::ObjectTransform;
use serde::{Deserialize, Serialize};

/// Provot's default strain limit: springs may stretch at most 10 % beyond rest length.
pub const DEFAULT_STRAIN_LIMIT: f64 = 0.10;
/// Default number of Gauss–Seidel passes of the strain-limit correction per step.
pub const DEFAULT_STRAIN_ITERATIONS: u32 = 8;
/// Default frames per second.
pub const DEFAULT_FRAME_RATE: f64 = 24.0;
/// Standard gravity (m/s²), pointing down −Z.
pub const STANDARD_GRAVITY: f64 = 9.81;
/// Largest gravity magnitude a spec may ask for, m/s² (about 1000 g).
pub const MAX_GRAVITY: f64 = 1.0e4;
/// Largest extent a spec may place: cloth sides, thickness and every placed particle
/// coordinate stay within this many metres of the origin.
pub const MAX_EXTENT_M: f64 = 1.0e4;
/// Highest frame rate, frames per second.
pub const MAX_FRAME_RATE: f64 = 1.0e5;
/// Most strain-limit passes per step.
pub const MAX_STRAIN_ITERATIONS: u32 = 1000;
/// Most integration steps per frame.
pub const MAX_SUBSTEPS: u32 = 100_000;
/// Bytes one particle takes in one stored frame: position, normal (3 × f32 each), UV
/// (2 × f32), and its share of two triangles (2 × 3 × u32).
pub const FRAME_BYTES_PER_PARTICLE: u64 = 12 + 12 + 8 + 24;

/// Coulomb friction coefficients (dimensionless). Static ≥ kinetic.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Friction {
    /// Static coefficient μs: a contact sticks while |v_t| ≤ μs · Δv_n.
    #[serde(rename = "static")]
    pub static_coefficient: f64,
    /// Kinetic coefficient μk: a sliding contact loses μk · Δv_n of tangential speed.
    #[serde(rename = "kinetic")]
    pub kinetic_coefficient: f64,
}

impl Default for Friction {
    fn default() -> Self {
        Self { static_coefficient: 0.5, kinetic_coefficient: 0.4 }
    }
}

impl Friction {
    /// No friction.
    pub const NONE: Friction = Friction { static_coefficient: 0.0, kinetic_coefficient: 0.0 };

    fn validate(&self, key: &str) -> Result<(), SimError> {
        let Friction { static_coefficient: s, kinetic_coefficient: k } = *self;
        if !(s >= 0.0 && k >= 0.0 && s.is_finite() && k.is_finite()) || k > s {
            return Err(SimError::InvalidSpec {
                key: key.into(),
                reason: format!("need 0 <= kinetic ({k}) <= static ({s})"),
            });
        }
        Ok(())
    }
}

/// A rectangular cloth: an `nx × ny` particle grid over `size` metres, flat in the local XY
/// plane (centred at the origin, normal +Z), placed in the world by `initial_transform`.
///
/// Stiffnesses are spring constants in N/m per spring. For the structural springs this is
/// also the sheet's 2D stretch modulus (tension per unit width per unit strain), so the
/// material behaves the same at any resolution; shear and bend springs add to it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClothSpec {
    /// Side lengths along local x and y, metres.
    pub size: [f64; 2],
    /// Particles along local x and y (at least 2 each).
    pub resolution: [u32; 2],
    /// Total mass in kilograms, spread equally over the particles.
    pub mass: f64,
    /// Structural springs (grid edges), N/m.
    pub stretch_stiffness: f64,
    /// Shear springs (quad diagonals), N/m.
    pub shear_stiffness: f64,
    /// Bend springs (every second particle along rows and columns), N/m.
    pub bend_stiffness: f64,
    /// Damping along every spring, N·s/m (internal: conserves momentum).
    #[serde(default)]
    pub spring_damping: f64,
    /// Air drag rate, 1/s: `dv/dt = −air_damping · v`.
    #[serde(default)]
    pub air_damping: f64,
    /// Friction against colliders (a collider may override it).
    #[serde(default)]
    pub friction: Friction,
    /// Collision thickness, metres: the distance the cloth keeps from colliders and the
    /// radius within which particles repel each other.
    pub thickness: f64,
    /// Provot's strain limit (0.1 = 10 %); `None` disables it.
    #[serde(default = "default_strain_limit")]
    pub strain_limit: Option<f64>,
    /// Gauss–Seidel passes of the strain-limit correction per step.
    #[serde(default = "default_strain_iterations")]
    pub strain_iterations: u32,
    /// Vertex indices (`j · nx + i`) held fixed at their initial positions.
    #[serde(default)]
    pub pinned: Vec<u32>,
    /// Placement of the flat cloth in the world (scale, rotate Rz·Ry·Rx, translate).
    #[serde(default)]
    pub initial_transform: ObjectTransform,
    /// Gravity, m/s².
    #[serde(default = "default_gravity")]
    pub gravity: [f64; 3],
    /// Frames per second (the step is `1 / (frame_rate · substeps)`).
    #[serde(default = "default_frame_rate")]
    pub frame_rate: f64,
    /// Particle–particle repulsion within `thickness` (spatial hash).
    #[serde(default = "default_true")]
    pub self_collision: bool,
}

fn default_strain_limit() -> Option<f64> {
    Some(DEFAULT_STRAIN_LIMIT)
}
fn default_strain_iterations() -> u32 {
    DEFAULT_STRAIN_ITERATIONS
}
fn default_gravity() -> [f64; 3] {
    [0.0, 0.0, -STANDARD_GRAVITY]
}
fn default_frame_rate() -> f64 {
    DEFAULT_FRAME_RATE
}
fn default_true() -> bool {
    true
}

impl Default for ClothSpec {
    /// A 1 m square of light cotton-like cloth, 32 × 32 particles.
    fn default() -> Self {
        Self {
            size: [1.0, 1.0],
            resolution: [32, 32],
            mass: 0.15,
            stretch_stiffness: 20.0,
            shear_stiffness: 4.0,
            bend_stiffness: 0.5,
            spring_damping: 0.002,
            air_damping: 0.2,
            friction: Friction::default(),
            thickness: 0.005,
            strain_limit: default_strain_limit(),
            strain_iterations: DEFAULT_STRAIN_ITERATIONS,
            pinned: Vec::new(),
            initial_transform: ObjectTransform::default(),
            gravity: default_gravity(),
            frame_rate: DEFAULT_FRAME_RATE,
            self_collision: true,
        }
    }
}

impl ClothSpec {
    /// Number of particles.
    pub fn particle_count(&self) -> usize {
        self.resolution[0] as usize * self.resolution[1] as usize
    }

    /// Reads a spec from JSON (keys left out take their defaults, unknown keys are refused)
    /// and checks it; errors name the key path (`friction.static`, `gravity`).
    pub fn from_json(text: &str) -> Result<Self, SimError> {
        let mut de = serde_json::Deserializer::from_str(text);
        let spec: ClothSpec = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let path = e.path().to_string();
            let path = if path == "." { String::new() } else { path };
            let message = e.into_inner().to_string();
            let (key, message) = inlay_core::names::unknown_key(&path, &message).unwrap_or((path, message));
            SimError::Parse { key, message }
        })?;
        spec.validate()?;
        Ok(spec)
    }

    /// Checks every field, and the particle count against the process's limits
    /// (`inlay_core::limits`); errors name the offending key.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |key: &str, reason: String| Err(SimError::InvalidSpec { key: key.into(), reason });
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let non_negative = |v: f64| v.is_finite() && v >= 0.0;
        if !(positive(self.size[0]) && positive(self.size[1])) {
            return bad("size", format!("{:?} must be positive", self.size));
        }
        if self.size.iter().any(|&s| s > MAX_EXTENT_M) {
            return bad("size", format!("{:?}: at most {MAX_EXTENT_M} m a side", self.size));
        }
        if self.resolution[0] < 2 || self.resolution[1] < 2 {
            return bad("resolution", format!("{:?} needs at least 2 particles per side", self.resolution));
        }
        let particles = self.resolution[0] as u64 * self.resolution[1] as u64;
        inlay_core::limits::current()
            .check_particles(particles)
            .map_err(|source| SimError::Limit { key: "resolution".into(), source })?;
        if particles > u32::MAX as u64 / 2 {
            return bad("resolution", "too many particles".into());
        }
        if !positive(self.mass) {
            return bad("mass", format!("{} must be positive", self.mass));
        }
        for (key, v) in [
            ("stretch_stiffness", self.stretch_stiffness),
            ("shear_stiffness", self.shear_stiffness),
            ("bend_stiffness", self.bend_stiffness),
            ("spring_damping", self.spring_damping),
            ("air_damping", self.air_damping),
            ("thickness", self.thickness),
        ] {
            if !non_negative(v) {
                return bad(key, format!("{v} must be finite and >= 0"));
            }
        }
        if self.thickness > MAX_EXTENT_M {
            return bad("thickness", format!("{}: at most {MAX_EXTENT_M} m", self.thickness));
        }
        self.friction.validate("friction")?;
        if let Some(limit) = self.strain_limit {
            if !positive(limit) {
                return bad("strain_limit", format!("{limit} must be positive"));
            }
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return bad("gravity", format!("{:?} must be finite", self.gravity));
        }
        let g = glam::DVec3::from_array(self.gravity);
        if g.length() > MAX_GRAVITY {
            return bad("gravity", format!("{:?}: at most {MAX_GRAVITY} m/s² in magnitude", self.gravity));
        }
        if !positive(self.frame_rate) || self.frame_rate > MAX_FRAME_RATE {
            return bad(
                "frame_rate",
                format!("{} must be positive and at most {MAX_FRAME_RATE}", self.frame_rate),
            );
        }
        if self.strain_iterations > MAX_STRAIN_ITERATIONS {
            return bad(
                "strain_iterations",
                format!("{} is more than {MAX_STRAIN_ITERATIONS}", self.strain_iterations),
            );
        }
        let n = self.particle_count();
        if let Some(&p) = self.pinned.iter().find(|&&p| p as usize >= n) {
            return bad("pinned", format!("vertex {p} is out of range (cloth has {n})"));
        }
        let t = &self.initial_transform;
        if !t.translate.iter().chain(&t.rotate_deg).chain(&t.scale.as_vec().to_array()).all(|v| v.is_finite())
        {
            return bad("initial_transform", "must be finite".into());
        }
        // The transform is affine: the placed grid's extremes are at its corners.
        let m = t.world_from_object();
        let [hx, hy] = self.size.map(|s| s / 2.0);
        for corner in [[-hx, -hy], [hx, -hy], [-hx, hy], [hx, hy]] {
            let p = m.transform_point3(glam::DVec3::new(corner[0], corner[1], 0.0));
            if !(p.abs().max_element() <= MAX_EXTENT_M) {
                return bad(
                    "initial_transform",
                    format!("places the cloth at {p:?}, beyond {MAX_EXTENT_M} m from the origin"),
                );
            }
        }
        Ok(())
    }
}

/// Errors of the cloth simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The spec's text does not parse or does not fit the schema (an unknown key, a wrong
    /// type); `key` is the key path, empty for a syntax error.
    #[error("cloth spec: {}{message}", if key.is_empty() { String::new() } else { format!("`{key}`: ") })]
    Parse {
        /// The key path.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A size of the spec exceeds a resource limit.
    #[error("cloth spec: `{key}`: {source}")]
    Limit {
        /// The key that asked for it.
        key: String,
        /// The limit exceeded.
        #[source]
        source: inlay_core::limits::LimitExceeded,
    },
    /// The frames asked for would not fit in memory.
    #[error(transparent)]
    TooManyFrames(inlay_core::limits::LimitExceeded),
    /// A field of the [`ClothSpec`] (or a collider) is out of range.
    #[error("cloth spec: `{key}`: {reason}")]
    InvalidSpec {
        /// The offending key.
        key: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The time step exceeds the explicit integrator's stability bound.
    #[error(
        "time step {dt:.3e} s exceeds the stability bound {limit:.3e} s of the springs; \
         use at least {min_substeps} substeps per frame or softer springs"
    )]
    StepTooLarge {
        /// The requested step, seconds.
        dt: f64,
        /// The largest stable step, seconds.
        limit: f64,
        /// The fewest substeps per frame that are stable.
        min_substeps: u32,
    },
    /// A collider is malformed.
    #[error("collider {index}: {reason}")]
    InvalidCollider {
        /// Index in the collider list.
        index: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// The state became non-finite, or left the range of the f32 meshes it is written as
    /// (should not happen within the stability bound).
    #[error("simulation diverged at step {step}: a position is no longer finite")]
    Diverged {
        /// The step at which a non-finite position appeared.
        step: u64,
    },
}
