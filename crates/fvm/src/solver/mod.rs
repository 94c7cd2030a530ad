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
//!
//! This file holds the solver's state, construction and accessors; `step`
//! the step in order, `stability` the Courant and viscous limits and the
//! adaptive step, `pressure` the Poisson problem (conductances, right-hand
//! side, correction, continuity residual), `refresh` what a committed
//! velocity gives once per state (LES viscosity, fluxes, explicit terms,
//! cell outputs).

use crate::error::{ensure, FvmError};
use crate::geometry::{face_index, Geometry};
use crate::ghosts::{fill_cell_ghosts, CellGhost};
use crate::grid::{Grid, Layout, Spacing};
use crate::momentum::CutNode;
use crate::multigrid::{FineMap, MgReport, Multigrid};
use crate::par::{argmax_slabs, Spans, SyncPtr};
use crate::params::{BoundaryCondition, FluidParams};
use crate::pressure_system::PressureSystem;
use crate::{COURANT_LIMIT, VISCOUS_LIMIT};
use ifprs_core::{Column, Real, Vec3};
use rayon::prelude::*;
use std::time::Instant;

mod pressure;
mod refresh;
mod stability;
mod step;

use pressure::write_conductances;

/// Ghost layers of the face (velocity) arrays.
pub(crate) const GV: usize = 2;

/// `max(m, max_q value(q))` over the `q < mask.len()` with `mask[q] > 0` (`m` where
/// none), for values `>= 0` (or NaN), in four lanes so the loop vectorises. A maximum is
/// exact and does not depend on the order it visits the values in, so this equals the
/// scalar left-to-right loop bit for bit (`f64::max` skips a NaN either way; a masked-out
/// value counts as 0, which never exceeds `m >= 0`).
#[inline(always)]
pub(crate) fn masked_max<V: Fn(usize) -> Real>(m: Real, mask: &[Real], value: V) -> Real {
    let n = mask.len();
    let mut acc = [m; 4];
    let body = n - n % 4;
    for q in (0..body).step_by(4) {
        for l in 0..4 {
            let a = if mask[q + l] > 0.0 { value(q + l) } else { 0.0 };
            acc[l] = acc[l].max(a);
        }
    }
    for q in body..n {
        let a = if mask[q] > 0.0 { value(q) } else { 0.0 };
        acc[0] = acc[0].max(a);
    }
    (acc[0].max(acc[1])).max(acc[2].max(acc[3]))
}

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

/// Every fluid cell an inflow face opens into must connect, through open
/// faces, to a cell of an open boundary face with open area: otherwise the
/// closed region's pressure solve (pure Neumann, made compatible by removing
/// the net source) would silently delete the water the inflow brings.
fn check_inflow_reaches_an_outlet(
    geometry: &Geometry,
    bcs: &crate::params::Boundaries,
    n: [usize; 3],
    per: [bool; 3],
) -> Result<(), FvmError> {
    if !(0..3).any(|a| (0..2).any(|s| bcs.get(a, s).is_inflow())) {
        return Ok(());
    }
    let cell = |q: [usize; 3]| q[0] + n[0] * (q[1] + n[1] * q[2]);
    let ap = |a: usize, q: [usize; 3]| geometry.face_aperture(a)[face_index(n, a, q[0], q[1], q[2])];
    // the cells behind the open area of the faces of one kind
    let behind = |want: fn(&BoundaryCondition) -> bool| {
        let mut out = Vec::new();
        for a in 0..3 {
            if per[a] {
                continue;
            }
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            for side in 0..2 {
                if !want(&bcs.get(a, side)) {
                    continue;
                }
                for jc in 0..n[c] {
                    for jb in 0..n[b] {
                        let mut q = [0; 3];
                        q[b] = jb;
                        q[c] = jc;
                        q[a] = if side == 0 { 0 } else { n[a] };
                        if ap(a, q) > 0.0 {
                            if side == 1 {
                                q[a] -= 1;
                            }
                            out.push(cell(q));
                        }
                    }
                }
            }
        }
        out
    };
    let outlet = behind(BoundaryCondition::is_open);
    let mut reached = vec![false; n[0] * n[1] * n[2]];
    let mut queue = outlet.clone();
    for &c in &outlet {
        reached[c] = true;
    }
    while let Some(c) = queue.pop() {
        let q = [c % n[0], (c / n[0]) % n[1], c / (n[0] * n[1])];
        for a in 0..3 {
            for up in [false, true] {
                // the face between q and its neighbour along a, and the neighbour
                let (face, nb) = if up {
                    let mut f = q;
                    f[a] += 1;
                    let mut nb = q;
                    nb[a] = if q[a] + 1 < n[a] {
                        q[a] + 1
                    } else if per[a] {
                        0
                    } else {
                        continue;
                    };
                    (f, nb)
                } else {
                    let mut nb = q;
                    nb[a] = if q[a] > 0 {
                        q[a] - 1
                    } else if per[a] {
                        n[a] - 1
                    } else {
                        continue;
                    };
                    (q, nb)
                };
                let k = cell(nb);
                if !reached[k] && ap(a, face) > 0.0 {
                    reached[k] = true;
                    queue.push(k);
                }
            }
        }
    }
    ensure!(
        behind(BoundaryCondition::is_inflow).iter().all(|&c| reached[c]),
        FvmError::InvalidBoundaries {
            reason: "an inflow face opens into fluid that no open face with open area drains (the volume it brings cannot leave)"
        }
    );
    Ok(())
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
    /// Whether the change `alpha_c - alpha_c_prev` a step sees happened during the
    /// step before it ([`FluidSolver::set_alpha_change_lagged`]).
    pub(crate) alpha_lagged: bool,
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
        check_inflow_reaches_an_outlet(&geometry, &params.boundaries, n, per)?;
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
            alpha_lagged: false,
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

    /// Declares when the fluid fraction changes: `false` (the default), `alpha_c`
    /// is the fraction at the end of the step being taken, so `dalpha/dt =
    /// (alpha_c - alpha_c_prev) / dt`; `true`, the change between the `alpha_c` of
    /// two consecutive steps happened during the earlier step (a coupling that
    /// spreads the particles where the last DEM advance left them), so the rate is
    /// that change over the earlier step's length. With steps of equal length the two
    /// are the same; with unequal ones only the second is the particles' rate (a step
    /// cut a thousandfold would otherwise see a thousand times their rate of change,
    /// and the projection's pressure would throw them: docs/verification.md,
    /// "Sliver steps").
    pub fn set_alpha_change_lagged(&mut self, lagged: bool) {
        self.alpha_lagged = lagged;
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
