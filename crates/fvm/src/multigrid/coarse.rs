//! The coarse levels of the multigrid: unstructured aggregates stored as sparse
//! rows.
//!
//! Owns [`Coarse`]: one level below the fine grid, whose unknowns are the
//! aggregates built by [`super::aggregate`], with its symmetric operator in
//! compressed rows, the recipe that recomputes the operator from the level below
//! each time the fine conductances change, a multi-colour Gauss-Seidel smoother,
//! the residual, and the transfers to and from the level below (restriction sums
//! the children's residuals, prolongation adds the aggregate's correction to
//! each child: piecewise constant, transposes of each other).
//!
//! Every loop is parallel over rows whose results depend only on values of
//! other rows (colours) or of the level below, in an order fixed by the
//! hierarchy, so results do not depend on the thread count. It must not know
//! about the grid, velocities or the Krylov iteration.

use super::simd::Float;
use crate::par::SendPtr;
use ifprs_core::Real;
use rayon::prelude::*;

/// Rows per rayon task in the coarse loops (smaller loops run on the calling thread).
const MIN_ROWS: usize = 2048;

/// Lists of `(source, weight)` per item, in compressed form.
#[derive(Clone, Debug, Default)]
pub(crate) struct Sums {
    pub ptr: Vec<u32>,
    pub src: Vec<u32>,
    pub w: Vec<Real>,
}

impl Sums {
    #[inline(always)]
    pub fn eval(&self, q: usize, from: &[Real]) -> Real {
        let (a, b) = (self.ptr[q] as usize, self.ptr[q + 1] as usize);
        let mut s = 0.0;
        for e in a..b {
            s += from[self.src[e] as usize] * self.w[e];
        }
        s
    }
    pub fn len(&self) -> usize {
        self.ptr.len().saturating_sub(1)
    }
}

/// One coarse level (see the module documentation), smoothed in precision `F`
/// (its operator is recomputed in double precision and rounded).
#[derive(Debug, Default)]
pub(crate) struct Coarse<F: Float> {
    /// Unknowns.
    pub n: usize,
    /// Compressed rows of the off-diagonal conductances `T_ij > 0` (`A_ij = -T_ij`),
    /// in double precision (`val64`, `diag64`: the direct solve) and in `F`.
    pub row: Vec<u32>,
    pub col: Vec<u32>,
    pub val64: Vec<Real>,
    pub diag64: Vec<Real>,
    pub val: Vec<F>,
    pub diag: Vec<F>,
    pub inv_diag: Vec<F>,
    /// Dirichlet conductance of each unknown (all axes).
    pub tdir: Vec<Real>,
    /// Undirected edges: their conductance from the level below (`edge_sums`),
    /// and their two positions in `val`.
    pub edge_sums: Sums,
    pub edge_pos: Vec<(u32, u32)>,
    pub edge_val: Vec<Real>,
    /// Dirichlet entries: unknown, value from the level below.
    pub dir_unknown: Vec<u32>,
    pub dir_sums: Sums,
    pub dir_val: Vec<Real>,
    /// Children (unknowns of the level below, padded fine indices on level 1), per unknown.
    pub child_ptr: Vec<u32>,
    pub child: Vec<u32>,
    /// Aggregate on the next level of each unknown (empty on the last level).
    pub agg: Vec<u32>,
    /// Unknowns are numbered colour by colour: colour `c` is the rows
    /// `colour_ptr[c]..colour_ptr[c + 1]` (no two rows of a colour are coupled).
    pub colour_ptr: Vec<u32>,
    pub phi: Vec<F>,
    pub rhs: Vec<F>,
    pub res: Vec<F>,
}

/// Calls `f(r0, r1)` for chunks `r0..r1` covering the rows `lo..hi`, in parallel.
#[inline]
fn par_chunks<F: Fn(usize, usize) + Sync + Send>(lo: usize, hi: usize, f: F) {
    let n = hi - lo;
    if n <= MIN_ROWS {
        f(lo, hi);
    } else {
        let chunks = n.div_ceil(MIN_ROWS);
        (0..chunks).into_par_iter().for_each(|q| f(lo + q * MIN_ROWS, (lo + (q + 1) * MIN_ROWS).min(hi)));
    }
}

/// Calls `f(r)` for every row of `0..n`, in parallel over chunks of rows.
#[inline]
fn par_range<F: Fn(usize) + Sync + Send>(n: usize, f: F) {
    par_chunks(0, n, |r0, r1| (r0..r1).for_each(&f))
}

impl<F: Float> Coarse<F> {
    /// Recomputes the operator from the level below: `edge_from` holds the lower
    /// level's edge conductances (the fine face arrays, concatenated by axis, on
    /// level 1), `dir_from` its Dirichlet values.
    pub fn update(&mut self, edge_from: &[Real], dir_from: &[Real]) {
        {
            let ev = SendPtr(self.edge_val.as_mut_ptr());
            let v64 = SendPtr(self.val64.as_mut_ptr());
            let vp = SendPtr(self.val.as_mut_ptr());
            let (sums, pos) = (&self.edge_sums, &self.edge_pos);
            par_range(sums.len(), |e| {
                let (ev, v64, vp) = (ev, v64, vp);
                let v = sums.eval(e, edge_from);
                let (p, q) = pos[e];
                // SAFETY: edge e and its two row positions are written by this task only.
                unsafe {
                    *ev.0.add(e) = v;
                    *v64.0.add(p as usize) = v;
                    *v64.0.add(q as usize) = v;
                    *vp.0.add(p as usize) = F::from_f64(v);
                    *vp.0.add(q as usize) = F::from_f64(v);
                }
            });
        }
        self.tdir.iter_mut().for_each(|t| *t = 0.0);
        for d in 0..self.dir_sums.len() {
            let v = self.dir_sums.eval(d, dir_from);
            self.dir_val[d] = v;
            self.tdir[self.dir_unknown[d] as usize] += v;
        }
        let (row, val, tdir) = (&self.row, &self.val64, &self.tdir);
        let d64 = SendPtr(self.diag64.as_mut_ptr());
        let (dp, ip) = (SendPtr(self.diag.as_mut_ptr()), SendPtr(self.inv_diag.as_mut_ptr()));
        par_range(self.n, |r| {
            let (a, b) = (row[r] as usize, row[r + 1] as usize);
            let mut d = 0.0;
            for e in a..b {
                d += val[e];
            }
            d += tdir[r];
            // SAFETY: row r is written by this task only.
            unsafe {
                d64.write(r, d);
                dp.write(r, F::from_f64(d));
                ip.write(r, F::from_f64(if d > 0.0 { 1.0 / d } else { 0.0 }));
            }
        });
    }

    /// `phi = 0`, then `sweeps` symmetric-order multi-colour Gauss-Seidel sweeps
    /// (colours ascending when `forward`, descending otherwise).
    pub fn smooth(&mut self, sweeps: usize, forward: bool, zero_start: bool) {
        if zero_start {
            self.phi.iter_mut().for_each(|p| *p = F::ZERO);
        }
        let nc = self.colour_ptr.len() - 1;
        for _ in 0..sweeps {
            for q in 0..nc {
                let c = if forward { q } else { nc - 1 - q };
                let (lo, hi) = (self.colour_ptr[c] as usize, self.colour_ptr[c + 1] as usize);
                let (row, col, val, rhs, invd) = (&self.row, &self.col, &self.val, &self.rhs, &self.inv_diag);
                let pp = SendPtr(self.phi.as_mut_ptr());
                par_chunks(lo, hi, |r0, r1| {
                    let (rows, rh, iv) = (&row[r0..=r1], &rhs[r0..r1], &invd[r0..r1]);
                    for q in 0..r1 - r0 {
                        let (a, b) = (rows[q] as usize, rows[q + 1] as usize);
                        let mut s = rh[q];
                        for (&v, &c) in val[a..b].iter().zip(&col[a..b]) {
                            // SAFETY: rows of other colours are not written during this colour;
                            // every column is < n (built so).
                            s += v * unsafe { pp.read(c as usize) };
                        }
                        // SAFETY: row r0 + q is written by this task only and read by no other task now.
                        unsafe { pp.write(r0 + q, s * iv[q]) };
                    }
                });
            }
        }
    }

    /// `res = rhs - A phi`.
    pub fn residual(&mut self) {
        let (row, col, val, rhs, diag, phi) = (&self.row, &self.col, &self.val, &self.rhs, &self.diag, &self.phi);
        let rp = SendPtr(self.res.as_mut_ptr());
        par_chunks(0, self.n, |r0, r1| {
            // SAFETY: rows r0..r1 are written by this task only.
            let out = unsafe { rp.slice(r0, r1 - r0) };
            let (rows, rh, dg, ph) = (&row[r0..=r1], &rhs[r0..r1], &diag[r0..r1], &phi[r0..r1]);
            for q in 0..r1 - r0 {
                let (a, b) = (rows[q] as usize, rows[q + 1] as usize);
                let mut s = dg[q] * ph[q];
                for (&v, &c) in val[a..b].iter().zip(&col[a..b]) {
                    s -= v * phi[c as usize];
                }
                out[q] = rh[q] - s;
            }
        });
    }

    /// `rhs = sum of the children's residuals` (`from`: the level below's residual).
    pub fn restrict_from(&mut self, from: &[F]) {
        let (cp, ch) = (&self.child_ptr, &self.child);
        let rp = SendPtr(self.rhs.as_mut_ptr());
        par_chunks(0, self.n, |r0, r1| {
            // SAFETY: rows r0..r1 are written by this task only.
            let out = unsafe { rp.slice(r0, r1 - r0) };
            let ptr = &cp[r0..=r1];
            for q in 0..r1 - r0 {
                let mut s = F::ZERO;
                for &c in &ch[ptr[q] as usize..ptr[q + 1] as usize] {
                    s += from[c as usize];
                }
                out[q] = s;
            }
        });
    }

    /// `phi += next.phi[agg]`: the next level's correction, piecewise constant.
    pub fn prolong_from(&mut self, next_phi: &[F]) {
        let agg = &self.agg;
        let pp = SendPtr(self.phi.as_mut_ptr());
        par_chunks(0, self.n, |r0, r1| {
            // SAFETY: rows r0..r1 are written by this task only.
            let out = unsafe { pp.slice(r0, r1 - r0) };
            for (p, &a) in out.iter_mut().zip(&agg[r0..r1]) {
                *p += next_phi[a as usize];
            }
        });
    }
}
