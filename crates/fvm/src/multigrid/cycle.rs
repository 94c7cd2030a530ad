//! The V-cycle: the preconditioner of the Krylov iteration, in single or double
//! precision.
//!
//! Owns [`Hierarchy`]: the fine level's smoother copy ([`super::fine::Smoother`]),
//! the coarse levels ([`super::coarse::Coarse`]), the aggregate of every fine cell
//! and the coarsest direct solve, all in one precision `F`, with the update of
//! their operators from the double-precision fine operator and one symmetric
//! V-cycle `z = M r` (pre-smoothing red then black, post-smoothing black then
//! red; coarse levels colour by colour forward, then backward). In single
//! precision the cycle moves half the bytes of double precision and the row
//! kernels use eight lanes instead of four; the Krylov iteration around it stays
//! in double precision and uses the flexible (Polak-Ribiere) update, so the
//! solution meets the same tolerance. It must not know about the Krylov
//! iteration or the fluid.

use super::aggregate::{self, FineGraph};
use super::coarse::Coarse;
use super::direct::Direct;
use super::fine::{Fine, Smoother};
use super::simd::Float;
use crate::error::FvmError;
use crate::par::SendPtr;
use ifprs_core::Real;

pub(crate) struct Hierarchy<F: Float> {
    sm: Smoother<F>,
    pub coarse: Vec<Coarse<F>>,
    /// Aggregate on level 1 of each padded fine cell (`u32::MAX`: no unknown).
    fine_agg: Vec<u32>,
    direct: Option<Direct>,
    /// Wall time of the V-cycles' parts since the hierarchy was built [s]
    /// (see [`VCYCLE_PARTS`]).
    pub parts: [Real; 5],
}

/// The parts of a V-cycle that [`Hierarchy::parts`] times: the fine level's
/// pre-smoothing, its residual and the restriction to level 1, every coarse level
/// (smoothing, residuals, transfers, the direct solve), the prolongation to the fine
/// level, and the fine level's post-smoothing.
pub const VCYCLE_PARTS: [&str; 5] =
    ["fine pre-smoothing", "fine residual + restriction", "coarse levels", "prolongation", "fine post-smoothing"];

impl<F: Float> Hierarchy<F> {
    /// The hierarchy of `fine` built from the strength conductances of `fg`.
    pub fn build(fine: &Fine, fg: &FineGraph, max_coarse: usize) -> Hierarchy<F> {
        let (coarse, fine_agg) = aggregate::build::<F>(fg, max_coarse);
        let direct = coarse.last().map(|c| Direct::new(c.n));
        Hierarchy { sm: Smoother::new(fine.len()), coarse, fine_agg, direct, parts: [0.0; 5] }
    }

    /// Recomputes every level's operator from the fine one and refactors the coarsest.
    pub fn update(&mut self, fine: &Fine, tolerance: Real) -> Result<(), FvmError> {
        self.sm.load(fine);
        for l in 0..self.coarse.len() {
            let (lo, hi) = self.coarse.split_at_mut(l);
            if l == 0 {
                hi[0].update(&fine.t, &fine.tdir);
            } else {
                let below = &lo[l - 1];
                hi[0].update(&below.edge_val, &below.dir_val);
            }
        }
        match (&mut self.direct, self.coarse.last()) {
            (Some(d), Some(c)) => d.factor(c, tolerance),
            _ => Ok(()),
        }
    }

    /// `z = M r` on the fine cells: one V-cycle from a zero guess with `pre` / `post`
    /// sweeps per level.
    pub fn precondition(&mut self, fine: &Fine, r: &[Real], z: &mut [Real], pre: usize, post: usize) {
        {
            let rp = SendPtr(self.sm.rhs.as_mut_ptr());
            // SAFETY: every row is visited by one task only.
            fine.for_rows(|c, n| {
                for (o, &x) in unsafe { rp.slice(c, n) }.iter_mut().zip(&r[c..c + n]) {
                    *o = F::from_f64(x);
                }
            });
        }
        self.vcycle(fine, pre, post);
        let zp = SendPtr(z.as_mut_ptr());
        let phi = &self.sm.phi;
        fine.for_rows(|c, n| {
            for (o, &x) in unsafe { zp.slice(c, n) }.iter_mut().zip(&phi[c..c + n]) {
                *o = x.to_f64();
            }
        });
    }

    fn vcycle(&mut self, fine: &Fine, pre: usize, post: usize) {
        let mut t = std::time::Instant::now();
        let mut lap = |parts: &mut [Real; 5], q: usize| {
            let now = std::time::Instant::now();
            parts[q] += (now - t).as_secs_f64();
            t = now;
        };
        let sm = &mut self.sm;
        for s in 0..pre {
            // red then black (from the zero guess first)
            sm.gs_pair(fine, if s == 0 { None } else { Some(0) });
        }
        lap(&mut self.parts, 0);
        if !self.coarse.is_empty() {
            sm.residual(fine);
            self.coarse[0].restrict_from(&self.sm.res);
            lap(&mut self.parts, 1);
            self.coarse_cycle(0, pre, post);
            lap(&mut self.parts, 2);
            let sm = &mut self.sm;
            let (agg, cphi) = (&self.fine_agg, &self.coarse[0].phi);
            let pp = SendPtr(sm.phi.as_mut_ptr());
            fine.for_rows(|c, n| {
                // SAFETY: every row is visited by one task only.
                for (p, &a) in unsafe { pp.slice(c, n) }.iter_mut().zip(&agg[c..c + n]) {
                    if a != u32::MAX {
                        *p += cphi[a as usize];
                    }
                }
            });
            fine.sync(&mut sm.phi);
            lap(&mut self.parts, 3);
        }
        let sm = &mut self.sm;
        for _ in 0..post {
            sm.gs_pair(fine, Some(1));
        }
        lap(&mut self.parts, 4);
    }

    fn coarse_cycle(&mut self, l: usize, pre: usize, post: usize) {
        if l + 1 == self.coarse.len() {
            if let Some(d) = &mut self.direct {
                d.solve(&mut self.coarse[l]);
            }
            return;
        }
        self.coarse[l].smooth(pre, true, true);
        self.coarse[l].residual();
        {
            let (lo, hi) = self.coarse.split_at_mut(l + 1);
            hi[0].restrict_from(&lo[l].res);
        }
        self.coarse_cycle(l + 1, pre, post);
        {
            let (lo, hi) = self.coarse.split_at_mut(l + 1);
            lo[l].prolong_from(&hi[0].phi);
        }
        self.coarse[l].smooth(post, false, false);
    }
}
