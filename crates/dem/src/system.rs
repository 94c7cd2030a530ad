//! The DEM system ([`DemSystem`]): parameters ([`DemParams`]), validation,
//! sub-cycled time stepping ([`DemSystem::advance`]) and step reports
//! ([`StepReport`]).
//!
//! # Sub-cycling (thesis sec. 4.2; OpenFOAM-style)
//! One call of [`DemSystem::advance`] covers one fluid step `dt_outer`. It is
//! split into `n = ceil(dt_outer / dt_max)` equal sub-steps, where
//! `dt_max = t_c / collision_resolution_steps` and `t_c` is the shortest
//! collision time of the scene: for every material, the particles of least
//! mass and of least `m^2/R` are taken as representatives, and `t_c` is the
//! minimum over all representative pairs (including a representative with a
//! copy of itself, the stiffest like-like pair) and representative-wall pairs:
//! * linear: `t_c = pi / sqrt(k/m* - (c/(2 m*))^2)` (dry restitution);
//! * Hertz: `t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5)` with
//!   `v = max(impact_velocity_ref_m_s, 2 max|u|)` (the reference speed is a floor
//!   on the current largest relative speed).
//!
//! With [`DemParams::dt_fixed`] the sub-step is `dt_outer / ceil(dt_outer / dt_fixed)`,
//! and a `dt_fixed` above `dt_max` is an error naming both values.
//!
//! # Integration: velocity Verlet (kick-drift-kick)
//! Per sub-step of length `dt`, with `h = dt/2` and `m_eff = m + added_mass`:
//! 1. kick: `u <- (m_eff u + h (F + beta u_drag)) / (m_eff + h beta)`,
//!    `omega <- omega + h T / I`, with `F = F_contact + m g + F_ext`,
//!    `T = T_contact + T_ext`, `I = m d^2/10` (no added inertia for rotation);
//! 2. drift: `x <- x + dt u`;
//! 3. contact forces at the new positions (see [`crate::contact`]);
//! 4. kick again with the new forces.
//!
//! The implicit treatment of the drag `beta (u_drag - u)` (Su/Sp split) makes
//! each kick unconditionally stable however short the particle response time
//! `m_eff / beta` is compared with `dt`: the velocity relaxes monotonically
//! towards `u_drag + F / beta`. Without drag the scheme is the symplectic
//! velocity Verlet. The drag impulse each kick actually applies,
//! `h beta (u_drag - u_new)`, is summed per particle over the advance
//! ([`DemSystem::drag_impulse`]; skipped when no particle has
//! `drag_coeff > 0`), so the coupling can hand exactly that momentum to the
//! fluid. The second kick of one sub-step and the first kick of the
//! next are done in one pass over memory (same arithmetic). The coupling slots
//! are read once per advance into per-particle kick coefficients, and during
//! an advance the state lives in a packed per-particle record that the
//! kernels read; the particle columns are written back at the end of the
//! advance (or when an error is returned).
//!
//! # Parallelism and determinism
//! Hot loops run over fixed-size chunks with rayon. Pair forces are owned by
//! blocks of consecutive particles whose size depends on N only
//! (`clamp(N/4, 512, 8192)`). A block computes the rows of its particles in
//! pair order (no atomics): both sides of a pair inside the block are added
//! directly, the first side of a pair that leaves the block too, and the
//! second side of such a pair is stored per pair and added afterwards by its
//! owner in pair order, followed by the wall contacts. Energy and wall-force
//! sums are taken per chunk and added in chunk order. Every sum is therefore
//! formed in the same order whatever the number of threads, and results are
//! bitwise identical for any thread count (`tests/determinism.rs`). Spatially
//! sorted particles ([`DemSystem::sort_spatially`]) keep most pairs inside
//! their block.

use crate::contact::{
    contact, hertz_collision_time, linear_collision_time, ContactHist, ContactInput, ContactModel,
    ContactOutput, KernelCfg, WetRestitution,
};
use crate::error::{ensure, non_negative, positive, DemError};
use crate::insert::{Inserter, InserterState, Remover};
use crate::material::{linear_stiffness_from_modulus, pair_table, Material, PairProperties};
use crate::neighbor::{BuildInput, PairList, PairOut, NO_INDEX, WHOLE_WALL};
use crate::par::{chunk_range, n_chunks, SharedMut, PARTICLE_CHUNK};
use crate::particles::Particles;
use crate::walls::{Geom, Wall, WallDef};
use ifprs_core::{Column, Real, Vec3};
use rayon::prelude::*;
use std::time::Instant;

#[path = "checkpoint.rs"]
mod checkpoint;

/// Simulation parameters.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct DemParams {
    /// Gravitational acceleration [m/s^2] (default (0, 0, -9.81)).
    pub gravity: Vec3,
    /// Normal contact model (default Hertz).
    pub contact_model: ContactModel,
    /// Sub-steps per shortest collision (default 20; the thesis used 12-20).
    pub collision_resolution_steps: u32,
    /// Fixed sub-step [s]; must not exceed the collision resolution.
    pub dt_fixed: Option<Real>,
    /// Reference impact speed [m/s] (default 1): floor of the speed in the Hertz
    /// collision time, and the speed at which the linear stiffness is derived
    /// from E when no direct stiffness is given.
    pub impact_velocity_ref_m_s: Real,
    /// Wet restitution (Legendre); `None` = dry contacts.
    pub wet_restitution: Option<WetRestitution>,
    /// Linear model: `k_t / k_n` (default 2/7).
    pub tangential_stiffness_ratio: Real,
    /// Viscous damping of the tangential spring (default true).
    pub tangential_damping: bool,
    /// Rolling damping ratio `eta_r` of the rolling spring (default 0.3, Ai et al. 2011).
    pub rolling_damping_ratio: Real,
    /// Twisting friction over the contact patch (default true; see [`crate::contact`]).
    pub twisting_friction: bool,
    /// Integrate rotation (default true). `false` locks all angular velocities
    /// (block-like particles that can only slide).
    pub rotation: bool,
    /// Verlet skin as a fraction of the largest diameter (default 0.1).
    pub skin_ratio: Real,
    /// Largest overlap accepted in the initial state, as a fraction of the
    /// smaller diameter (particles) or of the diameter (walls) (default 0.01).
    pub initial_overlap_tolerance: Real,
}

impl Default for DemParams {
    fn default() -> Self {
        DemParams {
            gravity: Vec3::new(0.0, 0.0, -ifprs_core::consts::G),
            contact_model: ContactModel::Hertz,
            collision_resolution_steps: 20,
            dt_fixed: None,
            impact_velocity_ref_m_s: 1.0,
            wet_restitution: None,
            tangential_stiffness_ratio: 2.0 / 7.0,
            tangential_damping: true,
            rolling_damping_ratio: 0.3,
            twisting_friction: true,
            rotation: true,
            skin_ratio: 0.1,
            initial_overlap_tolerance: 0.01,
        }
    }
}

impl DemParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), DemError> {
        let bad =
            |field: &'static str, value: Real, allowed: &'static str| DemError::InvalidParameter {
                field,
                value,
                allowed,
            };
        ensure!(
            self.gravity.iter().all(|g| g.is_finite()),
            bad("gravity", self.gravity.norm(), "finite")
        );
        ensure!(
            self.collision_resolution_steps >= 1,
            bad(
                "collision_resolution_steps",
                self.collision_resolution_steps as Real,
                ">= 1"
            )
        );
        if let Some(dt) = self.dt_fixed {
            ensure!(positive(dt), bad("dt_fixed", dt, "finite and > 0 s"));
        }
        ensure!(
            positive(self.impact_velocity_ref_m_s),
            bad(
                "impact_velocity_ref_m_s",
                self.impact_velocity_ref_m_s,
                "finite and > 0 m/s"
            )
        );
        ensure!(
            positive(self.tangential_stiffness_ratio),
            bad(
                "tangential_stiffness_ratio",
                self.tangential_stiffness_ratio,
                "finite and > 0"
            )
        );
        ensure!(
            non_negative(self.rolling_damping_ratio),
            bad(
                "rolling_damping_ratio",
                self.rolling_damping_ratio,
                "finite and >= 0"
            )
        );
        ensure!(
            non_negative(self.skin_ratio),
            bad("skin_ratio", self.skin_ratio, "finite and >= 0")
        );
        ensure!(
            non_negative(self.initial_overlap_tolerance) && self.initial_overlap_tolerance < 1.0,
            bad(
                "initial_overlap_tolerance",
                self.initial_overlap_tolerance,
                "0 <= tol < 1"
            )
        );
        if let Some(w) = &self.wet_restitution {
            ensure!(
                positive(w.fluid_density),
                bad(
                    "wet_restitution.fluid_density",
                    w.fluid_density,
                    "finite and > 0 kg/m^3"
                )
            );
            ensure!(
                positive(w.fluid_dynamic_viscosity),
                bad(
                    "wet_restitution.fluid_dynamic_viscosity",
                    w.fluid_dynamic_viscosity,
                    "finite and > 0 Pa s"
                )
            );
            ensure!(
                non_negative(w.added_mass_coeff),
                bad(
                    "wet_restitution.added_mass_coeff",
                    w.added_mass_coeff,
                    "finite and >= 0"
                )
            );
            ensure!(
                non_negative(w.beta_l),
                bad("wet_restitution.beta_l", w.beta_l, "finite and >= 0")
            );
        }
        Ok(())
    }
}

/// What one [`DemSystem::advance`] did.
#[derive(Clone, Debug, Default, PartialEq)]
#[non_exhaustive]
pub struct StepReport {
    /// Number of sub-steps.
    pub substeps: u32,
    /// Sub-step length [s].
    pub dt_sub: Real,
    /// Shortest collision time of the scene [s].
    pub collision_time: Real,
    /// Largest allowed sub-step `collision_time / collision_resolution_steps` [s].
    pub dt_max: Real,
    /// Active contacts (overlap > 0) after the last sub-step, pairs plus walls.
    pub n_contacts: usize,
    /// Particle-particle contacts among them.
    pub n_particle_contacts: usize,
    /// Particle-wall contacts among them.
    pub n_wall_contacts: usize,
    /// Contacts that started during this advance (collisions).
    pub n_new_contacts: usize,
    /// Largest overlap over all sub-steps divided by the smaller diameter of the pair.
    pub max_overlap_ratio: Real,
    /// Kinetic energy (translational + rotational, without added mass) at the end [J].
    pub kinetic_energy: Real,
    /// Particles at the end of the advance.
    pub n_particles: usize,
    /// Neighbour-list rebuilds during this advance.
    pub neighbor_rebuilds: u32,
    /// Particles inserted / removed at the end of this advance.
    pub inserted: usize,
    /// Mass inserted [kg].
    pub inserted_mass_kg: Real,
    /// Particles removed.
    pub removed: usize,
    /// Mass removed [kg].
    pub removed_mass_kg: Real,
    /// Simulation time at the end [s].
    pub time: Real,
    /// Force exerted by the particles on each wall after the last sub-step [N].
    pub wall_forces: Vec<Vec3>,
}

/// Accumulated wall time per phase [s] (for benchmarks).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Kicks and drifts.
    pub integrate_s: f64,
    /// Neighbour-list rebuilds.
    pub neighbor_s: f64,
    /// Particle-particle contact forces.
    pub pair_forces_s: f64,
    /// Wall contacts and per-particle force gather.
    pub wall_gather_s: f64,
    /// Sub-steps done.
    pub substeps: u64,
}

/// Mutable access to the coupling slots only (no re-validation needed).
pub struct CouplingSlots<'a> {
    /// External force [N].
    pub force_x: &'a mut Column<Real>,
    /// External force [N].
    pub force_y: &'a mut Column<Real>,
    /// External force [N].
    pub force_z: &'a mut Column<Real>,
    /// External torque [N m].
    pub torque_x: &'a mut Column<Real>,
    /// External torque [N m].
    pub torque_y: &'a mut Column<Real>,
    /// External torque [N m].
    pub torque_z: &'a mut Column<Real>,
    /// Added mass [kg].
    pub added_mass: &'a mut Column<Real>,
    /// Implicit drag coefficient [kg/s].
    pub drag_coeff: &'a mut Column<Real>,
    /// Drag target velocity [m/s].
    pub drag_u: &'a mut Column<Real>,
    /// Drag target velocity [m/s].
    pub drag_v: &'a mut Column<Real>,
    /// Drag target velocity [m/s].
    pub drag_w: &'a mut Column<Real>,
}

/// Key of mesh contacts in the wall history (matched by normal, not by key).
const MESH_KEY: u32 = u32::MAX - 1;

/// History of one particle-wall contact.
#[derive(Clone, Copy, Debug)]
pub(crate) struct WallContact {
    wall: u32,
    key: u32,
    n: Vec3,
    hist: ContactHist,
}

#[derive(Default, Clone)]
struct WallChunk {
    start: Vec<u32>,
    entries: Vec<WallContact>,
}

#[derive(Clone, Copy, Debug)]
struct MeshHit {
    tri: u32,
    n: Vec3,
    dist: Real,
}

#[derive(Default)]
struct ChunkStats {
    wall_forces: Vec<Vec3>,
    wall_contacts: usize,
    new_contacts: usize,
    max_ratio: Real,
}

/// Packed per-particle state for the contact kernels (one record per particle,
/// two cache lines), refreshed by the drift and before any force evaluation.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(32))]
pub(crate) struct PState {
    /// Position [m].
    p: Vec3,
    /// Radius [m].
    r: Real,
    /// Velocity [m/s].
    v: Vec3,
    /// Translational inertia m + added mass [kg].
    me: Real,
    /// Angular velocity [rad/s].
    w: Vec3,
    /// Mass [kg].
    m: Real,
}

/// Contact force and torque accumulators of one particle: (fx, fy, fz, tx, ty, tz).
type Acc6 = [Real; 6];

/// Kick coefficients of one particle, constant over an advance:
/// `u <- a u + b (F_contact + f)`, `omega <- omega + c (T_contact + t)`,
/// with `f = m g + F_ext + beta u_drag`, `a = m_eff/(m_eff + h beta)`,
/// `b = h/(m_eff + h beta)`, `c = h/I`.
#[derive(Clone, Copy, Debug, Default)]
struct KickCoef {
    f: Vec3,
    t: Vec3,
    a: Real,
    b: Real,
    c: Real,
}

/// Implicit-drag data of one particle for the impulse accumulation (only
/// filled in advances where some particle has `drag_coeff > 0`).
#[derive(Clone, Copy, Debug, Default)]
struct DragCoef {
    /// Drag target velocity `u_drag` [m/s].
    ud: Vec3,
    /// `h beta` [kg].
    hb: Real,
}

struct PairEval {
    f: Vec3,
    ti: Vec3,
    tj: Vec3,
    /// Overlap [m] and the smaller diameter [m]: the overlap ratio is their
    /// quotient, divided out only when it is a new maximum.
    delta: Real,
    d_min: Real,
    touching: bool,
    new_contact: bool,
}

/// Shared constants of one force evaluation.
struct ForceCtx<'a> {
    cfg: KernelCfg,
    table: &'a [PairProperties],
    nmat: usize,
    /// Upper bound of `|delta_dot| dt / 2` for any pair [m].
    window: Real,
}

/// The pair `(i, j)` that [`screen_block`] found within reach.
#[inline(always)]
fn eval_pair<const HERTZ: bool>(
    i: usize,
    j: usize,
    st: &[PState],
    mat: &[u32],
    ctx: &ForceCtx<'_>,
    h: &mut ContactHist,
) -> Option<PairEval> {
    let (a, b) = (&st[i], &st[j]);
    let dv = b.p - a.p;
    let sum = a.r + b.r;
    let lim = sum + ctx.window;
    let d2 = dv.norm_squared();
    // Repeats the screen's test: the kernel compiles to fewer instructions with it.
    if d2 >= lim * lim {
        if h.is_active() {
            *h = ContactHist::INACTIVE;
        }
        return None;
    }
    if d2 == 0.0 {
        // Coincident centres: no defined normal; push apart along x.
        return eval_pair_dir::<HERTZ>(a, b, Vec3::new(1.0, 0.0, 0.0), 0.0, mat[i], mat[j], ctx, h);
    }
    let dist = d2.sqrt();
    eval_pair_dir::<HERTZ>(a, b, dv * (1.0 / dist), dist, mat[i], mat[j], ctx, h)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn eval_pair_dir<const HERTZ: bool>(
    a: &PState,
    b: &PState,
    n: Vec3,
    dist: Real,
    mat_a: u32,
    mat_b: u32,
    ctx: &ForceCtx<'_>,
    h: &mut ContactHist,
) -> Option<PairEval> {
    let sum = a.r + b.r;
    let delta = sum - dist;
    let li = a.r - 0.5 * delta;
    let lj = b.r - 0.5 * delta;
    let v_c = a.v - b.v + (li * a.w + lj * b.w).cross(&n);
    let (ma, mb) = (a.me, b.me);
    // Three independent divisions rather than one shared one: R* feeds the
    // longest dependency chain of the kernel (sqrt(R* delta), then the
    // damping), and short separate chains finish earlier.
    let r_star = a.r * b.r / sum;
    let m_star = ma * mb / (ma + mb);
    let inv_m_star = (ma + mb) / (ma * mb);
    let pp = &ctx.table[mat_a as usize * ctx.nmat + mat_b as usize];
    let first = !h.is_active();
    let m_star_dry = if first { a.m * b.m / (a.m + b.m) } else { 0.0 };
    let i_roll = if pp.rolling_friction > 0.0 {
        let ia = 0.4 * a.m * a.r * a.r + a.m * li * li;
        let ib = 0.4 * b.m * b.r * b.r + b.m * lj * lj;
        ia * ib / (ia + ib)
    } else {
        0.0
    };
    let i_twist = if ctx.cfg.twisting {
        let ia = 0.4 * a.m * a.r * a.r;
        let ib = 0.4 * b.m * b.r * b.r;
        ia * ib / (ia + ib)
    } else {
        0.0
    };
    let m_am_star = match &ctx.cfg.wet {
        Some(wet) if first => {
            let vol = 4.0 / 3.0 * std::f64::consts::PI;
            let x = a.m + wet.added_mass(vol * a.r * a.r * a.r);
            let y = b.m + wet.added_mass(vol * b.r * b.r * b.r);
            x * y / (x + y)
        }
        _ => 0.0,
    };
    let inp = ContactInput {
        n,
        delta,
        v_c,
        w_rel: a.w - b.w,
        r_star,
        m_star,
        inv_m_star,
        m_star_dry,
        i_roll,
        i_twist,
        m_am_star,
    };
    let out = contact::<HERTZ>(&inp, pp, &ctx.cfg, h)?;
    let nf = n.cross(&out.f_t);
    Some(PairEval {
        f: out.f,
        ti: li * nf + out.m_roll,
        tj: lj * nf - out.m_roll,
        delta,
        d_min: 2.0 * a.r.min(b.r),
        touching: delta > 0.0,
        new_contact: out.new_contact,
    })
}

/// Particles per pair-force block: a function of N only (never of the thread
/// count), large enough that few pairs cross blocks, small enough for two
/// threads to share the work of 10^3 particles.
fn pair_block(n: usize) -> usize {
    (n / 4).clamp(512, 8192)
}

/// Pairs screened per block before the full kernel.
const SCREEN_BLOCK: usize = 256;

/// Screens the pairs of the block starting at pair `p0` (history slice
/// `hist`): writes the indices of pairs within reach (centre distance below
/// the sum of radii plus the kick window) to `near` and returns their number;
/// clears the history of pairs out of reach. No branch on the distance, so the
/// full kernel then runs back to back over the pairs that matter.
#[inline(always)]
fn screen_block(
    p0: usize,
    pi: &[u32],
    pj: &[u32],
    st: &[PState],
    window: Real,
    hist: &mut [ContactHist],
    near: &mut [u32; SCREEN_BLOCK],
) -> usize {
    let mut k = 0usize;
    for (q, h) in hist.iter_mut().enumerate() {
        let p = p0 + q;
        let (a, b) = (&st[pi[p] as usize], &st[pj[p] as usize]);
        let d2 = (b.p - a.p).norm_squared();
        let lim = a.r + b.r + window;
        let is_near = d2 < lim * lim;
        near[k] = p as u32;
        k += is_near as usize;
        if !is_near && h.is_active() {
            *h = ContactHist::INACTIVE;
        }
    }
    k
}

/// A particle as the first body of wall contacts.
struct WallBody {
    pos: Vec3,
    u: Vec3,
    om: Vec3,
    d: Real,
    r: Real,
    m: Real,
    me: Real,
    inertia: Real,
    m_am: Real,
    mat: usize,
}

impl WallBody {
    #[inline(always)]
    fn new(s: &PState, mat: u32, wet: Option<&WetRestitution>) -> Self {
        let r = s.r;
        WallBody {
            pos: s.p,
            u: s.v,
            om: s.w,
            d: 2.0 * r,
            r,
            m: s.m,
            me: s.me,
            inertia: 0.4 * s.m * r * r,
            m_am: wet.map_or(0.0, |w| {
                s.m + w.added_mass(4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            }),
            mat: mat as usize,
        }
    }

    /// Contact with a wall feature at signed distance `dist` along the unit normal `nrm`.
    #[inline(always)]
    fn contact<const HERTZ: bool>(
        &self,
        nrm: Vec3,
        dist: Real,
        pp: &PairProperties,
        cfg: &KernelCfg,
        h: &mut ContactHist,
    ) -> Option<ContactOutput> {
        let lever = dist.max(0.0);
        let inp = ContactInput {
            n: nrm,
            delta: self.r - dist,
            v_c: self.u + (lever * self.om).cross(&nrm),
            w_rel: self.om,
            r_star: self.r,
            m_star: self.me,
            inv_m_star: 1.0 / self.me,
            m_star_dry: self.m,
            i_roll: self.inertia + self.m * lever * lever,
            i_twist: self.inertia,
            m_am_star: self.m_am,
        };
        contact::<HERTZ>(&inp, pp, cfg, h)
    }
}

/// The DEM engine: particles, materials, walls and their contacts.
pub struct DemSystem {
    particles: Particles,
    materials: Vec<Material>,
    walls: Vec<WallDef>,
    geoms: Vec<Geom>,
    params: DemParams,
    table: Vec<PairProperties>,
    list: PairList,
    list_valid: bool,
    pending_map: Option<Vec<u32>>,
    /// Contact force and torque of each particle from the last evaluation.
    fct: Vec<Acc6>,
    /// Packed state for the kernels; during an advance it is the state, the
    /// columns are written back at its end.
    st: Vec<PState>,
    /// `st` equals the columns (false after edits, insertion, removal).
    state_valid: bool,
    /// Per-advance kick coefficients.
    kick: Vec<KickCoef>,
    /// Per-advance implicit-drag data (empty use when `drag_on` is false).
    drag: Vec<DragCoef>,
    /// Some particle has `drag_coeff > 0` in the current advance.
    drag_on: bool,
    /// Implicit-drag impulse of the last advance, per axis and particle [N s].
    drag_imp: [Vec<Real>; 3],
    /// `drag_imp` may hold non-zero values.
    drag_imp_nonzero: bool,
    forces_valid: bool,
    wall_hist: Vec<WallChunk>,
    wall_next: Vec<WallChunk>,
    stats: Vec<ChunkStats>,
    mesh_hits: Vec<Vec<MeshHit>>,
    reps: Vec<usize>,
    wall_materials: Vec<u32>,
    v_max_last: Real,
    time: Real,
    inserters: Vec<InserterState>,
    removers: Vec<Remover>,
    dirty: bool,
    ids_snapshot: Vec<u64>,
    timings: PhaseTimes,
    inserted_total: (usize, Real),
    removed_total: (usize, Real),
}

impl std::fmt::Debug for DemSystem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DemSystem")
            .field("particles", &self.particles.len())
            .field("materials", &self.materials.len())
            .field("walls", &self.walls.len())
            .field("time", &self.time)
            .finish()
    }
}

impl DemSystem {
    /// Validates the input and builds the system. Errors name the offending
    /// field and value: bad parameters, materials or walls, non-positive
    /// diameter or density, unknown material, duplicate ids, particles
    /// overlapping each other or a wall by more than
    /// [`DemParams::initial_overlap_tolerance`], a particle centre outside a
    /// wall (or inside a solid).
    pub fn new(
        mut particles: Particles,
        materials: Vec<Material>,
        walls: Vec<WallDef>,
        params: DemParams,
    ) -> Result<DemSystem, DemError> {
        params.validate()?;
        for (i, m) in materials.iter().enumerate() {
            m.validate(i)?;
        }
        if materials.is_empty() && (!particles.is_empty() || !walls.is_empty()) {
            return Err(DemError::InvalidParameter {
                field: "materials.len()",
                value: 0.0,
                allowed: ">= 1 when there are particles or walls",
            });
        }
        let mut geoms = Vec::with_capacity(walls.len());
        for (i, w) in walls.iter().enumerate() {
            ensure!(
                (w.material as usize) < materials.len(),
                DemError::InvalidWall {
                    index: i,
                    field: "material",
                    value: w.material as Real,
                    allowed: "an index into the material table",
                }
            );
            geoms.push(Geom::new(&w.wall, i)?);
        }
        particles.validate(materials.len())?;
        particles.bump_next_id();
        let table = pair_table(&materials);
        let mut wall_materials: Vec<u32> = walls.iter().map(|w| w.material).collect();
        wall_materials.sort_unstable();
        wall_materials.dedup();
        let mut sys = DemSystem {
            particles,
            materials,
            walls,
            geoms,
            params,
            table,
            list: PairList::default(),
            list_valid: false,
            pending_map: None,
            fct: Vec::new(),
            st: Vec::new(),
            state_valid: false,
            kick: Vec::new(),
            drag: Vec::new(),
            drag_on: false,
            drag_imp: Default::default(),
            drag_imp_nonzero: false,
            forces_valid: false,
            wall_hist: Vec::new(),
            wall_next: Vec::new(),
            stats: Vec::new(),
            mesh_hits: Vec::new(),
            reps: Vec::new(),
            wall_materials,
            v_max_last: 0.0,
            time: 0.0,
            inserters: Vec::new(),
            removers: Vec::new(),
            dirty: false,
            ids_snapshot: Vec::new(),
            timings: PhaseTimes::default(),
            inserted_total: (0, 0.0),
            removed_total: (0, 0.0),
        };
        sys.resize_buffers();
        sys.compute_reps();
        sys.pack_state();
        sys.rebuild(None);
        sys.check_initial_overlaps()?;
        sys.v_max_last = sys.max_speed();
        Ok(sys)
    }

    // ----- accessors -------------------------------------------------------

    /// The particles.
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// Mutable particles. Any change is allowed (positions, sizes, removal,
    /// reordering); the next [`DemSystem::advance`] re-validates everything and
    /// keeps the contact history of particles whose ids it finds again. For
    /// the coupling slots alone use the cheaper [`DemSystem::coupling_mut`].
    pub fn particles_mut(&mut self) -> &mut Particles {
        if !self.dirty {
            self.dirty = true;
            self.ids_snapshot.clear();
            self.ids_snapshot
                .extend_from_slice(self.particles.id.as_slice());
        }
        &mut self.particles
    }

    /// The coupling slots (external force and torque, added mass, implicit
    /// drag), constant over the sub-steps of the next advance.
    pub fn coupling_mut(&mut self) -> CouplingSlots<'_> {
        let p = &mut self.particles;
        CouplingSlots {
            force_x: &mut p.force_x,
            force_y: &mut p.force_y,
            force_z: &mut p.force_z,
            torque_x: &mut p.torque_x,
            torque_y: &mut p.torque_y,
            torque_z: &mut p.torque_z,
            added_mass: &mut p.added_mass,
            drag_coeff: &mut p.drag_coeff,
            drag_u: &mut p.drag_u,
            drag_v: &mut p.drag_v,
            drag_w: &mut p.drag_w,
        }
    }

    /// Impulse of the implicit drag `beta (u_drag - u)` each particle received
    /// during the last [`DemSystem::advance`], per axis (x, y, z) [N s].
    ///
    /// It is the impulse the kicks actually applied, not an estimate: in a
    /// kick `u' = (m_eff u + h (F + beta u_drag)) / (m_eff + h beta)` the drag
    /// impulse is `h beta (u_drag - u')`, summed over every kick of the
    /// advance, so that `m_eff (u_end - u_start) = (F_contact + m g + F_ext) dt
    /// + J_drag` holds to round-off. The slices are aligned with the particle
    /// order after the advance: particles removed at its end are dropped,
    /// particles inserted at its end have zero impulse. Later removals and
    /// reorderings through [`DemSystem::remove_particles_where`] and
    /// [`DemSystem::sort_spatially`] are applied to it too (edits through
    /// [`DemSystem::particles_mut`] are not: until the next advance it refers
    /// to the particles before the edit). All zero when no particle had
    /// `drag_coeff > 0` (then nothing is accumulated).
    pub fn drag_impulse(&self) -> [&[Real]; 3] {
        let [x, y, z] = &self.drag_imp;
        [x.as_slice(), y.as_slice(), z.as_slice()]
    }

    /// Material table.
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// Walls.
    pub fn walls(&self) -> &[WallDef] {
        &self.walls
    }

    /// Parameters.
    pub fn params(&self) -> &DemParams {
        &self.params
    }

    /// Simulation time [s].
    pub fn time(&self) -> Real {
        self.time
    }

    /// Accumulated time per phase (benchmarks).
    pub fn phase_times(&self) -> &PhaseTimes {
        &self.timings
    }

    /// Resets [`DemSystem::phase_times`].
    pub fn reset_phase_times(&mut self) {
        self.timings = PhaseTimes::default();
    }

    /// Number of neighbour-list builds so far.
    pub fn neighbor_builds(&self) -> u64 {
        self.list.builds
    }

    /// Candidate pairs in the current neighbour list.
    pub fn neighbor_pairs(&self) -> usize {
        self.list.len()
    }

    /// Pair properties of materials `a` and `b`.
    pub fn pair_properties(&self, a: u32, b: u32) -> Option<PairProperties> {
        let n = self.materials.len();
        ((a as usize) < n && (b as usize) < n).then(|| self.table[a as usize * n + b as usize])
    }

    /// Shortest collision time of the current scene [s] (see the module docs).
    pub fn collision_time(&self) -> Real {
        self.collision_time_estimate()
    }

    /// Largest sub-step the collision resolution allows,
    /// `collision_time / collision_resolution_steps` [s].
    pub fn contact_time_step(&self) -> Real {
        self.collision_time_estimate() / self.params.collision_resolution_steps as Real
    }

    /// Kinetic energy (translational + rotational, particle mass only) [J].
    pub fn kinetic_energy(&self) -> Real {
        self.particles.kinetic_energy()
    }

    /// Gravitational potential energy `-sum m g . x` [J].
    pub fn potential_energy(&self) -> Real {
        let g = self.params.gravity;
        (0..self.particles.len())
            .map(|i| -self.particles.mass(i) * g.dot(&self.particles.position(i)))
            .sum()
    }

    /// Adds an inserter (validated); returns its index.
    pub fn add_inserter(&mut self, ins: Inserter) -> Result<usize, DemError> {
        let idx = self.inserters.len();
        ins.validate(idx, self.materials.len())?;
        self.inserters.push(InserterState::new(ins));
        Ok(idx)
    }

    /// Adds a remover (validated); returns its index.
    pub fn add_remover(&mut self, rem: Remover) -> Result<usize, DemError> {
        let idx = self.removers.len();
        rem.validate(idx)?;
        self.removers.push(rem);
        Ok(idx)
    }

    /// Totals of inserter `k`: (particles, mass [kg], mass still owed [kg]).
    pub fn insertion_totals(&self, k: usize) -> Option<(usize, Real, Real)> {
        self.inserters
            .get(k)
            .map(|s| (s.inserted, s.inserted_kg, s.owed_kg))
    }

    /// All inserted (count, mass [kg]) and removed (count, mass [kg]).
    pub fn exchange_totals(&self) -> ((usize, Real), (usize, Real)) {
        (self.inserted_total, self.removed_total)
    }

    /// Removes every particle for which `pred(particles, index)` is true and
    /// keeps the contact history of the others. Returns (count, mass [kg]).
    pub fn remove_particles_where(
        &mut self,
        pred: impl FnMut(&Particles, usize) -> bool,
    ) -> (usize, Real) {
        let r = self.particles.remove_where(pred);
        let out = (r.ids.len(), r.mass_kg);
        // While particles_mut edits are pending, the id matching of the next
        // advance covers this removal too.
        if !r.ids.is_empty() && !self.dirty {
            self.topology_changed(r.kept_old_index);
        }
        out
    }

    /// Reorders the particles along the cells of the neighbour grid (cells of
    /// the largest diameter plus skin; the axis of smallest extent fastest, the
    /// largest slowest; index order inside a cell), so that neighbours are
    /// close in memory and mostly in the same pair-force block. Contact history is kept; particle
    /// indices change (ids do not). Returns the permutation (new -> old index).
    pub fn sort_spatially(&mut self) -> Vec<u32> {
        let p = &self.particles;
        let n = p.len();
        if n == 0 {
            return Vec::new();
        }
        let d_max = p
            .diameter
            .as_slice()
            .iter()
            .fold(0.0, |a: Real, &b| a.max(b));
        let cell = d_max * (1.0 + self.params.skin_ratio);
        let mut lo = Vec3::repeat(Real::INFINITY);
        let mut hi = Vec3::repeat(Real::NEG_INFINITY);
        for i in 0..n {
            lo = lo.inf(&p.position(i));
            hi = hi.sup(&p.position(i));
        }
        let dims: Vec<u64> = (0..3)
            .map(|k| (((hi[k] - lo[k]) / cell).floor() as u64).min(1 << 20) + 1)
            .collect();
        // The axis of largest extent varies slowest, so blocks of consecutive
        // particles are slabs across the smallest extents and few contacts
        // cross them.
        let mut axes = [0usize, 1, 2];
        axes.sort_by_key(|&k| std::cmp::Reverse(dims[k]));
        let key = |i: usize| -> u64 {
            let c: Vec<u64> = (0..3)
                .map(|k| {
                    (((p.position(i)[k] - lo[k]) / cell).floor().max(0.0) as u64).min(dims[k] - 1)
                })
                .collect();
            let (a, b, f) = (axes[0], axes[1], axes[2]);
            c[f] + dims[f] * (c[b] + dims[b] * c[a])
        };
        let mut order: Vec<(u64, u32)> = (0..n).map(|i| (key(i), i as u32)).collect();
        order.sort_unstable();
        let perm: Vec<u32> = order.iter().map(|o| o.1).collect();
        if perm.iter().enumerate().all(|(k, &o)| k as u32 == o) {
            return perm;
        }
        if self.dirty {
            // Pending particles_mut edits: the id matching of the next advance covers the reorder.
            self.particles.permute(&perm);
        } else {
            self.particles.permute(&perm);
            self.topology_changed(perm.clone());
        }
        perm
    }

    // ----- stepping -------------------------------------------------------

    /// Advances the system by `dt_outer` [s] (one fluid step), sub-cycling as
    /// described in the module docs, then applies removers and inserters.
    pub fn advance(&mut self, dt_outer: Real) -> Result<StepReport, DemError> {
        // Run the whole advance on a rayon worker (one hand-off per call
        // instead of one per parallel loop).
        if rayon::current_thread_index().is_none() {
            return rayon::scope(|_| self.advance_on_worker(dt_outer));
        }
        self.advance_on_worker(dt_outer)
    }

    fn advance_on_worker(&mut self, dt_outer: Real) -> Result<StepReport, DemError> {
        ensure!(
            positive(dt_outer),
            DemError::InvalidParameter {
                field: "dt_outer",
                value: dt_outer,
                allowed: "finite and > 0 s"
            }
        );
        if self.dirty {
            self.revalidate()?;
        }
        self.particles.check_columns()?;
        let t_c = self.collision_time_estimate();
        let steps = self.params.collision_resolution_steps;
        let dt_max = t_c / steps as Real;
        let n_sub: u64 = match self.params.dt_fixed {
            Some(dtf) => {
                ensure!(
                    dtf <= dt_max * (1.0 + 1e-12),
                    DemError::TimeStepTooLarge {
                        dt_fixed: dtf,
                        dt_max,
                        collision_time: t_c,
                        steps
                    }
                );
                ((dt_outer / dtf) * (1.0 - 1e-12)).ceil().max(1.0) as u64
            }
            None => {
                if dt_max.is_finite() {
                    (dt_outer / dt_max).ceil().max(1.0) as u64
                } else {
                    1
                }
            }
        };
        ensure!(
            n_sub <= 1_000_000_000,
            DemError::InvalidParameter {
                field: "dt_outer",
                value: dt_outer,
                allowed: "at most 1e9 sub-steps of the contact time step",
            }
        );
        let dt = dt_outer / n_sub as Real;
        let mut report = StepReport {
            substeps: n_sub as u32,
            dt_sub: dt,
            collision_time: t_c,
            dt_max,
            ..Default::default()
        };
        let builds0 = self.list.builds;

        if !self.state_valid {
            self.pack_state();
        }
        if let Some(i) = self.prepare_kicks(dt) {
            return Err(self.non_finite_error(i, self.time));
        }
        if !self.list_valid {
            let map = self.pending_map.take();
            self.rebuild(map.as_deref());
        }
        let mut max_ratio: Real = 0.0;
        let mut new_contacts = 0usize;
        if !self.forces_valid {
            // Forces at the start state, for the first half kick: with this
            // advance's kick window and dashpot factor (as every evaluation),
            // without history increments (those of this state are made).
            let v_max = self
                .st
                .iter()
                .map(|s| s.v.norm_squared())
                .fold(0.0, Real::max)
                .sqrt();
            let (_, _, nc, mr) = self.compute_forces(dt, v_max * dt, false);
            new_contacts += nc;
            max_ratio = mr;
            self.forces_valid = true;
        }
        let mut counts = (0usize, 0usize);
        for s in 0..n_sub {
            let t0 = Instant::now();
            let (disp2, v2, bad) = self.kick_drift(dt, s > 0);
            self.timings.integrate_s += t0.elapsed().as_secs_f64();
            if let Some(i) = bad {
                self.write_back();
                self.forces_valid = false;
                return Err(self.non_finite_error(i, self.time + s as Real * dt));
            }
            if self.list.expired(disp2.sqrt(), v2.sqrt() * dt) {
                let map = self.pending_map.take();
                self.rebuild(map.as_deref());
            }
            let (pc, wc, nc, mr) = self.compute_forces(dt, v2.sqrt() * dt, true);
            counts = (pc, wc);
            new_contacts += nc;
            max_ratio = max_ratio.max(mr);
            self.timings.substeps += 1;
        }
        let t0 = Instant::now();
        let (ke, v2, bad) = self.final_kick();
        self.timings.integrate_s += t0.elapsed().as_secs_f64();
        if let Some(i) = bad {
            self.forces_valid = false;
            return Err(self.non_finite_error(i, self.time + dt_outer));
        }
        self.v_max_last = v2.sqrt();
        self.time += dt_outer;
        report.n_particle_contacts = counts.0;
        report.n_wall_contacts = counts.1;
        report.n_contacts = counts.0 + counts.1;
        report.n_new_contacts = new_contacts;
        report.max_overlap_ratio = max_ratio;
        report.kinetic_energy = ke;
        report.wall_forces = self.wall_force_sum();
        report.neighbor_rebuilds = (self.list.builds - builds0) as u32;

        // Outlets, then inlets.
        if !self.removers.is_empty() {
            let n = self.particles.len();
            let keep: Vec<bool> = (0..n)
                .map(|i| {
                    let p = self.particles.position(i);
                    !self.removers.iter().any(|r| r.region.contains(p))
                })
                .collect();
            if keep.iter().any(|k| !k) {
                let r = self.particles.retain_mask(&keep);
                report.removed = r.ids.len();
                report.removed_mass_kg = r.mass_kg;
                self.removed_total.0 += r.ids.len();
                self.removed_total.1 += r.mass_kg;
                self.topology_changed(r.kept_old_index);
            }
        }
        if !self.inserters.is_empty() {
            let n0 = self.particles.len();
            let t_start = self.time - dt_outer;
            for st in &mut self.inserters {
                let (k, m) = st.run(
                    &mut self.particles,
                    &self.walls,
                    &self.geoms,
                    t_start,
                    dt_outer,
                );
                report.inserted += k;
                report.inserted_mass_kg += m;
            }
            if self.particles.len() > n0 {
                self.inserted_total.0 += report.inserted;
                self.inserted_total.1 += report.inserted_mass_kg;
                let mut map: Vec<u32> = (0..n0 as u32).collect();
                map.resize(self.particles.len(), NO_INDEX);
                self.topology_changed(map);
            }
        }
        report.n_particles = self.particles.len();
        report.time = self.time;
        Ok(report)
    }

    // ----- internals ------------------------------------------------------

    fn resize_buffers(&mut self) {
        let n = self.particles.len();
        self.fct.resize(n, [0.0; 6]);
        self.st.resize(n, PState::default());
        let nc = n_chunks(n, PARTICLE_CHUNK);
        self.wall_hist.resize_with(nc, WallChunk::default);
        for (c, ch) in self.wall_hist.iter_mut().enumerate() {
            let len = chunk_range(c, PARTICLE_CHUNK, n).len();
            if ch.start.len() != len + 1 {
                ch.start.clear();
                ch.start.resize(len + 1, 0);
                ch.entries.clear();
            }
        }
        self.wall_next.resize_with(nc, WallChunk::default);
        let nw = self.walls.len();
        self.stats.resize_with(nc, ChunkStats::default);
        self.mesh_hits.resize_with(nc, Vec::new);
        for s in &mut self.stats {
            s.wall_forces.resize(nw, Vec3::zeros());
        }
    }

    /// Representatives for the collision-time estimate: per material, the
    /// particle of least mass and the one of least m^2/R.
    fn compute_reps(&mut self) {
        let nm = self.materials.len();
        let mut best: Vec<[(Real, usize); 2]> = vec![[(Real::INFINITY, usize::MAX); 2]; nm];
        let p = &self.particles;
        for i in 0..p.len() {
            let m = p.mass(i);
            let r = 0.5 * p.diameter[i];
            let b = &mut best[p.material[i] as usize];
            if m < b[0].0 {
                b[0] = (m, i);
            }
            if m * m / r < b[1].0 {
                b[1] = (m * m / r, i);
            }
        }
        self.reps = best
            .iter()
            .flat_map(|b| b.iter().map(|x| x.1))
            .filter(|&i| i != usize::MAX)
            .collect();
        self.reps.sort_unstable();
        self.reps.dedup();
    }

    fn max_speed(&self) -> Real {
        let p = &self.particles;
        (0..p.len())
            .map(|i| p.velocity(i).norm_squared())
            .fold(0.0, Real::max)
            .sqrt()
    }

    fn collision_time_estimate(&self) -> Real {
        let p = &self.particles;
        let prm = &self.params;
        let nm = self.materials.len();
        let v = prm.impact_velocity_ref_m_s.max(2.0 * self.v_max_last);
        let tc_pair = |m_star: Real, r_star: Real, pp: &PairProperties| -> Real {
            match prm.contact_model {
                ContactModel::LinearSpringDashpot => {
                    let k = pp.normal_stiffness.unwrap_or_else(|| {
                        linear_stiffness_from_modulus(
                            pp.e_star,
                            r_star,
                            m_star,
                            prm.impact_velocity_ref_m_s,
                        )
                    });
                    linear_collision_time(k, m_star, pp.linear_damping_ratio)
                }
                ContactModel::Hertz => hertz_collision_time(m_star, r_star, pp.e_star, v),
            }
        };
        let mut t = Real::INFINITY;
        for (ai, &a) in self.reps.iter().enumerate() {
            if a >= p.len() {
                continue;
            }
            let (ma, ra, mata) = (p.mass(a), 0.5 * p.diameter[a], p.material[a] as usize);
            for &b in &self.reps[ai..] {
                if b >= p.len() {
                    continue;
                }
                let (mb, rb, matb) = (p.mass(b), 0.5 * p.diameter[b], p.material[b] as usize);
                // b == a stands for two like particles.
                let pp = &self.table[mata * nm + matb];
                t = t.min(tc_pair(ma * mb / (ma + mb), ra * rb / (ra + rb), pp));
            }
            for &wm in &self.wall_materials {
                t = t.min(tc_pair(ma, ra, &self.table[mata * nm + wm as usize]));
            }
        }
        t
    }

    fn check_initial_overlaps(&self) -> Result<(), DemError> {
        let p = &self.particles;
        let tol = self.params.initial_overlap_tolerance;
        for k in 0..self.list.len() {
            let (i, j) = (self.list.pi[k] as usize, self.list.pj[k] as usize);
            let dist = (p.position(j) - p.position(i)).norm();
            let overlap = 0.5 * (p.diameter[i] + p.diameter[j]) - dist;
            let dmin = p.diameter[i].min(p.diameter[j]);
            if overlap > tol * dmin {
                return Err(DemError::OverlappingParticles {
                    id_a: p.id[i],
                    id_b: p.id[j],
                    overlap_m: overlap,
                    ratio: overlap / dmin,
                    allowed_ratio: tol,
                });
            }
        }
        for i in 0..p.len() {
            let c = p.position(i);
            let r = 0.5 * p.diameter[i];
            for (w, (def, g)) in self.walls.iter().zip(&self.geoms).enumerate() {
                let dist = match &def.wall {
                    Wall::Mesh(m) => m.distance(c),
                    _ => {
                        let s = g.min_signed_distance(c);
                        if s < 0.0 {
                            return Err(DemError::ParticleOutsideWall {
                                id: p.id[i],
                                wall: w,
                                signed_distance_m: s,
                            });
                        }
                        s
                    }
                };
                let overlap = r - dist;
                if overlap > tol * p.diameter[i] {
                    return Err(DemError::ParticleWallOverlap {
                        id: p.id[i],
                        wall: w,
                        overlap_m: overlap,
                        allowed_m: tol * p.diameter[i],
                    });
                }
            }
        }
        Ok(())
    }

    /// Re-validates after `particles_mut` and transfers history by id.
    fn revalidate(&mut self) -> Result<(), DemError> {
        self.particles.validate(self.materials.len())?;
        self.particles.bump_next_id();
        self.dirty = false;
        let ids = self.particles.id.as_slice();
        let map: Vec<u32> = if ids == self.ids_snapshot.as_slice() {
            (0..ids.len() as u32).collect()
        } else {
            let old: std::collections::HashMap<u64, u32> = self
                .ids_snapshot
                .iter()
                .enumerate()
                .map(|(k, &id)| (id, k as u32))
                .collect();
            ids.iter()
                .map(|id| old.get(id).copied().unwrap_or(NO_INDEX))
                .collect()
        };
        self.topology_changed(map);
        self.check_initial_overlaps_soft()
    }

    /// After `particles_mut`, only positions on the wrong side of a wall are
    /// rejected (overlaps created by the user are resolved by the contacts).
    fn check_initial_overlaps_soft(&self) -> Result<(), DemError> {
        let p = &self.particles;
        for i in 0..p.len() {
            let c = p.position(i);
            for (w, (def, g)) in self.walls.iter().zip(&self.geoms).enumerate() {
                if !def.wall.is_mesh() {
                    let s = g.min_signed_distance(c);
                    if s < 0.0 {
                        return Err(DemError::ParticleOutsideWall {
                            id: p.id[i],
                            wall: w,
                            signed_distance_m: s,
                        });
                    }
                }
            }
        }
        Ok(())
    }

    /// Particles were removed, inserted or reordered: `map[new] = old` (or NO_INDEX).
    fn topology_changed(&mut self, map: Vec<u32>) {
        let composed = match self.pending_map.take() {
            None => map.clone(),
            Some(prev) => map
                .iter()
                .map(|&o| {
                    if o == NO_INDEX {
                        NO_INDEX
                    } else {
                        prev[o as usize]
                    }
                })
                .collect(),
        };
        // Wall history: regroup by the new indices.
        let n = self.particles.len();
        let old = std::mem::take(&mut self.wall_hist);
        let mut fresh: Vec<WallChunk> = vec![WallChunk::default(); n_chunks(n, PARTICLE_CHUNK)];
        for (c, ch) in fresh.iter_mut().enumerate() {
            ch.start.push(0);
            for k in chunk_range(c, PARTICLE_CHUNK, n) {
                // Wall history is indexed by the previous topology: one-step map.
                let o = map[k];
                if o != NO_INDEX {
                    let (oc, ol) = (o as usize / PARTICLE_CHUNK, o as usize % PARTICLE_CHUNK);
                    if let Some(och) = old.get(oc) {
                        if ol + 1 < och.start.len() {
                            let r = och.start[ol] as usize..och.start[ol + 1] as usize;
                            ch.entries.extend_from_slice(&och.entries[r]);
                        }
                    }
                }
                ch.start.push(ch.entries.len() as u32);
            }
        }
        self.wall_hist = fresh;
        self.remap_drag_impulse(&map);
        self.pending_map = Some(composed);
        self.list_valid = false;
        self.forces_valid = false;
        self.state_valid = false;
        self.resize_buffers();
        self.compute_reps();
    }

    /// Carries the drag impulses over a change of particle order:
    /// `map[new] = old` (or `NO_INDEX`, zero impulse).
    fn remap_drag_impulse(&mut self, map: &[u32]) {
        let n = map.len();
        if !self.drag_imp_nonzero {
            for c in &mut self.drag_imp {
                c.resize(n, 0.0);
            }
            return;
        }
        for c in &mut self.drag_imp {
            let v: Vec<Real> = map
                .iter()
                .map(|&o| c.get(o as usize).copied().unwrap_or(0.0))
                .collect();
            *c = v;
        }
    }

    /// Prepares the drag impulse accumulators for an advance of `n` particles.
    fn reset_drag_impulse(&mut self) {
        let n = self.particles.len();
        if self.drag_on || self.drag_imp_nonzero {
            for c in &mut self.drag_imp {
                c.clear();
            }
        }
        for c in &mut self.drag_imp {
            c.resize(n, 0.0);
        }
        self.drag_imp_nonzero = self.drag_on;
    }

    fn rebuild(&mut self, map: Option<&[u32]>) {
        let t0 = Instant::now();
        // The build reads the position columns: bring them up to date.
        {
            let st = &self.st;
            for (k, col) in [
                &mut self.particles.x,
                &mut self.particles.y,
                &mut self.particles.z,
            ]
            .into_iter()
            .enumerate()
            {
                for (c, s) in col.as_mut_slice().iter_mut().zip(st) {
                    *c = s.p[k];
                }
            }
        }
        let p = &self.particles;
        let d_max = p
            .diameter
            .as_slice()
            .iter()
            .fold(0.0, |a: Real, &b| a.max(b));
        let inp = BuildInput {
            x: p.x.as_slice(),
            y: p.y.as_slice(),
            z: p.z.as_slice(),
            diameter: p.diameter.as_slice(),
            walls: &self.walls,
            geoms: &self.geoms,
            skin: self.params.skin_ratio * d_max,
        };
        self.list.build(&inp, map);
        self.list_valid = true;
        self.timings.neighbor_s += t0.elapsed().as_secs_f64();
    }

    fn kernel_cfg(&self, dt: Real, dt_hist: Real) -> KernelCfg {
        KernelCfg {
            dt,
            dt_hist,
            kt_ratio: self.params.tangential_stiffness_ratio,
            tangential_damping: self.params.tangential_damping,
            rolling_damping_ratio: self.params.rolling_damping_ratio,
            twisting: self.params.twisting_friction,
            v_ref: self.params.impact_velocity_ref_m_s,
            wet: self.params.wet_restitution,
        }
    }

    /// Contact forces at the current state into `fc`/`tc`, for kicks of a
    /// sub-step `dt`; `increments` false evaluates them again at a state whose
    /// history increments were already made (start of an advance). Returns
    /// (pair contacts, wall contacts, new contacts, max overlap ratio).
    fn compute_forces(
        &mut self,
        dt: Real,
        window: Real,
        increments: bool,
    ) -> (usize, usize, usize, Real) {
        let dt_hist = if increments { dt } else { 0.0 };
        match self.params.contact_model {
            ContactModel::LinearSpringDashpot => {
                self.compute_forces_impl::<false>(dt, dt_hist, window)
            }
            _ => self.compute_forces_impl::<true>(dt, dt_hist, window),
        }
    }

    /// [`DemSystem::compute_forces`] for one contact model (`HERTZ`), so the
    /// kernel is compiled without the other model's branches.
    fn compute_forces_impl<const HERTZ: bool>(
        &mut self,
        dt: Real,
        dt_hist: Real,
        window: Real,
    ) -> (usize, usize, usize, Real) {
        let ctx = ForceCtx {
            cfg: self.kernel_cfg(dt, dt_hist),
            table: &self.table,
            nmat: self.materials.len(),
            window,
        };
        let pst = &self.st;
        let mat = self.particles.material.as_slice();
        let n = self.particles.len();
        let t0 = Instant::now();
        let list = &mut self.list;
        // Pair forces, owned by blocks of particles (see `pair_block`): block b
        // computes the rows of its particles, adds both sides of pairs inside
        // the block directly and the first side of pairs leaving the block; the
        // second side of those goes to `out` and is gathered below. The blocks
        // depend on N only, so the sums are the same for any thread count.
        let blk = pair_block(n);
        let nb = n_chunks(n, blk);
        let (pair_contacts, new_contacts, max_ratio) = {
            let fct = SharedMut::new(&mut self.fct);
            let hist = SharedMut::new(&mut list.hist);
            let out = SharedMut::new(&mut list.out);
            let active = SharedMut::new(&mut list.active);
            let (pi, pj, rs) = (&list.pi, &list.pj, &list.row_start);
            (0..nb)
                .into_par_iter()
                .map(|bk| {
                    let parts = chunk_range(bk, blk, n);
                    let (i_end, prange) =
                        (parts.end, rs[parts.start] as usize..rs[parts.end] as usize);
                    // SAFETY: block bk owns its particles' accumulators and its rows' pairs.
                    let (fb, hb) =
                        unsafe { (fct.slice_mut(parts.clone()), hist.slice_mut(prange.clone())) };
                    fb.fill([0.0; 6]);
                    let (mut k, mut nc, mut mr) = (0usize, 0usize, 0.0 as Real);
                    let mut near = [0u32; SCREEN_BLOCK];
                    let mut p0 = prange.start;
                    while p0 < prange.end {
                        let p1 = (p0 + SCREEN_BLOCK).min(prange.end);
                        for p in p0..p1 {
                            unsafe { active.write(p, 0) };
                        }
                        let cnt = screen_block(
                            p0,
                            pi,
                            pj,
                            pst,
                            window,
                            &mut hb[p0 - prange.start..p1 - prange.start],
                            &mut near,
                        );
                        for &p in &near[..cnt] {
                            let p = p as usize;
                            let (i, j) = (pi[p] as usize, pj[p] as usize);
                            let h = &mut hb[p - prange.start];
                            if let Some(e) = eval_pair::<HERTZ>(i, j, pst, mat, &ctx, h) {
                                let fi = &mut fb[i - parts.start];
                                fi[0] += e.f.x;
                                fi[1] += e.f.y;
                                fi[2] += e.f.z;
                                fi[3] += e.ti.x;
                                fi[4] += e.ti.y;
                                fi[5] += e.ti.z;
                                // Second body: inside the block directly, otherwise
                                // via `out`, gathered by its own block below.
                                if j < i_end {
                                    let fj = &mut fb[j - parts.start];
                                    fj[0] -= e.f.x;
                                    fj[1] -= e.f.y;
                                    fj[2] -= e.f.z;
                                    fj[3] += e.tj.x;
                                    fj[4] += e.tj.y;
                                    fj[5] += e.tj.z;
                                } else {
                                    unsafe {
                                        out.write(p, PairOut { f: -e.f, t: e.tj });
                                        active.write(p, 1);
                                    }
                                }
                                k += e.touching as usize;
                                nc += e.new_contact as usize;
                                if e.delta > mr * e.d_min {
                                    mr = e.delta / e.d_min;
                                }
                            }
                        }
                        p0 = p1;
                    }
                    (k, nc, mr)
                })
                .reduce(|| (0, 0, 0.0), |x, y| (x.0 + y.0, x.1 + y.1, x.2.max(y.2)))
        };
        let t1 = Instant::now();
        self.timings.pair_forces_s += (t1 - t0).as_secs_f64();

        // Per particle: gather pair forces (parallel path), add wall contacts.
        let list = &self.list;
        let fct = SharedMut::new(&mut self.fct);
        let walls = &self.walls;
        let geoms = &self.geoms;
        let old = &self.wall_hist;
        let wet = self.params.wet_restitution;
        let ctxr = &ctx;
        self.wall_next.resize_with(old.len(), WallChunk::default);
        self.wall_next
            .par_iter_mut()
            .zip(self.stats.par_iter_mut())
            .zip(self.mesh_hits.par_iter_mut())
            .enumerate()
            .for_each(|(c, ((next, st), hits))| {
                next.start.clear();
                next.entries.clear();
                next.start.push(0);
                st.wall_forces.iter_mut().for_each(|f| *f = Vec3::zeros());
                st.wall_contacts = 0;
                st.new_contacts = 0;
                st.max_ratio = 0.0;
                let och = &old[c];
                let range = chunk_range(c, PARTICLE_CHUNK, n);
                // First particle of k's pair block, advanced without a division per particle.
                let mut first = (range.start / blk) * blk;
                for (local, k) in range.enumerate() {
                    while k >= first + blk {
                        first += blk;
                    }
                    // SAFETY: particle k belongs to chunk c only.
                    // Own block's pair sums, then the pairs from earlier blocks
                    // (in pair order), then the walls.
                    let a = unsafe { fct.read(k) };
                    let (mut f, mut t) = (Vec3::new(a[0], a[1], a[2]), Vec3::new(a[3], a[4], a[5]));
                    let tl = &list.t_list[list.t_start[k] as usize..list.t_start[k + 1] as usize];
                    for &p in tl {
                        let p = p as usize;
                        // Pairs from earlier blocks come first in the list.
                        if (list.pi[p] as usize) >= first {
                            break;
                        }
                        if list.active[p] != 0 {
                            let o = &list.out[p];
                            f += o.f;
                            t += o.t;
                        }
                    }
                    let cands = &list.wc[list.wc_start[k] as usize..list.wc_start[k + 1] as usize];
                    if !cands.is_empty() {
                        let olds =
                            &och.entries[och.start[local] as usize..och.start[local + 1] as usize];
                        let b = WallBody::new(&pst[k], mat[k], wet.as_ref());
                        let reach = b.r + ctxr.window;
                        let mut used: u64 = 0;
                        let mut q = 0usize;
                        while q < cands.len() {
                            let w = cands[q].0 as usize;
                            let def = &walls[w];
                            let pp = &ctxr.table[b.mat * ctxr.nmat + def.material as usize];
                            let mut apply = |out: &ContactOutput, nrm: Vec3, dist: Real| {
                                let lever = dist.max(0.0);
                                if b.r - dist > 0.0 {
                                    st.wall_contacts += 1;
                                    st.max_ratio = st.max_ratio.max((b.r - dist) / b.d);
                                }
                                st.new_contacts += out.new_contact as usize;
                                f += out.f;
                                t += lever * nrm.cross(&out.f_t) + out.m_roll;
                                st.wall_forces[w] -= out.f;
                            };
                            match &def.wall {
                                Wall::Mesh(mesh) => {
                                    hits.clear();
                                    while q < cands.len() && cands[q].0 as usize == w {
                                        let tri = cands[q].1;
                                        if let Some((dv, dist)) =
                                            mesh.hit_candidate(tri, b.pos, reach)
                                        {
                                            let nrm = if dist > 0.0 {
                                                dv / dist
                                            } else {
                                                -mesh.face_normal(tri)
                                            };
                                            hits.push(MeshHit { tri, n: nrm, dist });
                                        }
                                        q += 1;
                                    }
                                    if hits.is_empty() {
                                        continue;
                                    }
                                    hits.sort_unstable_by(|a, c| {
                                        a.dist.total_cmp(&c.dist).then(a.tri.cmp(&c.tri))
                                    });
                                    let cosm = mesh.cos_merge();
                                    let mut acc_n: [Vec3; 16] = [Vec3::zeros(); 16];
                                    let mut na = 0usize;
                                    for hit in hits.iter() {
                                        if acc_n[..na].iter().any(|a| a.dot(&hit.n) >= cosm) {
                                            continue;
                                        }
                                        if na < acc_n.len() {
                                            acc_n[na] = hit.n;
                                            na += 1;
                                        }
                                        // History of the unused old contact of this mesh with the closest normal.
                                        let mut best: Option<(usize, Real)> = None;
                                        for (oi, o) in olds.iter().enumerate() {
                                            let free = oi >= 64 || used & (1u64 << oi) == 0;
                                            if free && o.wall as usize == w && o.key == MESH_KEY {
                                                let cs = o.n.dot(&hit.n);
                                                if cs >= cosm && best.is_none_or(|bb| cs > bb.1) {
                                                    best = Some((oi, cs));
                                                }
                                            }
                                        }
                                        let mut h = match best {
                                            Some((oi, _)) => {
                                                if oi < 64 {
                                                    used |= 1u64 << oi;
                                                }
                                                olds[oi].hist
                                            }
                                            None => ContactHist::INACTIVE,
                                        };
                                        if let Some(out) = b.contact::<HERTZ>(
                                            hit.n, hit.dist, pp, &ctxr.cfg, &mut h,
                                        ) {
                                            apply(&out, hit.n, hit.dist);
                                            next.entries.push(WallContact {
                                                wall: w as u32,
                                                key: MESH_KEY,
                                                n: hit.n,
                                                hist: h,
                                            });
                                        }
                                    }
                                }
                                _ => {
                                    debug_assert_eq!(cands[q].1, WHOLE_WALL);
                                    geoms[w].hits(b.pos, reach, |hit| {
                                        let mut h = olds
                                            .iter()
                                            .find(|o| o.wall as usize == w && o.key == hit.key)
                                            .map(|o| o.hist)
                                            .unwrap_or(ContactHist::INACTIVE);
                                        if let Some(out) = b.contact::<HERTZ>(
                                            hit.n, hit.dist, pp, &ctxr.cfg, &mut h,
                                        ) {
                                            apply(&out, hit.n, hit.dist);
                                            next.entries.push(WallContact {
                                                wall: w as u32,
                                                key: hit.key,
                                                n: hit.n,
                                                hist: h,
                                            });
                                        }
                                    });
                                    q += 1;
                                }
                            }
                        }
                    }
                    next.start.push(next.entries.len() as u32);
                    // SAFETY: particle k belongs to chunk c only.
                    unsafe { fct.write(k, [f.x, f.y, f.z, t.x, t.y, t.z]) };
                }
            });
        std::mem::swap(&mut self.wall_hist, &mut self.wall_next);
        self.timings.wall_gather_s += t1.elapsed().as_secs_f64();
        let (mut wc, mut nc2, mut mr2) = (0usize, 0usize, 0.0 as Real);
        for s in &self.stats {
            wc += s.wall_contacts;
            nc2 += s.new_contacts;
            mr2 = mr2.max(s.max_ratio);
        }
        (pair_contacts, wc, new_contacts + nc2, max_ratio.max(mr2))
    }

    fn wall_force_sum(&self) -> Vec<Vec3> {
        let mut out = vec![Vec3::zeros(); self.walls.len()];
        for s in &self.stats {
            for (o, f) in out.iter_mut().zip(&s.wall_forces) {
                *o += f;
            }
        }
        out
    }

    /// Refreshes the packed kernel state from the particle columns.
    fn pack_state(&mut self) {
        let p = &self.particles;
        let n = p.len();
        self.st.resize(n, PState::default());
        let st = SharedMut::new(&mut self.st);
        (0..n_chunks(n, PARTICLE_CHUNK))
            .into_par_iter()
            .for_each(|c| {
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let d = p.diameter[i];
                    let m = p.density[i] * (std::f64::consts::PI / 6.0) * d * d * d;
                    let s = PState {
                        p: p.position(i),
                        r: 0.5 * d,
                        v: p.velocity(i),
                        me: m + p.added_mass[i],
                        w: p.angular_velocity(i),
                        m,
                    };
                    // SAFETY: particle i belongs to chunk c only.
                    unsafe { st.write(i, s) };
                }
            });
    }

    /// Per-advance kick coefficients from the coupling slots (constant over
    /// the sub-steps), refreshing masses in the packed state, and the drag
    /// data for the impulse accumulation when some `drag_coeff > 0`. Returns
    /// the first particle with an invalid coupling slot.
    fn prepare_kicks(&mut self, dt: Real) -> Option<usize> {
        let n = self.particles.len();
        let g = self.params.gravity;
        let rot = self.params.rotation;
        let h = 0.5 * dt;
        self.drag_on = self
            .particles
            .drag_coeff
            .as_slice()
            .iter()
            .any(|&b| b > 0.0);
        self.reset_drag_impulse();
        let drag_on = self.drag_on;
        if drag_on {
            self.drag.resize(n, DragCoef::default());
        }
        let p = &self.particles;
        self.kick.resize(n, KickCoef::default());
        let kick = SharedMut::new(&mut self.kick);
        let drag = SharedMut::new(&mut self.drag);
        let st = SharedMut::new(&mut self.st);
        (0..n_chunks(n, PARTICLE_CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut bad = None;
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let d = p.diameter[i];
                    let m = p.density[i] * (std::f64::consts::PI / 6.0) * d * d * d;
                    let am = p.added_mass[i];
                    let beta = p.drag_coeff[i];
                    let me = m + am;
                    let ud = Vec3::new(p.drag_u[i], p.drag_v[i], p.drag_w[i]);
                    let f = m * g + Vec3::new(p.force_x[i], p.force_y[i], p.force_z[i]) + beta * ud;
                    let t = Vec3::new(p.torque_x[i], p.torque_y[i], p.torque_z[i]);
                    let inv = 1.0 / (me + h * beta);
                    let ok = (f.x + f.y + f.z + t.x + t.y + t.z).is_finite()
                        && beta >= 0.0
                        && beta.is_finite()
                        && am >= 0.0
                        && am.is_finite();
                    if !ok && bad.is_none() {
                        bad = Some(i);
                    }
                    let c_rot = if rot { h / (0.1 * m * d * d) } else { 0.0 };
                    // SAFETY: particle i belongs to chunk c only.
                    unsafe {
                        kick.write(
                            i,
                            KickCoef {
                                f,
                                t,
                                a: me * inv,
                                b: h * inv,
                                c: c_rot,
                            },
                        );
                        if drag_on {
                            drag.write(i, DragCoef { ud, hb: h * beta });
                        }
                        let s = st.get_mut(i);
                        s.m = m;
                        s.me = me;
                    }
                }
                bad
            })
            .reduce(
                || None,
                |a, b| match (a, b) {
                    (Some(x), Some(y)) => Some(x.min(y)),
                    (x, y) => x.or(y),
                },
            )
    }

    /// Kick(s) and drift on the packed state. Returns (max squared
    /// displacement since the last build, max squared speed, first particle
    /// with a non-finite state).
    fn kick_drift(&mut self, dt: Real, double_kick: bool) -> (Real, Real, Option<usize>) {
        if self.drag_on {
            self.kick_drift_impl::<true>(dt, double_kick)
        } else {
            self.kick_drift_impl::<false>(dt, double_kick)
        }
    }

    /// [`DemSystem::kick_drift`]; `DRAG` accumulates the implicit-drag impulse
    /// `h beta (u_drag - u')` of every kick.
    fn kick_drift_impl<const DRAG: bool>(
        &mut self,
        dt: Real,
        double_kick: bool,
    ) -> (Real, Real, Option<usize>) {
        let n = self.particles.len();
        let fct = &self.fct;
        let kick = &self.kick;
        let drag = &self.drag;
        let x0 = &self.list.x0;
        let st = SharedMut::new(&mut self.st);
        let [jx, jy, jz] = &mut self.drag_imp;
        let (jx, jy, jz) = (SharedMut::new(jx), SharedMut::new(jy), SharedMut::new(jz));
        (0..n_chunks(n, PARTICLE_CHUNK))
            .into_par_iter()
            .map(|c| {
                let (mut dmax, mut vmax, mut bad) = (0.0 as Real, 0.0 as Real, None);
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let k = &kick[i];
                    let fc = &fct[i];
                    let f = Vec3::new(fc[0], fc[1], fc[2]) + k.f;
                    let t = Vec3::new(fc[3], fc[4], fc[5]) + k.t;
                    // SAFETY: particle i belongs to chunk c only.
                    let s = unsafe { st.get_mut(i) };
                    let mut u = k.a * s.v + k.b * f;
                    let mut w = s.w + k.c * t;
                    let mut imp = Vec3::zeros();
                    if DRAG {
                        imp = drag[i].hb * (drag[i].ud - u);
                    }
                    if double_kick {
                        u = k.a * u + k.b * f;
                        w += k.c * t;
                        if DRAG {
                            imp += drag[i].hb * (drag[i].ud - u);
                        }
                    }
                    if DRAG {
                        // SAFETY: particle i belongs to chunk c only.
                        unsafe {
                            *jx.get_mut(i) += imp.x;
                            *jy.get_mut(i) += imp.y;
                            *jz.get_mut(i) += imp.z;
                        }
                    }
                    let x = s.p + dt * u;
                    s.v = u;
                    s.w = w;
                    s.p = x;
                    let e =
                        Vec3::new(x.x - x0[0][i], x.y - x0[1][i], x.z - x0[2][i]).norm_squared();
                    if e > dmax {
                        dmax = e;
                    }
                    let s2 = u.norm_squared();
                    if s2 > vmax {
                        vmax = s2;
                    }
                    if !(x.x + x.y + x.z + s2 + w.x + w.y + w.z).is_finite() && bad.is_none() {
                        bad = Some(i);
                    }
                }
                (dmax, vmax, bad)
            })
            .reduce(
                || (0.0, 0.0, None),
                |a, b| {
                    let bad = match (a.2, b.2) {
                        (Some(x), Some(y)) => Some(x.min(y)),
                        (x, y) => x.or(y),
                    };
                    (a.0.max(b.0), a.1.max(b.1), bad)
                },
            )
    }

    /// The last half kick of an advance, writing the state back to the
    /// columns. Returns (kinetic energy, max squared speed, first particle
    /// with a non-finite state).
    fn final_kick(&mut self) -> (Real, Real, Option<usize>) {
        if self.drag_on {
            self.final_kick_impl::<true>()
        } else {
            self.final_kick_impl::<false>()
        }
    }

    fn final_kick_impl<const DRAG: bool>(&mut self) -> (Real, Real, Option<usize>) {
        let n = self.particles.len();
        let fct = &self.fct;
        let kick = &self.kick;
        let drag = &self.drag;
        let st = SharedMut::new(&mut self.st);
        let [jx, jy, jz] = &mut self.drag_imp;
        let (jx, jy, jz) = (SharedMut::new(jx), SharedMut::new(jy), SharedMut::new(jz));
        let mv = kin_cols(&mut self.particles);
        let parts: Vec<(Real, Real, Option<usize>)> = (0..n_chunks(n, PARTICLE_CHUNK))
            .into_par_iter()
            .map(|c| {
                let (mut ke, mut vmax, mut bad) = (0.0 as Real, 0.0 as Real, None);
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let k = &kick[i];
                    let fc = &fct[i];
                    // SAFETY: particle i belongs to chunk c only.
                    unsafe {
                        let s = st.get_mut(i);
                        let u = k.a * s.v + k.b * (Vec3::new(fc[0], fc[1], fc[2]) + k.f);
                        let w = s.w + k.c * (Vec3::new(fc[3], fc[4], fc[5]) + k.t);
                        if DRAG {
                            let imp = drag[i].hb * (drag[i].ud - u);
                            *jx.get_mut(i) += imp.x;
                            *jy.get_mut(i) += imp.y;
                            *jz.get_mut(i) += imp.z;
                        }
                        s.v = u;
                        s.w = w;
                        mv.x.write(i, s.p.x);
                        mv.y.write(i, s.p.y);
                        mv.z.write(i, s.p.z);
                        mv.u.write(i, u.x);
                        mv.v.write(i, u.y);
                        mv.w.write(i, u.z);
                        mv.ox.write(i, w.x);
                        mv.oy.write(i, w.y);
                        mv.oz.write(i, w.z);
                        let s2 = u.norm_squared();
                        ke += 0.5 * s.m * s2 + 0.2 * s.m * s.r * s.r * w.norm_squared();
                        if s2 > vmax {
                            vmax = s2;
                        }
                        if bad.is_none() && !(s2 + w.x + w.y + w.z).is_finite() {
                            bad = Some(i);
                        }
                    }
                }
                (ke, vmax, bad)
            })
            .collect();
        let mut out = (0.0, 0.0, None);
        for (ke, v, b) in parts {
            out.0 += ke;
            out.1 = Real::max(out.1, v);
            if out.2.is_none() {
                out.2 = b;
            }
        }
        self.state_valid = true;
        out
    }

    /// Copies the packed state to the columns (positions, velocities, spins).
    fn write_back(&mut self) {
        let st = &self.st;
        let mv = kin_cols(&mut self.particles);
        for (i, s) in st.iter().enumerate() {
            // SAFETY: sequential, i < n.
            unsafe {
                mv.x.write(i, s.p.x);
                mv.y.write(i, s.p.y);
                mv.z.write(i, s.p.z);
                mv.u.write(i, s.v.x);
                mv.v.write(i, s.v.y);
                mv.w.write(i, s.v.z);
                mv.ox.write(i, s.w.x);
                mv.oy.write(i, s.w.y);
                mv.oz.write(i, s.w.z);
            }
        }
    }

    fn non_finite_error(&self, i: usize, time: Real) -> DemError {
        let p = &self.particles;
        // Coupling inputs first: they are the usual root cause.
        let inputs: [(&'static str, Real); 9] = [
            ("force_x", p.force_x[i]),
            ("force_y", p.force_y[i]),
            ("force_z", p.force_z[i]),
            ("torque_x", p.torque_x[i]),
            ("torque_y", p.torque_y[i]),
            ("torque_z", p.torque_z[i]),
            ("drag_u", p.drag_u[i]),
            ("drag_v", p.drag_v[i]),
            ("drag_w", p.drag_w[i]),
        ];
        if let Some(&(field, value)) = inputs.iter().find(|(_, v)| !v.is_finite()) {
            return DemError::InvalidParticle {
                index: i,
                id: p.id[i],
                field,
                value,
                allowed: "finite",
            };
        }
        let fields: [(&'static str, Real); 9] = [
            ("u", p.u[i]),
            ("v", p.v[i]),
            ("w", p.w[i]),
            ("omega_x", p.omega_x[i]),
            ("omega_y", p.omega_y[i]),
            ("omega_z", p.omega_z[i]),
            ("x", p.x[i]),
            ("y", p.y[i]),
            ("z", p.z[i]),
        ];
        if p.drag_coeff[i] < 0.0 || !p.drag_coeff[i].is_finite() {
            return DemError::InvalidParticle {
                index: i,
                id: p.id[i],
                field: "drag_coeff",
                value: p.drag_coeff[i],
                allowed: "finite and >= 0 kg/s",
            };
        }
        if p.added_mass[i] < 0.0 || !p.added_mass[i].is_finite() {
            return DemError::InvalidParticle {
                index: i,
                id: p.id[i],
                field: "added_mass",
                value: p.added_mass[i],
                allowed: "finite and >= 0 kg",
            };
        }
        let (field, value) = fields
            .iter()
            .copied()
            .find(|(_, v)| !v.is_finite())
            .unwrap_or(("|u|", p.velocity(i).norm()));
        DemError::NonFiniteState {
            index: i,
            id: p.id[i],
            field,
            value,
            time,
        }
    }
}

/// Mutable columns for the integration loops.
struct MutCols<'a> {
    x: SharedMut<'a, Real>,
    y: SharedMut<'a, Real>,
    z: SharedMut<'a, Real>,
    u: SharedMut<'a, Real>,
    v: SharedMut<'a, Real>,
    w: SharedMut<'a, Real>,
    ox: SharedMut<'a, Real>,
    oy: SharedMut<'a, Real>,
    oz: SharedMut<'a, Real>,
}

/// Mutable kinematic columns for the integration loops.
fn kin_cols(p: &mut Particles) -> MutCols<'_> {
    let Particles {
        x,
        y,
        z,
        u,
        v,
        w,
        omega_x,
        omega_y,
        omega_z,
        ..
    } = p;
    MutCols {
        x: SharedMut::new(x.as_mut_slice()),
        y: SharedMut::new(y.as_mut_slice()),
        z: SharedMut::new(z.as_mut_slice()),
        u: SharedMut::new(u.as_mut_slice()),
        v: SharedMut::new(v.as_mut_slice()),
        w: SharedMut::new(w.as_mut_slice()),
        ox: SharedMut::new(omega_x.as_mut_slice()),
        oy: SharedMut::new(omega_y.as_mut_slice()),
        oz: SharedMut::new(omega_z.as_mut_slice()),
    }
}
