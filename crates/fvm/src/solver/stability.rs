//! The stability limits of a state: the Courant and viscous rates, the largest
//! stable step and the adaptive step.

use super::*;

impl FluidSolver {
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
}
