//! The structured fine level of the multigrid: layout, coefficients and the
//! red-black smoother.
//!
//! Owns [`FineMap`] (how a physical cell `(i, j, k)` maps into the level's padded
//! arrays), [`Fine`] (the fine operator in double precision: conductances,
//! diagonals, the mask, the row ranges; what the Krylov iteration applies) and
//! [`Smoother`] (the fine level of the V-cycle in its own precision: a copy of the
//! coefficients, its iterate, right-hand side and residual, with the red-black
//! Gauss-Seidel half-sweeps).
//!
//! The arrays are stored with the grid's *longest* axis as the unit-stride axis
//! (internal axis 0), and a flat axis (the `y` of 2D mode) as the outermost one
//! (internal axis 2). On the inclined-fall-pipe grid the pipe runs along `z`, so
//! the rows the smoother walks follow the pipe (~400 cells) instead of crossing it
//! (~16): the per-row overhead of the loops is paid 25 times less often. Loops run
//! in parallel over work-balanced ranges of internal axis-2 slabs. It must not
//! know about the coarse levels or the Krylov iteration.

use super::simd::{gs_row_dispatch, lx_row_dispatch, wide_simd, Float, Stencil};
use crate::grid::Layout;
use crate::par::{SendPtr, Spans, SyncPtr};
use ifprs_core::Real;

/// Physical -> internal index map of the fine level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct FineMap {
    /// Padded layout of the internal axes (one ghost layer each).
    pub lay: Layout,
    /// `perm[q]` = the physical axis stored as internal axis `q`.
    pub perm: [usize; 3],
    /// `inv[a]` = the internal axis of physical axis `a`.
    pub inv: [usize; 3],
}

impl FineMap {
    /// The map for a grid of `n` physical cells per axis: the longest axis (the
    /// first of equals) becomes internal axis 0, a flat axis (`n = 1`) internal axis 2.
    pub fn new(n: [usize; 3]) -> FineMap {
        let mut first = 0;
        for a in 1..3 {
            if n[a] > n[first] {
                first = a;
            }
        }
        let rest: Vec<usize> = (0..3).filter(|&a| a != first).collect();
        let (b, c) = (rest[0], rest[1]);
        // a flat axis goes last; otherwise keep physical order
        let perm = if n[b] == 1 && n[c] > 1 { [first, c, b] } else { [first, b, c] };
        let mut inv = [0; 3];
        for q in 0..3 {
            inv[perm[q]] = q;
        }
        FineMap { lay: Layout::new([n[perm[0]], n[perm[1]], n[perm[2]]], 1), perm, inv }
    }
    /// Padded index of physical cell `(i, j, k)` (coordinates up to one ghost layer outside allowed via `idx`).
    #[inline(always)]
    pub fn at(&self, i: usize, j: usize, k: usize) -> usize {
        let q = [i, j, k];
        self.lay.at(q[self.perm[0]], q[self.perm[1]], q[self.perm[2]])
    }
    /// Index offset of the neighbour along physical axis `a`.
    #[inline(always)]
    pub fn stride(&self, a: usize) -> usize {
        self.lay.s[self.inv[a]]
    }
    /// Physical `[i, j, k]` of internal interior coordinates `q`.
    #[inline]
    pub fn physical(&self, q: [usize; 3]) -> [usize; 3] {
        let mut p = [0; 3];
        for r in 0..3 {
            p[self.perm[r]] = q[r];
        }
        p
    }
    /// Per-axis flags of the internal axes, reordered to the physical axes.
    #[inline]
    pub fn physical_bools(&self, q: [bool; 3]) -> [bool; 3] {
        let mut p = [false; 3];
        for r in 0..3 {
            p[self.perm[r]] = q[r];
        }
        p
    }
}

/// The fine level (internal axes; see the module documentation).
pub(crate) struct Fine {
    pub map: FineMap,
    /// Interior cells per internal axis.
    pub n: [usize; 3],
    /// Periodic internal axes.
    pub periodic: [bool; 3],
    /// Whether internal axis 2 couples cells (false on the flat axis of 2D mode).
    pub axis2: bool,
    /// Cells carrying an unknown (padded).
    pub active: Vec<bool>,
    /// Row ranges of the active cells.
    pub spans: Spans,
    /// Face conductances, internal axis by axis (`t[a * len + c]`: minus face of padded cell `c` along `a`).
    pub t: Vec<Real>,
    /// Dirichlet conductances, internal axis by axis and cell (as `t`).
    pub tdir: Vec<Real>,
    pub diag: Vec<Real>,
    pub inv_diag: Vec<Real>,
}

impl Fine {
    /// A level with no unknowns yet (`active` and coefficients set by the caller).
    pub fn new(map: FineMap, periodic_physical: [bool; 3]) -> Fine {
        let lay = map.lay;
        let n = lay.m;
        let periodic = [periodic_physical[map.perm[0]], periodic_physical[map.perm[1]], periodic_physical[map.perm[2]]];
        let len = lay.len();
        let z = || vec![0.0; len];
        Fine {
            map,
            n,
            periodic,
            axis2: n[2] > 1 || periodic[2],
            active: vec![false; len],
            spans: Spans::default(),
            t: vec![0.0; 3 * len],
            tdir: vec![0.0; 3 * len],
            diag: z(),
            inv_diag: z(),
        }
    }

    /// Length of the padded arrays.
    #[inline]
    pub fn len(&self) -> usize {
        self.map.lay.len()
    }

    pub fn make_spans(&mut self) {
        let (lay, act) = (self.map.lay, &self.active);
        self.spans = Spans::new(self.n, |i, j, k| act[lay.at(i, j, k)]);
    }

    #[inline]
    pub fn lay(&self) -> Layout {
        self.map.lay
    }

    /// The conductances of each internal axis.
    #[inline]
    pub fn t3(&self) -> [&[Real]; 3] {
        let len = self.len();
        [&self.t[..len], &self.t[len..2 * len], &self.t[2 * len..]]
    }

    /// The Dirichlet conductances of each internal axis.
    #[inline]
    pub fn tdir3(&self) -> [&[Real]; 3] {
        let len = self.len();
        [&self.tdir[..len], &self.tdir[len..2 * len], &self.tdir[2 * len..]]
    }

    /// Copies interior boundary layers into the ghost layers of periodic axes.
    pub fn sync_periodic<F: Copy>(lay: &Layout, n: [usize; 3], periodic: [bool; 3], v: &mut [F]) {
        for a in 0..3 {
            // a single periodic cell couples only to itself (zero conductance): nothing to copy
            if !periodic[a] || n[a] == 1 {
                continue;
            }
            let (b, c) = ((a + 1) % 3, (a + 2) % 3);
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

    pub fn sync<F: Copy>(&self, v: &mut [F]) {
        Fine::sync_periodic(&self.map.lay, self.n, self.periodic, v);
    }

    /// Diagonals from the conductances (`1/diag = 0` on cells without an unknown).
    pub fn compute_diag(&mut self) {
        let lay = self.lay();
        let (s1, s2) = (lay.s[1], lay.s[2]);
        let (dp, ip) = (SyncPtr(self.diag.as_mut_ptr()), SyncPtr(self.inv_diag.as_mut_ptr()));
        let (t, tdir, active) = (self.t3(), self.tdir3(), &self.active);
        let sp = &self.spans;
        sp.par_balanced(|k| {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                if hi <= lo {
                    continue;
                }
                let (c0, m) = (lay.at(0, j, k) + lo, hi - lo);
                fn seg(v: &[Real], at: usize, m: usize) -> &[Real] {
                    &v[at..at + m]
                }
                let r = |v, off: usize| seg(v, c0 + off, m);
                // SAFETY: slab k is written by this task only.
                let (dv, iv) = unsafe { (dp.slice(c0, m), ip.slice(c0, m)) };
                diag_row(
                    [r(t[0], 0), r(t[0], 1), r(t[1], 0), r(t[1], s1), r(t[2], 0), r(t[2], s2)],
                    [r(tdir[0], 0), r(tdir[1], 0), r(tdir[2], 0)],
                    &active[c0..c0 + m],
                    dv,
                    iv,
                );
            }
        });
    }

    fn stencil<'a>(&'a self, rhs: &'a [Real]) -> Stencil<'a, Real> {
        let lay = self.lay();
        Stencil { t: self.t3(), diag: &self.diag, inv_diag: &self.inv_diag, rhs, s1: lay.s[1], s2: lay.s[2] }
    }

    /// `out = L x` on one row chunk (for the Krylov loop): see [`lx_row_dispatch`].
    #[inline(always)]
    pub fn apply_row(&self, wide: bool, x: &[Real], c0: usize, out: &mut [Real]) {
        let st = self.stencil(&self.diag);
        if self.axis2 {
            lx_row_dispatch::<Real, false, true>(wide, &st, x, c0, out);
        } else {
            lx_row_dispatch::<Real, false, false>(wide, &st, x, c0, out);
        }
    }

    /// `(L x)_c` of an active cell.
    #[inline(always)]
    pub fn lx(&self, x: &[Real], c: usize) -> Real {
        let lay = self.lay();
        let (s1, s2) = (lay.s[1], lay.s[2]);
        let t = self.t3();
        self.diag[c] * x[c]
            - t[0][c] * x[c - 1]
            - t[0][c + 1] * x[c + 1]
            - t[1][c] * x[c - s1]
            - t[1][c + s1] * x[c + s1]
            - t[2][c] * x[c - s2]
            - t[2][c + s2] * x[c + s2]
    }

    /// Calls `f(c0, len)` for every non-empty row `[c0, c0 + len)` of the spans, in parallel.
    pub fn for_rows<F: Fn(usize, usize) + Sync + Send>(&self, f: F) {
        let lay = self.lay();
        let sp = &self.spans;
        sp.par_balanced(|k| {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                if hi > lo {
                    f(lay.at(lo, j, k), hi - lo);
                }
            }
        });
    }

    /// Applies `f(c)` to every cell index inside the spans, in parallel.
    pub fn for_cells<F: Fn(usize) + Sync + Send>(&self, f: F) {
        let lay = self.lay();
        let sp = &self.spans;
        sp.par_balanced(|k| {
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

/// The fine level of the V-cycle in precision `F`: the coefficients of [`Fine`]
/// rounded to `F` (refreshed by [`Smoother::load`]), with the level's iterate,
/// right-hand side and residual.
pub(crate) struct Smoother<F: Float> {
    /// Conductances, internal axis by axis (as [`Fine::t`]).
    pub t: Vec<F>,
    pub diag: Vec<F>,
    pub inv_diag: Vec<F>,
    pub phi: Vec<F>,
    pub rhs: Vec<F>,
    pub res: Vec<F>,
}

impl<F: Float> Smoother<F> {
    pub fn new(len: usize) -> Smoother<F> {
        let z = || vec![F::ZERO; len];
        Smoother { t: vec![F::ZERO; 3 * len], diag: z(), inv_diag: z(), phi: z(), rhs: z(), res: z() }
    }

    /// Rounds the fine operator's conductances and diagonals to `F`, where the
    /// stencil of an active cell reads them (the minus and plus faces of every cell of
    /// the spans; the rest stays zero).
    pub fn load(&mut self, fine: &Fine) {
        let lay = fine.lay();
        let len = fine.len();
        let tp = SendPtr(self.t.as_mut_ptr());
        let (dp, ip) = (SendPtr(self.diag.as_mut_ptr()), SendPtr(self.inv_diag.as_mut_ptr()));
        let (t, d, iv) = (&fine.t, &fine.diag, &fine.inv_diag);
        let cvt = |dst: SendPtr<F>, src: &[Real], at: usize, n: usize| {
            // SAFETY: see the callers (disjoint slabs, or identical values written twice).
            for (o, &x) in unsafe { dst.slice(at, n) }.iter_mut().zip(&src[at..at + n]) {
                *o = F::from_f64(x);
            }
        };
        let sp = &fine.spans;
        // two phases: the plus faces of a slab's cells lie in the next slab
        sp.par_balanced_two_phase(|k| {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                if hi <= lo {
                    continue;
                }
                let (c, n) = (lay.at(lo, j, k), hi - lo);
                cvt(dp, d, c, n);
                cvt(ip, iv, c, n);
                cvt(tp, t, c, n + 1);
                for a in 1..3 {
                    cvt(tp, t, a * len + c, n);
                    cvt(tp, t, a * len + c + lay.s[a], n);
                }
            }
        });
    }

    fn stencil(&self, len: usize, lay: Layout) -> Stencil<'_, F> {
        Stencil {
            t: [&self.t[..len], &self.t[len..2 * len], &self.t[2 * len..]],
            diag: &self.diag,
            inv_diag: &self.inv_diag,
            rhs: &self.rhs,
            s1: lay.s[1],
            s2: lay.s[2],
        }
    }

    /// One red (colour 0) or black (colour 1) Gauss-Seidel half-sweep.
    pub fn gs_colour(&mut self, fine: &Fine, colour: usize) {
        if fine.axis2 {
            self.gs_sweep::<true>(fine, colour);
        } else {
            self.gs_sweep::<false>(fine, colour);
        }
        fine.sync(&mut self.phi);
    }

    /// The first red half-sweep from a zero initial guess: `rhs / diag` on red
    /// cells, zero on black ones (the values of a plain sweep from zero).
    pub fn gs_first_red(&mut self, fine: &Fine) {
        let ptr = SendPtr(self.phi.as_mut_ptr());
        let (rhs, invd) = (&self.rhs[..], &self.inv_diag[..]);
        // SAFETY: slab k is written by this task only.
        fine.spans.par_balanced(|k| unsafe { first_red_slab(fine, ptr, rhs, invd, k) });
        fine.sync(&mut self.phi);
    }

    /// Half-sweep kernel. Cells without an unknown inside the spans have `1/diag = 0`
    /// and stay at (signed) zero, so the loop needs no branch.
    fn gs_sweep<const A2: bool>(&mut self, fine: &Fine, colour: usize) {
        let lay = fine.lay();
        let ptr = SendPtr(self.phi.as_mut_ptr());
        let len = self.phi.len();
        let st = self.stencil(len, lay);
        let wide = wide_simd();
        // SAFETY: the slab belongs to this task's range (two-phase ranges).
        fine.spans.par_balanced_two_phase(|k| unsafe { gs_slab::<F, A2>(fine, wide, ptr, &st, len, k, colour) });
    }

    /// A whole Gauss-Seidel sweep: colour `first` (`None`: the first red half-sweep
    /// from a zero guess, [`Self::gs_first_red`]; `Some(c)`: colour `c`), then the other
    /// colour, fused into one pass over the slabs ([`crate::par::Spans::par_balanced_fused`];
    /// the same values as the two half-sweeps one after the other). Without a periodic
    /// axis only: periodic ghosts are copied between the two half-sweeps.
    pub fn gs_pair(&mut self, fine: &Fine, first: Option<usize>) {
        if fine.periodic.iter().any(|&p| p) {
            match first {
                None => self.gs_first_red(fine),
                Some(c) => self.gs_colour(fine, c),
            }
            let second = first.map_or(1, |c| 1 - c);
            return self.gs_colour(fine, second);
        }
        if fine.axis2 {
            self.gs_pair_fused::<true>(fine, first);
        } else {
            self.gs_pair_fused::<false>(fine, first);
        }
    }

    fn gs_pair_fused<const A2: bool>(&mut self, fine: &Fine, first: Option<usize>) {
        let lay = fine.lay();
        let ptr = SendPtr(self.phi.as_mut_ptr());
        let len = self.phi.len();
        let st = self.stencil(len, lay);
        let (rhs, invd) = (&self.rhs[..], &self.inv_diag[..]);
        let wide = wide_simd();
        let second = first.map_or(1, |c| 1 - c);
        // SAFETY: `par_balanced_fused` runs each pass on a slab in one task, never next
        // to a slab another task writes at the same time.
        fine.spans.par_balanced_fused(
            |k| unsafe {
                match first {
                    None => first_red_slab(fine, ptr, rhs, invd, k),
                    Some(c) => gs_slab::<F, A2>(fine, wide, ptr, &st, len, k, c),
                }
            },
            |k| unsafe { gs_slab::<F, A2>(fine, wide, ptr, &st, len, k, second) },
        );
    }

    /// `res = rhs - L phi` on the active cells (0 elsewhere in the spans).
    pub fn residual(&mut self, fine: &Fine) {
        let lay = fine.lay();
        let out = SendPtr(self.res.as_mut_ptr());
        let len = self.phi.len();
        let st = self.stencil(len, lay);
        let phi = &self.phi[..];
        let sp = &fine.spans;
        let wide = wide_simd();
        let a2 = fine.axis2;
        sp.par_balanced(|k| {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                if lo >= hi {
                    continue;
                }
                let c = lay.at(lo, j, k);
                // SAFETY: slab k of `res` is written by this task only.
                let o = unsafe { out.slice(c, hi - lo) };
                if a2 {
                    lx_row_dispatch::<F, true, true>(wide, &st, phi, c, o);
                } else {
                    lx_row_dispatch::<F, true, false>(wide, &st, phi, c, o);
                }
            }
        });
    }
}

/// The first red half-sweep on slab `k` (see [`Smoother::gs_first_red`]).
///
/// # Safety
/// No other task reads or writes slab `k` of `phi` meanwhile.
#[inline(always)]
unsafe fn first_red_slab<F: Float>(fine: &Fine, ptr: SendPtr<F>, rhs: &[F], invd: &[F], k: usize) {
    let lay = fine.lay();
    let sp = &fine.spans;
    for j in 0..sp.m[1] {
        let (lo, hi) = sp.row(j, k);
        if hi <= lo {
            continue;
        }
        let c = lay.at(lo, j, k);
        let n = hi - lo;
        let out = ptr.slice(c, n);
        let first = (lo + j + k) % 2; // 0: the row starts on a red cell
        for (q, (o, (&r, &d))) in out.iter_mut().zip(rhs[c..c + n].iter().zip(&invd[c..c + n])).enumerate() {
            *o = if (q + first) % 2 == 0 { r * d } else { F::ZERO };
        }
    }
}

/// One colour's Gauss-Seidel update on slab `k` (see [`Smoother::gs_colour`]).
///
/// # Safety
/// No other task writes slab `k` or its neighbours meanwhile, nor reads slab `k`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn gs_slab<F: Float, const A2: bool>(
    fine: &Fine,
    wide: bool,
    ptr: SendPtr<F>,
    st: &Stencil<F>,
    len: usize,
    k: usize,
    colour: usize,
) {
    let lay = fine.lay();
    let s2 = lay.s[2];
    let sp = &fine.spans;
    for j in 0..sp.m[1] {
        let (lo, hi) = sp.row(j, k);
        if lo >= hi {
            continue;
        }
        let base = lay.at(0, j, k);
        // every index below is inside the padded arrays (one ghost layer on every axis)
        assert!(base + hi + s2 <= len && base + lo >= s2);
        gs_row_dispatch::<F, A2>(wide, ptr, st, base + lo, hi - lo, (lo + j + k + colour) % 2);
    }
}

/// The diagonal (the sum of a row's six conductances and three Dirichlet ones, in
/// that order) and its inverse (zero for inactive cells) over one row segment; the
/// outputs are parameters of their own so that the loop needs no aliasing checks.
#[inline(always)]
fn diag_row(t: [&[Real]; 6], tdir: [&[Real]; 3], active: &[bool], dv: &mut [Real], iv: &mut [Real]) {
    let m = dv.len().min(iv.len()).min(active.len());
    let [t0, t1, t2, t3, t4, t5] = t.map(|x| &x[..m]);
    let [d0, d1, d2] = tdir.map(|x| &x[..m]);
    for q in 0..m {
        let d = t0[q] + t1[q] + t2[q] + t3[q] + t4[q] + t5[q] + d0[q] + d1[q] + d2[q];
        dv[q] = d;
        iv[q] = if active[q] && d > 0.0 { 1.0 / d } else { 0.0 };
    }
}
