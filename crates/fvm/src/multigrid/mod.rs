//! Multigrid for the masked, variable-coefficient pressure Poisson equation.
//!
//! Owns [`Multigrid`]: a structured fine level with a red-black Gauss-Seidel
//! smoother ([`fine`], row kernels in [`simd`]), a hierarchy of coarse levels
//! made of aggregates ([`aggregate`] builds it, [`coarse`] holds and smooths
//! it), the direct solve of the coarsest level ([`direct`]) and the Krylov
//! wrapper, CG preconditioned by one symmetric V-cycle ([`pcg`]).
//!
//! The equation on every level is, for each unknown `c`,
//!
//! ```text
//!   sum_f T_f (phi_c - phi_nb(f)) + T_dir,c phi_c = b_c
//! ```
//!
//! with face conductances `T_f >= 0` (the fluid solver uses
//! `T_f = A_f S_f alpha_f c_f / d_f`, aperture times area times fluid fraction
//! times the velocity-correction coefficient over the centre distance) and
//! Dirichlet conductances `T_dir` at open boundaries (phi = 0 on the face).
//! The operator is symmetric positive (semi-)definite.
//!
//! Coarse levels: each is made of aggregates of the unknowns of the level below
//! that lie in one 2 x 2 x 2 block of it and are connected through strong open
//! faces (see [`aggregate`] for why, and for the coarse conductances, which are
//! rediscretised from the fine ones). Restriction sums the children's residuals,
//! prolongation adds the aggregate's correction to every child (transposes of
//! each other); the V-cycle is symmetric (pre-smoothing in colour order,
//! post-smoothing in reverse), so it is a valid CG preconditioner. The hierarchy
//! is built once, from the strength conductances given by
//! [`Multigrid::set_strength`] (the geometry's in the fluid solver; the first
//! coefficients set otherwise); each coefficient update recomputes the coarse
//! operators from the fine conductances along that fixed hierarchy.
//!
//! Null space: a connected group of fluid cells that touches no Dirichlet
//! boundary (a closed box) is pure Neumann. Its right-hand side is projected
//! to zero sum before solving and its solution to zero mean after; on the
//! coarsest level every such group gets a rank-one term `s e e^T` so the
//! Cholesky factorisation exists and solves the singular system on its range.
//!
//! It must not know about velocities or the fluid equations.

pub(crate) mod aggregate;
pub(crate) mod coarse;
pub(crate) mod cycle;
pub use cycle::VCYCLE_PARTS;
pub(crate) mod direct;
pub(crate) mod fine;
pub(crate) mod pcg;
pub(crate) mod simd;

use crate::error::FvmError;
use crate::geometry::{face_index, Geometry};
use crate::grid::Grid;
use crate::params::{Boundaries, MultigridParams};
use crate::pressure_system::PressureSystem;
use cycle::Hierarchy;
use fine::Fine;
pub(crate) use fine::FineMap;
use ifprs_core::Real;

/// Outcome of one pressure solve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MgReport {
    /// Cycles performed (V-cycles, or PCG iterations each applying one V-cycle).
    pub cycles: usize,
    /// Initial residual, max over cells of `|r_c| / S_c` [units of b / m^2].
    pub initial_residual: Real,
    /// Final residual in the same norm.
    pub final_residual: Real,
    /// Geometric-mean reduction of the residual 2-norm per cycle,
    /// `(|r_n| / |r_0|)^(1/n)`.
    pub mean_factor: Real,
    /// Largest single-cycle reduction factor `|r_k| / |r_{k-1}|` of the solve.
    pub max_factor: Real,
}

/// Cell widths and centre distances of one axis (`dc[0]`, `dc[n]`: half the end
/// widths, or the wrap-around distance on a periodic axis).
fn axis_tables(faces: &[Real], periodic: bool) -> (Vec<Real>, Vec<Real>) {
    let n = faces.len() - 1;
    let w: Vec<Real> = (0..n).map(|i| faces[i + 1] - faces[i]).collect();
    let dc = (0..=n)
        .map(|i| {
            if i == 0 || i == n {
                if periodic {
                    0.5 * (w[0] + w[n - 1])
                } else {
                    0.5 * w[if i == 0 { 0 } else { n - 1 }]
                }
            } else {
                0.5 * (w[i - 1] + w[i])
            }
        })
        .collect();
    (w, dc)
}

const NO_COMP: u32 = u32::MAX;

/// The V-cycle in single or double precision ([`MultigridParams::single_precision`]).
pub(crate) enum Precond {
    Single(Hierarchy<f32>),
    Double(Hierarchy<f64>),
}

/// Runs `$body` with `$h` bound to the hierarchy, whatever its precision.
macro_rules! with_hierarchy {
    ($prec:expr, $h:ident => $body:expr) => {
        match $prec {
            $crate::multigrid::Precond::Single($h) => $body,
            $crate::multigrid::Precond::Double($h) => $body,
        }
    };
}
pub(crate) use with_hierarchy;

/// Multigrid solver of the masked, variable-coefficient Poisson equation (see
/// the module documentation for the operator and the hierarchy).
pub struct Multigrid {
    fine: Fine,
    /// The V-cycle (built on the first coefficient update), in the precision of the parameters.
    prec: Option<Precond>,
    params: MultigridParams,
    /// Fine-grid face coordinates per physical axis [m].
    faces: [Vec<Real>; 3],
    /// Centres, widths and centre distances per internal axis, and the domain lengths.
    centres: [Vec<Real>; 3],
    widths: [Vec<Real>; 3],
    dcs: [Vec<Real>; 3],
    length: [Real; 3],
    /// Strength conductances of the hierarchy (internal axes, as `Fine::t`).
    strength: Option<(Vec<Real>, Vec<Real>)>,
    hierarchy_ready: bool,
    // fine-level closed (pure Neumann) components
    comp: Vec<u32>,
    closed_count: Vec<usize>,
    closed_sum: Vec<Real>,
    components_ready: bool,
    queue: Vec<usize>,
    // Krylov vectors (fine layout)
    x: Vec<Real>,
    r: Vec<Real>,
    z: Vec<Real>,
    /// The previous preconditioned residual (flexible CG).
    zold: Vec<Real>,
    p: Vec<Real>,
    q: Vec<Real>,
    inv_area: Vec<Real>,
    partials: Vec<Real>,
    partials2: Vec<(Real, Real)>,
    history: Vec<Real>,
}

impl Multigrid {
    /// Solver for `grid` with unknowns on the cells where `active` (flat cell
    /// index) is true, periodic axes as given. Coefficients start at zero: set
    /// them with [`Multigrid::set_coefficients`] or use [`Multigrid::for_geometry`].
    pub fn new(
        grid: &Grid,
        active: &[bool],
        periodic: [bool; 3],
        params: MultigridParams,
    ) -> Result<Multigrid, FvmError> {
        params.validate()?;
        crate::error::ensure!(
            active.len() == grid.cells(),
            FvmError::SizeMismatch { what: "multigrid active mask", expected: grid.cells(), got: active.len() }
        );
        let n = grid.n();
        let map = FineMap::new(n);
        let mut fine = Fine::new(map, periodic);
        let mut n_active = 0usize;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let a = active[grid.index(i, j, k)];
                    fine.active[map.at(i, j, k)] = a;
                    n_active += a as usize;
                }
            }
        }
        crate::error::ensure!(n_active > 0, FvmError::NoFluidCells { cells: grid.cells() });
        let len = map.lay.len();
        let mut inv_area = vec![0.0; len];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let (wx, wy, wz) = (grid.widths(0)[i], grid.widths(1)[j], grid.widths(2)[k]);
                    let mut s: Real = wx * wy;
                    s = s.max(wy * wz);
                    if !grid.is_2d() {
                        s = s.max(wx * wz);
                    }
                    inv_area[map.at(i, j, k)] = 1.0 / s;
                }
            }
        }
        fine.make_spans();
        let faces = [grid.faces(0).to_vec(), grid.faces(1).to_vec(), grid.faces(2).to_vec()];
        let mut centres: [Vec<Real>; 3] = Default::default();
        let mut widths: [Vec<Real>; 3] = Default::default();
        let mut dcs: [Vec<Real>; 3] = Default::default();
        let mut length = [0.0; 3];
        for q in 0..3 {
            let a = map.perm[q];
            let (w, dc) = axis_tables(&faces[a], periodic[a]);
            centres[q] = grid.centers(a).to_vec();
            widths[q] = w;
            dcs[q] = dc;
            length[q] = faces[a][n[a]] - faces[a][0];
        }
        let nz = fine.n[2];
        let z = || vec![0.0; len];
        Ok(Multigrid {
            fine,
            prec: None,
            params,
            faces,
            centres,
            widths,
            dcs,
            length,
            strength: None,
            hierarchy_ready: false,
            comp: vec![NO_COMP; len],
            closed_count: Vec::new(),
            closed_sum: Vec::new(),
            components_ready: false,
            queue: Vec::new(),
            x: z(),
            r: z(),
            z: z(),
            zold: z(),
            p: z(),
            q: z(),
            inv_area,
            partials: Vec::with_capacity(nz),
            partials2: Vec::with_capacity(nz),
            history: Vec::with_capacity(params.max_cycles + 1),
        })
    }

    /// The pressure-Poisson operator of `geometry` with unit coefficients:
    /// `T_f = A_f S_f / d_f`, Dirichlet (phi = 0) on open boundary faces,
    /// no flux through walls. Used for verification and benchmarks.
    pub fn for_geometry(
        grid: &Grid,
        geometry: &Geometry,
        boundaries: &Boundaries,
        params: MultigridParams,
    ) -> Result<Multigrid, FvmError> {
        boundaries.validate()?;
        let active: Vec<bool> = geometry.solid_mask().iter().map(|s| !s).collect();
        let periodic = boundaries.periodic_axes();
        let mut mg = Multigrid::new(grid, &active, periodic, params)?;
        let n = grid.n();
        let map = mg.fine.map;
        let len = map.lay.len();
        {
            let lv = &mut mg.fine;
            for a in 0..3 {
                if a == 1 && grid.is_2d() {
                    continue;
                }
                let q = map.inv[a];
                let (b, c) = ((a + 1) % 3, (a + 2) % 3);
                let (w, dc) = axis_tables(grid.faces(a), periodic[a]);
                let ap = geometry.face_aperture(a);
                let mut m = n;
                m[a] += 1;
                for k in 0..m[2] {
                    for j in 0..m[1] {
                        for i in 0..m[0] {
                            let ijk = [i, j, k];
                            let s = grid.widths(b)[ijk[b]] * grid.widths(c)[ijk[c]];
                            let af = ap[face_index(n, a, i, j, k)];
                            let fi = ijk[a];
                            let boundary = fi == 0 || fi == n[a];
                            let tval = af * s / dc[fi];
                            let _ = &w;
                            if !boundary {
                                lv.t[q * len + map.at(i, j, k)] = tval;
                            } else if periodic[a] {
                                if n[a] > 1 {
                                    lv.t[q * len + map.at(i, j, k)] = tval;
                                }
                            } else if boundaries.get(a, (fi == n[a]) as usize).is_open() {
                                let mut cell = ijk;
                                if fi == n[a] {
                                    cell[a] -= 1;
                                }
                                lv.tdir[q * len + map.at(cell[0], cell[1], cell[2])] += tval;
                            }
                        }
                    }
                }
            }
        }
        mg.strength = Some((mg.fine.t.clone(), mg.fine.tdir.clone()));
        mg.update_coefficients()?;
        Ok(mg)
    }

    /// Per coarse level: (unknowns, off-diagonal non-zeros, smoother colours).
    fn coarse_stats(&self) -> Vec<(usize, usize, usize)> {
        match &self.prec {
            None => Vec::new(),
            Some(p) => {
                with_hierarchy!(p, h => h.coarse.iter().map(|c| (c.n, c.col.len(), c.colour_ptr.len() - 1)).collect())
            }
        }
    }
    /// Number of levels (the fine level and the coarse ones).
    pub fn levels(&self) -> usize {
        1 + self.coarse_stats().len()
    }
    /// Unknowns per level, fine first.
    pub fn level_sizes(&self) -> Vec<usize> {
        let fine = self.fine.active.iter().filter(|&&a| a).count();
        std::iter::once(fine).chain(self.coarse_stats().iter().map(|c| c.0)).collect()
    }
    /// Off-diagonal non-zeros per level (fine first: two per open interior face), and
    /// the number of smoother colours per coarse level.
    pub fn level_nonzeros(&self) -> Vec<usize> {
        let [t0, t1, t2] = self.fine.t3();
        let fine = [t0, t1, t2].iter().map(|t| t.iter().filter(|&&v| v > 0.0).count()).sum::<usize>() * 2;
        std::iter::once(fine).chain(self.coarse_stats().iter().map(|c| c.1)).collect()
    }
    /// Smoother colours of each coarse level.
    pub fn level_colours(&self) -> Vec<usize> {
        self.coarse_stats().iter().map(|c| c.2).collect()
    }
    /// Wall time of the V-cycles' parts ([`VCYCLE_PARTS`], in that order) summed
    /// over every V-cycle since the hierarchy was built [s] (zeros before the first
    /// coefficient update): where a cycle's time goes, for benchmarks.
    pub fn vcycle_parts(&self) -> [Real; 5] {
        match &self.prec {
            None => [0.0; 5],
            Some(p) => with_hierarchy!(p, h => h.parts),
        }
    }
    /// Fine cells inside the per-row active ranges the smoother sweeps.
    pub fn swept_cells(&self) -> usize {
        self.fine.spans.points
    }
    /// Unknowns of the coarsest (direct) level.
    pub fn coarse_unknowns(&self) -> usize {
        self.coarse_stats().last().map(|c| c.0).unwrap_or(0)
    }
    /// Residual 2-norms of the last solve, one per cycle (index 0 = initial).
    pub fn history(&self) -> &[Real] {
        &self.history
    }
    /// Parameters.
    pub fn params(&self) -> &MultigridParams {
        &self.params
    }
    /// Changes the parameters that do not affect the hierarchy (tolerance, cycles, smoothing, mode).
    pub fn set_params(&mut self, p: MultigridParams) -> Result<(), FvmError> {
        p.validate()?;
        self.params.tolerance = p.tolerance;
        self.params.max_cycles = p.max_cycles;
        self.params.pre_smooth = p.pre_smooth;
        self.params.post_smooth = p.post_smooth;
        self.params.mode = p.mode;
        if p.single_precision != self.params.single_precision {
            self.params.single_precision = p.single_precision;
            self.hierarchy_ready = false;
            self.update_coefficients()?;
        }
        Ok(())
    }

    /// How physical cells map into the fine arrays (`fine_coefficients_mut`, `rhs_mut`, `solution`).
    pub(crate) fn fine_map(&self) -> FineMap {
        self.fine.map
    }

    /// Fine-level face conductances per *physical* axis `a` (minus face of each
    /// padded cell, index [`FineMap::at`]; the ghost slot `n_a` holds the plus face
    /// of the last cell) and Dirichlet conductances; call
    /// [`Multigrid::update_coefficients`] after writing.
    pub(crate) fn fine_coefficients_mut(&mut self) -> ([&mut [Real]; 3], [&mut [Real]; 3]) {
        let len = self.fine.len();
        let inv = self.fine.map.inv;
        fn split(v: &mut [Real], len: usize, inv: [usize; 3]) -> [&mut [Real]; 3] {
            let (a, rest) = v.split_at_mut(len);
            let (b, c) = rest.split_at_mut(len);
            let mut s = [Some(a), Some(b), Some(c)];
            [s[inv[0]].take().unwrap(), s[inv[1]].take().unwrap(), s[inv[2]].take().unwrap()]
        }
        let fine = &mut self.fine;
        (split(&mut fine.t, len, inv), split(&mut fine.tdir, len, inv))
    }
    pub(crate) fn rhs_mut(&mut self) -> &mut Vec<Real> {
        &mut self.r
    }
    /// Non-zero where padded fine cell `c` carries an unknown (after `update_coefficients`).
    #[inline]
    pub(crate) fn fine_inv_diag(&self) -> &[Real] {
        &self.fine.inv_diag
    }
    pub(crate) fn solution(&self) -> &[Real] {
        &self.x
    }

    /// Sets the strength conductances the hierarchy is built from (per physical
    /// axis, with the layout of [`Multigrid::fine_coefficients_mut`]): the
    /// geometry's conductances, so that the hierarchy never depends on the state.
    /// Must be called before the first [`Multigrid::update_coefficients`] to take effect.
    pub(crate) fn set_strength(&mut self, t: [&[Real]; 3], tdir: [&[Real]; 3]) {
        let len = self.fine.len();
        let inv = self.fine.map.inv;
        let mut st = vec![0.0; 3 * len];
        let mut sd = vec![0.0; 3 * len];
        for a in 0..3 {
            let q = inv[a];
            st[q * len..(q + 1) * len].copy_from_slice(t[a]);
            sd[q * len..(q + 1) * len].copy_from_slice(tdir[a]);
        }
        self.strength = Some((st, sd));
        self.hierarchy_ready = false;
    }

    /// Sets the fine conductances from a closure `t(axis, [i, j, k] of the face)`
    /// (faces `0..=n_a` along `axis`) and Dirichlet conductances
    /// `tdir(axis, cell)`, then updates the hierarchy's operators.
    pub fn set_coefficients<F, D>(&mut self, t: F, tdir: D) -> Result<(), FvmError>
    where
        F: Fn(usize, [usize; 3]) -> Real,
        D: Fn(usize, [usize; 3]) -> Real,
    {
        let map = self.fine.map;
        let n = map.physical(self.fine.n);
        let per = map.physical_bools(self.fine.periodic);
        let len = map.lay.len();
        let lv = &mut self.fine;
        for a in 0..3 {
            let q = map.inv[a];
            let mut m = n;
            m[a] += 1;
            for k in 0..m[2] {
                for j in 0..m[1] {
                    for i in 0..m[0] {
                        let f = [i, j, k];
                        let mut v = t(a, f);
                        if (f[a] == 0 || f[a] == n[a]) && (!per[a] || n[a] == 1) {
                            v = 0.0;
                        }
                        lv.t[q * len + map.at(i, j, k)] = v;
                        if f[a] < n[a] {
                            lv.tdir[q * len + map.at(i, j, k)] = tdir(a, f);
                        }
                    }
                }
            }
        }
        self.update_coefficients()
    }

    /// Recomputes the diagonals and every coarse operator after the fine
    /// conductances changed, and refactors the coarsest level. The first call
    /// also builds the hierarchy.
    pub fn update_coefficients(&mut self) -> Result<(), FvmError> {
        self.fine.compute_diag();
        if !self.components_ready {
            self.find_fine_components();
            self.components_ready = true;
        }
        if !self.hierarchy_ready {
            self.build_hierarchy();
        }
        let tol = self.params.tolerance;
        match &mut self.prec {
            Some(p) => with_hierarchy!(p, h => h.update(&self.fine, tol)),
            None => Ok(()),
        }
    }

    fn build_hierarchy(&mut self) {
        let (st, sd) = match &self.strength {
            Some((a, b)) => (a.clone(), b.clone()),
            None => (self.fine.t.clone(), self.fine.tdir.clone()),
        };
        let fg = aggregate::FineGraph {
            lay: self.fine.map.lay,
            active: &self.fine.active,
            strength: &st,
            strength_dir: &sd,
            periodic: self.fine.periodic,
            centres: [&self.centres[0], &self.centres[1], &self.centres[2]],
            widths: [&self.widths[0], &self.widths[1], &self.widths[2]],
            dcs: [&self.dcs[0], &self.dcs[1], &self.dcs[2]],
            length: self.length,
        };
        let mc = self.params.max_coarse_cells;
        self.prec = Some(if self.params.single_precision {
            Precond::Single(Hierarchy::build(&self.fine, &fg, mc))
        } else {
            Precond::Double(Hierarchy::build(&self.fine, &fg, mc))
        });
        self.hierarchy_ready = true;
    }

    fn find_fine_components(&mut self) {
        let lv = &self.fine;
        let lay = lv.lay();
        let n = lv.n;
        let len = lay.len();
        self.comp.fill(NO_COMP);
        self.closed_count.clear();
        let mut next = 0u32;
        let mut dirichlet_flags: Vec<bool> = Vec::new();
        let mut counts: Vec<usize> = Vec::new();
        let (t, tdir) = (lv.t3(), lv.tdir3());
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c0 = lay.at(i, j, k);
                    if lv.inv_diag[c0] == 0.0 || self.comp[c0] != NO_COMP {
                        continue;
                    }
                    let id = next;
                    next += 1;
                    let mut dir = false;
                    let mut cnt = 0usize;
                    self.queue.clear();
                    self.queue.push(c0);
                    self.comp[c0] = id;
                    while let Some(c) = self.queue.pop() {
                        cnt += 1;
                        dir |= tdir[0][c] + tdir[1][c] + tdir[2][c] > 0.0;
                        let coords = lay.unpack(c);
                        for a in 0..3 {
                            for side in 0..2 {
                                let tv = if side == 0 { t[a][c] } else { t[a][c + lay.s[a]] };
                                if tv <= 0.0 {
                                    continue;
                                }
                                let mut nb = coords;
                                if side == 0 {
                                    nb[a] = if nb[a] == 0 { n[a] - 1 } else { nb[a] - 1 };
                                } else {
                                    nb[a] = if nb[a] + 1 == n[a] { 0 } else { nb[a] + 1 };
                                }
                                let cn = lay.at(nb[0], nb[1], nb[2]);
                                if lv.inv_diag[cn] != 0.0 && self.comp[cn] == NO_COMP {
                                    self.comp[cn] = id;
                                    self.queue.push(cn);
                                }
                            }
                        }
                    }
                    dirichlet_flags.push(dir);
                    counts.push(cnt);
                }
            }
        }
        let _ = len;
        // renumber: closed components get 0..m, Dirichlet ones NO_COMP
        let mut remap = vec![NO_COMP; next as usize];
        for (id, &d) in dirichlet_flags.iter().enumerate() {
            if !d {
                remap[id] = self.closed_count.len() as u32;
                self.closed_count.push(counts[id]);
            }
        }
        for c in self.comp.iter_mut() {
            if *c != NO_COMP {
                *c = remap[*c as usize];
            }
        }
        self.closed_sum = vec![0.0; self.closed_count.len()];
    }

    /// Number of pure-Neumann (closed) fluid regions on the fine level.
    pub fn closed_regions(&self) -> usize {
        self.closed_count.len()
    }

    /// The fine operator with right-hand side `self.r` (as the fluid step leaves it
    /// just before [`Multigrid::solve_padded`]) as a [`PressureSystem`].
    pub(crate) fn capture_system(&self, tol_abs: Real, scale: Real) -> PressureSystem {
        let lv = &self.fine;
        let map = lv.map;
        let n = map.physical(lv.n);
        let len = map.lay.len();
        let cells = n[0] * n[1] * n[2];
        let flat = |v: &[Real]| -> Vec<Real> {
            let mut out = vec![0.0; cells];
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        out[i + n[0] * (j + n[1] * k)] = v[map.at(i, j, k)];
                    }
                }
            }
            out
        };
        let t = [0, 1, 2].map(|a| {
            let q = map.inv[a];
            let mut m = n;
            m[a] += 1;
            let mut out = vec![0.0; m[0] * m[1] * m[2]];
            for k in 0..m[2] {
                for j in 0..m[1] {
                    for i in 0..m[0] {
                        out[i + m[0] * (j + m[1] * k)] = lv.t[q * len + map.at(i, j, k)];
                    }
                }
            }
            out
        });
        let tdir = [0, 1, 2].map(|a| {
            let q = map.inv[a];
            flat(&lv.tdir[q * len..(q + 1) * len])
        });
        let mut active = vec![false; cells];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    active[i + n[0] * (j + n[1] * k)] = lv.active[map.at(i, j, k)];
                }
            }
        }
        PressureSystem {
            faces: self.faces.clone(),
            periodic: map.physical_bools(lv.periodic),
            active,
            t,
            tdir,
            rhs: flat(&self.r),
            tol_abs,
            scale,
        }
    }

    /// Solves `L phi = b` with `b` and `phi` as flat cell arrays
    /// (`i + nx (j + ny k)`), to `max_c |r_c| / S_c <= tolerance * max_c |b_c| / S_c`.
    pub fn solve(&mut self, b: &[Real], phi: &mut [Real]) -> Result<MgReport, FvmError> {
        rayon::scope(|_| self.solve_flat(b, phi, None))
    }

    /// As [`Multigrid::solve`], to the absolute tolerance `max_c |r_c| / S_c <= tol_abs`
    /// (`scale` only scales the numbers of a [`FvmError::SolverNotConverged`]).
    pub fn solve_to(&mut self, b: &[Real], phi: &mut [Real], tol_abs: Real, scale: Real) -> Result<MgReport, FvmError> {
        rayon::scope(|_| self.solve_flat(b, phi, Some((tol_abs, scale))))
    }

    fn solve_flat(&mut self, b: &[Real], phi: &mut [Real], tol: Option<(Real, Real)>) -> Result<MgReport, FvmError> {
        let map = self.fine.map;
        let n = map.physical(self.fine.n);
        let cells = n[0] * n[1] * n[2];
        crate::error::ensure!(
            b.len() == cells,
            FvmError::SizeMismatch { what: "multigrid rhs", expected: cells, got: b.len() }
        );
        crate::error::ensure!(
            phi.len() == cells,
            FvmError::SizeMismatch { what: "multigrid solution", expected: cells, got: phi.len() }
        );
        self.r.fill(0.0);
        let mut scale: Real = 0.0;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = map.at(i, j, k);
                    if self.fine.inv_diag[c] != 0.0 {
                        let v = b[i + n[0] * (j + n[1] * k)];
                        self.r[c] = v;
                        scale = scale.max(v.abs() * self.inv_area[c]);
                    }
                }
            }
        }
        let (tol_abs, scale) = tol.unwrap_or((self.params.tolerance * scale, scale));
        let rep = self.solve_padded(tol_abs, scale)?;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    phi[i + n[0] * (j + n[1] * k)] = self.x[map.at(i, j, k)];
                }
            }
        }
        Ok(rep)
    }
}

#[cfg(test)]
mod tests;
