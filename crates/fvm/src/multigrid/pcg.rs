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

impl Multigrid {
    /// z = M r: one V-cycle on `self.r` (zero initial guess), result in `self.z`.
    fn precondition(&mut self) {
        std::mem::swap(&mut self.fine.rhs, &mut self.r);
        self.vcycle();
        std::mem::swap(&mut self.fine.rhs, &mut self.r);
        std::mem::swap(&mut self.fine.phi, &mut self.z);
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

    /// Per-slab (sum of squares, max |v| / S) of a fine vector, combined in slab order.
    fn norms_of(fine: &Fine, v: &[Real], inv_area: &[Real], partials: &mut Vec<(Real, Real)>) -> (Real, Real) {
        let lay = fine.lay();
        let sp = &fine.spans;
        sp.partials_balanced(partials, |k| {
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
        let (mut s, mut m) = (0.0, 0.0 as Real);
        for &(a, b) in partials.iter() {
            s += a;
            m = m.max(b);
        }
        (s.sqrt(), m)
    }

    /// `q = L p` and returns `p . q` in one pass.
    fn apply_dot_pq(&mut self) -> Real {
        let fine = &self.fine;
        let lay = fine.lay();
        let (p, qp) = (&self.p, SyncPtr(self.q.as_mut_ptr()));
        let sp = &fine.spans;
        let wide = super::simd::wide_simd();
        sp.partials_balanced(&mut self.partials, |k| {
            let mut s = 0.0;
            let mut tmp = [0.0 as Real; 64];
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                let mut c = row + lo;
                while c < row + hi {
                    let n = 64.min(row + hi - c);
                    fine.apply_row(wide, p, c, &mut tmp[..n]);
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
        let (mut s, mut m) = (0.0, 0.0 as Real);
        for &(a, b) in self.partials2.iter() {
            s += a;
            m = m.max(b);
        }
        (s.sqrt(), m)
    }

    /// `r . z`.
    fn dot_rz(&mut self) -> Real {
        let fine = &self.fine;
        let lay = fine.lay();
        let (va, vb) = (&self.r, &self.z);
        let sp = &fine.spans;
        sp.partials_balanced(&mut self.partials, |k| {
            let mut s = 0.0;
            for j in 0..sp.m[1] {
                let (lo, hi) = sp.row(j, k);
                let row = lay.at(0, j, k);
                for c in row + lo..row + hi {
                    s += va[c] * vb[c];
                }
            }
            s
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
            // SAFETY (all span loops below): every cell index is visited by one task only.
            self.fine.for_cells(|c| unsafe { xp.write(c, 0.0) });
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
                // p = z (the next preconditioning overwrites z)
                std::mem::swap(&mut self.p, &mut self.z);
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
                    self.precondition();
                    let rz_new = self.dot_rz();
                    let beta = rz_new / rz;
                    rz = rz_new;
                    {
                        let (pp, z) = (SyncPtr(self.p.as_mut_ptr()), &self.z);
                        self.fine.for_cells(|c| unsafe { pp.write(c, z[c] + beta * pp.read(c)) });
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
