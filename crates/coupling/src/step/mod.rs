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

use ifprs_core::{Real, Vec3};
use ifprs_dem::system::{DemSystem, StepReport};
use ifprs_fvm::{FluidSolver, FluidStepReport};

use crate::forces::{assemble, FluidProps, ForceModels, SampledFluid, StressForm};
use crate::geometry::CellGeometry;
use crate::kernel::KernelParams;
use crate::lateral::{LateralState, ParticleInput};
use crate::transfer::{
    check_particles, sample, spread, spread_tracked, ParticleView, SlabRanges, NO_RANGE,
};
use crate::CouplingError;
use rayon::prelude::*;

mod checkpoint;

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

/// What step 1 (spreading) reports.
struct Spread {
    /// Particle volume on the grid, sum of alpha_p kappa V [m^3].
    volume_on_grid: Real,
    /// Fluid cells where alpha_c was clamped to alpha_min.
    clamped: usize,
    /// Largest alpha_p of any cell [-].
    max_ap: Real,
    /// Whether the drag reaction is semi-implicit this step.
    semi: bool,
    /// max K dt / (rho alpha_c) [-].
    drag_number: Real,
    /// Reaction momentum given to the fluid over the step, sum f kappa V dt [kg m/s].
    momentum_to_fluid: Vec3,
}

/// Per k-slab partial results of the spreading pass (combined in slab order).
#[derive(Default)]
struct SlabSums {
    max_ap: Real,
    clamped: usize,
    drag_number: Real,
    /// sum of alpha_p kappa V and of f_a kappa V over the slab
    integral: [Real; 4],
}

/// Names of the coupling phases timed by [`CoupledSystem::phase_times`].
pub const COUPLING_PHASES: [&str; 2] = ["spread", "sample + forces"];

/// Scratch of the lateral models: cell vorticity, and per particle the
/// sampled vorticity and sub-grid k and the explicit lateral force.
#[derive(Clone, Debug, Default)]
struct LateralScratch {
    cell_vorticity: [Vec<Real>; 3],
    vorticity: [Vec<Real>; 3],
    k: Vec<Real>,
    force: [Vec<Real>; 3],
}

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
        s.touch_everything();
        s.check()?;
        s.time = s.fluid.time();
        // alpha_c at t = 0 from the initial particles, so that the first step has no spurious d(alpha)/dt.
        s.spread_volume_and_forces(0.0)?;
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
        let view = ParticleView {
            x: p.x.as_slice(),
            y: p.y.as_slice(),
            z: p.z.as_slice(),
            diameter: p.diameter.as_slice(),
        };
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

    /// Stops the step (before it changes any state) where the spread particle
    /// fraction of a fluid cell (in `self.cell[0]`) would leave alpha_c below
    /// `alpha_min`. One parallel read of the spread field; the details of the error
    /// are gathered only when it fails.
    fn packing_guard(&self, alpha_min: Real) -> Result<(), CouplingError> {
        let ff = &self.geom.fluid_fraction;
        let over = |c: usize, ap: Real| {
            ff[c] > crate::geometry::MIN_FLUID_FRACTION && 1.0 - ap < alpha_min
        };
        let ap = &self.cell[0];
        let slab = self.geom.n[0] * self.geom.n[1];
        // alpha_p is zero outside the spread's ranges
        let any = self.touched.par_iter().enumerate().any(|(k, &(lo, hi))| {
            (lo as usize..hi as usize).any(|l| {
                let c = k * slab + l;
                over(c, ap[c])
            })
        });
        if !any {
            return Ok(());
        }
        let (cells, worst) = ap
            .iter()
            .enumerate()
            .filter(|&(c, &a)| over(c, a))
            .fold((0usize, 0usize), |(n, w), (c, &a)| {
                (n + 1, if n == 0 || a > ap[w] { c } else { w })
            });
        let [nx, ny, _] = self.geom.n;
        let (i, j, k) = (worst % nx, (worst / nx) % ny, worst / (nx * ny));
        let centre = |a: usize, q: usize| 0.5 * (self.geom.faces[a][q] + self.geom.faces[a][q + 1]);
        let (x, y, z) = (centre(0, i), centre(1, j), centre(2, k));
        let dx = self.local_spacing([x, y, z]);
        let d_max = self
            .dem
            .particles()
            .diameter
            .as_slice()
            .iter()
            .fold(0.0, |m: Real, &d| m.max(d));
        Err(CouplingError::PackingExceeded {
            alpha_p: ap[worst],
            x,
            y,
            z,
            cells,
            alpha_min,
            limit: 1.0 - alpha_min,
            kernel: self.params.kernel.kind.name(),
            gamma: self.params.kernel.gamma,
            d_max,
            dx,
            ratio: d_max / dx,
        })
    }

    /// Marks every cell as possibly touched (after construction and restores).
    pub(crate) fn touch_everything(&mut self) {
        let slab = (self.geom.n[0] * self.geom.n[1]) as u32;
        self.touched.clear();
        self.touched.resize(self.geom.n[2], (0, slab));
    }

    /// Step 1: alpha_c and the force density (and K) from the particles.
    fn spread_volume_and_forces(&mut self, dt: Real) -> Result<Spread, CouplingError> {
        self.align();
        let n = self.dem.particles().len();
        let p = self.dem.particles();
        for i in 0..n {
            self.pp.volume[i] = ifprs_core::math::sphere_volume(p.diameter[i]);
            for a in 0..3 {
                self.pp.neg_f[a][i] = -self.pp.f_int[a][i];
            }
        }
        let view = ParticleView {
            x: p.x.as_slice(),
            y: p.y.as_slice(),
            z: p.z.as_slice(),
            diameter: p.diameter.as_slice(),
        };
        let slab = self.geom.n[0] * self.geom.n[1];
        // the cell fields are non-zero only where the last spread wrote
        {
            let prev = &self.touched;
            for c in &mut self.cell {
                c.par_chunks_mut(slab)
                    .zip(prev.par_iter())
                    .for_each(|(v, &(lo, hi))| {
                        if lo < hi {
                            v[lo as usize..hi as usize].fill(0.0);
                        }
                    });
            }
        }
        {
            let [c0, c1, c2, c3, c4] = &mut self.cell;
            spread_tracked(
                &self.geom,
                &self.params.kernel,
                &view,
                &[
                    &self.pp.volume,
                    &self.pp.neg_f[0],
                    &self.pp.neg_f[1],
                    &self.pp.neg_f[2],
                    &self.pp.beta,
                ],
                &mut [c0, c1, c2, c3, c4],
                &mut self.touched_now,
            )?;
        }
        // this step visits what the last one touched (to reset it) and what this one touches
        for (prev, now) in self.touched.iter_mut().zip(&self.touched_now) {
            *prev = hull(*prev, *now);
        }
        let alpha_min = self.fluid.params().alpha_min;
        if let Err(e) = self.packing_guard(alpha_min) {
            // nothing was changed but the cell fields: keep them reset where needed next time
            return Err(e);
        }
        // One parallel pass over the k-slabs: alpha_c = 1 - alpha_p (bounded below by
        // the fluid's alpha_min), the clamped cells, the largest alpha_p, the drag
        // number, and the slab sums of the particle volume and the force density on
        // the grid (the order of `transfer::integrate`: the same bits).
        let rho = self.props.density;
        let geom = &self.geom;
        let [nx, _, _] = geom.n;
        let cell = &self.cell;
        let visit = &self.touched;
        let inputs = self.fluid.coupling_inputs_mut();
        let per_slab: Vec<SlabSums> = inputs
            .alpha_c
            .par_chunks_mut(slab)
            .enumerate()
            .map(|(k, alpha)| {
                let mut s = SlabSums::default();
                // cells outside the range hold no particle (alpha_p, forces and K zero):
                // they add exact zeros to the sums and already hold their values
                let (lo, hi) = (visit[k].0 as usize, visit[k].1 as usize);
                if lo >= hi {
                    return s;
                }
                for j in lo / nx..=(hi - 1) / nx {
                    for i in lo.saturating_sub(j * nx)..(hi - j * nx).min(nx) {
                        let l = i + nx * j;
                        let c = geom.index(i, j, k);
                        let ap = cell[0][c];
                        s.max_ap = s.max_ap.max(ap);
                        let kappa = geom.fluid_fraction[c];
                        let a = if kappa <= crate::geometry::MIN_FLUID_FRACTION {
                            1.0
                        } else if 1.0 - ap < alpha_min {
                            s.clamped += 1;
                            alpha_min
                        } else {
                            1.0 - ap
                        };
                        alpha[l] = a;
                        s.drag_number = s.drag_number.max(cell[4][c] * dt / (rho * a.max(1e-3)));
                        let v = geom.volume(i, j, k);
                        for q in 0..4 {
                            s.integral[q] += cell[q][c] * kappa * v;
                        }
                    }
                }
                s
            })
            .collect();
        let mut max_ap: Real = 0.0;
        let mut clamped = 0usize;
        let mut drag_number: Real = 0.0;
        for s in &per_slab {
            max_ap = max_ap.max(s.max_ap);
            clamped += s.clamped;
            drag_number = drag_number.max(s.drag_number);
        }
        let integral = |q: usize| -> Real { per_slab.iter().map(|s| s.integral[q]).sum() };
        let vol = integral(0);
        // the reaction part of the force density (without the semi-implicit K u^n term)
        let momentum_to_fluid = Vec3::new(integral(1), integral(2), integral(3)) * dt;
        // Drag reaction: explicit exact, or semi-implicit (the force density gains K u^n).
        let semi = match self.params.fluid_side_drag {
            FluidSideDrag::Explicit => false,
            FluidSideDrag::SemiImplicit => true,
            FluidSideDrag::Auto => drag_number > 1.0,
        };
        let k_field = &cell[4];
        let [fx, fy, fz] = inputs.force_density;
        let vel = inputs.velocity;
        let outs: [&mut [Real]; 4] = [fx, fy, fz, inputs.drag_coeff];
        // only inside the visited ranges: outside them the outputs already hold zeros
        outs.into_par_iter().enumerate().for_each(|(a, out)| {
            for (k, &(lo, hi)) in visit.iter().enumerate() {
                if lo >= hi {
                    continue;
                }
                let r = k * slab + lo as usize..k * slab + hi as usize;
                if a == 3 {
                    if semi {
                        out[r.clone()].copy_from_slice(&k_field[r]);
                    } else {
                        out[r].iter_mut().for_each(|k| *k = 0.0);
                    }
                } else if semi {
                    for c in r {
                        out[c] = cell[1 + a][c] + k_field[c] * vel[a][c];
                    }
                } else {
                    out[r.clone()].copy_from_slice(&cell[1 + a][r]);
                }
            }
        });
        std::mem::swap(&mut self.touched, &mut self.touched_now);
        Ok(Spread {
            volume_on_grid: vol,
            clamped,
            max_ap,
            semi,
            drag_number,
            momentum_to_fluid,
        })
    }

    /// Persistent state of the lateral models (for checkpoints).
    pub fn lateral_state(&self) -> &LateralState {
        &self.lateral_state
    }

    /// Mutable state of the lateral models (for restoring checkpoints).
    pub fn lateral_state_mut(&mut self) -> &mut LateralState {
        &mut self.lateral_state
    }

    /// Prepares the lateral models' fields: sizes the per-particle arrays and,
    /// when a model needs it, the fluid vorticity (curl of the cell velocity)
    /// on the cells; they are sampled together with the other fields.
    fn prepare_lateral_fields(&mut self, n: usize) {
        let models = self.params.forces.lateral;
        let lat = &mut self.lat;
        for a in 0..3 {
            lat.vorticity[a].clear();
            lat.vorticity[a].resize(n, 0.0);
            lat.force[a].clear();
            lat.force[a].resize(n, 0.0);
        }
        lat.k.clear();
        lat.k.resize(n, 0.0);
        if models.needs_vorticity() {
            let cells = self.geom.cells();
            for c in &mut lat.cell_vorticity {
                c.resize(cells, 0.0);
            }
            let f = &self.fluid;
            let [c0, c1, c2] = &mut lat.cell_vorticity;
            crate::geometry::curl(
                &self.geom,
                [f.u().as_slice(), f.v().as_slice(), f.w().as_slice()],
                [c0, c1, c2],
            );
        }
    }

    /// Filter width at `pos`: cube root of the containing cell's volume (square root of its x-z area in 2D) [m].
    fn filter_width(&self, pos: [Real; 3]) -> Real {
        let h = |a: usize| self.geom.width(a, self.geom.locate(a, pos[a]));
        if self.geom.two_d {
            (h(0) * h(2)).sqrt()
        } else {
            (h(0) * h(1) * h(2)).cbrt()
        }
    }

    /// Step 3-4: sample the fluid and fill the DEM's coupling slots.
    fn sample_and_assemble(&mut self, dt: Real) -> Result<(), CouplingError> {
        let n = self.dem.particles().len();
        self.pp.resize(n);
        let lateral_on = self.params.forces.lateral.any();
        let (need_w, need_k) = {
            let m = &self.params.forces.lateral;
            (lateral_on && m.needs_vorticity(), lateral_on && m.needs_k())
        };
        if lateral_on {
            self.prepare_lateral_fields(n);
        }
        {
            let p = self.dem.particles();
            let view = ParticleView {
                x: p.x.as_slice(),
                y: p.y.as_slice(),
                z: p.z.as_slice(),
                diameter: p.diameter.as_slice(),
            };
            let f = &self.fluid;
            let pp = &mut self.pp;
            let [u0, u1, u2] = &mut pp.u;
            let [g0, g1, g2] = &mut pp.grad_p;
            let [v0, v1, v2] = &mut pp.visc;
            let [d0, d1, d2] = &mut pp.dudt;
            let mut fields: Vec<&[Real]> = vec![
                f.u().as_slice(),
                f.v().as_slice(),
                f.w().as_slice(),
                f.alpha_c().as_slice(),
                f.grad_p(0).as_slice(),
                f.grad_p(1).as_slice(),
                f.grad_p(2).as_slice(),
                f.visc(0).as_slice(),
                f.visc(1).as_slice(),
                f.visc(2).as_slice(),
                f.dudt(0).as_slice(),
                f.dudt(1).as_slice(),
                f.dudt(2).as_slice(),
            ];
            let mut outputs: Vec<&mut [Real]> = vec![
                u0,
                u1,
                u2,
                &mut pp.alpha,
                g0,
                g1,
                g2,
                v0,
                v1,
                v2,
                d0,
                d1,
                d2,
            ];
            // the lateral models' fields ride on the same weights (each output is
            // computed independently, so the baseline fields do not change)
            let lat = &mut self.lat;
            if need_w {
                fields.extend(lat.cell_vorticity.iter().map(|c| c.as_slice()));
                outputs.extend(lat.vorticity.iter_mut().map(|v| v.as_mut_slice()));
            }
            if need_k {
                fields.push(f.k_sgs().as_slice());
                outputs.push(lat.k.as_mut_slice());
            }
            sample(
                &self.geom,
                &self.params.kernel,
                &view,
                &fields,
                &mut outputs,
            )?;
        }
        let mut lateral_inputs = Vec::new();
        if lateral_on {
            let ids = self.dem.particles().id.as_slice().to_vec();
            self.lateral_state.align(&ids);
            let p = self.dem.particles();
            lateral_inputs = (0..n)
                .map(|i| ParticleInput {
                    id: p.id[i],
                    d: p.diameter[i],
                    density: p.density[i],
                    position: Vec3::new(p.x[i], p.y[i], p.z[i]),
                    velocity: Vec3::new(p.u[i], p.v[i], p.w[i]),
                    omega: Vec3::new(p.omega_x[i], p.omega_y[i], p.omega_z[i]),
                    fluid_velocity: Vec3::new(self.pp.u[0][i], self.pp.u[1][i], self.pp.u[2][i]),
                    vorticity: Vec3::new(
                        self.lat.vorticity[0][i],
                        self.lat.vorticity[1][i],
                        self.lat.vorticity[2][i],
                    ),
                    k_sgs: self.lat.k[i],
                    delta: self.filter_width([p.x[i], p.y[i], p.z[i]]),
                })
                .collect();
        }
        let time = self.time;
        let g = self.dem.params().gravity;
        let rho = self.props.density;
        let models = self.params.forces;
        let props = self.props;
        let law = models
            .drag
            .map(|d| d.law)
            .unwrap_or(crate::forces::DragLaw::BrownLawler);
        let mut torques = Vec::new();
        let pp = &mut self.pp;
        let (d, u, v, w) = {
            let p = self.dem.particles();
            (
                p.diameter.as_slice().to_vec(),
                p.u.as_slice().to_vec(),
                p.v.as_slice().to_vec(),
                p.w.as_slice().to_vec(),
            )
        };
        let slots = self.dem.coupling_mut();
        let fx = slots.force_x.as_mut_slice();
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let s = SampledFluid {
                velocity: Vec3::new(pp.u[0][i], pp.u[1][i], pp.u[2][i]),
                alpha: pp.alpha[i],
                grad_p_dyn: Vec3::new(
                    pp.grad_p[0][i] - rho * g.x,
                    pp.grad_p[1][i] - rho * g.y,
                    pp.grad_p[2][i] - rho * g.z,
                ),
                div_tau: Vec3::new(pp.visc[0][i], pp.visc[1][i], pp.visc[2][i]),
                dudt: Vec3::new(pp.dudt[0][i], pp.dudt[1][i], pp.dudt[2][i]),
            };
            let mut c = assemble(&models, &props, g, d[i], Vec3::new(u[i], v[i], w[i]), &s);
            if lateral_on {
                // lateral and shape models on top of the baseline forces (crate::lateral)
                let lo = crate::lateral::evaluate(
                    &models.lateral,
                    &props,
                    law,
                    time,
                    dt,
                    &lateral_inputs[i],
                    c.drag_coeff,
                    c.added_mass,
                    self.lateral_state.get_mut(i),
                );
                c.drag_coeff *= lo.drag_factor;
                c.drag_velocity += lo.fluctuation;
                c.force += lo.force;
                for a in 0..3 {
                    self.lat.force[a][i] = lo.force[a];
                }
                torques.push(lo.torque);
            }
            pp.beta[i] = c.drag_coeff;
            out.push(c);
        }
        for i in 0..n {
            fx[i] = out[i].force.x;
        }
        let fy = slots.force_y.as_mut_slice();
        for i in 0..n {
            fy[i] = out[i].force.y;
        }
        let fz = slots.force_z.as_mut_slice();
        for i in 0..n {
            fz[i] = out[i].force.z;
        }
        let am = slots.added_mass.as_mut_slice();
        for i in 0..n {
            am[i] = out[i].added_mass;
        }
        let dc = slots.drag_coeff.as_mut_slice();
        for i in 0..n {
            dc[i] = out[i].drag_coeff;
        }
        let du = slots.drag_u.as_mut_slice();
        for i in 0..n {
            du[i] = out[i].drag_velocity.x;
        }
        let dv = slots.drag_v.as_mut_slice();
        for i in 0..n {
            dv[i] = out[i].drag_velocity.y;
        }
        let dw = slots.drag_w.as_mut_slice();
        for i in 0..n {
            dw[i] = out[i].drag_velocity.z;
        }
        if lateral_on {
            let tx = slots.torque_x.as_mut_slice();
            for i in 0..n {
                tx[i] = torques[i].x;
            }
            let ty = slots.torque_y.as_mut_slice();
            for i in 0..n {
                ty[i] = torques[i].y;
            }
            let tz = slots.torque_z.as_mut_slice();
            for i in 0..n {
                tz[i] = torques[i].z;
            }
        }
        Ok(())
    }

    /// Makes particles inserted or removed in the DEM advance that just ended
    /// no volume source for the next fluid step.
    ///
    /// The next step's d(alpha_c)/dt compares its alpha_c with the fluid's
    /// `alpha_c_prev` (this step's). A rock that appears (or vanishes) within
    /// one step would enter it as a source V_p / dt at one place: in a closed
    /// domain (pipe and tank without a free surface) the projection must then
    /// drive the whole fluid, which showed as pressure pulses of 1-5 kPa and a
    /// continuity residual 70x the converged one at every insertion and
    /// removal (docs/verification.md). Here `alpha_c_prev` is rebuilt as if
    /// the inserted particles had already been where they are now and the
    /// removed ones had not been there, so d(alpha_c)/dt sees only the motion
    /// of particles present in both steps. The fluid the new rock displaces
    /// (and the water that fills a removed rock's place) is deleted (created)
    /// instead of pushed away: what a free surface far from the pipe would
    /// absorb, and what a feeder and a tank outlet do in the lab.
    fn discount_inserted_and_removed(
        &mut self,
        ids_before: &[u64],
        spread_at: &[Vec<Real>; 4],
    ) -> Result<(), CouplingError> {
        let p = self.dem.particles();
        let before: std::collections::HashSet<u64> = ids_before.iter().copied().collect();
        let after: std::collections::HashSet<u64> = p.id.as_slice().iter().copied().collect();
        // inserted particles at their present positions count +V, removed ones at
        // the positions this step spread them at count -V
        let (mut x, mut y, mut z, mut d, mut v) = (vec![], vec![], vec![], vec![], vec![]);
        for (i, id) in p.id.as_slice().iter().enumerate() {
            if !before.contains(id) {
                x.push(p.x[i]);
                y.push(p.y[i]);
                z.push(p.z[i]);
                d.push(p.diameter[i]);
                v.push(ifprs_core::math::sphere_volume(p.diameter[i]));
            }
        }
        for (j, id) in ids_before.iter().enumerate() {
            if !after.contains(id) {
                x.push(spread_at[0][j]);
                y.push(spread_at[1][j]);
                z.push(spread_at[2][j]);
                d.push(spread_at[3][j]);
                v.push(-ifprs_core::math::sphere_volume(spread_at[3][j]));
            }
        }
        // a scratch field of its own: the cell fields stay zero outside the spread's ranges
        let ap = &self.cell[0];
        let corr = &mut self.scratch;
        corr.clear();
        corr.resize(self.geom.cells(), 0.0);
        let view = ParticleView {
            x: &x,
            y: &y,
            z: &z,
            diameter: &d,
        };
        spread(
            &self.geom,
            &self.params.kernel,
            &view,
            &[&v],
            &mut [corr.as_mut_slice()],
        )?;
        // alpha_c_prev as the spread of this step's alpha_p with the change applied,
        // bounded as in `spread_volume_and_forces`
        let alpha_min = self.fluid.params().alpha_min;
        let kappa = &self.geom.fluid_fraction;
        let prev = self.fluid.alpha_c_prev_mut();
        for c in 0..prev.len() {
            if kappa[c] <= crate::geometry::MIN_FLUID_FRACTION || corr[c] == 0.0 {
                continue;
            }
            prev[c] = (1.0 - (ap[c] + corr[c])).clamp(alpha_min, 1.0);
        }
        Ok(())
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
    pub fn step(&mut self, dt: Real) -> Result<CoupledReport, crate::StepError> {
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
        let fluid_report = self.fluid.step(dt)?;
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
