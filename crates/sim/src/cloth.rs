//! The cloth state and its time step.
//!
//! # One step (length `dt`, from time t to t + dt)
//! 1. **Forces**: gravity, Hooke springs with damping along each spring (Provot 1995, §2:
//!    structural, shear and bend springs), air drag; velocities `v += dt · f / m`.
//! 2. **Self-collision**: particles closer than the thickness (found with a spatial hash)
//!    get equal and opposite repulsion impulses so their predicted distance grows back towards
//!    the thickness (the velocity-level repulsion of Bridson et al. 2002, §7.2, simplified).
//! 3. **Collider response** (Bridson, Fedkiw, Anderson 2002, §7.2–7.3): each particle's
//!    predicted position `x + dt·v` is tested against every collider at t + dt; within the
//!    thickness, the normal relative velocity is raised by `Δv_n` so the particle ends the
//!    step on the thickness shell, and Coulomb friction acts on the tangential relative
//!    velocity: it sticks if `|v_t| ≤ μs Δv_n`, otherwise it loses `μk Δv_n` of speed.
//! 4. **Positions**: `x += dt · v`.
//! 5. **Strain limit** (Provot 1995, §5): springs stretched beyond `(1 + τ)` of rest length
//!    (structural and shear) are shortened back by moving both ends towards each other
//!    (only the free end if one is pinned), Gauss–Seidel over the springs; the position
//!    change is added to the velocity (`v += Δx / dt`), as Provot does.
//! 6. **Projection**: particles still inside a collider's thickness shell are pushed out
//!    along the normal and lose their inward normal velocity.
//!
//! # Integrator
//! Symplectic (semi-implicit) Euler: `v ← v + dt·a(x)`, then `x ← x + dt·v`. It is
//! explicit (cheap: one force evaluation per step), first-order, and symplectic, so without
//! damping the energy of the spring system oscillates about its initial value instead of
//! drifting (explicit Euler gains energy and blows up; velocity Verlet would be as good but
//! needs the collision response split across two half-kicks). Its stability bound
//! `dt < 2 / ω_max` is checked up front: `ω_max² ≤ max_i 2 Σ_j k_ij / m_i` (Gershgorin on the
//! spring stiffness matrix), with damping counted as `γ_max = 2 Σ_j c_ij / m_i`. Soft springs
//! plus the strain limit, as Provot proposes, keep that bound loose.

use glam::DVec3;

use crate::collider::Collider;
use crate::frame::ClothFrame;
use crate::hash::SpatialHash;
use crate::spec::{ClothSpec, Friction, SimError, FRAME_BYTES_PER_PARTICLE, MAX_SUBSTEPS};

/// Fraction of the missing separation restored per step by self-repulsion (below 1 to
/// avoid jitter between neighbouring pairs).
const REPULSION_FRACTION: f64 = 0.5;
/// Collider queries look this many thicknesses beyond the shell (plus the step's travel).
const QUERY_MARGIN: f64 = 2.0;
/// Repulsion partners handled per particle and step (closest-first is not needed: in the
/// demo cases a particle has at most a handful within the thickness).
const MAX_REPULSION_PAIRS: usize = 16;
/// Strain-limit passes stop early once no spring exceeds the limit by more than this
/// (relative strain).
const STRAIN_TOLERANCE: f64 = 1e-4;

/// The kind of a spring (Provot 1995, Fig. 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpringKind {
    /// Between grid neighbours along a row or column.
    Structural,
    /// Along quad diagonals.
    Shear,
    /// Between particles two apart along a row or column.
    Bend,
}

/// A spring between particles `a` and `b`.
#[derive(Clone, Copy, Debug)]
pub struct Spring {
    /// First particle.
    pub a: u32,
    /// Second particle.
    pub b: u32,
    /// Rest length, metres.
    pub rest: f64,
    /// Spring constant, N/m.
    pub stiffness: f64,
    /// Kind.
    pub kind: SpringKind,
}

/// A cloth being simulated.
#[derive(Clone, Debug)]
pub struct Cloth {
    spec: ClothSpec,
    nx: usize,
    ny: usize,
    particle_mass: f64,
    x: Vec<DVec3>,
    v: Vec<DVec3>,
    force: Vec<DVec3>,
    /// Inverse masses (0 for pinned particles).
    inv_mass: Vec<f64>,
    springs: Vec<Spring>,
    /// Indices into `springs` of the strain-limited (structural and shear) springs.
    limited: Vec<u32>,
    hash: SpatialHash,
    step_count: u64,
}

impl Cloth {
    /// Builds the particle grid and springs of `spec`, placed by its initial transform, at
    /// rest.
    pub fn new(spec: &ClothSpec) -> Result<Self, SimError> {
        spec.validate()?;
        let (nx, ny) = (spec.resolution[0] as usize, spec.resolution[1] as usize);
        // Springs (at most 6 a particle) and the per-particle state (x, v, force, 1/m, hash).
        let n = (nx * ny) as u64;
        let bytes = n * (6 * std::mem::size_of::<Spring>() as u64 + 3 * 24 + 8 + 40);
        inlay_core::limits::current()
            .check_alloc(format!("a cloth of {nx}x{ny} particles: bytes"), bytes)
            .map_err(|source| SimError::Limit { key: "resolution".into(), source })?;
        let world_from_cloth = spec.initial_transform.world_from_object();
        let mut x = Vec::with_capacity(nx * ny);
        for j in 0..ny {
            for i in 0..nx {
                let local = DVec3::new(
                    (i as f64 / (nx - 1) as f64 - 0.5) * spec.size[0],
                    (j as f64 / (ny - 1) as f64 - 0.5) * spec.size[1],
                    0.0,
                );
                x.push(world_from_cloth.transform_point3(local));
            }
        }
        let n = nx * ny;
        let particle_mass = spec.mass / n as f64;
        let mut inv_mass = vec![1.0 / particle_mass; n];
        for &p in &spec.pinned {
            inv_mass[p as usize] = 0.0;
        }
        let id = |i: usize, j: usize| (j * nx + i) as u32;
        let mut springs = Vec::new();
        let mut add = |a: u32, b: u32, k: f64, kind: SpringKind| {
            let rest = (x[a as usize] - x[b as usize]).length();
            springs.push(Spring { a, b, rest, stiffness: k, kind });
        };
        for j in 0..ny {
            for i in 0..nx {
                if i + 1 < nx {
                    add(id(i, j), id(i + 1, j), spec.stretch_stiffness, SpringKind::Structural);
                }
                if j + 1 < ny {
                    add(id(i, j), id(i, j + 1), spec.stretch_stiffness, SpringKind::Structural);
                }
                if i + 1 < nx && j + 1 < ny {
                    add(id(i, j), id(i + 1, j + 1), spec.shear_stiffness, SpringKind::Shear);
                    add(id(i + 1, j), id(i, j + 1), spec.shear_stiffness, SpringKind::Shear);
                }
                if i + 2 < nx {
                    add(id(i, j), id(i + 2, j), spec.bend_stiffness, SpringKind::Bend);
                }
                if j + 2 < ny {
                    add(id(i, j), id(i, j + 2), spec.bend_stiffness, SpringKind::Bend);
                }
            }
        }
        if springs.iter().any(|s| !(s.rest > 0.0)) {
            return Err(SimError::InvalidSpec {
                key: "initial_transform".into(),
                reason: "collapses the cloth (zero-length springs)".into(),
            });
        }
        let limited = springs
            .iter()
            .enumerate()
            .filter(|(_, s)| s.kind != SpringKind::Bend)
            .map(|(k, _)| k as u32)
            .collect();
        Ok(Self {
            spec: spec.clone(),
            nx,
            ny,
            particle_mass,
            v: vec![DVec3::ZERO; n],
            force: vec![DVec3::ZERO; n],
            x,
            inv_mass,
            springs,
            limited,
            hash: SpatialHash::new(spec.thickness.max(f64::MIN_POSITIVE)),
            step_count: 0,
        })
    }

    /// The largest stable step (seconds) of the explicit integrator for this cloth (see the
    /// module docs).
    pub fn stable_step(&self) -> f64 {
        let n = self.x.len();
        let mut k_sum = vec![0.0f64; n];
        for s in &self.springs {
            k_sum[s.a as usize] += s.stiffness;
            k_sum[s.b as usize] += s.stiffness;
        }
        let mut c_count = vec![0.0f64; n];
        for s in &self.springs {
            c_count[s.a as usize] += 1.0;
            c_count[s.b as usize] += 1.0;
        }
        let m = self.particle_mass;
        let omega2 = k_sum.iter().fold(0.0f64, |a, &k| a.max(2.0 * k / m));
        let gamma = c_count.iter().fold(0.0f64, |a, &c| a.max(2.0 * c * self.spec.spring_damping / m))
            + self.spec.air_damping;
        let omega = omega2.sqrt();
        if omega + gamma <= 0.0 {
            f64::INFINITY
        } else {
            2.0 / (omega + gamma)
        }
    }

    /// Particles along x and y.
    pub fn resolution(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Mass of one particle, kg.
    pub fn particle_mass(&self) -> f64 {
        self.particle_mass
    }

    /// Positions, metres (vertex `j · nx + i`).
    pub fn positions(&self) -> &[DVec3] {
        &self.x
    }

    /// Velocities, m/s.
    pub fn velocities(&self) -> &[DVec3] {
        &self.v
    }

    /// Mutable velocities (to set initial conditions; pinned particles are reset to rest on
    /// the next step).
    pub fn velocities_mut(&mut self) -> &mut [DVec3] {
        &mut self.v
    }

    /// The springs.
    pub fn springs(&self) -> &[Spring] {
        &self.springs
    }

    /// Total kinetic energy, J.
    pub fn kinetic_energy(&self) -> f64 {
        0.5 * self.particle_mass * self.v.iter().map(|v| v.length_squared()).sum::<f64>()
    }

    /// Elastic energy of the springs plus gravitational potential energy (zero at z = 0
    /// for the default gravity), J.
    pub fn potential_energy(&self) -> f64 {
        let g = DVec3::from_array(self.spec.gravity);
        let elastic: f64 = self
            .springs
            .iter()
            .map(|s| {
                let l = (self.x[s.a as usize] - self.x[s.b as usize]).length();
                0.5 * s.stiffness * (l - s.rest) * (l - s.rest)
            })
            .sum();
        let gravity: f64 = self.x.iter().map(|x| -self.particle_mass * g.dot(*x)).sum();
        elastic + gravity
    }

    /// Total linear momentum, kg·m/s.
    pub fn momentum(&self) -> DVec3 {
        self.v.iter().copied().sum::<DVec3>() * self.particle_mass
    }

    /// The largest relative stretch `L / L0 − 1` over the structural and shear springs.
    pub fn max_strain(&self) -> f64 {
        self.limited
            .iter()
            .map(|&k| {
                let s = self.springs[k as usize];
                (self.x[s.a as usize] - self.x[s.b as usize]).length() / s.rest - 1.0
            })
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// The current state as a render mesh at time `time` (frames).
    pub fn frame(&self, time: f64) -> ClothFrame {
        ClothFrame::from_grid(&self.x, self.nx, self.ny, time)
    }

    /// [`Cloth::frame`], or [`SimError::Diverged`] when a position or normal of the mesh is
    /// not finite (positions beyond the f32 range of the written meshes included).
    pub fn checked_frame(&self, time: f64) -> Result<ClothFrame, SimError> {
        let frame = self.frame(time);
        if !frame.is_finite() {
            return Err(SimError::Diverged { step: self.step_count });
        }
        Ok(frame)
    }

    /// Advances by `dt` seconds from time `t` (frames), `dt_frames = dt · frame_rate`.
    /// Colliders must have been validated ([`simulate`] does).
    pub fn step(&mut self, colliders: &[Collider], t: f64, dt: f64) -> Result<(), SimError> {
        let dt_frames = dt * self.spec.frame_rate;
        let frame_seconds = 1.0 / self.spec.frame_rate;
        let thickness = self.spec.thickness;
        let n = self.x.len();

        // 1. Forces (Provot 1995, eq. 2–4): gravity, springs with damping, air drag.
        let gravity = DVec3::from_array(self.spec.gravity) * self.particle_mass;
        self.force.iter_mut().for_each(|f| *f = gravity);
        let c = self.spec.spring_damping;
        for s in &self.springs {
            let (a, b) = (s.a as usize, s.b as usize);
            let d = self.x[b] - self.x[a];
            let len = d.length();
            if len <= 0.0 {
                continue;
            }
            let u = d / len;
            let magnitude = s.stiffness * (len - s.rest) + c * (self.v[b] - self.v[a]).dot(u);
            let f = u * magnitude;
            self.force[a] += f;
            self.force[b] -= f;
        }
        let drag = (1.0 - self.spec.air_damping * dt).max(0.0);
        for i in 0..n {
            if self.inv_mass[i] == 0.0 {
                self.v[i] = DVec3::ZERO;
                continue;
            }
            self.v[i] = (self.v[i] + self.force[i] * (self.inv_mass[i] * dt)) * drag;
        }

        // 2. Self-collision: repulsion impulses between particles closer than the thickness.
        if self.spec.self_collision && thickness > 0.0 {
            self.self_repulsion(dt);
        }

        // 3. Collider response with Coulomb friction (Bridson et al. 2002, §7.2–7.3).
        let t_next = t + dt_frames;
        for i in 0..n {
            if self.inv_mass[i] == 0.0 {
                continue;
            }
            for collider in colliders {
                let predicted = self.x[i] + self.v[i] * dt;
                let range = thickness * (1.0 + QUERY_MARGIN) + self.v[i].length() * dt;
                let Some(contact) = collider.query(predicted, t_next, dt_frames, frame_seconds, range) else {
                    continue;
                };
                if contact.distance >= thickness {
                    continue;
                }
                let friction = collider.friction.unwrap_or(self.spec.friction);
                self.v[i] = contact_response(self.v[i], &contact, thickness, dt, friction);
            }
        }

        // 4. Positions (symplectic Euler: with the updated velocities).
        for i in 0..n {
            self.x[i] += self.v[i] * dt;
        }

        // 5. Provot's strain limit; the position corrections are added to the velocities
        //    (`v += Δx / dt`, Provot 1995 §5). Only corrections are added, so particles the
        //    limit does not touch keep their velocity exactly.
        if let Some(limit) = self.spec.strain_limit {
            self.force.copy_from_slice(&self.x); // the force buffer holds the predicted positions
            self.strain_limit(limit);
            for i in 0..n {
                let correction = self.x[i] - self.force[i];
                if correction != DVec3::ZERO && self.inv_mass[i] != 0.0 {
                    self.v[i] += correction / dt;
                }
            }
        }

        // 6. Projection out of the colliders' thickness shells (position only; the inward
        //    normal velocity is removed, none is added, so nothing pops out).
        for i in 0..n {
            if self.inv_mass[i] == 0.0 {
                continue;
            }
            for collider in colliders {
                let Some(contact) = collider.query(self.x[i], t_next, dt_frames, frame_seconds, thickness)
                else {
                    continue;
                };
                if contact.distance < thickness {
                    self.x[i] += contact.normal * (thickness - contact.distance);
                    let vn = (self.v[i] - contact.velocity).dot(contact.normal);
                    if vn < 0.0 {
                        self.v[i] -= contact.normal * vn;
                    }
                }
            }
        }
        self.step_count += 1;
        if !self.x.iter().all(|p| p.is_finite()) {
            return Err(SimError::Diverged { step: self.step_count });
        }
        Ok(())
    }

    /// Provot 1995, §5: iteratively shortens structural and shear springs stretched beyond
    /// `(1 + limit) · rest` (Gauss–Seidel; pinned particles do not move).
    fn strain_limit(&mut self, limit: f64) {
        for _ in 0..self.spec.strain_iterations {
            let mut worst = 0.0f64;
            for &k in &self.limited {
                let s = self.springs[k as usize];
                let (a, b) = (s.a as usize, s.b as usize);
                let d = self.x[b] - self.x[a];
                let len = d.length();
                let max_len = s.rest * (1.0 + limit);
                if len <= max_len {
                    continue;
                }
                worst = worst.max(len / s.rest - 1.0 - limit);
                let (wa, wb) = (self.inv_mass[a], self.inv_mass[b]);
                let w = wa + wb;
                if w == 0.0 {
                    continue;
                }
                let excess = d * ((len - max_len) / len);
                self.x[a] += excess * (wa / w);
                self.x[b] -= excess * (wb / w);
            }
            if worst < STRAIN_TOLERANCE {
                break;
            }
        }
    }

    /// Velocity-level repulsion between particles closer than the thickness that are not
    /// grid neighbours (those are held apart by their springs).
    fn self_repulsion(&mut self, dt: f64) {
        let h = self.spec.thickness;
        self.hash.build(&self.x);
        let nx = self.nx;
        for i in 0..self.x.len() {
            let xi = self.x[i];
            let (ii, ij) = ((i % nx) as i64, (i / nx) as i64);
            let mut impulses = [(0u32, DVec3::ZERO); MAX_REPULSION_PAIRS];
            let mut count = 0;
            let x = &self.x;
            let v = &self.v;
            self.hash.for_each_near(xi, |j| {
                let j = j as usize;
                if j <= i || count == impulses.len() {
                    return;
                }
                let (ji, jj) = ((j % nx) as i64, (j / nx) as i64);
                if (ji - ii).abs() <= 1 && (jj - ij).abs() <= 1 {
                    return;
                }
                let d = x[j] - xi;
                let dist = d.length();
                if dist >= h || dist <= 0.0 {
                    return;
                }
                let nrm = d / dist;
                let predicted = dist + dt * (v[j] - v[i]).dot(nrm);
                if predicted < h {
                    impulses[count] = (j as u32, nrm * (REPULSION_FRACTION * (h - predicted) / dt));
                    count += 1;
                }
            });
            for &(j, dv) in &impulses[..count] {
                let j = j as usize;
                let (wi, wj) = (self.inv_mass[i], self.inv_mass[j]);
                let w = wi + wj;
                if w == 0.0 {
                    continue;
                }
                // Equal and opposite momentum changes: Δv_i = −w_i/w · dv, Δv_j = w_j/w · dv.
                self.v[i] -= dv * (wi / w);
                self.v[j] += dv * (wj / w);
            }
        }
    }
}

/// Bridson et al. 2002, §7.2–7.3: raise the normal relative velocity so the particle ends the
/// step on the thickness shell, then apply Coulomb friction to the tangential part.
fn contact_response(
    v: DVec3,
    contact: &crate::collider::Contact,
    thickness: f64,
    dt: f64,
    f: Friction,
) -> DVec3 {
    let n = contact.normal;
    let v_rel = v - contact.velocity;
    let vn = v_rel.dot(n);
    let dvn = (thickness - contact.distance) / dt;
    let vn_new = vn + dvn;
    let vt = v_rel - n * vn;
    let speed_t = vt.length();
    let vt_new = if speed_t <= f.static_coefficient * dvn {
        DVec3::ZERO
    } else {
        vt * (1.0 - f.kinetic_coefficient * dvn / speed_t).max(0.0)
    };
    contact.velocity + vt_new + n * vn_new
}

/// Simulates `spec` among `colliders` and returns `frames` meshes: frame 0 is the initial
/// state, frame f + 1 follows frame f after `substeps` steps of `1 / (frame_rate · substeps)`
/// seconds. Errors on an invalid spec or collider, sizes beyond the process's limits (the
/// frames are all kept), a step beyond the stability bound, or divergence (a frame that is not
/// finite as f32 is never returned).
pub fn simulate(
    spec: &ClothSpec,
    colliders: &[Collider],
    frames: usize,
    substeps: u32,
) -> Result<Vec<ClothFrame>, SimError> {
    let mut cloth = Cloth::new(spec)?;
    for (i, c) in colliders.iter().enumerate() {
        c.validate(i)?;
    }
    if substeps == 0 || substeps > MAX_SUBSTEPS {
        return Err(SimError::InvalidSpec {
            key: "substeps".into(),
            reason: format!("{substeps}: must be 1 to {MAX_SUBSTEPS}"),
        });
    }
    // Every frame is kept: check their memory before making any.
    let frame_bytes = (cloth.x.len() as u64).saturating_mul(FRAME_BYTES_PER_PARTICLE);
    let (nx, ny) = cloth.resolution();
    inlay_core::limits::current()
        .check_alloc(
            format!("{frames} frames of a {nx}x{ny} cloth: bytes"),
            (frames as u64).saturating_mul(frame_bytes),
        )
        .map_err(SimError::TooManyFrames)?;
    let dt = 1.0 / (spec.frame_rate * substeps as f64);
    let limit = cloth.stable_step();
    if dt > limit {
        let min_substeps = (1.0 / (spec.frame_rate * limit)).ceil().min(u32::MAX as f64) as u32;
        return Err(SimError::StepTooLarge { dt, limit, min_substeps });
    }
    let mut out = Vec::with_capacity(frames);
    for f in 0..frames {
        if f > 0 {
            for s in 0..substeps {
                let t = (f - 1) as f64 + s as f64 / substeps as f64;
                cloth.step(colliders, t, dt)?;
            }
        }
        out.push(cloth.checked_frame(f as f64)?);
    }
    Ok(out)
}
