//! Geometric multigrid for the masked, variable-coefficient pressure Poisson
//! equation.
//!
//! Owns [`Multigrid`]: the cell-centred hierarchy, the red-black Gauss-Seidel
//! smoother (parallel over z-slabs with rayon), restriction and
//! prolongation, the coarsest-level direct solve (dense Cholesky from faer)
//! and the Krylov wrapper (CG preconditioned by one symmetric V-cycle).
//!
//! The equation on every level is, for each active cell `c`,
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
//! Coarsening halves every axis with more than one cell (`n -> ceil(n/2)`,
//! the coarse faces are every other fine face, so an odd count leaves one
//! single-child cell). Coarse operators are *rediscretised* from the fine
//! conductances: a coarse face conductance is the sum of the fine
//! conductances on that face, each scaled by its fine centre distance over
//! the coarse one (`T_C = sum T_f d_f / D_C`), which is what the same
//! conductance formula gives on the coarse grid with summed open areas.
//! Masks and apertures therefore carry over: a coarse cell is active iff a
//! child is, a coarse face is open only where fine faces are. Restriction
//! sums the child residuals, prolongation injects (piecewise constant); the
//! V-cycle is symmetric (pre-smoothing red then black, post-smoothing black
//! then red), so it is a valid CG preconditioner.
//!
//! Null space: a connected group of fluid cells that touches no Dirichlet
//! boundary (a closed box) is pure Neumann. Its right-hand side is projected
//! to zero sum before solving and its solution to zero mean after; on the
//! coarsest level every such group gets a rank-one term `s e e^T` so the
//! Cholesky factorisation exists and solves the singular system on its range.
//!
//! It must not know about velocities or the fluid equations.

use crate::error::FvmError;
use crate::geometry::{face_index, Geometry};
use crate::grid::{Grid, Layout};
use crate::par::{Spans, SyncPtr};
use crate::params::{Boundaries, MultigridMode, MultigridParams};
use crate::pressure_system::PressureSystem;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{Mat, Par};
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

struct Level {
    n: [usize; 3],
    lay: Layout,
    periodic: [bool; 3],
    w: [Vec<Real>; 3],
    dc: [Vec<Real>; 3],
    coarsen: [bool; 3],
    use_axis: [bool; 3],
    active: Vec<bool>,
    /// Row ranges of the active cells (loops skip the solid part of the box).
    spans: Spans,
    t: [Vec<Real>; 3],
    tdir: [Vec<Real>; 3],
    diag: Vec<Real>,
    inv_diag: Vec<Real>,
    phi: Vec<Real>,
    rhs: Vec<Real>,
}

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

impl Level {
    fn new(faces: &[Vec<Real>; 3], periodic: [bool; 3]) -> Level {
        let n = [faces[0].len() - 1, faces[1].len() - 1, faces[2].len() - 1];
        let lay = Layout::new(n, 1);
        let len = lay.len();
        let mut w: [Vec<Real>; 3] = Default::default();
        let mut dc: [Vec<Real>; 3] = Default::default();
        for a in 0..3 {
            let (wa, da) = axis_tables(&faces[a], periodic[a]);
            w[a] = wa;
            dc[a] = da;
        }
        let z = || vec![0.0; len];
        Level {
            n,
            lay,
            periodic,
            w,
            dc,
            coarsen: [false; 3],
            use_axis: [n[0] > 1 || periodic[0], n[1] > 1, n[2] > 1 || periodic[2]],
            active: vec![false; len],
            spans: Spans::default(),
            t: [z(), z(), z()],
            tdir: [z(), z(), z()],
            diag: z(),
            inv_diag: z(),
            phi: z(),
            rhs: z(),
        }
    }

    fn cells(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Copies interior boundary layers into the ghost layers of periodic axes.
    fn sync_periodic(lay: &Layout, n: [usize; 3], periodic: [bool; 3], v: &mut [Real]) {
        for a in 0..3 {
            // a single periodic cell couples only to itself (zero conductance): nothing to copy
            if !periodic[a] || n[a] == 1 {
                continue;
            }
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
            // iterate over the full padded range of the transverse axes
            let pb = lay.p[b] as isize - 2;
            let pc = lay.p[c] as isize - 2;
            for jc in -1..=pc {
                for jb in -1..=pb {
                    let mut lo = [0isize; 3];
                    lo[b] = jb;
                    lo[c] = jc;
                    let mut hi = lo;
                    let mut src_lo = lo;
                    let mut src_hi = lo;
                    lo[a] = -1;
                    src_lo[a] = n[a] as isize - 1;
                    hi[a] = n[a] as isize;
                    src_hi[a] = 0;
                    v[lay.idx(lo[0], lo[1], lo[2])] = v[lay.idx(src_lo[0], src_lo[1], src_lo[2])];
                    v[lay.idx(hi[0], hi[1], hi[2])] = v[lay.idx(src_hi[0], src_hi[1], src_hi[2])];
                }
            }
        }
    }

    fn make_spans(&mut self) {
        let (lay, act) = (self.lay, &self.active);
        self.spans = Spans::new(self.n, |i, j, k| act[lay.at(i, j, k)]);
    }

    fn compute_diag(&mut self) {
        let lay = self.lay;
        let (s1, s2) = (lay.s[1], lay.s[2]);
        let (t, tdir, active) = (&self.t, &self.tdir, &self.active);
        let (dp, ip) = (SyncPtr(self.diag.as_mut_ptr()), SyncPtr(self.inv_diag.as_mut_ptr()));
        let sp = &self.spans;
        sp.par_k(|k| {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                for c in row + lo..row + hi {
                    let dv = t[0][c]
                        + t[0][c + 1]
                        + t[1][c]
                        + t[1][c + s1]
                        + t[2][c]
                        + t[2][c + s2]
                        + tdir[0][c]
                        + tdir[1][c]
                        + tdir[2][c];
                    // SAFETY: slab k is written by this task only.
                    unsafe {
                        dp.write(c, dv);
                        ip.write(c, if active[c] && dv > 0.0 { 1.0 / dv } else { 0.0 });
                    }
                }
            }
        });
    }

    /// One red (colour 0) or black (colour 1) Gauss-Seidel half-sweep.
    fn gs_colour(&mut self, colour: usize) {
        if self.use_axis[1] {
            self.gs_sweep::<true, false>(colour);
        } else {
            self.gs_sweep::<false, false>(colour);
        }
        Level::sync_periodic(&self.lay, self.n, self.periodic, &mut self.phi);
    }

    /// The first red half-sweep from a zero initial guess, which also zeroes
    /// the black cells (one pass instead of a zeroing pass plus a sweep; the
    /// values are those of the plain sweep: every neighbour term is 0).
    fn gs_first_red(&mut self) {
        if self.use_axis[1] {
            self.gs_sweep::<true, true>(0);
        } else {
            self.gs_sweep::<false, true>(0);
        }
        Level::sync_periodic(&self.lay, self.n, self.periodic, &mut self.phi);
    }

    /// Half-sweep kernel. Inactive cells inside the spans have `1/diag = 0`
    /// and stay at (signed) zero, so the loop needs no branch. `FIRST`: the
    /// current iterate is zero (the sweep writes `rhs / diag` on its colour and
    /// zero on the other one).
    #[inline(always)]
    fn gs_sweep<const Y: bool, const FIRST: bool>(&mut self, colour: usize) {
        let lay = self.lay;
        let (s1, s2) = (lay.s[1], lay.s[2]);
        let ptr = SyncPtr(self.phi.as_mut_ptr());
        let (t0, t1, t2) = (&self.t[0][..], &self.t[1][..], &self.t[2][..]);
        let (rhs, invd) = (&self.rhs[..], &self.inv_diag[..]);
        let len = self.phi.len();
        let sp = &self.spans;
        let wide = wide_simd();
        let row_loop = |k: usize| {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                if lo >= hi {
                    continue;
                }
                let base = lay.at(0, j, k);
                // every index below is inside the padded arrays: interior cells and their
                // face neighbours (ghost layer 1 exists on every axis)
                assert!(base + hi + s2 <= len && base + lo >= s2);
                if FIRST {
                    for i in lo..hi {
                        let c = base + i;
                        // SAFETY: slab k is written by this task only; bounds asserted above.
                        unsafe {
                            let v =
                                if (i + j + k) % 2 == 0 { *rhs.get_unchecked(c) * *invd.get_unchecked(c) } else { 0.0 };
                            ptr.write(c, v);
                        }
                    }
                    continue;
                }
                // SAFETY: the row belongs to this task (see `par_blocks`); bounds asserted above.
                unsafe {
                    gs_row_dispatch::<Y>(
                        wide,
                        ptr,
                        t0,
                        t1,
                        t2,
                        rhs,
                        invd,
                        base + lo,
                        hi - lo,
                        (lo + j + k + colour) % 2,
                        s1,
                        s2,
                    )
                };
            }
        };
        if FIRST {
            sp.par_k(row_loop);
        } else {
            sp.par_blocks(row_loop);
        }
    }

    /// `(L x)_c` of an active cell.
    #[inline(always)]
    fn lx(&self, x: &[Real], c: usize) -> Real {
        let (s1, s2) = (self.lay.s[1], self.lay.s[2]);
        let t = &self.t;
        self.diag[c] * x[c]
            - t[0][c] * x[c - 1]
            - t[0][c + 1] * x[c + 1]
            - t[1][c] * x[c - s1]
            - t[1][c + s1] * x[c + s1]
            - t[2][c] * x[c - s2]
            - t[2][c + s2] * x[c + s2]
    }

    /// `out = L x` on active cells (0 elsewhere); `x` must have synced ghosts.
    #[cfg_attr(not(test), allow(dead_code))]
    fn apply(&self, x: &[Real], out: &mut [Real]) {
        let lay = self.lay;
        let invd = &self.inv_diag;
        let op = SyncPtr(out.as_mut_ptr());
        let sp = &self.spans;
        sp.par_k(|k| {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                for c in row + lo..row + hi {
                    let v = if invd[c] != 0.0 { self.lx(x, c) } else { 0.0 };
                    // SAFETY: slab k is written by this task only.
                    unsafe { op.write(c, v) };
                }
            }
        });
    }

    /// Applies `f(c)` to every cell index inside the spans, in parallel over slabs.
    fn for_cells<F: Fn(usize) + Sync + Send>(&self, f: F) {
        let lay = self.lay;
        let sp = &self.spans;
        sp.par_k(|k| {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                for c in row + lo..row + hi {
                    f(c);
                }
            }
        });
    }
}

/// Geometric multigrid solver of the masked, variable-coefficient Poisson
/// equation (see the module documentation for the operator).
pub struct Multigrid {
    levels: Vec<Level>,
    /// Fine-grid face coordinates per axis [m].
    faces: [Vec<Real>; 3],
    params: MultigridParams,
    // coarsest-level direct solve
    dense_map: Vec<usize>,
    dense_index: Vec<u32>,
    chol: Mat<Real>,
    dense_rhs: Mat<Real>,
    mem: MemBuffer,
    comp_scratch: Vec<u32>,
    queue: Vec<usize>,
    // fine-level closed (pure Neumann) components
    comp: Vec<u32>,
    closed_count: Vec<usize>,
    closed_sum: Vec<Real>,
    components_ready: bool,
    // Krylov vectors (fine layout)
    x: Vec<Real>,
    r: Vec<Real>,
    z: Vec<Real>,
    p: Vec<Real>,
    q: Vec<Real>,
    inv_area: Vec<Real>,
    partials: Vec<Real>,
    partials2: Vec<(Real, Real)>,
    history: Vec<Real>,
}

const NO_COMP: u32 = u32::MAX;

impl Multigrid {
    /// Hierarchy for `grid` with unknowns on the cells where `active` (flat
    /// cell index) is true, periodic axes as given. Coefficients start at
    /// zero: set them with [`Multigrid::set_coefficients`] or use
    /// [`Multigrid::for_geometry`].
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
        let faces = [grid.faces(0).to_vec(), grid.faces(1).to_vec(), grid.faces(2).to_vec()];
        let mut fine = Level::new(&faces, periodic);
        let n = grid.n();
        let mut n_active = 0usize;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let a = active[grid.index(i, j, k)];
                    fine.active[fine.lay.at(i, j, k)] = a;
                    n_active += a as usize;
                }
            }
        }
        crate::error::ensure!(n_active > 0, FvmError::NoFluidCells { cells: grid.cells() });
        let mut inv_area = vec![0.0; fine.lay.len()];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let (wx, wy, wz) = (fine.w[0][i], fine.w[1][j], fine.w[2][k]);
                    let mut s: Real = wx * wy;
                    s = s.max(wy * wz);
                    if !grid.is_2d() {
                        s = s.max(wx * wz);
                    }
                    inv_area[fine.lay.at(i, j, k)] = 1.0 / s;
                }
            }
        }
        let mut levels = vec![fine];
        let mut faces = faces;
        loop {
            let lv = levels.last().unwrap();
            let count = (0..lv.lay.len()).filter(|&c| lv.active[c]).count();
            if count <= params.max_coarse_cells || levels.len() >= 24 {
                break;
            }
            let coarsen = [lv.n[0] > 1, lv.n[1] > 1, lv.n[2] > 1];
            if !coarsen.iter().any(|&c| c) {
                break;
            }
            let mut cf: [Vec<Real>; 3] = Default::default();
            for a in 0..3 {
                cf[a] = if coarsen[a] {
                    let nn = lv.n[a].div_ceil(2);
                    (0..=nn).map(|i| faces[a][(2 * i).min(lv.n[a])]).collect()
                } else {
                    faces[a].clone()
                };
            }
            let mut c = Level::new(&cf, periodic);
            // active coarse cells: any active child
            for k in 0..lv.n[2] {
                for j in 0..lv.n[1] {
                    for i in 0..lv.n[0] {
                        if lv.active[lv.lay.at(i, j, k)] {
                            let pi = if coarsen[0] { i / 2 } else { i };
                            let pj = if coarsen[1] { j / 2 } else { j };
                            let pk = if coarsen[2] { k / 2 } else { k };
                            let ci = c.lay.at(pi, pj, pk);
                            c.active[ci] = true;
                        }
                    }
                }
            }
            levels.last_mut().unwrap().coarsen = coarsen;
            levels.push(c);
            faces = cf;
        }
        for lv in levels.iter_mut() {
            lv.make_spans();
        }
        let coarsest = levels.last().unwrap();
        let mut dense_map = Vec::new();
        let mut dense_index = vec![u32::MAX; coarsest.lay.len()];
        for c in 0..coarsest.lay.len() {
            if coarsest.active[c] {
                dense_index[c] = dense_map.len() as u32;
                dense_map.push(c);
            }
        }
        let nd = dense_map.len();
        let req = llt::factor::cholesky_in_place_scratch::<Real>(nd, Par::Seq, Default::default())
            .or(llt::solve::solve_in_place_scratch::<Real>(nd, 1, Par::Seq));
        let len0 = levels[0].lay.len();
        let nz = levels[0].n[2];
        let z = || vec![0.0; len0];
        Ok(Multigrid {
            levels,
            faces: [grid.faces(0).to_vec(), grid.faces(1).to_vec(), grid.faces(2).to_vec()],
            params,
            dense_map,
            dense_index,
            chol: Mat::zeros(nd, nd),
            dense_rhs: Mat::zeros(nd, 1),
            mem: MemBuffer::new(req),
            comp_scratch: vec![0; nd],
            queue: Vec::with_capacity(len0.max(nd)),
            comp: vec![NO_COMP; len0],
            closed_count: Vec::new(),
            closed_sum: Vec::new(),
            components_ready: false,
            x: z(),
            r: z(),
            z: z(),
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
        let lay = mg.levels[0].lay;
        let (w, dc) = (mg.levels[0].w.clone(), mg.levels[0].dc.clone());
        {
            let lv = &mut mg.levels[0];
            for a in 0..3 {
                if a == 1 && grid.is_2d() {
                    continue;
                }
                let (b, c) = ((a + 1) % 3, (a + 2) % 3);
                let ap = geometry.face_aperture(a);
                let mut m = n;
                m[a] += 1;
                for k in 0..m[2] {
                    for j in 0..m[1] {
                        for i in 0..m[0] {
                            let ijk = [i, j, k];
                            let s = w[b][ijk[b]] * w[c][ijk[c]];
                            let af = ap[face_index(n, a, i, j, k)];
                            let fi = ijk[a];
                            let boundary = fi == 0 || fi == n[a];
                            let tval = af * s / dc[a][fi];
                            if !boundary {
                                lv.t[a][lay.at(i, j, k)] = tval;
                            } else if periodic[a] {
                                if n[a] > 1 {
                                    lv.t[a][lay.at(i, j, k)] = tval;
                                }
                            } else if boundaries.get(a, (fi == n[a]) as usize).is_open() {
                                let mut cell = ijk;
                                if fi == n[a] {
                                    cell[a] -= 1;
                                }
                                lv.tdir[a][lay.at(cell[0], cell[1], cell[2])] += tval;
                            }
                        }
                    }
                }
            }
        }
        mg.update_coefficients()?;
        Ok(mg)
    }

    /// Number of levels.
    pub fn levels(&self) -> usize {
        self.levels.len()
    }
    /// Cells per axis of each level.
    pub fn level_dims(&self) -> Vec<[usize; 3]> {
        self.levels.iter().map(|l| l.n).collect()
    }
    /// Fine cells inside the per-row active ranges the smoother sweeps.
    pub fn swept_cells(&self) -> usize {
        self.levels[0].spans.points
    }
    /// Unknowns of the coarsest (direct) level.
    pub fn coarse_unknowns(&self) -> usize {
        self.dense_map.len()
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
        Ok(())
    }

    /// Fine-level face conductances `t[a]` (minus face of each padded cell; the
    /// ghost slot `n_a` holds the plus face of the last cell) and Dirichlet
    /// conductances `tdir[a]`; call [`Multigrid::update_coefficients`] after writing.
    pub(crate) fn fine_coefficients_mut(&mut self) -> (&mut [Vec<Real>; 3], &mut [Vec<Real>; 3]) {
        let lv = &mut self.levels[0];
        (&mut lv.t, &mut lv.tdir)
    }
    pub(crate) fn rhs_mut(&mut self) -> &mut Vec<Real> {
        &mut self.r
    }
    /// True when padded fine cell `c` carries an unknown (after `update_coefficients`).
    #[inline]
    pub(crate) fn fine_inv_diag(&self) -> &[Real] {
        &self.levels[0].inv_diag
    }
    pub(crate) fn solution(&self) -> &[Real] {
        &self.x
    }

    /// Sets the fine conductances from a closure `t(axis, [i, j, k] of the face)`
    /// (faces `0..=n_a` along `axis`) and Dirichlet conductances
    /// `tdir(axis, cell)`, then rebuilds the hierarchy.
    pub fn set_coefficients<F, D>(&mut self, t: F, tdir: D) -> Result<(), FvmError>
    where
        F: Fn(usize, [usize; 3]) -> Real,
        D: Fn(usize, [usize; 3]) -> Real,
    {
        let lv = &mut self.levels[0];
        let n = lv.n;
        let lay = lv.lay;
        for a in 0..3 {
            let mut m = n;
            m[a] += 1;
            for k in 0..m[2] {
                for j in 0..m[1] {
                    for i in 0..m[0] {
                        let f = [i, j, k];
                        let mut v = t(a, f);
                        if (f[a] == 0 || f[a] == n[a]) && (!lv.periodic[a] || n[a] == 1) {
                            v = 0.0;
                        }
                        lv.t[a][lay.at(i, j, k)] = v;
                        if f[a] < n[a] {
                            lv.tdir[a][lay.at(i, j, k)] = tdir(a, f);
                        }
                    }
                }
            }
        }
        self.update_coefficients()
    }

    /// Rebuilds diagonals, coarse operators and the coarsest factorisation
    /// after the fine conductances changed.
    pub fn update_coefficients(&mut self) -> Result<(), FvmError> {
        self.levels[0].compute_diag();
        if !self.components_ready {
            self.find_fine_components();
            self.components_ready = true;
        }
        for l in 0..self.levels.len() - 1 {
            let (f, c) = self.levels.split_at_mut(l + 1);
            build_coarse(&f[l], &mut c[0]);
            c[0].compute_diag();
        }
        self.factor_coarsest()
    }

    fn find_fine_components(&mut self) {
        let lv = &self.levels[0];
        let lay = lv.lay;
        let n = lv.n;
        self.comp.fill(NO_COMP);
        self.closed_count.clear();
        let mut next = 0u32;
        let mut dirichlet_flags: Vec<bool> = Vec::new();
        let mut counts: Vec<usize> = Vec::new();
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
                        dir |= lv.tdir[0][c] + lv.tdir[1][c] + lv.tdir[2][c] > 0.0;
                        let [ci, cj, ck] = unpack(&lay, c);
                        let coords = [ci, cj, ck];
                        for a in 0..3 {
                            for side in 0..2 {
                                let tv = if side == 0 { lv.t[a][c] } else { lv.t[a][c + lay.s[a]] };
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

    fn factor_coarsest(&mut self) -> Result<(), FvmError> {
        let lv = self.levels.last().unwrap();
        let lay = lv.lay;
        let n = lv.n;
        let nd = self.dense_map.len();
        if nd == 0 {
            return Ok(());
        }
        let mut m = self.chol.as_mut();
        m.fill(0.0);
        for (row, &c) in self.dense_map.iter().enumerate() {
            let [ci, cj, ck] = unpack(&lay, c);
            let coords = [ci, cj, ck];
            m[(row, row)] = lv.diag[c];
            for a in 0..3 {
                for side in 0..2 {
                    let tv = if side == 0 { lv.t[a][c] } else { lv.t[a][c + lay.s[a]] };
                    if tv == 0.0 {
                        continue;
                    }
                    let mut nb = coords;
                    if side == 0 {
                        nb[a] = if nb[a] == 0 { n[a] - 1 } else { nb[a] - 1 };
                    } else {
                        nb[a] = if nb[a] + 1 == n[a] { 0 } else { nb[a] + 1 };
                    }
                    let di = self.dense_index[lay.at(nb[0], nb[1], nb[2])];
                    if di != u32::MAX && di as usize != row {
                        m[(row, di as usize)] -= tv;
                    }
                }
            }
        }
        // components of the coarse graph; rank-one term for closed ones
        self.comp_scratch.fill(u32::MAX);
        let mut next = 0u32;
        for start in 0..nd {
            if self.comp_scratch[start] != u32::MAX {
                continue;
            }
            self.queue.clear();
            self.queue.push(start);
            self.comp_scratch[start] = next;
            let mut dir = 0.0;
            let mut dsum = 0.0;
            let mut members = 0usize;
            let mut qi = 0;
            while qi < self.queue.len() {
                let r = self.queue[qi];
                qi += 1;
                members += 1;
                let c = self.dense_map[r];
                dir += lv.tdir[0][c] + lv.tdir[1][c] + lv.tdir[2][c];
                dsum += lv.diag[c];
                for col in 0..nd {
                    if col != r && m[(r, col)] != 0.0 && self.comp_scratch[col] == u32::MAX {
                        self.comp_scratch[col] = next;
                        self.queue.push(col);
                    }
                }
            }
            if dir <= 0.0 {
                let s = if dsum > 0.0 { dsum / (members * members) as Real } else { 1.0 };
                for a in 0..members {
                    for b in 0..members {
                        let (ra, rb) = (self.queue[a], self.queue[b]);
                        m[(ra, rb)] += s;
                    }
                }
            }
            next += 1;
        }
        let stack = MemStack::new(&mut self.mem);
        llt::factor::cholesky_in_place(self.chol.as_mut(), Default::default(), Par::Seq, stack, Default::default())
            .map_err(|_| FvmError::SolverNotConverged {
                iterations: 0,
                residual: Real::INFINITY,
                tolerance: self.params.tolerance,
            })?;
        Ok(())
    }

    fn solve_coarsest(&mut self) {
        let l = self.levels.len() - 1;
        let lv = &mut self.levels[l];
        lv.phi.fill(0.0);
        if self.dense_map.is_empty() {
            return;
        }
        for (row, &c) in self.dense_map.iter().enumerate() {
            self.dense_rhs[(row, 0)] = lv.rhs[c];
        }
        let stack = MemStack::new(&mut self.mem);
        llt::solve::solve_in_place(self.chol.as_ref(), self.dense_rhs.as_mut(), Par::Seq, stack);
        for (row, &c) in self.dense_map.iter().enumerate() {
            lv.phi[c] = self.dense_rhs[(row, 0)];
        }
        Level::sync_periodic(&lv.lay, lv.n, lv.periodic, &mut lv.phi);
    }

    fn vcycle(&mut self, l: usize) {
        if l == self.levels.len() - 1 {
            self.solve_coarsest();
            return;
        }
        let (pre, post) = (self.params.pre_smooth, self.params.post_smooth);
        {
            let lv = &mut self.levels[l];
            if pre == 0 {
                let ph = SyncPtr(lv.phi.as_mut_ptr());
                // SAFETY: every cell index is visited by one task only.
                lv.for_cells(|c| unsafe { ph.write(c, 0.0) });
                Level::sync_periodic(&lv.lay, lv.n, lv.periodic, &mut lv.phi);
            }
            for s in 0..pre {
                if s == 0 {
                    lv.gs_first_red();
                } else {
                    lv.gs_colour(0);
                }
                lv.gs_colour(1);
            }
        }
        {
            let (f, c) = self.levels.split_at_mut(l + 1);
            restrict_residual(&f[l], &mut c[0]);
        }
        self.vcycle(l + 1);
        {
            let (f, c) = self.levels.split_at_mut(l + 1);
            prolong_add(&c[0], &mut f[l]);
            let lv = &mut f[l];
            Level::sync_periodic(&lv.lay, lv.n, lv.periodic, &mut lv.phi);
            for _ in 0..post {
                lv.gs_colour(1);
                lv.gs_colour(0);
            }
        }
    }

    /// z = M r: one V-cycle on `self.r` (zero initial guess), result in `self.z`.
    fn precondition(&mut self) {
        std::mem::swap(&mut self.levels[0].rhs, &mut self.r);
        self.vcycle(0);
        std::mem::swap(&mut self.levels[0].rhs, &mut self.r);
        std::mem::swap(&mut self.levels[0].phi, &mut self.z);
    }

    fn project_closed(&mut self, which: u8) {
        if self.closed_count.is_empty() {
            return;
        }
        let v = if which == 0 { &mut self.r } else { &mut self.x };
        self.closed_sum.fill(0.0);
        for (c, &id) in self.comp.iter().enumerate() {
            if id != NO_COMP {
                self.closed_sum[id as usize] += v[c];
            }
        }
        for (s, &cnt) in self.closed_sum.iter_mut().zip(&self.closed_count) {
            *s /= cnt as Real;
        }
        for (c, &id) in self.comp.iter().enumerate() {
            if id != NO_COMP {
                v[c] -= self.closed_sum[id as usize];
            }
        }
    }

    /// (2-norm, max_c |v_c| / S_c) of a fine vector (r or q).
    fn norms(&mut self, which: u8) -> (Real, Real) {
        let lv = &self.levels[0];
        let lay = lv.lay;
        let v = if which == 0 { &self.r } else { &self.q };
        let inv_area = &self.inv_area;
        let sp = &lv.spans;
        let (s2, m) = sp.sum_max_k(&mut self.partials2, |k| {
            let mut s = 0.0;
            let mut m: Real = 0.0;
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                for c in row + lo..row + hi {
                    let x = v[c];
                    s += x * x;
                    m = m.max(x.abs() * inv_area[c]);
                }
            }
            (s, m)
        });
        (s2.sqrt(), m)
    }

    /// `q = L p` and returns `p . q` in one pass (same summation order as [`Multigrid::dot`]).
    fn apply_dot_pq(&mut self) -> Real {
        let lv = &self.levels[0];
        let lay = lv.lay;
        let (p, qp) = (&self.p, SyncPtr(self.q.as_mut_ptr()));
        let sp = &lv.spans;
        let wide = wide_simd();
        sp.sum_k(&mut self.partials, |k| {
            let mut s = 0.0;
            let mut tmp = [0.0 as Real; 64];
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                let mut c = row + lo;
                while c < row + hi {
                    let n = 64.min(row + hi - c);
                    lx_row_dispatch::<false>(wide, lv, p, c, &mut tmp[..n]);
                    // SAFETY: slab k is written by this task only.
                    let q = unsafe { qp.slice(c, n) };
                    for i in 0..n {
                        q[i] = tmp[i];
                        s += p[c + i] * tmp[i];
                    }
                    c += n;
                }
            }
            s
        })
    }

    /// `x += alpha p`, `r -= alpha q`, and returns the norms of the new `r`
    /// (as [`Multigrid::norms`]) in one pass.
    fn update_xr_norms(&mut self, alpha: Real) -> (Real, Real) {
        let lv = &self.levels[0];
        let lay = lv.lay;
        let (xp, rp) = (SyncPtr(self.x.as_mut_ptr()), SyncPtr(self.r.as_mut_ptr()));
        let (p, q, inv_area) = (&self.p, &self.q, &self.inv_area);
        let sp = &lv.spans;
        let (s2, m) = sp.sum_max_k(&mut self.partials2, |k| {
            let mut s = 0.0;
            let mut m: Real = 0.0;
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                for c in row + lo..row + hi {
                    // SAFETY: slab k is written by this task only.
                    let x = unsafe {
                        xp.write(c, xp.read(c) + alpha * p[c]);
                        let x = rp.read(c) - alpha * q[c];
                        rp.write(c, x);
                        x
                    };
                    s += x * x;
                    m = m.max(x.abs() * inv_area[c]);
                }
            }
            (s, m)
        });
        (s2.sqrt(), m)
    }

    fn dot(&mut self, a: u8, b: u8) -> Real {
        let lv = &self.levels[0];
        let lay = lv.lay;
        let pick = |w: u8| -> &[Real] {
            match w {
                0 => &self.r,
                1 => &self.z,
                2 => &self.p,
                _ => &self.q,
            }
        };
        let (va, vb) = (pick(a), pick(b));
        let sp = &lv.spans;
        sp.sum_k(&mut self.partials, |k| {
            let mut s = 0.0;
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                for c in row + lo..row + hi {
                    s += va[c] * vb[c];
                }
            }
            s
        })
    }

    /// Solves `L x = b` for `b` given in `self.r` (fine padded layout, zero
    /// outside the active spans), result in `self.x`. Stops when
    /// `max_c |r_c| / S_c <= tol_abs`.
    pub(crate) fn solve_padded(&mut self, tol_abs: Real, scale: Real) -> Result<MgReport, FvmError> {
        self.history.clear();
        let (lay, n, per) = (self.levels[0].lay, self.levels[0].n, self.levels[0].periodic);
        self.project_closed(0);
        {
            let xp = SyncPtr(self.x.as_mut_ptr());
            // SAFETY (all span loops below): every cell index is visited by one task only.
            self.levels[0].for_cells(|c| unsafe { xp.write(c, 0.0) });
            Level::sync_periodic(&lay, n, per, &mut self.x);
        }
        let (r0, m0) = self.norms(0);
        self.history.push(r0);
        let mut rep =
            MgReport { cycles: 0, initial_residual: m0, final_residual: m0, mean_factor: 0.0, max_factor: 0.0 };
        if m0 <= tol_abs || r0 == 0.0 {
            return Ok(rep);
        }
        let max_cycles = self.params.max_cycles;
        let mut last = r0;
        let mut mres = m0;
        match self.params.mode {
            MultigridMode::Pcg => {
                self.precondition();
                let mut rz = self.dot(0, 1);
                // p = z (the next preconditioning overwrites z)
                std::mem::swap(&mut self.p, &mut self.z);
                for it in 1..=max_cycles {
                    Level::sync_periodic(&lay, n, per, &mut self.p);
                    let pq = self.apply_dot_pq();
                    if !(pq > 0.0) || !rz.is_finite() {
                        break;
                    }
                    let alpha = rz / pq;
                    let (rn, mn) = self.update_xr_norms(alpha);
                    self.history.push(rn);
                    rep.max_factor = rep.max_factor.max(rn / last);
                    last = rn;
                    mres = mn;
                    rep.cycles = it;
                    if mn <= tol_abs {
                        break;
                    }
                    self.precondition();
                    let rz_new = self.dot(0, 1);
                    let beta = rz_new / rz;
                    rz = rz_new;
                    {
                        let (pp, z) = (SyncPtr(self.p.as_mut_ptr()), &self.z);
                        self.levels[0].for_cells(|c| unsafe { pp.write(c, z[c] + beta * pp.read(c)) });
                    }
                }
            }
            MultigridMode::VCycle => {
                // b is kept in p; r = b - L x
                {
                    let (pp, r) = (SyncPtr(self.p.as_mut_ptr()), &self.r);
                    self.levels[0].for_cells(|c| unsafe { pp.write(c, r[c]) });
                }
                for it in 1..=max_cycles {
                    self.precondition();
                    {
                        let (xp, z) = (SyncPtr(self.x.as_mut_ptr()), &self.z);
                        self.levels[0].for_cells(|c| unsafe { xp.write(c, xp.read(c) + z[c]) });
                    }
                    Level::sync_periodic(&lay, n, per, &mut self.x);
                    {
                        let rp = SyncPtr(self.r.as_mut_ptr());
                        let (lv, x, b) = (&self.levels[0], &self.x, &self.p);
                        let invd = &lv.inv_diag;
                        lv.for_cells(|c| unsafe { rp.write(c, if invd[c] != 0.0 { b[c] - lv.lx(x, c) } else { 0.0 }) });
                    }
                    self.project_closed(0);
                    let (rn, mn) = self.norms(0);
                    self.history.push(rn);
                    rep.max_factor = rep.max_factor.max(rn / last);
                    last = rn;
                    mres = mn;
                    rep.cycles = it;
                    if mn <= tol_abs || !rn.is_finite() {
                        break;
                    }
                }
            }
        }
        self.project_closed(1);
        Level::sync_periodic(&lay, n, per, &mut self.x);
        rep.final_residual = mres;
        rep.mean_factor = if rep.cycles > 0 { (last / r0).powf(1.0 / rep.cycles as Real) } else { 0.0 };
        if !(mres <= tol_abs) {
            return Err(FvmError::SolverNotConverged {
                iterations: rep.cycles,
                residual: mres / scale.max(Real::MIN_POSITIVE),
                tolerance: tol_abs / scale.max(Real::MIN_POSITIVE),
            });
        }
        Ok(rep)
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

    /// The fine operator with right-hand side `self.r` (as the fluid step leaves it
    /// just before [`Multigrid::solve_padded`]) as a [`PressureSystem`].
    pub(crate) fn capture_system(&self, tol_abs: Real, scale: Real) -> PressureSystem {
        let lv = &self.levels[0];
        let (n, lay) = (lv.n, lv.lay);
        let faces = self.faces.clone();
        let cells = lv.cells();
        let flat = |v: &[Real]| -> Vec<Real> {
            let mut out = vec![0.0; cells];
            for k in 0..n[2] {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        out[i + n[0] * (j + n[1] * k)] = v[lay.at(i, j, k)];
                    }
                }
            }
            out
        };
        let t = [0, 1, 2].map(|a| {
            let mut m = n;
            m[a] += 1;
            let mut out = vec![0.0; m[0] * m[1] * m[2]];
            for k in 0..m[2] {
                for j in 0..m[1] {
                    for i in 0..m[0] {
                        out[i + m[0] * (j + m[1] * k)] = lv.t[a][lay.at(i, j, k)];
                    }
                }
            }
            out
        });
        let mut active = vec![false; cells];
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    active[i + n[0] * (j + n[1] * k)] = lv.active[lay.at(i, j, k)];
                }
            }
        }
        PressureSystem {
            faces,
            periodic: lv.periodic,
            active,
            t,
            tdir: [flat(&lv.tdir[0]), flat(&lv.tdir[1]), flat(&lv.tdir[2])],
            rhs: flat(&self.r),
            tol_abs,
            scale,
        }
    }

    fn solve_flat(&mut self, b: &[Real], phi: &mut [Real], tol: Option<(Real, Real)>) -> Result<MgReport, FvmError> {
        let lv = &self.levels[0];
        let n = lv.n;
        let cells = lv.cells();
        crate::error::ensure!(
            b.len() == cells,
            FvmError::SizeMismatch { what: "multigrid rhs", expected: cells, got: b.len() }
        );
        crate::error::ensure!(
            phi.len() == cells,
            FvmError::SizeMismatch { what: "multigrid solution", expected: cells, got: phi.len() }
        );
        let lay = lv.lay;
        self.r.fill(0.0);
        let mut scale: Real = 0.0;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = lay.at(i, j, k);
                    if lv.inv_diag[c] != 0.0 {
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
                    phi[i + n[0] * (j + n[1] * k)] = self.x[lay.at(i, j, k)];
                }
            }
        }
        Ok(rep)
    }
}

/// True when the row kernels may use 256-bit vectors (AVX2, detected at run
/// time). The wide and the baseline versions perform the same IEEE operations
/// in the same order (no fused multiply-add), so results are bitwise equal.
#[inline]
fn wide_simd() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn lx_row_avx2<const RES: bool>(lv: &Level, x: &[Real], c0: usize, out: &mut [Real]) {
    lx_row::<RES>(lv, x, c0, out)
}

#[inline(always)]
fn lx_row_dispatch<const RES: bool>(wide: bool, lv: &Level, x: &[Real], c0: usize, out: &mut [Real]) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        // SAFETY: AVX2 is available (checked by `wide_simd`).
        return unsafe { lx_row_avx2::<RES>(lv, x, c0, out) };
    }
    let _ = wide;
    lx_row::<RES>(lv, x, c0, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn gs_row_avx2<const Y: bool>(
    phi: SyncPtr,
    t0: &[Real],
    t1: &[Real],
    t2: &[Real],
    rhs: &[Real],
    invd: &[Real],
    c0: usize,
    len: usize,
    skip: usize,
    s1: usize,
    s2: usize,
) {
    gs_row::<Y>(phi, t0, t1, t2, rhs, invd, c0, len, skip, s1, s2)
}

/// [`gs_row`] with 256-bit vectors where available.
///
/// # Safety
/// As [`gs_row`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gs_row_dispatch<const Y: bool>(
    wide: bool,
    phi: SyncPtr,
    t0: &[Real],
    t1: &[Real],
    t2: &[Real],
    rhs: &[Real],
    invd: &[Real],
    c0: usize,
    len: usize,
    skip: usize,
    s1: usize,
    s2: usize,
) {
    #[cfg(target_arch = "x86_64")]
    if wide {
        return gs_row_avx2::<Y>(phi, t0, t1, t2, rhs, invd, c0, len, skip, s1, s2);
    }
    let _ = wide;
    gs_row::<Y>(phi, t0, t1, t2, rhs, invd, c0, len, skip, s1, s2)
}

/// `out[i] = (L x)_c` for the cells `c = c0 + i` of one row (0 where the
/// cell is inactive), `RES`: `rhs_c - (L x)_c` instead. Contiguous loads and
/// selects, so it vectorises; every value is computed with the operations of
/// [`Level::lx`].
#[inline(always)]
fn lx_row<const RES: bool>(lv: &Level, x: &[Real], c0: usize, out: &mut [Real]) {
    let n = out.len();
    let (s1, s2) = (lv.lay.s[1], lv.lay.s[2]);
    let c = c0;
    let (d, iv, rh) = (&lv.diag[c..c + n], &lv.inv_diag[c..c + n], &lv.rhs[c..c + n]);
    let (ax, bx) = (&lv.t[0][c..c + n], &lv.t[0][c + 1..c + 1 + n]);
    let (ay, by) = (&lv.t[1][c..c + n], &lv.t[1][c + s1..c + s1 + n]);
    let (az, bz) = (&lv.t[2][c..c + n], &lv.t[2][c + s2..c + s2 + n]);
    let (x0, xm, xp) = (&x[c..c + n], &x[c - 1..c - 1 + n], &x[c + 1..c + 1 + n]);
    let (ym, yp) = (&x[c - s1..c - s1 + n], &x[c + s1..c + s1 + n]);
    let (zm, zp) = (&x[c - s2..c - s2 + n], &x[c + s2..c + s2 + n]);
    for i in 0..n {
        let v = d[i] * x0[i]
            - ax[i] * xm[i]
            - bx[i] * xp[i]
            - ay[i] * ym[i]
            - by[i] * yp[i]
            - az[i] * zm[i]
            - bz[i] * zp[i];
        let v = if RES { rh[i] - v } else { v };
        out[i] = if iv[i] != 0.0 { v } else { 0.0 };
    }
}

/// Red-black Gauss-Seidel update of the cells of one colour in the row
/// `[c0, c0 + len)`: `phi_c = (rhs_c + sum_nb T phi_nb) / diag_c` where the
/// first cell has the colour iff `skip == 0`. The update is computed for the
/// whole row into a small buffer (contiguous loads, so it vectorises; each
/// value is computed with the same operations as the scalar update) and
/// stored on the cells of the colour only; the values at the other colour
/// are discarded.
///
/// # Safety
/// Indices `c0 - s2 .. c0 + len + s2` are inside the arrays; no other task
/// writes cells this row reads (see [`Spans::par_blocks`]), and no other task
/// reads the row's cells of this colour.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gs_row<const Y: bool>(
    phi: SyncPtr,
    t0: &[Real],
    t1: &[Real],
    t2: &[Real],
    rhs: &[Real],
    invd: &[Real],
    c0: usize,
    len: usize,
    skip: usize,
    s1: usize,
    s2: usize,
) {
    const W: usize = 64;
    let mut tmp = [0.0 as Real; W];
    let mut off = 0;
    while off < len {
        let n = W.min(len - off);
        let c = c0 + off;
        {
            let ph = phi.0 as *const Real;
            let rd = |o: usize| std::slice::from_raw_parts(ph.add(o), n);
            let (pxm, pxp, pzm, pzp) = (rd(c - 1), rd(c + 1), rd(c - s2), rd(c + s2));
            let (ax, bx) = (&t0[c..c + n], &t0[c + 1..c + 1 + n]);
            let (az, bz) = (&t2[c..c + n], &t2[c + s2..c + s2 + n]);
            let (rh, iv) = (&rhs[c..c + n], &invd[c..c + n]);
            let tm = &mut tmp[..n];
            if Y {
                let (pym, pyp) = (rd(c - s1), rd(c + s1));
                let (ay, by) = (&t1[c..c + n], &t1[c + s1..c + s1 + n]);
                for i in 0..n {
                    let mut s = rh[i] + ax[i] * pxm[i] + bx[i] * pxp[i] + az[i] * pzm[i] + bz[i] * pzp[i];
                    s += ay[i] * pym[i] + by[i] * pyp[i];
                    tm[i] = s * iv[i];
                }
            } else {
                for i in 0..n {
                    let s = rh[i] + ax[i] * pxm[i] + bx[i] * pxp[i] + az[i] * pzm[i] + bz[i] * pzp[i];
                    tm[i] = s * iv[i];
                }
            }
        }
        let mut i = (skip + off) % 2;
        while i < n {
            phi.write(c + i, tmp[i]);
            i += 2;
        }
        off += n;
    }
}

#[inline]
fn unpack(lay: &Layout, c: usize) -> [usize; 3] {
    lay.unpack(c)
}

/// Child index range along one axis of coarse index `ci`.
#[inline]
fn children(ci: usize, coarsen: bool, nf: usize) -> std::ops::Range<usize> {
    if coarsen {
        2 * ci..(2 * ci + 2).min(nf)
    } else {
        ci..ci + 1
    }
}

fn build_coarse(f: &Level, c: &mut Level) {
    let cl = c.lay;
    let fl = f.lay;
    let cn = c.n;
    let fnn = f.n;
    let co = f.coarsen;
    let per = c.periodic;
    let tptr = [SyncPtr(c.t[0].as_mut_ptr()), SyncPtr(c.t[1].as_mut_ptr()), SyncPtr(c.t[2].as_mut_ptr())];
    let dptr = [SyncPtr(c.tdir[0].as_mut_ptr()), SyncPtr(c.tdir[1].as_mut_ptr()), SyncPtr(c.tdir[2].as_mut_ptr())];
    let (cw, cdc) = (&c.w, &c.dc);
    let cactive = &c.active;
    let sp = &c.spans;
    // Every non-zero coarse conductance is the minus face of an active coarse
    // cell (a face is open only between two active cells); the periodic plus
    // face of the last cell (ghost slot) repeats face 0.
    let coarse_face = |a: usize, cc: [usize; 3]| -> Real {
        let (b, d) = ((a + 1) % 3, (a + 2) % 3);
        let fa = if co[a] { (2 * cc[a]).min(fnn[a]) } else { cc[a] };
        let mut sum = 0.0;
        for jb in children(cc[b], co[b], fnn[b]) {
            for jd in children(cc[d], co[d], fnn[d]) {
                let mut fi = [0usize; 3];
                fi[a] = fa;
                fi[b] = jb;
                fi[d] = jd;
                sum += f.t[a][fl.at(fi[0], fi[1], fi[2])];
            }
        }
        if per[a] && cn[a] == 1 {
            0.0
        } else {
            sum * f.dc[a][fa] / cdc[a][cc[a]]
        }
    };
    sp.par_k(|kc| {
        for jc in 0..cn[1] {
            let (lo, hi) = sp.row(jc, kc);
            for ic in lo..hi {
                let cc = [ic, jc, kc];
                let idx = cl.at(ic, jc, kc);
                for a in 0..3 {
                    let (b, d) = ((a + 1) % 3, (a + 2) % 3);
                    let v = coarse_face(a, cc);
                    // SAFETY: each coarse cell (and its periodic ghost slot) is visited by one task.
                    unsafe { tptr[a].write(idx, v) };
                    if per[a] && cc[a] == 0 && cn[a] > 1 {
                        let mut g = cc;
                        g[a] = cn[a];
                        unsafe { tptr[a].write(cl.at(g[0], g[1], g[2]), v) };
                    }
                    let mut s = 0.0;
                    if cactive[idx] {
                        for ja in children(cc[a], co[a], fnn[a]) {
                            for jb in children(cc[b], co[b], fnn[b]) {
                                for jd in children(cc[d], co[d], fnn[d]) {
                                    let mut fi = [0usize; 3];
                                    fi[a] = ja;
                                    fi[b] = jb;
                                    fi[d] = jd;
                                    let td = f.tdir[a][fl.at(fi[0], fi[1], fi[2])];
                                    if td != 0.0 {
                                        s += td * f.w[a][ja] / cw[a][cc[a]];
                                    }
                                }
                            }
                        }
                    }
                    unsafe { dptr[a].write(idx, s) };
                }
            }
        }
    });
    // a periodic ghost slot written from slab kc = 0 may lie in slab cn[2] (axis z):
    // that write happened inside the task of slab 0 only, no other task touches it.
    let _ = fnn;
}

/// Coarse right-hand side = sum of the child residuals `rhs - L phi` (the
/// fine residual is formed on the fly, no separate pass).
fn restrict_residual(f: &Level, c: &mut Level) {
    const W: usize = 32;
    let cl = c.lay;
    let fl = f.lay;
    let (fnn, co) = (f.n, f.coarsen);
    let fphi = &f.phi;
    let cact = &c.active;
    let op = SyncPtr(c.rhs.as_mut_ptr());
    let sp = &c.spans;
    let wide = wide_simd();
    sp.par_k(|kc| {
        let mut acc = [0.0 as Real; W];
        let mut res = [0.0 as Real; 2 * W];
        for jc in 0..sp.m[1] {
            let (lo, hi) = sp.row(jc, kc);
            let mut ic0 = lo;
            while ic0 < hi {
                let m = W.min(hi - ic0);
                // fine cells of the chunk along x
                let (fs, fe) = if co[0] { (2 * ic0, (2 * (ic0 + m)).min(fnn[0])) } else { (ic0, ic0 + m) };
                acc[..m].fill(0.0);
                // same summation order per coarse cell as a loop over (k, j, i) children
                for k in children(kc, co[2], fnn[2]) {
                    for j in children(jc, co[1], fnn[1]) {
                        let rr = &mut res[..fe - fs];
                        lx_row_dispatch::<true>(wide, f, fphi, fl.at(fs, j, k), rr);
                        if co[0] {
                            for (q, a) in acc[..m].iter_mut().enumerate() {
                                let i = 2 * q;
                                *a += rr[i];
                                if i + 1 < rr.len() {
                                    *a += rr[i + 1];
                                }
                            }
                        } else {
                            for (a, r) in acc[..m].iter_mut().zip(rr.iter()) {
                                *a += *r;
                            }
                        }
                    }
                }
                for q in 0..m {
                    let ci = cl.at(ic0 + q, jc, kc);
                    // SAFETY: coarse slab kc is written by this task only.
                    unsafe { op.write(ci, if cact[ci] { acc[q] } else { 0.0 }) };
                }
                ic0 += m;
            }
        }
    });
}

fn prolong_add(c: &Level, f: &mut Level) {
    let cl = c.lay;
    let fl = f.lay;
    let co = f.coarsen;
    let cphi = &c.phi;
    let invd = &f.inv_diag;
    let op = SyncPtr(f.phi.as_mut_ptr());
    let sp = &f.spans;
    sp.par_k(|k| {
        let pk = if co[2] { k / 2 } else { k };
        for j in 0..sp.m[1] {
            let pj = if co[1] { j / 2 } else { j };
            let (lo, hi) = sp.row(j, k);
            for i in lo..hi {
                let fi = fl.at(i, j, k);
                if invd[fi] == 0.0 {
                    continue;
                }
                let pi = if co[0] { i / 2 } else { i };
                // SAFETY: fine slab k is written by this task only.
                unsafe { op.write(fi, op.read(fi) + cphi[cl.at(pi, pj, pk)]) };
            }
        }
    });
}

#[cfg(test)]
#[allow(clippy::field_reassign_with_default)]
mod tests {
    use super::*;
    use crate::params::BoundaryCondition;
    use crate::sdf::PipeInterior;
    use ifprs_core::rng::Rng;
    use ifprs_core::Vec3;

    fn random_rhs(n: usize, seed: u64) -> Vec<Real> {
        let mut r = Rng::new(seed);
        (0..n).map(|_| r.uniform_in(-1.0, 1.0)).collect()
    }

    /// Brute-force check: after a solve the residual computed independently is small.
    fn check_solution(grid: &Grid, geo: &Geometry, bnd: &Boundaries, mode: MultigridMode) -> MgReport {
        let mut p = MultigridParams::default();
        p.mode = mode;
        p.tolerance = 1e-10;
        p.max_coarse_cells = 8;
        let mut mg = Multigrid::for_geometry(grid, geo, bnd, p).unwrap();
        let mut b = random_rhs(grid.cells(), 3);
        for (c, s) in geo.solid_mask().iter().enumerate() {
            if *s {
                b[c] = 0.0;
            }
        }
        if mg.closed_regions() > 0 {
            let m = b.iter().sum::<Real>() / geo.fluid_cells() as Real;
            for (c, s) in geo.solid_mask().iter().enumerate() {
                if !*s {
                    b[c] -= m;
                }
            }
        }
        let mut phi = vec![0.0; grid.cells()];
        let rep = mg.solve(&b, &mut phi).unwrap();
        // independent residual with the same conductances from the level
        let lv = &mg.levels[0];
        let mut xp = vec![0.0; lv.lay.len()];
        let n = grid.n();
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    xp[lv.lay.at(i, j, k)] = phi[grid.index(i, j, k)];
                }
            }
        }
        Level::sync_periodic(&lv.lay, n, lv.periodic, &mut xp);
        let mut out = vec![0.0; lv.lay.len()];
        lv.apply(&xp, &mut out);
        let mut maxr: Real = 0.0;
        let mut maxb: Real = 0.0;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = grid.index(i, j, k);
                    if geo.is_fluid(c) {
                        maxr = maxr.max((out[lv.lay.at(i, j, k)] - b[c]).abs());
                        maxb = maxb.max(b[c].abs());
                    }
                }
            }
        }
        assert!(maxr <= 1e-8 * maxb, "residual {maxr} vs {maxb}");
        eprintln!("MG {:?} levels {:?}", rep, mg.level_dims());
        rep
    }

    #[test]
    fn solves_dirichlet_neumann_and_periodic_problems() {
        let grid = Grid::uniform([12, 10, 9], Vec3::zeros(), Vec3::new(1.2, 1.0, 0.9)).unwrap();
        let geo = Geometry::all_fluid(&grid);
        for mode in [MultigridMode::Pcg, MultigridMode::VCycle] {
            let open = Boundaries::default().with(crate::params::Side::ZMax, BoundaryCondition::OPEN);
            let r = check_solution(&grid, &geo, &open, mode);
            assert!(r.mean_factor < 0.3, "{mode:?} open: {r:?}");
            let closed = Boundaries::default();
            let r = check_solution(&grid, &geo, &closed, mode);
            assert!(r.mean_factor < 0.3, "{mode:?} closed: {r:?}");
            let per = Boundaries::default().periodic(0).periodic(2);
            check_solution(&grid, &geo, &per, mode);
        }
    }

    #[test]
    fn masked_pipe_with_cut_cells_converges_fast() {
        let h = 0.12 / 16.0;
        let grid =
            Grid::uniform([20, 20, 24], Vec3::new(-10.0 * h, -10.0 * h, 0.0), Vec3::new(10.0 * h, 10.0 * h, 24.0 * h))
                .unwrap();
        let pipe =
            PipeInterior::new(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 1.0), 0.06).closed_ends(false, false);
        let geo = Geometry::from_sdf(&grid, &pipe, Default::default()).unwrap();
        let bnd = Boundaries::default().with(crate::params::Side::ZMax, BoundaryCondition::OPEN);
        let r = check_solution(&grid, &geo, &bnd, MultigridMode::Pcg);
        assert!(r.mean_factor < 0.2, "{r:?}");
    }

    #[test]
    fn two_d_mode_solves() {
        let grid = Grid::uniform_2d(32, 24, (0.0, 1.0), (0.0, 0.75), 0.1).unwrap();
        let geo = Geometry::all_fluid(&grid);
        check_solution(&grid, &geo, &Boundaries::default(), MultigridMode::Pcg);
    }
}
