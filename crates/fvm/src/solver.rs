//! The fluid solver: state, coupling inputs and outputs, and the projection
//! time step.
//!
//! Owns [`FluidSolver`] and [`FluidStepReport`]. One [`FluidSolver::step`]
//! advances the volume-averaged equations (thesis eq. 4.1, pressure on the
//! fluid fraction, see `docs/formulation.md` "Fluid")
//!
//! ```text
//!   d(alpha rho u)/dt + div(alpha rho u u) = -alpha grad p + div(alpha tau)
//!                                            + alpha rho g + f_exp - K u
//!   d(alpha)/dt + div(alpha u) = 0
//! ```
//!
//! with `p = rho g.(x - x_ref) + p_dyn`, so gravity and the hydrostatic
//! gradient cancel identically and only `p_dyn` is solved for:
//!
//! 1. predictor (per face, implicit in `K` and in the embedded-wall viscous term):
//!    `(alpha/dt + K/rho + a_w) u* = alpha u^n/dt + AB2[-N(u) + V(u)] + f/rho - alpha grad p_dyn^n / rho`;
//! 2. pressure Poisson for the increment `phi` (multigrid, [`crate::Multigrid`]):
//!    `sum_f A_f S_f alpha_f c_f (phi_nb - phi_P) / d_f = sum_f A_f S_f alpha_f u*_f + theta V (alpha^{n+1} - alpha^n)/dt`,
//!    `c_f = alpha_f / (rho (alpha_f/dt + K_f/rho + a_w))`;
//! 3. correction `u = u* - c_f grad phi`, `p_dyn += phi`.
//!
//! The kernels of step 1 (advection, viscous stress, embedded walls, LES)
//! live in [`crate::momentum`]. The solver must not know about particles:
//! the coupling writes `alpha_c`, the force density and the drag coefficient
//! into the input columns before each step.

use crate::error::{ensure, FvmError};
use crate::geometry::{face_index, Geometry};
use crate::grid::{Grid, Layout, Spacing};
use crate::momentum::{fill_cell_ghosts, CellGhost, CutNode};
use crate::multigrid::{FineMap, MgReport, Multigrid};
use crate::par::{argmax_slabs, Spans, SyncPtr};
use crate::params::{BoundaryCondition, FluidParams};
use crate::pressure_system::PressureSystem;
use crate::{COURANT_LIMIT, VISCOUS_LIMIT};
use ifprs_core::{Column, Real, Vec3};
use rayon::prelude::*;
use std::time::Instant;

/// Ghost layers of the face (velocity) arrays.
pub(crate) const GV: usize = 2;

/// Cells per chunk of the row kernels' stack buffers.
const ROW_CHUNK: usize = 64;

/// What one [`FluidSolver::step`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FluidStepReport {
    /// Time step taken [s].
    pub dt: Real,
    /// Simulated time after the step [s].
    pub time: Real,
    /// Largest Courant number `dt * sum_a |u_a| / dx_a` at the start of the step.
    pub courant: Real,
    /// Cell `[i, j, k]` of that Courant number.
    pub courant_cell: [usize; 3],
    /// Largest explicit viscous number `dt * nu_eff * sum_a 4 / dx_a^2`.
    pub viscous_number: Real,
    /// Pressure solve: cycles, initial/final residual and reduction factor per cycle.
    pub pressure: MgReport,
    /// Velocity scale of the step [m/s]: `max(|u*|, |theta V dalpha/dt| / S)`.
    pub velocity_scale: Real,
    /// Discrete continuity residual after the projection, max over cells of
    /// `|theta V dalpha/dt + sum_f A_f S_f alpha_f u_f| / S_c`, divided by the
    /// velocity scale.
    pub continuity_residual: Real,
    /// Net volume source removed from closed (pure-Neumann) regions [m^3/s]
    /// (non-zero when `alpha_c` changes the total fluid volume of a closed box).
    pub closed_volume_defect: Real,
    /// Wall time of the momentum part (inputs, predictor, explicit terms, outputs) [s].
    pub time_momentum_s: Real,
    /// Wall time of the pressure part (Poisson setup, solve, correction) [s].
    pub time_pressure_s: Real,
}

/// One velocity component on its faces (padded, [`GV`] ghost layers).
pub(crate) struct Comp {
    pub lay: Layout,
    /// Velocity u^n [m/s].
    pub u: Vec<Real>,
    /// Predictor / scratch.
    pub us: Vec<Real>,
    /// Advection N(u) = (1/V) sum F_e (u_e - u_P) [alpha m/s^2].
    pub adv: Vec<Real>,
    /// Explicit viscous term (1/rho) div(alpha tau) [alpha m/s^2].
    pub vis: Vec<Real>,
    /// Explicit terms `vis - adv` of the current level.
    pub e: Vec<Real>,
    /// Explicit terms of the previous level (AB2 history).
    pub eprev: Vec<Real>,
    /// Inverse advective control volume `1 / (V_u max(mean theta, 1/2))` (static).
    pub ive: Vec<Real>,
    /// Volume flux A S alpha u [m^3/s].
    pub flux: Vec<Real>,
    /// Effective aperture (0 = no unknown).
    pub ap: Vec<Real>,
    /// alpha at the face.
    pub af: Vec<Real>,
    /// Velocity-correction coefficient c_f = alpha_f / (rho D_f) [m^3 s / kg].
    pub cf: Vec<Real>,
    /// Nodes next to embedded walls.
    pub cut: Vec<CutNode>,
    /// False for v in 2D mode.
    pub solved: bool,
    /// Node index range per axis [lo, hi) of momentum nodes.
    pub range: [[usize; 2]; 3],
    /// Row ranges of the nodes with an open face (loops skip the solid box).
    pub spans: Spans,
}

impl Comp {
    /// The whole node range (boundary nodes included).
    pub fn full_range(&self) -> [[usize; 2]; 3] {
        [[0, self.lay.m[0]], [0, self.lay.m[1]], [0, self.lay.m[2]]]
    }
}

/// Calls `f(p0, i0, i1, j, k)` for every row segment `i0..i1` of `spans` inside
/// `range` (`p0`: the padded index of node `(i0, j, k)`; the nodes of a segment are
/// contiguous), in parallel over z-slabs, for loops over contiguous slices that
/// vectorise.
pub(crate) fn for_node_rows<F: Fn(usize, usize, usize, usize, usize) + Sync + Send>(
    lay: &Layout,
    spans: &Spans,
    range: [[usize; 2]; 3],
    f: F,
) {
    let slab = |k: usize| {
        for j in range[1][0]..range[1][1] {
            let (lo, hi) = spans.row(j, k);
            let (lo, hi) = (lo.max(range[0][0]), hi.min(range[0][1]));
            if lo < hi {
                f(lay.at(lo, j, k), lo, hi, j, k);
            }
        }
    };
    if spans.small() {
        (range[2][0]..range[2][1]).for_each(slab);
    } else {
        (range[2][0]..range[2][1]).into_par_iter().with_min_len(spans.min_slabs()).for_each(slab);
    }
}

/// Deterministic arg-max over the slabs of `spans`.
fn argmax_spans<F: Fn(usize) -> (Real, usize) + Sync + Send>(
    spans: &Spans,
    partials: &mut Vec<(Real, usize)>,
    f: F,
) -> (Real, usize) {
    let n = spans.m[2];
    argmax_slabs(n, (spans.points / n.max(1)).max(1), partials, f)
}

/// The volume-averaged incompressible fluid on a staggered cut-cell grid.
pub struct FluidSolver {
    pub(crate) grid: Grid,
    pub(crate) geometry: Geometry,
    pub(crate) params: FluidParams,
    pub(crate) n: [usize; 3],
    pub(crate) is2d: bool,
    /// Flat axes: one periodic cell (the y axis of 2D mode): nothing varies
    /// along them, face arrays carry no ghosts there.
    pub(crate) flat: [bool; 3],
    /// Periodic per axis (y counts as periodic in 2D mode).
    pub(crate) per: [bool; 3],
    pub(crate) lay_c: Layout,
    /// Row ranges of the fluid cells, and of every cell.
    pub(crate) cell_spans: Spans,
    pub(crate) all_spans: Spans,
    pub(crate) sv: Spacing,
    pub(crate) sp: Spacing,
    pub(crate) comps: [Comp; 3],
    // padded cell arrays
    pub(crate) th: Vec<Real>,
    pub(crate) alpha_pad: Vec<Real>,
    pub(crate) drag_pad: Vec<Real>,
    pub(crate) fpad: [Vec<Real>; 3],
    pub(crate) kc: Vec<Real>,
    pub(crate) pd: Vec<Real>,
    pub(crate) inv_area: Vec<Real>,
    // coupling inputs (flat)
    pub(crate) alpha_c: Column<Real>,
    pub(crate) alpha_prev: Column<Real>,
    pub(crate) force: [Column<Real>; 3],
    pub(crate) drag: Column<Real>,
    // outputs (flat)
    pub(crate) vel: [Column<Real>; 3],
    pub(crate) p: Column<Real>,
    pub(crate) p_dyn: Column<Real>,
    pub(crate) grad_p: [Column<Real>; 3],
    pub(crate) visc: [Column<Real>; 3],
    pub(crate) dudt: [Column<Real>; 3],
    pub(crate) nu_sgs: Column<Real>,
    pub(crate) k_sgs: Column<Real>,
    pub(crate) mg: Multigrid,
    pub(crate) time: Real,
    pub(crate) steps: u64,
    pub(crate) dt_prev: Real,
    pub(crate) explicit_valid: bool,
    pub(crate) part_arg: Vec<(Real, usize)>,
    pub(crate) part_sm: Vec<(Real, Real)>,
    /// Accumulated wall time per phase [s] (see [`FluidSolver::phase_times`]).
    pub(crate) phases: [Real; PHASES.len()],
    /// Record the next step's pressure system ([`FluidSolver::capture_pressure_system`]).
    pub(crate) capture_next: bool,
    pub(crate) captured: Option<PressureSystem>,
    /// `(max_rate, max_viscous_rate)` of the current state, computed once per state
    /// (cleared by every change of the velocity or the sub-grid viscosity).
    pub(crate) rates: Option<[(Real, usize); 2]>,
}

/// The coupling inputs of a step, borrowed together ([`FluidSolver::coupling_inputs_mut`]).
pub struct CouplingInputs<'a> {
    /// alpha_c at t^{n+1} per cell [-].
    pub alpha_c: &'a mut [Real],
    /// Explicit force density per axis [N/m^3].
    pub force_density: [&'a mut [Real]; 3],
    /// Drag coefficient K of the semi-implicit drag [kg/(m^3 s)].
    pub drag_coeff: &'a mut [Real],
    /// Cell-centred fluid velocity per axis [m/s] (read only).
    pub velocity: [&'a [Real]; 3],
}

/// Names of the phases of a step timed by [`FluidSolver::phase_times`].
pub const PHASES: [&str; 11] = [
    "stability check",
    "inputs",
    "predictor",
    "poisson setup",
    "multigrid hierarchy",
    "poisson solve",
    "correction + continuity",
    "commit",
    "explicit operator (ghosts, LES, fluxes, N, V)",
    "outputs",
    "total",
];

impl FluidSolver {
    /// Solver on `grid` with cut-cell `geometry` (built on the same grid) and
    /// `params`; the fluid starts at rest with `alpha_c = 1`, no forcing.
    pub fn new(grid: Grid, geometry: Geometry, params: FluidParams) -> Result<FluidSolver, FvmError> {
        params.validate()?;
        ensure!(
            geometry.grid() == &grid,
            FvmError::SizeMismatch {
                what: "geometry grid (cells)",
                expected: grid.cells(),
                got: geometry.grid().cells()
            }
        );
        let n = grid.n();
        let is2d = grid.is_2d();
        let mut per = params.boundaries.periodic_axes();
        if is2d {
            per[1] = true;
        }
        let flat = [n[0] == 1 && per[0], n[1] == 1 && per[1], n[2] == 1 && per[2]];
        let lay_c = Layout::new(n, 1);
        let sv = Spacing::new(&grid, per, GV, false);
        let sp = Spacing::new(&grid, per, GV, true);
        let cells = grid.cells();
        let lc = lay_c.len();

        let mut comps: Vec<Comp> = Vec::with_capacity(3);
        for a in 0..3 {
            let mut m = n;
            m[a] += 1;
            let ghosts = [0, 1, 2].map(|b| if flat[b] { 0 } else { GV });
            let lay = Layout::with_ghosts(m, ghosts);
            let len = lay.len();
            let mut ap = vec![0.0; len];
            let solved = !(is2d && a == 1);
            if solved {
                let gap = geometry.face_aperture(a);
                for k in 0..m[2] {
                    for j in 0..m[1] {
                        for i in 0..m[0] {
                            let mut v = gap[face_index(n, a, i, j, k)];
                            let f = [i, j, k][a];
                            if per[a] && f == n[a] {
                                let mut q = [i, j, k];
                                q[a] = 0;
                                v = gap[face_index(n, a, q[0], q[1], q[2])];
                            }
                            ap[lay.at(i, j, k)] = v;
                        }
                    }
                }
            }
            let mut range = [[0usize; 2]; 3];
            for b in 0..3 {
                range[b] = if b == a {
                    if per[a] {
                        [0, n[a]]
                    } else {
                        [1, n[a]]
                    }
                } else {
                    [0, n[b]]
                };
            }
            let z = || vec![0.0; len];
            comps.push(Comp {
                lay,
                u: z(),
                us: z(),
                adv: z(),
                vis: z(),
                e: z(),
                eprev: z(),
                ive: z(),
                flux: z(),
                ap,
                af: vec![1.0; len],
                cf: z(),
                cut: Vec::new(),
                solved,
                range,
                spans: Spans::default(),
            });
        }
        let mut comps: [Comp; 3] = comps.try_into().ok().expect("three components");
        for c in comps.iter_mut() {
            let (lay, ap) = (c.lay, &c.ap);
            c.spans = if c.solved {
                Spans::new(lay.m, |i, j, k| ap[lay.at(i, j, k)] > 0.0)
            } else {
                Spans::new(lay.m, |_, _, _| false)
            };
        }

        // padded theta: periodic wrap, zero in non-periodic ghosts
        let mut th = vec![0.0; lc];
        let theta = geometry.cell_fluid_fraction();
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    th[lay_c.at(i, j, k)] =
                        if geometry.is_fluid(grid.index(i, j, k)) { theta[grid.index(i, j, k)] } else { 0.0 };
                }
            }
        }
        fill_cell_ghosts(&lay_c, n, per, &mut th, |_, _| CellGhost::Value(0.0));
        // static inverse control volumes of the momentum nodes
        for (a, comp) in comps.iter_mut().enumerate() {
            let lay = comp.lay;
            let others = [(a + 1) % 3, (a + 2) % 3];
            for k in 0..lay.m[2] {
                for j in 0..lay.m[1] {
                    for i in 0..lay.m[0] {
                        let p = lay.at(i, j, k);
                        if comp.ap[p] <= 0.0 {
                            continue;
                        }
                        let q = [i, j, k];
                        let cp = lay_c.at(i, j, k);
                        let cm = cp - lay_c.s[a];
                        let mut vol = sv.dc(a, q[a] as isize);
                        for &b in &others {
                            vol *= sv.w(b, q[b] as isize);
                        }
                        comp.ive[p] = 1.0 / (vol * (0.5 * (th[cm] + th[cp])).max(0.5));
                    }
                }
            }
        }

        // the pressure unknowns: fluid cells with at least one flux-carrying face
        let mut mg_active = vec![false; cells];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = grid.index(i, j, k);
                    if !geometry.is_fluid(c) {
                        continue;
                    }
                    let mut open = false;
                    for (a, comp) in comps.iter().enumerate() {
                        if !comp.solved {
                            continue;
                        }
                        for s in 0..2 {
                            let mut q = [i, j, k];
                            q[a] += s;
                            let f = q[a];
                            let bnd = (f == 0 || f == n[a]) && !per[a];
                            let carries = !bnd || params.boundaries.get(a, (f == n[a]) as usize).is_open();
                            open |= carries && comp.ap[comp.lay.at(q[0], q[1], q[2])] > 0.0;
                        }
                    }
                    mg_active[c] = open;
                }
            }
        }
        // the flat y axis of 2D mode carries no pressure coupling: not periodic for the solver
        let mg = Multigrid::new(&grid, &mg_active, params.boundaries.periodic_axes(), params.pressure)?;
        let mut inv_area = vec![0.0; lc];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let (wx, wy, wz) = (grid.widths(0)[i], grid.widths(1)[j], grid.widths(2)[k]);
                    let mut s: Real = (wx * wy).max(wy * wz);
                    if !is2d {
                        s = s.max(wx * wz);
                    }
                    inv_area[lay_c.at(i, j, k)] = 1.0 / s;
                }
            }
        }
        let zc = || Column::filled(cells, 0.0);
        let nz = n[2] + 2 * GV + 2;
        let geometry_fluid: Vec<bool> = geometry.solid_mask().iter().map(|s| !s).collect();
        let nu_mol = params.kinematic_viscosity;
        let mut s = FluidSolver {
            grid,
            geometry,
            params,
            n,
            is2d,
            flat,
            per,
            lay_c,
            cell_spans: Spans::new(n, |i, j, k| geometry_fluid[i + n[0] * (j + n[1] * k)]),
            all_spans: Spans::full(n),
            sv,
            sp,
            comps,
            th,
            alpha_pad: vec![1.0; lc],
            drag_pad: vec![0.0; lc],
            fpad: [vec![0.0; lc], vec![0.0; lc], vec![0.0; lc]],
            kc: vec![nu_mol; lc],
            pd: vec![0.0; lc],
            inv_area,
            alpha_c: Column::filled(cells, 1.0),
            alpha_prev: Column::filled(cells, 1.0),
            force: [zc(), zc(), zc()],
            drag: zc(),
            vel: [zc(), zc(), zc()],
            p: zc(),
            p_dyn: zc(),
            grad_p: [zc(), zc(), zc()],
            visc: [zc(), zc(), zc()],
            dudt: [zc(), zc(), zc()],
            nu_sgs: zc(),
            k_sgs: zc(),
            mg,
            time: 0.0,
            steps: 0,
            dt_prev: 0.0,
            explicit_valid: false,
            part_arg: Vec::with_capacity(nz),
            part_sm: Vec::with_capacity(nz),
            phases: [0.0; PHASES.len()],
            capture_next: false,
            captured: None,
            rates: None,
        };
        s.build_cut_nodes();
        {
            // the multigrid's hierarchy follows the geometry's conductances, never the state
            let map = s.mg.fine_map();
            let len = map.lay.len();
            let mut st = [vec![0.0; len], vec![0.0; len], vec![0.0; len]];
            let mut sd = [vec![0.0; len], vec![0.0; len], vec![0.0; len]];
            {
                let [t0, t1, t2] = &mut st;
                let [d0, d1, d2] = &mut sd;
                let (t, d) = ([t0.as_mut_slice(), t1, t2], [d0.as_mut_slice(), d1, d2]);
                write_conductances(&s.grid, &s.sp, &s.comps, s.per, s.params.boundaries, map, true, t, d);
            }
            s.mg.set_strength([&st[0], &st[1], &st[2]], [&sd[0], &sd[1], &sd[2]]);
        }
        s.set_pd_ghosts();
        s.load_inputs()?;
        s.refresh(0.0);
        Ok(s)
    }

    // ------------------------------------------------------------------ access

    /// The grid.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// The cut-cell geometry.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }
    /// The parameters.
    pub fn params(&self) -> &FluidParams {
        &self.params
    }
    /// Simulated time [s].
    pub fn time(&self) -> Real {
        self.time
    }
    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }
    /// Wall time spent in each phase of [`FluidSolver::step`] since construction
    /// [s], named by [`PHASES`] (diagnostics: where the cost of a step goes).
    pub fn phase_times(&self) -> impl Iterator<Item = (&'static str, Real)> + '_ {
        PHASES.iter().copied().zip(self.phases.iter().copied())
    }

    /// Cells inside the per-row fluid ranges the cell loops sweep (the cost
    /// scale of a step; between the fluid-cell count and the box size).
    pub fn swept_cells(&self) -> usize {
        self.cell_spans.points
    }

    /// Records the pressure system (operator, right-hand side, tolerance) of the next
    /// step with a non-zero velocity scale, for [`FluidSolver::captured_pressure_system`]
    /// (benchmarks and solver comparisons; the step itself is unchanged).
    pub fn capture_pressure_system(&mut self) {
        self.capture_next = true;
    }

    /// The system recorded after [`FluidSolver::capture_pressure_system`], if a step has run since.
    pub fn captured_pressure_system(&self) -> Option<&PressureSystem> {
        self.captured.as_ref()
    }

    /// The pressure solver (levels, history of the last solve).
    pub fn multigrid(&self) -> &Multigrid {
        &self.mg
    }

    /// Fluid volume fraction alpha_c at the end of the coming step (t^{n+1}), per cell.
    pub fn alpha_c(&self) -> &Column<Real> {
        &self.alpha_c
    }
    /// Write access to alpha_c (t^{n+1}); values in fluid cells must lie in `[alpha_min, 1]`.
    pub fn alpha_c_mut(&mut self) -> &mut [Real] {
        self.alpha_c.as_mut_slice()
    }
    /// alpha_c at the start of the coming step (t^n). After each step it is set
    /// to alpha_c, so by default d(alpha)/dt = 0 unless the coupling writes a new alpha_c.
    pub fn alpha_c_prev(&self) -> &Column<Real> {
        &self.alpha_prev
    }
    /// Write access to alpha_c at t^n (e.g. to prescribe d(alpha)/dt in a test).
    pub fn alpha_c_prev_mut(&mut self) -> &mut [Real] {
        self.alpha_prev.as_mut_slice()
    }
    /// Explicit force density on the fluid along `axis` (0, 1, 2) [N/m^3], per cell.
    pub fn force_density(&self, axis: usize) -> &Column<Real> {
        &self.force[axis]
    }
    /// Write access to the explicit force density along `axis` (0, 1, 2) [N/m^3].
    pub fn force_density_mut(&mut self, axis: usize) -> &mut [Real] {
        self.force[axis].as_mut_slice()
    }
    /// Write access to `f_exp,x` [N/m^3].
    pub fn force_density_x_mut(&mut self) -> &mut [Real] {
        self.force_density_mut(0)
    }
    /// Write access to `f_exp,y` [N/m^3].
    pub fn force_density_y_mut(&mut self) -> &mut [Real] {
        self.force_density_mut(1)
    }
    /// Write access to `f_exp,z` [N/m^3].
    pub fn force_density_z_mut(&mut self) -> &mut [Real] {
        self.force_density_mut(2)
    }
    /// Implicit drag coefficient K >= 0 [kg/(m^3 s)]: the fluid feels `-K u`.
    pub fn drag_coeff(&self) -> &Column<Real> {
        &self.drag
    }
    /// Write access to K [kg/(m^3 s)].
    pub fn drag_coeff_mut(&mut self) -> &mut [Real] {
        self.drag.as_mut_slice()
    }

    /// Write access to all coupling inputs at once - alpha_c (t^{n+1}), the three
    /// force densities [N/m^3] and the drag coefficient K [kg/(m^3 s)] - with read
    /// access to the cell-centred velocity [m/s], for a coupling that fills them in
    /// one pass over the cells (the same rules as the single accessors apply).
    pub fn coupling_inputs_mut(&mut self) -> CouplingInputs<'_> {
        let [f0, f1, f2] = &mut self.force;
        let [v0, v1, v2] = &self.vel;
        CouplingInputs {
            alpha_c: self.alpha_c.as_mut_slice(),
            force_density: [f0.as_mut_slice(), f1.as_mut_slice(), f2.as_mut_slice()],
            drag_coeff: self.drag.as_mut_slice(),
            velocity: [v0.as_slice(), v1.as_slice(), v2.as_slice()],
        }
    }

    /// Cell-centred velocity x-component [m/s] (mean of the two face values).
    pub fn u(&self) -> &Column<Real> {
        &self.vel[0]
    }
    /// Cell-centred velocity y-component [m/s].
    pub fn v(&self) -> &Column<Real> {
        &self.vel[1]
    }
    /// Cell-centred velocity z-component [m/s].
    pub fn w(&self) -> &Column<Real> {
        &self.vel[2]
    }
    /// Cell-centred velocity component `axis` [m/s].
    pub fn velocity(&self, axis: usize) -> &Column<Real> {
        &self.vel[axis]
    }
    /// Full pressure `p = rho g.(x - x_ref) + p_dyn` at cell centres [Pa].
    pub fn p(&self) -> &Column<Real> {
        &self.p
    }
    /// Dynamic pressure (the part solved for) [Pa].
    pub fn p_dyn(&self) -> &Column<Real> {
        &self.p_dyn
    }
    /// Full-pressure gradient at cell centres [Pa/m] along `axis`
    /// (`rho g + grad p_dyn`; a particle feels `-V_p grad p`).
    pub fn grad_p(&self, axis: usize) -> &Column<Real> {
        &self.grad_p[axis]
    }
    /// Viscous (+ sub-grid) stress divergence per unit fluid volume at cell
    /// centres, `div(alpha tau) / alpha` [N/m^3], along `axis`.
    pub fn visc(&self, axis: usize) -> &Column<Real> {
        &self.visc[axis]
    }
    /// Fluid material acceleration `Du/Dt = du/dt + u.grad u` at cell centres [m/s^2].
    pub fn dudt(&self, axis: usize) -> &Column<Real> {
        &self.dudt[axis]
    }
    /// `grad_p(0)`: full-pressure gradient, x [Pa/m].
    pub fn grad_p_x(&self) -> &Column<Real> {
        &self.grad_p[0]
    }
    /// `grad_p(1)`: full-pressure gradient, y [Pa/m].
    pub fn grad_p_y(&self) -> &Column<Real> {
        &self.grad_p[1]
    }
    /// `grad_p(2)`: full-pressure gradient, z [Pa/m].
    pub fn grad_p_z(&self) -> &Column<Real> {
        &self.grad_p[2]
    }
    /// `visc(0)`: viscous stress divergence per fluid volume, x [N/m^3].
    pub fn visc_x(&self) -> &Column<Real> {
        &self.visc[0]
    }
    /// `visc(1)`: viscous stress divergence per fluid volume, y [N/m^3].
    pub fn visc_y(&self) -> &Column<Real> {
        &self.visc[1]
    }
    /// `visc(2)`: viscous stress divergence per fluid volume, z [N/m^3].
    pub fn visc_z(&self) -> &Column<Real> {
        &self.visc[2]
    }
    /// `dudt(0)`: material acceleration, x [m/s^2].
    pub fn dudt_x(&self) -> &Column<Real> {
        &self.dudt[0]
    }
    /// `dudt(1)`: material acceleration, y [m/s^2].
    pub fn dudt_y(&self) -> &Column<Real> {
        &self.dudt[1]
    }
    /// `dudt(2)`: material acceleration, z [m/s^2].
    pub fn dudt_z(&self) -> &Column<Real> {
        &self.dudt[2]
    }
    /// Sub-grid kinematic viscosity [m^2/s] (0 when laminar).
    pub fn nu_sgs(&self) -> &Column<Real> {
        &self.nu_sgs
    }
    /// Sub-grid kinetic energy estimate `k = (nu_sgs / (C_k Delta))^2`, `C_k = 0.094` [m^2/s^2].
    pub fn k_sgs(&self) -> &Column<Real> {
        &self.k_sgs
    }
    /// Face velocities normal to `axis` [m/s], flat face index
    /// [`crate::geometry::face_index`].
    pub fn face_velocity(&self, axis: usize) -> Vec<Real> {
        let c = &self.comps[axis];
        let m = c.lay.m;
        let mut out = vec![0.0; m[0] * m[1] * m[2]];
        for k in 0..m[2] {
            for j in 0..m[1] {
                for i in 0..m[0] {
                    out[i + m[0] * (j + m[1] * k)] = c.u[c.lay.at(i, j, k)];
                }
            }
        }
        out
    }

    /// Sets the face velocities from `f(position) -> velocity` sampled at each
    /// face centre (component normal to the face); zero where no unknown
    /// lives (solid, closed faces, walls). Resets the AB2 history.
    pub fn set_velocity<F: Fn(Vec3) -> Vec3 + Sync>(&mut self, f: F) -> Result<(), FvmError> {
        let n = self.n;
        for a in 0..3 {
            let grid = &self.grid;
            let per = self.per;
            let bcs = self.params.boundaries;
            let comp = &mut self.comps[a];
            if !comp.solved {
                continue;
            }
            let m = comp.lay.m;
            for k in 0..m[2] {
                for j in 0..m[1] {
                    for i in 0..m[0] {
                        let q = [i, j, k];
                        let mut x = Vec3::zeros();
                        for b in 0..3 {
                            x[b] = if b == a { grid.faces(b)[q[b]] } else { grid.centers(b)[q[b]] };
                        }
                        let idx = comp.lay.at(i, j, k);
                        let f_idx = q[a];
                        let wall =
                            (f_idx == 0 || f_idx == n[a]) && !per[a] && !bcs.get(a, (f_idx == n[a]) as usize).is_open();
                        let v = if comp.ap[idx] > 0.0 && !wall { f(x)[a] } else { 0.0 };
                        ensure!(v.is_finite(), FvmError::NonFinite { field: "initial velocity", cell: q });
                        comp.u[idx] = v;
                    }
                }
            }
            if per[a] {
                for k in 0..m[2] {
                    for j in 0..m[1] {
                        for i in 0..m[0] {
                            let q = [i, j, k];
                            if q[a] == n[a] {
                                let mut z = q;
                                z[a] = 0;
                                comp.u[comp.lay.at(i, j, k)] = comp.u[comp.lay.at(z[0], z[1], z[2])];
                            }
                        }
                    }
                }
            }
        }
        self.explicit_valid = false;
        self.load_inputs()?;
        self.refresh(0.0);
        Ok(())
    }

    // ---------------------------------------------------------------- stability

    /// (max over fluid cells of `sum_a max|u_a| / dx_a` [1/s], its flat cell index).
    pub(crate) fn max_rate(&mut self) -> (Real, usize) {
        let (lc, grid) = (self.lay_c, &self.grid);
        let comps = &self.comps;
        let is2d = self.is2d;
        let cs = &self.cell_spans;
        let th = &self.th;
        argmax_spans(cs, &mut self.part_arg, |k| {
            let mut best = (0.0, grid.index(0, 0, k));
            let mut rate = [0.0 as Real; ROW_CHUNK];
            for j in 0..cs.m[1] {
                let (lo, hi) = cs.row(j, k);
                let mut i0 = lo;
                while i0 < hi {
                    let i1 = hi.min(i0 + ROW_CHUNK);
                    let n = i1 - i0;
                    // the rate of every cell of the chunk (row slices, so it vectorises) ...
                    let r = &mut rate[..n];
                    r.fill(0.0);
                    for (a, c) in comps.iter().enumerate() {
                        if a == 1 && is2d {
                            continue;
                        }
                        let p0 = c.lay.at(i0, j, k);
                        let p1 = p0 + c.lay.s[a];
                        let (u0, u1) = (&c.u[p0..p0 + n], &c.u[p1..p1 + n]);
                        match a {
                            0 => {
                                let w = &grid.widths(0)[i0..i1];
                                for q in 0..n {
                                    r[q] += u0[q].abs().max(u1[q].abs()) / w[q];
                                }
                            }
                            _ => {
                                let w = grid.widths(a)[[j, j, k][a]];
                                for q in 0..n {
                                    r[q] += u0[q].abs().max(u1[q].abs()) / w;
                                }
                            }
                        }
                    }
                    // ... then the first maximum over the fluid cells, in cell order
                    let c0 = lc.at(i0, j, k);
                    for q in 0..n {
                        if th[c0 + q] <= 0.0 {
                            continue;
                        }
                        if r[q] > best.0 || r[q].is_nan() {
                            best = (r[q], grid.index(i0 + q, j, k));
                        }
                    }
                    i0 = i1;
                }
            }
            best
        })
    }

    /// (max over fluid cells of `nu_eff sum_a 4 / dx_a^2` [1/s], its flat cell index).
    pub(crate) fn max_viscous_rate(&mut self) -> (Real, usize) {
        let grid = &self.grid;
        let nu = self.params.kinematic_viscosity;
        let sgs = self.nu_sgs.as_slice();
        let (lc, th) = (self.lay_c, &self.th);
        let is2d = self.is2d;
        let cs = &self.cell_spans;
        argmax_spans(cs, &mut self.part_arg, |k| {
            let mut best = (0.0, grid.index(0, 0, k));
            let mut rate = [0.0 as Real; ROW_CHUNK];
            let wz = grid.widths(2)[k];
            let tz = 4.0 / (wz * wz);
            for j in 0..cs.m[1] {
                let (lo, hi) = cs.row(j, k);
                let wyj = grid.widths(1)[j];
                let tyj = 4.0 / (wyj * wyj);
                let mut i0 = lo;
                while i0 < hi {
                    let i1 = hi.min(i0 + ROW_CHUNK);
                    let n = i1 - i0;
                    let f0 = grid.index(i0, j, k);
                    let (wx, sg) = (&grid.widths(0)[i0..i1], &sgs[f0..f0 + n]);
                    let r = &mut rate[..n];
                    for q in 0..n {
                        // s = sum over the axes in order of 4 / w^2
                        let mut s = 0.0;
                        s += 4.0 / (wx[q] * wx[q]);
                        if !is2d {
                            s += tyj;
                        }
                        s += tz;
                        r[q] = (nu + sg[q]) * s;
                    }
                    let c0 = lc.at(i0, j, k);
                    for q in 0..n {
                        if th[c0 + q] > 0.0 && r[q] > best.0 {
                            best = (r[q], f0 + q);
                        }
                    }
                    i0 = i1;
                }
            }
            best
        })
    }

    /// `[max_rate, max_viscous_rate]` of the current state (cached until the state changes).
    pub(crate) fn rates(&mut self) -> [(Real, usize); 2] {
        if let Some(r) = self.rates {
            return r;
        }
        let r = [self.max_rate(), self.max_viscous_rate()];
        self.rates = Some(r);
        r
    }

    /// Largest stable time step [s]: `min(courant_max / max(sum |u|/dx),
    /// viscous_number_max * VISCOUS_LIMIT / max(nu_eff sum 4/dx^2), max_dt)`.
    pub fn stable_dt(&mut self) -> Real {
        let [(rate, _), (vrate, _)] = self.rates();
        let mut dt = self.params.max_dt;
        if rate > 0.0 {
            dt = dt.min(self.params.courant_max / rate);
        }
        if vrate > 0.0 {
            dt = dt.min(self.params.viscous_number_max * VISCOUS_LIMIT / vrate);
        }
        dt
    }

    /// One step with `dt = stable_dt()`.
    pub fn step_adaptive(&mut self) -> Result<FluidStepReport, FvmError> {
        let dt = self.stable_dt();
        self.step(dt)
    }

    // --------------------------------------------------------------------- step

    /// Advances the fluid by `dt` [s] (t^n -> t^{n+1}).
    ///
    /// Uses the current inputs: `alpha_c` (t^{n+1}), `alpha_c_prev` (t^n),
    /// force density and drag coefficient. On error the state is unchanged
    /// (nothing is committed).
    pub fn step(&mut self, dt: Real) -> Result<FluidStepReport, FvmError> {
        // run the whole step on a rayon worker: nested parallel loops then cost no
        // cross-thread hand-off each, which dominates on small grids
        rayon::scope(|_| self.step_inner(dt))
    }

    fn step_inner(&mut self, dt: Real) -> Result<FluidStepReport, FvmError> {
        let t0 = Instant::now();
        ensure!(dt.is_finite() && dt > 0.0, FvmError::InvalidTimeStep { dt });
        let [(rate, rc), (vrate, vc)] = self.rates();
        let courant = rate * dt;
        let courant_cell = self.grid.ijk(rc);
        ensure!(
            courant <= COURANT_LIMIT,
            FvmError::CourantAboveLimit { cell: courant_cell, courant, limit: COURANT_LIMIT, dt }
        );
        let viscous_number = vrate * dt;
        ensure!(
            viscous_number <= VISCOUS_LIMIT,
            FvmError::ViscousNumberAboveLimit {
                cell: self.grid.ijk(vc),
                number: viscous_number,
                limit: VISCOUS_LIMIT,
                dt
            }
        );
        let mut clock = Clock::start();
        clock.lap(&mut self.phases[0]);
        self.load_inputs()?;
        clock.lap(&mut self.phases[1]);
        if !self.explicit_valid {
            self.refresh_explicit();
            for c in self.comps.iter_mut() {
                c.eprev.copy_from_slice(&c.e);
            }
            self.dt_prev = 0.0;
            self.explicit_valid = true;
        }
        // AB2 weights for variable steps; forward Euler without history
        let (c1, c0) = if self.dt_prev > 0.0 {
            let ratio = dt / self.dt_prev;
            (1.0 + 0.5 * ratio, -0.5 * ratio)
        } else {
            (1.0, 0.0)
        };
        self.predictor(dt, c1, c0);
        clock.lap(&mut self.phases[2]);
        let t1 = Instant::now();
        self.poisson_coefficients();
        clock.lap(&mut self.phases[3]);
        self.mg.update_coefficients()?;
        clock.lap(&mut self.phases[4]);
        let (uref, defect) = self.poisson_rhs(dt);
        let tol = self.params.pressure.tolerance;
        if self.capture_next && uref > 0.0 {
            self.captured = Some(self.mg.capture_system(tol * uref, uref));
            self.capture_next = false;
        }
        let pressure = if uref > 0.0 {
            self.mg.solve_padded(tol * uref, uref)?
        } else {
            self.mg.rhs_mut().fill(0.0);
            let r = self.mg.solve_padded(0.0, 1.0);
            r.unwrap_or_default()
        };
        clock.lap(&mut self.phases[5]);
        self.correct()?;
        let cont = self.continuity_residual(dt);
        let continuity_residual = if uref > 0.0 { cont / uref } else { cont };
        clock.lap(&mut self.phases[6]);
        let t2 = Instant::now();
        // commit
        for c in self.comps.iter_mut() {
            std::mem::swap(&mut c.u, &mut c.us);
            // E^n becomes the history; the explicit operator below writes E^{n+1}
            std::mem::swap(&mut c.e, &mut c.eprev);
        }
        {
            let phi = self.mg.solution();
            let map = self.mg.fine_map();
            let (th, lc) = (&self.th, self.lay_c);
            let pp = SyncPtr(self.pd.as_mut_ptr());
            let cs = &self.cell_spans;
            cs.par_k(|k| {
                for j in 0..cs.m[1] {
                    let (lo, hi) = cs.row(j, k);
                    for i in lo..hi {
                        let c = lc.at(i, j, k);
                        if th[c] > 0.0 {
                            // SAFETY: slab k is written by this task only.
                            unsafe { pp.write(c, pp.read(c) + phi[map.at(i, j, k)]) };
                        }
                    }
                }
            });
        }
        self.set_pd_ghosts();
        let alpha = self.alpha_c.as_slice();
        self.alpha_prev.as_mut_slice().copy_from_slice(alpha);
        self.time += dt;
        self.steps += 1;
        self.dt_prev = dt;
        clock.lap(&mut self.phases[7]);
        let t3 = Instant::now();
        self.refresh_explicit();
        self.explicit_valid = true;
        clock.lap(&mut self.phases[8]);
        self.outputs(dt, false);
        clock.lap(&mut self.phases[9]);
        let t4 = Instant::now();
        self.phases[10] += (t4 - t0).as_secs_f64();
        Ok(FluidStepReport {
            dt,
            time: self.time,
            courant,
            courant_cell,
            viscous_number,
            pressure,
            velocity_scale: uref,
            continuity_residual,
            closed_volume_defect: defect,
            time_momentum_s: (t1 - t0).as_secs_f64() + (t4 - t3).as_secs_f64(),
            time_pressure_s: (t2 - t1).as_secs_f64(),
        })
    }

    /// Recomputes LES viscosity, fluxes, explicit terms and all cell outputs
    /// from the committed velocity (`dt > 0`: Du/Dt uses the previous cell velocity).
    fn refresh(&mut self, dt: Real) {
        if dt <= 0.0 {
            // no history: the next step starts with forward Euler
            self.dt_prev = 0.0;
        }
        self.refresh_explicit();
        self.explicit_valid = true;
        // outside a step (construction, new initial field): every cell, solid ones included
        self.outputs(dt, true);
    }

    /// Ghosts, LES, fluxes and the explicit operator at the current level.
    pub(crate) fn refresh_explicit(&mut self) {
        // the velocity (and with it the sub-grid viscosity) has changed
        self.rates = None;
        for a in 0..3 {
            self.fill_velocity_ghosts(a);
        }
        self.les();
        self.compute_kc();
        for a in 0..3 {
            self.compute_flux(a);
        }
        for a in 0..3 {
            self.explicit_terms(a);
        }
    }

    /// Copies the coupling inputs into padded arrays (with ghosts), checking
    /// them on fluid cells; computes alpha at the faces.
    pub(crate) fn load_inputs(&mut self) -> Result<(), FvmError> {
        let n = self.n;
        let lc = self.lay_c;
        let amin = self.params.alpha_min;
        let grid = &self.grid;
        let th = &self.th;
        let cs = &self.cell_spans;
        let checks: [(&'static str, &[Real], Real, Real); 6] = [
            ("alpha_c", self.alpha_c.as_slice(), amin, 1.0 + 1e-9),
            ("alpha_c_prev", self.alpha_prev.as_slice(), amin, 1.0 + 1e-9),
            ("force_density_x", self.force[0].as_slice(), -Real::MAX, Real::MAX),
            ("force_density_y", self.force[1].as_slice(), -Real::MAX, Real::MAX),
            ("force_density_z", self.force[2].as_slice(), -Real::MAX, Real::MAX),
            ("drag_coeff", self.drag.as_slice(), 0.0, Real::MAX),
        ];
        for (name, v, _, _) in checks.iter() {
            ensure!(
                v.len() == grid.cells(),
                FvmError::SizeMismatch { what: name, expected: grid.cells(), got: v.len() }
            );
        }
        // one pass: copy into the padded arrays, remember the first bad cell per slab
        let (ap, dp) = (SyncPtr(self.alpha_pad.as_mut_ptr()), SyncPtr(self.drag_pad.as_mut_ptr()));
        let fp = [
            SyncPtr(self.fpad[0].as_mut_ptr()),
            SyncPtr(self.fpad[1].as_mut_ptr()),
            SyncPtr(self.fpad[2].as_mut_ptr()),
        ];
        let bad = (0..n[2])
            .into_par_iter()
            .with_min_len(cs.min_slabs())
            .map(|k| {
                let mut first: Option<(usize, usize)> = None; // (flat cell, check index)
                for j in 0..n[1] {
                    let (lo, hi) = cs.row(j, k);
                    for i in lo..hi {
                        let cc = lc.at(i, j, k);
                        if th[cc] <= 0.0 {
                            continue;
                        }
                        let c = grid.index(i, j, k);
                        for (q, (_, v, lo_, hi_)) in checks.iter().enumerate() {
                            let x = v[c];
                            if !(x >= *lo_ && x <= *hi_) && first.is_none() {
                                first = Some((c, q));
                            }
                        }
                        // SAFETY: slab k of every padded array is written by this task only.
                        unsafe {
                            ap.write(cc, checks[0].1[c]);
                            dp.write(cc, checks[5].1[c]);
                            for a in 0..3 {
                                fp[a].write(cc, checks[2 + a].1[c]);
                            }
                        }
                    }
                }
                first
            })
            .reduce(
                || None,
                |x, y| match (x, y) {
                    (Some(a), Some(b)) => Some(if a.0 <= b.0 { a } else { b }),
                    (a, b) => a.or(b),
                },
            );
        if let Some((c, q)) = bad {
            let (name, v, lo, hi) = checks[q];
            return Err(FvmError::InvalidField { field: name, cell: grid.ijk(c), value: v[c], min: lo, max: hi });
        }
        let per = self.per;
        fill_cell_ghosts(&lc, n, per, &mut self.alpha_pad, |_, _| CellGhost::ZeroGradient);
        fill_cell_ghosts(&lc, n, per, &mut self.drag_pad, |_, _| CellGhost::ZeroGradient);
        for a in 0..3 {
            fill_cell_ghosts(&lc, n, per, &mut self.fpad[a], |_, _| CellGhost::ZeroGradient);
        }
        // alpha at faces (solid-aware mean of the two cells)
        for a in 0..3 {
            let comp = &mut self.comps[a];
            if !comp.solved {
                continue;
            }
            let (th, al) = (&self.th, &self.alpha_pad);
            let afp = SyncPtr(comp.af.as_mut_ptr());
            let dm = lc.s[a];
            for_node_rows(&comp.lay, &comp.spans, comp.full_range(), |p0, i0, i1, j, k| {
                let (n, cp) = (i1 - i0, lc.at(i0, j, k));
                let (thp, thm, alp, alm) =
                    (&th[cp..cp + n], &th[cp - dm..cp - dm + n], &al[cp..cp + n], &al[cp - dm..cp - dm + n]);
                // SAFETY: each row is visited by one task.
                let out = unsafe { afp.slice(p0, n) };
                for q in 0..n {
                    out[q] = face_mean(thm[q], thp[q], alm[q], alp[q], 1.0);
                }
            });
        }
        Ok(())
    }

    /// Dynamic-pressure ghosts: the open-boundary value, periodic copies, or zero gradient.
    pub(crate) fn set_pd_ghosts(&mut self) {
        let bcs = self.params.boundaries;
        let is2d = self.is2d;
        fill_cell_ghosts(&self.lay_c, self.n, self.per, &mut self.pd, |a, s| match bcs.get(a, s) {
            BoundaryCondition::Open { p_dyn } if !(is2d && a == 1) => CellGhost::Value(p_dyn),
            _ => CellGhost::ZeroGradient,
        });
    }

    /// Boundary nodes: walls 0, open zero-gradient u* (c_f from the boundary cell), periodic copies.
    pub(crate) fn boundary_predictor(&mut self, dt: Real) {
        let n = self.n;
        let inv_rho = 1.0 / self.params.density;
        let lc = self.lay_c;
        let bcs = self.params.boundaries;
        for a in 0..3 {
            let comp = &mut self.comps[a];
            if !comp.solved {
                continue;
            }
            let lay = comp.lay;
            let m = lay.m;
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for jc in 0..m[c] {
                for jb in 0..m[b] {
                    let mut q = [0usize; 3];
                    q[b] = jb;
                    q[c] = jc;
                    let at = |q: [usize; 3]| lay.at(q[0], q[1], q[2]);
                    if self.per[a] {
                        let mut qn = q;
                        qn[a] = n[a];
                        let (i0, i1) = (at(q), at(qn));
                        comp.us[i1] = comp.us[i0];
                        comp.cf[i1] = comp.cf[i0];
                        continue;
                    }
                    for side in 0..2 {
                        let mut qb = q;
                        qb[a] = if side == 0 { 0 } else { n[a] };
                        let ib = at(qb);
                        match bcs.get(a, side) {
                            BoundaryCondition::Open { .. } if comp.ap[ib] > 0.0 => {
                                let mut qi = qb;
                                qi[a] = if side == 0 { 1 } else { n[a] - 1 };
                                let mut qc = qb;
                                if side == 1 {
                                    qc[a] -= 1;
                                }
                                let cell = lc.at(qc[0], qc[1], qc[2]);
                                let alpha = comp.af[ib];
                                let d = alpha / dt + self.drag_pad[cell] * inv_rho;
                                comp.us[ib] = if n[a] > 1 { comp.us[at(qi)] } else { comp.u[ib] };
                                comp.cf[ib] = alpha * inv_rho / d;
                            }
                            _ => {
                                comp.us[ib] = 0.0;
                                comp.cf[ib] = 0.0;
                            }
                        }
                    }
                }
            }
        }
    }

    /// Fine-level conductances T_f = A S alpha c / d and Dirichlet terms.
    fn poisson_coefficients(&mut self) {
        let map = self.mg.fine_map();
        let (t, tdir) = self.mg.fine_coefficients_mut();
        write_conductances(&self.grid, &self.sp, &self.comps, self.per, self.params.boundaries, map, false, t, tdir);
    }

    /// `div[q]` = theta V dalpha/dt + sum_f A S alpha u* and `src[q]` = theta V dalpha/dt
    /// [m^3/s] of the cells `(lo + q, j, k)` of one row (every cell of the range; the
    /// caller uses the fluid ones). Contiguous row slices, so it vectorises; each
    /// value is computed with the same operations in the same order as cell by cell.
    #[inline(always)]
    fn divergence_row(&self, j: usize, k: usize, lo: usize, hi: usize, dt: Real, div: &mut [Real], src: &mut [Real]) {
        let grid = &self.grid;
        let n = hi - lo;
        let (wx, wy, wz) = (&grid.widths(0)[lo..hi], grid.widths(1)[j], grid.widths(2)[k]);
        let f0 = grid.index(lo, j, k);
        let (alpha, alpha0) = (&self.alpha_c.as_slice()[f0..f0 + n], &self.alpha_prev.as_slice()[f0..f0 + n]);
        let c0 = self.lay_c.at(lo, j, k);
        let th = &self.th[c0..c0 + n];
        let (div, src) = (&mut div[..n], &mut src[..n]);
        for q in 0..n {
            let v = th[q] * (wx[q] * wy * wz) * (alpha[q] - alpha0[q]) / dt;
            src[q] = v;
            div[q] = v;
        }
        for (a, comp) in self.comps.iter().enumerate() {
            if !comp.solved {
                continue;
            }
            let p0 = comp.lay.at(lo, j, k);
            let p1 = p0 + comp.lay.s[a];
            let (ap0, af0, u0) = (&comp.ap[p0..p0 + n], &comp.af[p0..p0 + n], &comp.us[p0..p0 + n]);
            let (ap1, af1, u1) = (&comp.ap[p1..p1 + n], &comp.af[p1..p1 + n], &comp.us[p1..p1 + n]);
            // s = widths((a + 1) % 3) * widths((a + 2) % 3), in that order
            match a {
                0 => {
                    let s = wy * wz;
                    for q in 0..n {
                        div[q] += s * (ap1[q] * af1[q] * u1[q] - ap0[q] * af0[q] * u0[q]);
                    }
                }
                1 => {
                    for q in 0..n {
                        let s = wz * wx[q];
                        div[q] += s * (ap1[q] * af1[q] * u1[q] - ap0[q] * af0[q] * u0[q]);
                    }
                }
                _ => {
                    for q in 0..n {
                        let s = wx[q] * wy;
                        div[q] += s * (ap1[q] * af1[q] * u1[q] - ap0[q] * af0[q] * u0[q]);
                    }
                }
            }
        }
    }

    /// Writes b = -(sum_f A S alpha u* + theta V dalpha/dt) into the solver and
    /// returns (velocity scale, net source of closed regions).
    fn poisson_rhs(&mut self, dt: Real) -> (Real, Real) {
        let lc = self.lay_c;
        let mut partials = std::mem::take(&mut self.part_sm);
        // max |u*| over the faces
        let mut umax: Real = 0.0;
        for c in self.comps.iter() {
            if !c.solved {
                continue;
            }
            let (us, ap) = (&c.us, &c.ap);
            let m = c
                .spans
                .sum_max_k(&mut partials, |k| {
                    let mut m: Real = 0.0;
                    for j in 0..c.lay.m[1] {
                        let (lo, hi) = c.spans.row(j, k);
                        let row = c.lay.at(0, j, k);
                        for p in row + lo..row + hi {
                            if ap[p] > 0.0 {
                                m = m.max(us[p].abs());
                            }
                        }
                    }
                    (0.0, m)
                })
                .1;
            umax = umax.max(m);
        }
        let mut b = std::mem::take(self.mg.rhs_mut());
        let bp = SyncPtr(b.as_mut_ptr());
        let (sum, smax) = {
            let invd = self.mg.fine_inv_diag();
            let map = self.mg.fine_map();
            let (inv_area, th) = (&self.inv_area, &self.th);
            let cs = &self.cell_spans;
            let this = &*self;
            cs.sum_max_k(&mut partials, |k| {
                let (mut smax, mut sum): (Real, Real) = (0.0, 0.0);
                let (mut div, mut src) = ([0.0 as Real; ROW_CHUNK], [0.0 as Real; ROW_CHUNK]);
                for j in 0..cs.m[1] {
                    let (lo, hi) = cs.row(j, k);
                    let mut i0 = lo;
                    while i0 < hi {
                        let i1 = hi.min(i0 + ROW_CHUNK);
                        this.divergence_row(j, k, i0, i1, dt, &mut div, &mut src);
                        for i in i0..i1 {
                            let cc = lc.at(i, j, k);
                            let mut val = 0.0;
                            if th[cc] > 0.0 {
                                smax = smax.max(src[i - i0].abs() * inv_area[cc]);
                                if invd[map.at(i, j, k)] != 0.0 {
                                    val = -div[i - i0];
                                }
                            }
                            sum += val;
                            // SAFETY: cell (i, j, k) is written by the task of slab k only.
                            unsafe { bp.write(map.at(i, j, k), val) };
                        }
                        i0 = i1;
                    }
                }
                (sum, smax)
            })
        };
        self.part_sm = partials;
        *self.mg.rhs_mut() = b;
        // closed-region net source (before the solver's projection)
        let defect = if self.mg.closed_regions() > 0 { sum.abs() } else { 0.0 };
        (umax.max(smax), defect)
    }

    /// u = u* - c grad phi on every flux-carrying face; checks for non-finite values.
    fn correct(&mut self) -> Result<(), FvmError> {
        let map = self.mg.fine_map();
        let phi = self.mg.solution();
        let sp = &self.sp;
        for a in 0..3 {
            let comp = &mut self.comps[a];
            if !comp.solved {
                continue;
            }
            let cf = &comp.cf;
            // one periodic cell along a: the face couples the cell to itself, grad phi = 0
            let flat_axis = self.per[a] && self.n[a] == 1;
            let up = SyncPtr(comp.us.as_mut_ptr());
            let dm = map.stride(a);
            let sp_ = &comp.spans;
            let lay = comp.lay;
            let range = comp.full_range();
            let bad = (0..lay.m[2])
                .into_par_iter()
                .with_min_len(sp_.min_slabs())
                .map(|k| {
                    for j in range[1][0]..range[1][1] {
                        let (lo, hi) = sp_.row(j, k);
                        for i in lo.max(range[0][0])..hi.min(range[0][1]) {
                            let p = lay.at(i, j, k);
                            let c = cf[p];
                            // SAFETY: slab k is written by this task only.
                            unsafe {
                                if c > 0.0 && !flat_axis {
                                    let cp = map.at(i, j, k);
                                    let cm = cp - dm;
                                    let fa = [i, j, k][a] as isize;
                                    up.write(p, up.read(p) - c * (phi[cp] - phi[cm]) / sp.dc(a, fa));
                                }
                                if !up.read(p).is_finite() {
                                    return Some([i, j, k]);
                                }
                            }
                        }
                    }
                    None
                })
                .reduce(|| None, |x, y| x.or(y));
            if let Some(cell) = bad {
                return Err(FvmError::NonFinite { field: ["u", "v", "w"][a], cell });
            }
        }
        Ok(())
    }

    /// max_c |theta V dalpha/dt + sum_f A S alpha u| / S_c with the corrected velocity [m/s].
    fn continuity_residual(&mut self, dt: Real) -> Real {
        let lc = self.lay_c;
        let mut partials = std::mem::take(&mut self.part_sm);
        let m = {
            let (inv_area, th) = (&self.inv_area, &self.th);
            let cs = &self.cell_spans;
            let this = &*self;
            cs.sum_max_k(&mut partials, |k| {
                let mut mx: Real = 0.0;
                let (mut div, mut src) = ([0.0 as Real; ROW_CHUNK], [0.0 as Real; ROW_CHUNK]);
                for j in 0..cs.m[1] {
                    let (lo, hi) = cs.row(j, k);
                    let mut i0 = lo;
                    while i0 < hi {
                        let i1 = hi.min(i0 + ROW_CHUNK);
                        this.divergence_row(j, k, i0, i1, dt, &mut div, &mut src);
                        for i in i0..i1 {
                            let cc = lc.at(i, j, k);
                            if th[cc] > 0.0 {
                                mx = mx.max(div[i - i0].abs() * inv_area[cc]);
                            }
                        }
                        i0 = i1;
                    }
                }
                (0.0, mx)
            })
            .1
        };
        self.part_sm = partials;
        m
    }
}

/// Writes the pressure conductances `T_f = A_f S_f alpha_f c_f / d_f` of every
/// flux-carrying face into `t` (per physical axis, multigrid layout `map`) and the
/// Dirichlet ones of open boundary faces into `tdir`; `geometric`: with
/// `alpha_f c_f = 1` (the geometry's conductances, the multigrid's strength).
#[allow(clippy::too_many_arguments)]
fn write_conductances(
    grid: &Grid,
    sp: &Spacing,
    comps: &[Comp; 3],
    per: [bool; 3],
    bcs: crate::params::Boundaries,
    map: FineMap,
    geometric: bool,
    t: [&mut [Real]; 3],
    tdir: [&mut [Real]; 3],
) {
    let n = grid.n();
    for a in 0..3 {
        let comp = &comps[a];
        if !comp.solved {
            continue;
        }
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let tp = SyncPtr(t[a].as_mut_ptr());
        let coef = |p: usize| if geometric { 1.0 } else { comp.af[p] * comp.cf[p] };
        let (wb, wc) = (grid.widths(b), grid.widths(c));
        let stride_x = map.stride(0);
        for_node_rows(&comp.lay, &comp.spans, comp.full_range(), |p0, i0, i1, j, k| {
            let mut out = map.at(i0, j, k);
            for (q, i) in (i0..i1).enumerate() {
                let p = p0 + q;
                let qq = [i, j, k];
                let fa = qq[a];
                let v = if (fa == 0 || fa == n[a]) && (!per[a] || n[a] == 1) {
                    0.0
                } else {
                    let s = wb[qq[b]] * wc[qq[c]];
                    comp.ap[p] * s * coef(p) / sp.dc(a, fa as isize)
                };
                // SAFETY: each face is visited by one task (the multigrid layout is a
                // permutation of the cells: consecutive x are `stride_x` apart).
                unsafe { tp.write(out, v) };
                out += stride_x;
            }
        });
        if per[a] {
            continue;
        }
        for side in 0..2 {
            if !bcs.get(a, side).is_open() {
                continue;
            }
            for jc in 0..n[c] {
                for jb in 0..n[b] {
                    let mut q = [0usize; 3];
                    q[b] = jb;
                    q[c] = jc;
                    q[a] = if side == 0 { 0 } else { n[a] };
                    let pidx = comp.lay.at(q[0], q[1], q[2]);
                    let s = grid.widths(b)[jb] * grid.widths(c)[jc];
                    let tv = comp.ap[pidx] * s * coef(pidx) / sp.dc(a, q[a] as isize);
                    if side == 1 {
                        q[a] -= 1;
                    }
                    tdir[a][map.at(q[0], q[1], q[2])] = tv;
                }
            }
        }
    }
}

/// Lap timer of the phases of a step.
struct Clock(Instant);
impl Clock {
    fn start() -> Clock {
        Clock(Instant::now())
    }
    fn lap(&mut self, acc: &mut Real) {
        let now = Instant::now();
        *acc += (now - self.0).as_secs_f64();
        self.0 = now;
    }
}

/// Mean of a cell quantity at a face between cells m and p, using only fluid
/// cells (`th > 0`); `none` when neither is fluid.
#[inline(always)]
pub(crate) fn face_mean(thm: Real, thp: Real, vm: Real, vp: Real, none: Real) -> Real {
    match (thm > 0.0, thp > 0.0) {
        (true, true) => 0.5 * (vm + vp),
        (true, false) => vm,
        (false, true) => vp,
        (false, false) => none,
    }
}
