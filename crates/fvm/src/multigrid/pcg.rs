//! The Krylov iteration around the V-cycle: preconditioned conjugate gradients
//! (or plain V-cycles), with the fine-level vector operations it needs.
//!
//! Owns [`Multigrid::solve_padded`] and the fused passes of one CG iteration
//! (`q = L p` with `p . q`, `x += alpha p` and `r -= alpha q` with the norms of
//! the new `r`), the closed-region projections and the stopping test
//! (`max_c |r_c| / S_c <= tol_abs`). Reductions are summed per slab and the
//! slabs in order, so results do not depend on the thread count. It must not
//! know about the hierarchy beyond "one V-cycle".

use super::fine::Fine;
use super::{MgReport, Multigrid, NO_COMP};
use crate::error::FvmError;
use crate::par::SyncPtr;
use crate::params::MultigridMode;
use ifprs_core::Real;

/// Four running sums of squares and maxima of `|v| / S` (lane `i` takes the
/// elements `i mod 4` of each row), so the loops vectorise; combined in a fixed
/// order, so results depend only on the data.
#[derive(Default)]
struct Lanes {
    s: [Real; 4],
    m: [Real; 4],
}

impl Lanes {
    #[inline(always)]
    fn add_norms(&mut self, v: &[Real], inv_area: &[Real]) {
        let n = v.len();
        let (v4, vt) = v.split_at(n - n % 4);
        let (a4, at) = inv_area.split_at(n - n % 4);
        for (vc, ac) in v4.chunks_exact(4).zip(a4.chunks_exact(4)) {
            for i in 0..4 {
                self.s[i] += vc[i] * vc[i];
                let a = vc[i].abs() * ac[i];
                // NaN propagates (a comparison with NaN is false): the stopping test then fails
                self.m[i] = if a > self.m[i] || a.is_nan() { a } else { self.m[i] };
            }
        }
        for (i, (&x, &a)) in vt.iter().zip(at).enumerate() {
            self.s[i] += x * x;
            let a = x.abs() * a;
            self.m[i] = if a > self.m[i] || a.is_nan() { a } else { self.m[i] };
        }
    }
    #[inline(always)]
    fn finish(&self) -> (Real, Real) {
        let mx = |a: Real, b: Real| if b > a || b.is_nan() { b } else { a };
        ((self.s[0] + self.s[1]) + (self.s[2] + self.s[3]), mx(mx(self.m[0], self.m[1]), mx(self.m[2], self.m[3])))
    }
}

/// Adds `a . b` into four lanes (as [`Lanes`]).
#[inline(always)]
fn dot_lanes(acc: &mut [Real; 4], a: &[Real], b: &[Real]) {
    let n = a.len().min(b.len());
    let (a4, at) = a[..n].split_at(n - n % 4);
    let (b4, bt) = b[..n].split_at(n - n % 4);
    for (x, y) in a4.chunks_exact(4).zip(b4.chunks_exact(4)) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    for (i, (&x, &y)) in at.iter().zip(bt).enumerate() {
        acc[i] += x * y;
    }
}

/// Slab partials (sum, max) combined in slab order (a NaN maximum propagates).
fn combine(partials: &[(Real, Real)]) -> (Real, Real) {
    let (mut s, mut m) = (0.0, 0.0 as Real);
    for &(a, b) in partials {
        s += a;
        m = if b > m || b.is_nan() { b } else { m };
    }
    (s.sqrt(), m)
}

impl Multigrid {
    /// z = M r: one V-cycle on `self.r` (zero initial guess), result in `self.z`.
    fn precondition(&mut self) {
        let (pre, post) = (self.params.pre_smooth, self.params.post_smooth);
        let (fine, r, z) = (&self.fine, &self.r, &mut self.z);
        if let Some(p) = &mut self.prec {
            super::with_hierarchy!(p, h => h.precondition(fine, r, z, pre, post));
        }
    }

    /// Projects `r` (`which = 0`) or `x` to zero mean on every closed region.
    fn project_closed(&mut self, which: u8) {
        if self.closed_count.is_empty() {
            return;
        }
        let v = if which == 0 { &mut self.r } else { &mut self.x };
        let (fine, comp) = (&self.fine, &self.comp);
        let lay = fine.lay();
        let sp = &fine.spans;
        if self.closed_count.len() == 1 {
            // one closed region (the common case: a closed tank): parallel slab sums in order
            let vv = &*v;
            sp.partials_balanced(&mut self.partials, |k| {
                let mut s = 0.0;
                for j in 0..sp.m[1] {
                    let (lo, hi) = sp.row(j, k);
                    let c = lay.at(lo, j, k);
                    for (&x, &id) in vv[c..c + hi - lo].iter().zip(&comp[c..c + hi - lo]) {
                        if id != NO_COMP {
                            s += x;
                        }
                    }
                }
                s
            });
            let mean = self.partials.iter().sum::<Real>() / self.closed_count[0] as Real;
            let vp = SyncPtr(v.as_mut_ptr());
            fine.for_rows(|c, n| {
                // SAFETY: every row is visited by one task only.
                let out = unsafe { vp.slice(c, n) };
                for (x, &id) in out.iter_mut().zip(&comp[c..c + n]) {
                    if id != NO_COMP {
                        *x -= mean;
                    }
                }
            });
            return;
        }
        self.closed_sum.fill(0.0);
        for k in 0..sp.m[2] {
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let c = lay.at(lo, j, k);
                for (&x, &id) in v[c..c + hi - lo].iter().zip(&comp[c..c + hi - lo]) {
                    if id != NO_COMP {
                        self.closed_sum[id as usize] += x;
                    }
                }
            }
        }
        for (s, &cnt) in self.closed_sum.iter_mut().zip(&self.closed_count) {
            *s /= cnt as Real;
        }
        let sums = &self.closed_sum;
        let vp = SyncPtr(v.as_mut_ptr());
        fine.for_rows(|c, n| {
            // SAFETY: every row is visited by one task only.
            let out = unsafe { vp.slice(c, n) };
            for (x, &id) in out.iter_mut().zip(&comp[c..c + n]) {
                if id != NO_COMP {
                    *x -= sums[id as usize];
                }
            }
        });
    }

    /// Per-slab (sum of squares, max |v| / S) of a fine vector, combined in slab order.
    fn norms_of(fine: &Fine, v: &[Real], inv_area: &[Real], partials: &mut Vec<(Real, Real)>) -> (Real, Real) {
        let lay = fine.lay();
        let sp = &fine.spans;
        sp.partials_balanced(partials, |k| {
            let mut acc = Lanes::default();
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let c = lay.at(lo, j, k);
                acc.add_norms(&v[c..c + hi - lo], &inv_area[c..c + hi - lo]);
            }
            acc.finish()
        });
        combine(partials)
    }

    /// `q = L p` and returns `p . q` in one pass.
    fn apply_dot_pq(&mut self) -> Real {
        let fine = &self.fine;
        let lay = fine.lay();
        let (p, qp) = (&self.p, SyncPtr(self.q.as_mut_ptr()));
        let sp = &fine.spans;
        let wide = super::simd::wide_simd();
        sp.partials_balanced(&mut self.partials, |k| {
            let mut acc = [0.0 as Real; 4];
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                if hi > lo {
                    let c = lay.at(lo, j, k);
                    // SAFETY: slab k is written by this task only.
                    let q = unsafe { qp.slice(c, hi - lo) };
                    fine.apply_row(wide, p, c, q);
                    dot_lanes(&mut acc, &p[c..c + hi - lo], q);
                }
            }
            (acc[0] + acc[1]) + (acc[2] + acc[3])
        });
        self.partials.iter().sum()
    }

    /// `x += alpha p`, `r -= alpha q`, and returns the norms of the new `r` in one pass.
    fn update_xr_norms(&mut self, alpha: Real) -> (Real, Real) {
        let fine = &self.fine;
        let lay = fine.lay();
        let (xp, rp) = (SyncPtr(self.x.as_mut_ptr()), SyncPtr(self.r.as_mut_ptr()));
        let (p, q, inv_area) = (&self.p, &self.q, &self.inv_area);
        let sp = &fine.spans;
        sp.partials_balanced(&mut self.partials2, |k| {
            let mut acc = Lanes::default();
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let (c, n) = (lay.at(lo, j, k), hi - lo);
                // SAFETY: slab k is written by this task only.
                let (x, r) = unsafe { (xp.slice(c, n), rp.slice(c, n)) };
                for ((x, r), (&p, &q)) in x.iter_mut().zip(r.iter_mut()).zip(p[c..c + n].iter().zip(&q[c..c + n])) {
                    *x += alpha * p;
                    *r -= alpha * q;
                }
                acc.add_norms(r, &inv_area[c..c + n]);
            }
            acc.finish()
        });
        combine(&self.partials2)
    }

    /// `(r . z, r . zold)` in one pass.
    fn dot_r_z_zold(&mut self) -> (Real, Real) {
        let fine = &self.fine;
        let lay = fine.lay();
        let (r, z, zo) = (&self.r, &self.z, &self.zold);
        let sp = &fine.spans;
        sp.partials_balanced(&mut self.partials2, |k| {
            let (mut a, mut b) = ([0.0 as Real; 4], [0.0 as Real; 4]);
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let c = lay.at(lo, j, k);
                let n = hi - lo;
                dot_lanes(&mut a, &r[c..c + n], &z[c..c + n]);
                dot_lanes(&mut b, &r[c..c + n], &zo[c..c + n]);
            }
            ((a[0] + a[1]) + (a[2] + a[3]), (b[0] + b[1]) + (b[2] + b[3]))
        });
        let (mut x, mut y) = (0.0, 0.0);
        for &(a, b) in self.partials2.iter() {
            x += a;
            y += b;
        }
        (x, y)
    }

    /// `r . z`.
    fn dot_rz(&mut self) -> Real {
        let fine = &self.fine;
        let lay = fine.lay();
        let (va, vb) = (&self.r, &self.z);
        let sp = &fine.spans;
        sp.partials_balanced(&mut self.partials, |k| {
            let mut acc = [0.0 as Real; 4];
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let c = lay.at(lo, j, k);
                dot_lanes(&mut acc, &va[c..c + hi - lo], &vb[c..c + hi - lo]);
            }
            (acc[0] + acc[1]) + (acc[2] + acc[3])
        });
        self.partials.iter().sum()
    }

    /// Solves `L x = b` for `b` given in `self.r` (fine padded layout, zero
    /// outside the active spans), result in `self.x`. Stops when
    /// `max_c |r_c| / S_c <= tol_abs`.
    pub(crate) fn solve_padded(&mut self, tol_abs: Real, scale: Real) -> Result<MgReport, FvmError> {
        self.history.clear();
        self.project_closed(0);
        {
            let xp = SyncPtr(self.x.as_mut_ptr());
            // SAFETY (all row loops below): every row is visited by one task only.
            self.fine.for_rows(|c, n| unsafe { xp.slice(c, n) }.fill(0.0));
            self.fine.sync(&mut self.x);
        }
        let (r0, m0) = Multigrid::norms_of(&self.fine, &self.r, &self.inv_area, &mut self.partials2);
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
                let mut rz = self.dot_rz();
                {
                    let (pp, z) = (SyncPtr(self.p.as_mut_ptr()), &self.z);
                    self.fine.for_rows(|c, n| unsafe { pp.slice(c, n) }.copy_from_slice(&z[c..c + n]));
                }
                for it in 1..=max_cycles {
                    self.fine.sync(&mut self.p);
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
                    // flexible (Polak-Ribiere) update: exact for a fixed symmetric preconditioner,
                    // robust to the rounding of a single-precision one
                    std::mem::swap(&mut self.z, &mut self.zold);
                    self.precondition();
                    let (rz_new, rz_old) = self.dot_r_z_zold();
                    let beta = (rz_new - rz_old) / rz;
                    rz = rz_new;
                    {
                        let (pp, z) = (SyncPtr(self.p.as_mut_ptr()), &self.z);
                        self.fine.for_rows(|c, n| {
                            for (p, &z) in unsafe { pp.slice(c, n) }.iter_mut().zip(&z[c..c + n]) {
                                *p = z + beta * *p;
                            }
                        });
                    }
                }
            }
            MultigridMode::VCycle => {
                // b is kept in p; r = b - L x
                {
                    let (pp, r) = (SyncPtr(self.p.as_mut_ptr()), &self.r);
                    self.fine.for_cells(|c| unsafe { pp.write(c, r[c]) });
                }
                for it in 1..=max_cycles {
                    self.precondition();
                    {
                        let (xp, z) = (SyncPtr(self.x.as_mut_ptr()), &self.z);
                        self.fine.for_cells(|c| unsafe { xp.write(c, xp.read(c) + z[c]) });
                    }
                    self.fine.sync(&mut self.x);
                    {
                        let rp = SyncPtr(self.r.as_mut_ptr());
                        let (lv, x, b) = (&self.fine, &self.x, &self.p);
                        let invd = &lv.inv_diag;
                        lv.for_cells(|c| unsafe { rp.write(c, if invd[c] != 0.0 { b[c] - lv.lx(x, c) } else { 0.0 }) });
                    }
                    self.project_closed(0);
                    let (rn, mn) = Multigrid::norms_of(&self.fine, &self.r, &self.inv_area, &mut self.partials2);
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
        self.fine.sync(&mut self.x);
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
}
