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
//!
//! # Modules
//! This file holds the system and its public API; each concern is a child:
//! `params` (the parameters and their validation), `report` (step reports,
//! phase timers), `step` (an advance: sub-cycling, collision time),
//! `kernels` (the packed pair and wall kernels), `forces` (one force
//! evaluation in owner blocks), `integrate` (kicks and drifts with implicit
//! drag, write-back), `topology` (initial checks, what insertion, removal and
//! sorting change), `diagnose` (blaming a non-finite state) and `checkpoint`
//! (the dynamic state as bytes).

use crate::contact::{
    apart_over_window, contact, hertz_collision_time, linear_collision_time, ContactHist,
    ContactInput, ContactModel, ContactOutput, KernelCfg, WetRestitution,
};
use crate::error::{ensure, non_negative, positive, DemError};
use crate::insert::{Inserter, InserterState, Remover};
use crate::material::{
    linear_stiffness_from_modulus, pair_table, Material, PairOverride, PairProperties,
};
use crate::neighbor::{BuildInput, PairList, PairOut, NO_INDEX, WHOLE_WALL};
use crate::par::{chunk_range, n_chunks, SharedMut, PARTICLE_CHUNK};
use crate::particles::Particles;
use crate::walls::{Geom, Wall, WallDef};
use ifprs_core::{Column, Real, Vec3};
use rayon::prelude::*;
use std::time::Instant;

mod checkpoint;
mod diagnose;
mod forces;
mod integrate;
mod kernels;
mod lanes;
mod params;
mod report;
mod step;
mod topology;

pub(crate) use kernels::WallContact;
use kernels::*;
use lanes::*;
pub use params::DemParams;
pub use report::{PhaseTimes, StepReport};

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
    /// The pair pass's lane batches, one per owner block (scratch, ~24 KiB each).
    lanes: Vec<Lanes>,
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
        let table = pair_table(&materials, &params.pair_overrides)?;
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
            lanes: Vec::new(),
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
}
