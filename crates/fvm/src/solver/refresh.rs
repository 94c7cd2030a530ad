//! What a committed velocity gives once per state: LES viscosity, fluxes, the
//! explicit terms and every cell output.

use super::*;

impl FluidSolver {
    /// Recomputes LES viscosity, fluxes, explicit terms and all cell outputs
    /// from the committed velocity (`dt > 0`: Du/Dt uses the previous cell velocity).
    pub(super) fn refresh(&mut self, dt: Real) {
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
                    if hi <= lo {
                        continue;
                    }
                    let (c0, cc0, m) = (grid.index(lo, j, k), lc.at(lo, j, k), hi - lo);
                    let thr = &th[cc0..cc0 + m];
                    if first.is_none() {
                        // the row's fluid cells in range (a branch-free pass), and only if one
                        // is not, the first bad cell and check in the cell-by-cell order
                        let ok = checks.iter().fold(true, |ok, (_, v, lo_, hi_)| {
                            v[c0..c0 + m]
                                .iter()
                                .zip(thr)
                                .fold(ok, |ok, (&x, &t)| ok & (t <= 0.0 || (x >= *lo_ && x <= *hi_)))
                        });
                        if !ok {
                            first = (0..m).filter(|&q| thr[q] > 0.0).find_map(|q| {
                                checks
                                    .iter()
                                    .position(|(_, v, lo_, hi_)| !(v[c0 + q] >= *lo_ && v[c0 + q] <= *hi_))
                                    .map(|ch| (c0 + q, ch))
                            });
                        }
                    }
                    let copy = |dst: SyncPtr, src: &[Real]| {
                        // SAFETY: slab k of every padded array is written by this task only.
                        masked_copy(unsafe { dst.slice(cc0, m) }, &src[c0..c0 + m], thr);
                    };
                    copy(ap, checks[0].1);
                    copy(dp, checks[5].1);
                    for a in 0..3 {
                        copy(fp[a], checks[2 + a].1);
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

    /// Boundary nodes: walls 0, inflow its normal velocity, open zero-gradient u* (c_f from the
    /// boundary cell), periodic copies.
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
            // each line along a writes its own two boundary nodes and reads only its own
            // nodes: the lines are independent (the higher transverse axis runs in
            // parallel, the lower one innermost, along memory where it is x)
            let (inner, outer) = (b.min(c), b.max(c));
            let (usp, cfp) = (SyncPtr(comp.us.as_mut_ptr()), SyncPtr(comp.cf.as_mut_ptr()));
            let (u, ap, af, drag) = (&comp.u, &comp.ap, &comp.af, &self.drag_pad);
            let periodic = self.per[a];
            let sides = [bcs.get(a, 0), bcs.get(a, 1)];
            let line = |ti: usize, to: usize| {
                let mut q = [0usize; 3];
                q[inner] = ti;
                q[outer] = to;
                let at = |q: [usize; 3]| lay.at(q[0], q[1], q[2]);
                // SAFETY (below): this line's nodes are read and written by this task only.
                if periodic {
                    let mut qn = q;
                    qn[a] = n[a];
                    let (i0, i1) = (at(q), at(qn));
                    unsafe {
                        usp.write(i1, usp.read(i0));
                        cfp.write(i1, cfp.read(i0));
                    }
                    return;
                }
                for side in 0..2 {
                    let mut qb = q;
                    qb[a] = if side == 0 { 0 } else { n[a] };
                    let ib = at(qb);
                    let (us_b, cf_b) = match sides[side] {
                        BoundaryCondition::Open { .. } if ap[ib] > 0.0 => {
                            let mut qi = qb;
                            qi[a] = if side == 0 { 1 } else { n[a] - 1 };
                            let mut qc = qb;
                            if side == 1 {
                                qc[a] -= 1;
                            }
                            let cell = lc.at(qc[0], qc[1], qc[2]);
                            let alpha = af[ib];
                            let d = alpha / dt + drag[cell] * inv_rho;
                            let us_b = if n[a] > 1 { unsafe { usp.read(at(qi)) } } else { u[ib] };
                            (us_b, alpha * inv_rho / d)
                        }
                        // the inflow's normal velocity, no pressure coupling
                        BoundaryCondition::Inflow { velocity } => (if ap[ib] > 0.0 { velocity[a] } else { 0.0 }, 0.0),
                        _ => (0.0, 0.0),
                    };
                    unsafe {
                        usp.write(ib, us_b);
                        cfp.write(ib, cf_b);
                    }
                }
            };
            if m[inner] * m[outer] < 8192 {
                (0..m[outer]).for_each(|to| (0..m[inner]).for_each(|ti| line(ti, to)));
            } else {
                let per_task = (4096 / m[inner].max(1)).max(1);
                (0..m[outer])
                    .into_par_iter()
                    .with_min_len(per_task)
                    .for_each(|to| (0..m[inner]).for_each(|ti| line(ti, to)));
            }
        }
    }
}

/// `dst[q] = src[q]` where `mask[q] > 0` (the rest of `dst` kept). `dst` is a `&mut`
/// parameter of its own, so the loop vectorises without alias checks (see `par::each_out`).
#[inline(always)]
fn masked_copy(dst: &mut [Real], src: &[Real], mask: &[Real]) {
    for ((d, &x), &t) in dst.iter_mut().zip(src).zip(mask) {
        *d = if t > 0.0 { x } else { *d };
    }
}
