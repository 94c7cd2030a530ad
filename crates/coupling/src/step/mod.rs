//! The coupled CFD-DEM time step ([`CoupledSystem::step`]).
//!
//! One outer step of length `dt` (the fluid step) does, in order:
//!
//! 1. **spread** (particle -> grid, [`crate::transfer::spread`]): particle
//!    volumes give alpha_p and alpha_c = 1 - alpha_p at t^{n+1} (eq. 4.6);
//!    the reactions of the interaction forces the particles received during
//!    the previous DEM advance (drag and added mass) give the force density
//!    on the fluid (eq. 4.9), and in semi-implicit mode the drag coefficient
//!    field K;
//! 2. **fluid step** (`ifprs-fvm`) with d(alpha_c)/dt from the change of
//!    alpha_c;
//! 3. **sample** (grid -> particle, [`crate::transfer::sample`]) the
//!    undisturbed velocity, fluid fraction, pressure gradient, viscous stress
//!    and material acceleration at every particle (eq. 4.10-4.12);
//! 4. **forces** ([`crate::forces::assemble`]) into the DEM's coupling slots,
//!    constant over the DEM sub-steps, drag implicit (Su/Sp split);
//! 5. **DEM advance** over `dt` in sub-steps resolving every collision;
//! 6. the **interaction force** of each particle over the step is recovered
//!    exactly from the DEM's accumulated drag impulse and the added-mass
//!    terms, and kept for step 1 of the next step.
//!
//! Because step 6 uses the impulse the particle actually received and step
//! 1 spreads it with weights that sum to one, the momentum the fluid gets is
//! exactly the momentum the particles gave, up to round-off (reported by
//! [`CoupledReport::momentum_imbalance`]).
//!
//! This file holds the system, its parameters and report and the step in
//! order; `spreading` holds step 1 and the packing guard, `sampling` steps
//! 3-4 with the lateral models' fields, `exchange` the book-keeping of
//! particles inserted or removed during a step, `checkpoint` the dynamic state.

use ifprs_core::{Real, Vec3};
use ifprs_dem::system::{DemSystem, StepReport};
use ifprs_fvm::{FluidSolver, FluidStepReport};

use crate::forces::{assemble, FluidProps, ForceModels, SampledFluid, StressForm};
use crate::geometry::CellGeometry;
use crate::kernel::KernelParams;
use crate::lateral::{LateralState, ParticleInput};
use crate::transfer::{
    check_particles, sample_cached, spread, spread_tracked, ParticleView, SampleCache, SlabRanges,
    NO_RANGE,
};
use crate::CouplingError;
use rayon::prelude::*;

mod checkpoint;
mod exchange;
mod sampling;
mod spreading;

use sampling::LateralScratch;
use spreading::Spread;

/// How the drag reaction enters the fluid momentum equation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FluidSideDrag {
    /// Explicit: the fluid receives exactly minus the impulse the particles got (exact balance).
    Explicit,
    /// Semi-implicit (DPMFoam-style): adds `K (u^n - u^{n+1})` with `K` the spread drag
    /// coefficient, which damps stiff coupling; balance exact in steady state.
    SemiImplicit,
    /// Explicit unless `max(K dt / (rho alpha)) > 1` in a step.
    Auto,
}

/// Threshold of gamma d_p / dx below which the kernel is too narrow and the
/// single-particle settling velocity error exceeds 2%. Measured by the
/// distance-factor study (`ifprs verify distance_factor`, docs/verification.md):
/// -2.43% at 0.5, -0.55% at 0.6, so the 2% crossing lies near 0.52; the
/// threshold is rounded up to 0.55. Pinned by the distance-factor case.
pub const GAMMA_RATIO_THRESHOLD: Real = 0.55;

/// Settings of the coupling.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct CouplingParams {
    /// Kernel and sampling.
    pub kernel: KernelParams,
    /// Force models.
    pub forces: ForceModels,
    /// Drag reaction on the fluid.
    pub fluid_side_drag: FluidSideDrag,
    /// Refuse settings known to be inaccurate instead of warning.
    pub strict: bool,
}

impl Default for CouplingParams {
    fn default() -> Self {
        CouplingParams {
            kernel: KernelParams::default(),
            forces: ForceModels::default(),
            fluid_side_drag: FluidSideDrag::Auto,
            strict: false,
        }
    }
}

/// Diagnostics of one coupled step.
#[derive(Clone, Debug, Default)]
pub struct CoupledReport {
    /// Outer step [s].
    pub dt: Real,
    /// Time after the step [s].
    pub time: Real,
    /// The DEM's report (sub-steps, contacts, ...).
    pub dem: StepReport,
    /// The fluid's report (Courant number, pressure solve, continuity residual).
    pub fluid: FluidStepReport,
    /// Momentum given to the fluid by the interaction forces this step [N s]
    /// (grid integral of the spread force density times dt).
    pub momentum_to_fluid: Vec3,
    /// Momentum the particles received from drag and added mass in the previous step [N s].
    pub momentum_from_particles: Vec3,
    /// |to_fluid + from_particles| / max(|from_particles|, tiny) [-].
    pub momentum_imbalance: Real,
    /// Particle volume on the grid (integral of alpha_p) [m^3].
    pub volume_on_grid: Real,
    /// Sum of particle volumes [m^3].
    pub volume_of_particles: Real,
    /// Largest alpha_p in a cell [-].
    pub max_alpha_p: Real,
    /// Cells where alpha_c was clamped to the fluid's alpha_min: always 0 in a step
    /// that completes, since the packing guard stops a step before any fluid cell
    /// would be clamped (kept in the report, and counted by the spreading pass).
    pub clamped_cells: usize,
    /// Whether the drag reaction was semi-implicit this step.
    pub semi_implicit: bool,
    /// Drag number of the step, max over cells of `K dt / (rho alpha_c)` [-]: the
    /// stiffness of the fluid-side drag reaction (`auto` goes semi-implicit above 1;
    /// docs/stability.md).
    pub drag_number: Real,
    /// Wall time of spreading, sampling and force assembly [s].
    pub time_coupling_s: Real,
}

/// Per-particle arrays of the coupling (indexed like the DEM particles).
#[derive(Clone, Debug, Default)]
struct PerParticle {
    u: [Vec<Real>; 3],
    alpha: Vec<Real>,
    grad_p: [Vec<Real>; 3],
    visc: [Vec<Real>; 3],
    dudt: [Vec<Real>; 3],
    /// Interaction force (drag + added mass) on each particle over the last DEM advance [N].
    f_int: [Vec<Real>; 3],
    /// Reaction quantities spread to the fluid: -f_int, drag coefficient, drag coefficient * u_p.
    neg_f: [Vec<Real>; 3],
    beta: Vec<Real>,
    volume: Vec<Real>,
}

impl PerParticle {
    fn resize(&mut self, n: usize) {
        for a in 0..3 {
            self.u[a].resize(n, 0.0);
            self.grad_p[a].resize(n, 0.0);
            self.visc[a].resize(n, 0.0);
            self.dudt[a].resize(n, 0.0);
            self.f_int[a].resize(n, 0.0);
            self.neg_f[a].resize(n, 0.0);
        }
        self.alpha.resize(n, 1.0);
        self.beta.resize(n, 0.0);
        self.volume.resize(n, 0.0);
    }
}

/// A DEM system coupled to a fluid solver.
pub struct CoupledSystem {
    /// The particles.
    pub dem: DemSystem,
    /// The fluid.
    pub fluid: FluidSolver,
    geom: CellGeometry,
    params: CouplingParams,
    props: FluidProps,
    pp: PerParticle,
    ids: Vec<u64>,
    cell: [Vec<Real>; 5],
    /// Per k-slab, the cells the last spread wrote (`transfer::spread_tracked`): the
    /// cell fields are zero outside them, and alpha_c, the force densities and K are
    /// at their no-particle values outside them. Every slab in full after construction
    /// and after a restore (the restored fields' extent is not known).
    touched: SlabRanges,
    /// Scratch of the spread's ranges and of the volume correction of inserted and removed particles.
    touched_now: SlabRanges,
    /// The sampling weights this step's spread kept for its sampling (same supports,
    /// same positions; emptied once sampled).
    samples: SampleCache,
    scratch: Vec<Real>,
    time: Real,
    steps: u64,
    last_momentum_from_particles: Vec3,
    /// Persistent state of the stochastic lateral models (checkpointed).
    lateral_state: LateralState,
    /// Scratch of the lateral models (rebuilt every step).
    lat: LateralScratch,
    /// Wall time since construction in the two coupling transfers [s]
    /// (diagnostics, not checkpointed): spreading volume and forces onto the
    /// grid, and sampling the fluid plus assembling the particle forces.
    phase_s: [Real; 2],
}

/// Names of the coupling phases timed by [`CoupledSystem::phase_times`].
pub const COUPLING_PHASES: [&str; 2] = ["spread", "sample + forces"];

impl CoupledSystem {
    /// Couples `dem` and `fluid`. Checks the kernel against the grid (and in
    /// strict mode refuses a kernel narrower than [`GAMMA_RATIO_THRESHOLD`]).
    pub fn new(
        dem: DemSystem,
        fluid: FluidSolver,
        params: CouplingParams,
    ) -> Result<CoupledSystem, CouplingError> {
        params.kernel.validate()?;
        params.forces.validate()?;
        let grid = fluid.grid();
        let n = grid.n();
        let faces = [
            grid.faces(0).to_vec(),
            grid.faces(1).to_vec(),
            grid.faces(2).to_vec(),
        ];
        let periodic = fluid.params().boundaries.periodic_axes();
        let two_d = n[1] == 1;
        let geom = CellGeometry::new(
            faces,
            fluid.geometry().cell_fluid_fraction().to_vec(),
            periodic,
            two_d,
        )?;
        let props = FluidProps {
            density: fluid.params().density,
            kinematic_viscosity: fluid.params().kinematic_viscosity,
        };
        let mut s = CoupledSystem {
            dem,
            fluid,
            geom,
            params,
            props,
            pp: PerParticle::default(),
            ids: Vec::new(),
            cell: Default::default(),
            touched: Vec::new(),
            touched_now: Vec::new(),
            samples: SampleCache::default(),
            scratch: Vec::new(),
            time: 0.0,
            steps: 0,
            last_momentum_from_particles: Vec3::zeros(),
            lateral_state: LateralState::default(),
            lat: LateralScratch::default(),
            phase_s: [0.0; 2],
        };
        let cells = s.geom.cells();
        for c in &mut s.cell {
            c.resize(cells, 0.0);
        }
        // the spread of a step places the particles where the last DEM advance left
        // them: the change of alpha_c a step sees happened during the step before it
        s.fluid.set_alpha_change_lagged(true);
        s.touch_everything();
        s.check()?;
        s.time = s.fluid.time();
        // alpha_c at t = 0 from the initial particles, so that the first step has no spurious d(alpha)/dt.
        s.spread_volume_and_forces(0.0)?;
        s.samples.invalidate(); // no sampling follows this spread
        let alpha = s.fluid.alpha_c().as_slice().to_vec();
        s.fluid.alpha_c_prev_mut().copy_from_slice(&alpha);
        Ok(s)
    }

    /// The grid as the kernels see it.
    pub fn geometry(&self) -> &CellGeometry {
        &self.geom
    }

    /// Coupling settings.
    pub fn params(&self) -> &CouplingParams {
        &self.params
    }

    /// Simulated time [s].
    pub fn time(&self) -> Real {
        self.time
    }

    /// Number of coupled steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Smallest ratio gamma d_p / dx over the particles, with dx the largest
    /// width (over the axes that carry distance) of the cell containing each
    /// particle [-] (infinite without particles).
    pub fn gamma_ratio(&self) -> Real {
        let p = self.dem.particles();
        let mut worst = Real::INFINITY;
        for i in 0..p.len() {
            let dx = self.local_spacing([p.x[i], p.y[i], p.z[i]]);
            worst = worst.min(self.params.kernel.gamma * p.diameter[i] / dx);
        }
        worst
    }

    /// Largest width of the cell containing `pos` over the distance-carrying axes [m].
    fn local_spacing(&self, pos: [Real; 3]) -> Real {
        let mut h: Real = 0.0;
        for a in 0..3 {
            if a == 1 && self.geom.two_d {
                continue;
            }
            h = h.max(self.geom.width(a, self.geom.locate(a, pos[a])));
        }
        h
    }

    fn check(&self) -> Result<(), CouplingError> {
        let p = self.dem.particles();
        let view = ParticleView::of(p);
        check_particles(&self.geom, &self.params.kernel, &view)?;
        if self.params.strict && self.params.kernel.kind.is_gaussian() {
            for i in 0..p.len() {
                let d = p.diameter[i];
                let dx = self.local_spacing([p.x[i], p.y[i], p.z[i]]);
                let ratio = self.params.kernel.gamma * d / dx;
                if ratio < GAMMA_RATIO_THRESHOLD {
                    return Err(CouplingError::KernelTooNarrow {
                        ratio,
                        threshold: GAMMA_RATIO_THRESHOLD,
                        gamma: self.params.kernel.gamma,
                        diameter: d,
                        dx,
                        gamma_min: GAMMA_RATIO_THRESHOLD * dx / d,
                    });
                }
            }
        }
        Ok(())
    }

    /// Re-aligns the per-particle arrays with the DEM's particles after
    /// insertion or removal (matching by id; new particles start with zero
    /// interaction force).
    fn align(&mut self) {
        let ids = self.dem.particles().id.as_slice();
        if ids == self.ids.as_slice() {
            return;
        }
        let n = ids.len();
        let old: std::collections::HashMap<u64, usize> = self
            .ids
            .iter()
            .enumerate()
            .map(|(i, &id)| (id, i))
            .collect();
        let mut f = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
        for (i, id) in ids.iter().enumerate() {
            if let Some(&j) = old.get(id) {
                for a in 0..3 {
                    f[a][i] = self.pp.f_int[a][j];
                }
            }
        }
        self.pp.f_int = f;
        self.pp.resize(n);
        self.ids = ids.to_vec();
    }

    /// Persistent state of the lateral models (for checkpoints).
    pub fn lateral_state(&self) -> &LateralState {
        &self.lateral_state
    }

    /// Mutable state of the lateral models (for restoring checkpoints).
    pub fn lateral_state_mut(&mut self) -> &mut LateralState {
        &mut self.lateral_state
    }

    /// Wall time spent in each coupling transfer since construction [s], named
    /// by [`COUPLING_PHASES`] (diagnostics; the fluid's phases are in
    /// [`FluidSolver::phase_times`], the DEM's in [`DemSystem::phase_times`]).
    pub fn phase_times(&self) -> impl Iterator<Item = (&'static str, Real)> + '_ {
        COUPLING_PHASES
            .iter()
            .copied()
            .zip(self.phase_s.iter().copied())
    }

    /// One coupled step of length `dt` [s].
    pub fn step(&mut self, dt: Real) -> Result<CoupledReport, CouplingError> {
        let t0 = std::time::Instant::now();
        let Spread {
            volume_on_grid: vol_grid,
            clamped,
            max_ap,
            semi,
            drag_number,
            momentum_to_fluid,
        } = self.spread_volume_and_forces(dt)?;
        let t_spread = t0.elapsed().as_secs_f64();
        let fluid_report = match self.fluid.step(dt) {
            Ok(r) => r,
            Err(e) => {
                // the step stops here: nothing may sample the kept weights later
                self.samples.invalidate();
                return Err(e.into());
            }
        };
        let t1 = std::time::Instant::now();
        self.sample_and_assemble(dt)?;
        let t_sample = t1.elapsed().as_secs_f64();
        self.phase_s[0] += t_spread;
        self.phase_s[1] += t_sample;
        let t_coupling = t_spread + t_sample;
        // Remember the state needed to recover the interaction impulse.
        let n = self.dem.particles().len();
        let (u_before, ids_before, spread_at) = {
            let p = self.dem.particles();
            (
                [
                    p.u.as_slice().to_vec(),
                    p.v.as_slice().to_vec(),
                    p.w.as_slice().to_vec(),
                ],
                p.id.as_slice().to_vec(),
                // where this step spread the particles (nothing moved them since)
                [
                    p.x.as_slice().to_vec(),
                    p.y.as_slice().to_vec(),
                    p.z.as_slice().to_vec(),
                    p.diameter.as_slice().to_vec(),
                ],
            )
        };
        let dem_report = self.dem.advance(dt)?;
        if self.dem.particles().id.as_slice() != ids_before.as_slice() {
            self.discount_inserted_and_removed(&ids_before, &spread_at)?;
        }
        let lateral_on = self.params.forces.lateral.any();
        // Interaction force over the step: accumulated drag impulse plus added mass
        // C_AM rho_f V (Du_f/Dt - du_p/dt), per particle still present.
        let p = self.dem.particles();
        let imp = drag_impulse(&self.dem);
        let mut from_particles = Vec3::zeros();
        let before: std::collections::HashMap<u64, usize> =
            if p.id.as_slice() == ids_before.as_slice() {
                Default::default()
            } else {
                ids_before
                    .iter()
                    .enumerate()
                    .map(|(i, &id)| (id, i))
                    .collect()
            };
        // `before` is also empty when no particle was present before the
        // advance: only equal id lists mean "same particles in the same order".
        let same = p.id.as_slice() == ids_before.as_slice();
        let m = p.len();
        self.pp.f_int.iter_mut().for_each(|f| f.resize(m, 0.0));
        let pp_beta_len = self.pp.dudt[0].len();
        for i in 0..m {
            let j = if same {
                Some(i)
            } else {
                before.get(&p.id[i]).copied()
            };
            let Some(j) = j else {
                for a in 0..3 {
                    self.pp.f_int[a][i] = 0.0;
                }
                continue;
            };
            let am = p.added_mass[i];
            let vel = [p.u[i], p.v[i], p.w[i]];
            for a in 0..3 {
                let dudt = if j < pp_beta_len {
                    self.pp.dudt[a][j]
                } else {
                    0.0
                };
                let j_am = am * (dudt * dt - (vel[a] - u_before[a][j]));
                // The drag impulse is empty when no particle had drag in the advance.
                let mut f = (imp[a].get(i).copied().unwrap_or(0.0) + j_am) / dt;
                if lateral_on {
                    // explicit lateral forces (lifts, shedding) are interaction forces too
                    f += self.lat.force[a][j];
                }
                self.pp.f_int[a][i] = f;
                from_particles[a] += f * dt;
            }
        }
        let _ = n;
        self.ids = p.id.as_slice().to_vec();
        self.pp.resize(m);
        self.time += dt;
        self.steps += 1;
        let prev = self.last_momentum_from_particles;
        self.last_momentum_from_particles = from_particles;
        let scale = prev.norm().max(momentum_to_fluid.norm()).max(1e-300);
        let volume_of_particles = self
            .pp
            .volume
            .iter()
            .take(m.min(self.pp.volume.len()))
            .sum::<Real>();
        Ok(CoupledReport {
            dt,
            time: self.time,
            dem: dem_report,
            fluid: fluid_report,
            momentum_to_fluid,
            momentum_from_particles: prev,
            momentum_imbalance: (momentum_to_fluid + prev).norm() / scale,
            volume_on_grid: vol_grid,
            volume_of_particles,
            max_alpha_p: max_ap,
            clamped_cells: clamped,
            semi_implicit: semi,
            drag_number,
            time_coupling_s: t_coupling,
        })
    }

    /// Sampled undisturbed fluid velocity at each particle (component `axis`) [m/s].
    pub fn sampled_velocity(&self, axis: usize) -> &[Real] {
        &self.pp.u[axis]
    }

    /// Sampled fluid fraction at each particle [-].
    pub fn sampled_alpha(&self) -> &[Real] {
        &self.pp.alpha
    }

    /// Interaction force (drag + added mass) on each particle over the last step [N].
    pub fn interaction_force(&self, axis: usize) -> &[Real] {
        &self.pp.f_int[axis]
    }

    /// Magnitude [N] of each fluid-force term (named by [`FORCE_TERMS`]) on each
    /// particle, from the fluid sampled at the last step (the force budget of
    /// `ifprs.info.force_budget`; a term switched off is 0):
    ///
    /// * buoyancy `rho_f V_p |g|`;
    /// * pressure-gradient and viscous force `|V_p (div tau - grad p_dyn)|`
    ///   (eq. 3.7; `V_p rho_f |Du_f/Dt|` in the material-derivative form);
    /// * added mass `C_AM rho_f V_p (Du_f/Dt - du_p/dt)` (eq. 3.6), taken as the
    ///   step's interaction force less the drag at its end;
    /// * drag `beta |u_f - u_p|` (eq. 3.3, 5.4) with the current particle velocity;
    /// * the lateral and shape models' explicit force (issue 8).
    pub fn force_terms(&self) -> [Vec<Real>; 5] {
        let p = self.dem.particles();
        let n = p.len();
        let m = n.min(self.pp.alpha.len()).min(self.pp.beta.len());
        let g = self.dem.params().gravity;
        let rho = self.props.density;
        let models = &self.params.forces;
        let pp = &self.pp;
        let lateral = models.lateral.any() && self.lat.force[0].len() >= m;
        let mut out: [Vec<Real>; 5] = Default::default();
        for o in out.iter_mut() {
            o.resize(n, 0.0);
        }
        for i in 0..m {
            let v_p = ifprs_core::math::sphere_volume(p.diameter[i]);
            let at = |a: &[Vec<Real>; 3]| Vec3::new(a[0][i], a[1][i], a[2][i]);
            if models.buoyancy {
                out[0][i] = rho * v_p * g.norm();
            }
            let grad_p_dyn = at(&pp.grad_p) - rho * g;
            out[1][i] = match models.fluid_stress {
                Some(StressForm::PressureAndViscous) => (v_p * (at(&pp.visc) - grad_p_dyn)).norm(),
                Some(StressForm::MaterialDerivative) => v_p * rho * at(&pp.dudt).norm(),
                None => 0.0,
            };
            let drag = pp.beta[i] * (at(&pp.u) - Vec3::new(p.u[i], p.v[i], p.w[i]));
            if models.added_mass.is_some() {
                out[2][i] = (at(&pp.f_int) - drag).norm();
            }
            out[3][i] = drag.norm();
            if lateral {
                out[4][i] = at(&self.lat.force).norm();
            }
        }
        out
    }
}

/// Names of the fluid-force terms of [`CoupledSystem::force_terms`].
pub const FORCE_TERMS: [&str; 5] = [
    "buoyancy",
    "pressure_viscous",
    "added_mass",
    "drag",
    "lateral",
];

/// Drag impulse each particle received during the last DEM advance [N s]:
/// the DEM's exact accumulation over every kick, aligned with its particles.
fn drag_impulse(dem: &DemSystem) -> [&[Real]; 3] {
    dem.drag_impulse()
}

/// The smallest range holding both slab ranges (`lo >= hi` is empty).
fn hull(a: (u32, u32), b: (u32, u32)) -> (u32, u32) {
    match (a.0 < a.1, b.0 < b.1) {
        (false, false) => NO_RANGE,
        (true, false) => a,
        (false, true) => b,
        (true, true) => (a.0.min(b.0), a.1.max(b.1)),
    }
}
