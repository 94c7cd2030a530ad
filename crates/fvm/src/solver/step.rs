//! One projection step in order (predictor, pressure, correction, refresh) and
//! its report; on error nothing is committed.

use super::*;

impl FluidSolver {
    // --------------------------------------------------------------------- step

    /// Advances the fluid by `dt` [s] (t^n -> t^{n+1}).
    ///
    /// Uses the current inputs: `alpha_c` (t^{n+1}), `alpha_c_prev` (t^n),
    /// force density and drag coefficient. On error the state is unchanged
    /// (nothing is committed).
    pub fn step(&mut self, dt: Real) -> Result<FluidStepReport, FvmError> {
        // run the whole step on a rayon worker: nested parallel loops then cost no
        // cross-thread hand-off each, which dominates on small grids
        rayon::scope(|_| self.step_inner(dt))
    }

    pub(super) fn step_inner(&mut self, dt: Real) -> Result<FluidStepReport, FvmError> {
        let t0 = Instant::now();
        ensure!(dt.is_finite() && dt > 0.0, FvmError::InvalidTimeStep { dt });
        let [(rate, rc), (vrate, vc)] = self.rates();
        let courant = rate * dt;
        let courant_cell = self.grid.ijk(rc);
        ensure!(
            courant <= COURANT_LIMIT,
            FvmError::CourantAboveLimit { cell: courant_cell, courant, limit: COURANT_LIMIT, dt }
        );
        let viscous_number = vrate * dt;
        ensure!(
            viscous_number <= VISCOUS_LIMIT,
            FvmError::ViscousNumberAboveLimit {
                cell: self.grid.ijk(vc),
                number: viscous_number,
                limit: VISCOUS_LIMIT,
                dt
            }
        );
        let mut clock = Clock::start();
        clock.lap(&mut self.phases[0]);
        self.load_inputs()?;
        clock.lap(&mut self.phases[1]);
        // the interval over which alpha_c - alpha_c_prev accumulated (before a lost
        // history resets dt_prev below)
        let dt_alpha = if self.alpha_lagged && self.dt_prev > 0.0 { self.dt_prev } else { dt };
        if !self.explicit_valid {
            self.refresh_explicit();
            for c in self.comps.iter_mut() {
                c.eprev.copy_from_slice(&c.e);
            }
            self.dt_prev = 0.0;
            self.explicit_valid = true;
        }
        // AB2 weights for variable steps; forward Euler without history
        let (c1, c0) = if self.dt_prev > 0.0 {
            let ratio = dt / self.dt_prev;
            (1.0 + 0.5 * ratio, -0.5 * ratio)
        } else {
            (1.0, 0.0)
        };
        self.predictor(dt, c1, c0);
        clock.lap(&mut self.phases[2]);
        let t1 = Instant::now();
        self.poisson_coefficients();
        clock.lap(&mut self.phases[3]);
        self.mg.update_coefficients()?;
        clock.lap(&mut self.phases[4]);
        let (uref, defect) = self.poisson_rhs(dt_alpha);
        let tol = self.params.pressure.tolerance;
        if self.capture_next && uref > 0.0 {
            self.captured = Some(self.mg.capture_system(tol * uref, uref));
            self.capture_next = false;
        }
        let pressure = if uref > 0.0 {
            self.mg.solve_padded(tol * uref, uref)?
        } else {
            self.mg.rhs_mut().fill(0.0);
            let r = self.mg.solve_padded(0.0, 1.0);
            r.unwrap_or_default()
        };
        clock.lap(&mut self.phases[5]);
        self.correct()?;
        let cont = self.continuity_residual(dt_alpha);
        let continuity_residual = if uref > 0.0 { cont / uref } else { cont };
        clock.lap(&mut self.phases[6]);
        let t2 = Instant::now();
        // commit
        for c in self.comps.iter_mut() {
            std::mem::swap(&mut c.u, &mut c.us);
            // E^n becomes the history; the explicit operator below writes E^{n+1}
            std::mem::swap(&mut c.e, &mut c.eprev);
        }
        {
            let phi = self.mg.solution();
            let map = self.mg.fine_map();
            let (th, lc) = (&self.th, self.lay_c);
            let pp = SyncPtr(self.pd.as_mut_ptr());
            let cs = &self.cell_spans;
            cs.par_k(|k| {
                for j in 0..cs.m[1] {
                    let (lo, hi) = cs.row(j, k);
                    for i in lo..hi {
                        let c = lc.at(i, j, k);
                        if th[c] > 0.0 {
                            // SAFETY: slab k is written by this task only.
                            unsafe { pp.write(c, pp.read(c) + phi[map.at(i, j, k)]) };
                        }
                    }
                }
            });
        }
        self.set_pd_ghosts();
        let alpha = self.alpha_c.as_slice();
        // a whole-box copy: in parallel chunks (the same bits)
        self.alpha_prev
            .as_mut_slice()
            .par_chunks_mut(crate::par::MIN_LEN)
            .zip(alpha.par_chunks(crate::par::MIN_LEN))
            .for_each(|(d, s)| d.copy_from_slice(s));
        self.time += dt;
        self.steps += 1;
        self.dt_prev = dt;
        clock.lap(&mut self.phases[7]);
        let t3 = Instant::now();
        self.refresh_explicit();
        self.explicit_valid = true;
        clock.lap(&mut self.phases[8]);
        self.outputs(dt, false);
        clock.lap(&mut self.phases[9]);
        let t4 = Instant::now();
        self.phases[10] += (t4 - t0).as_secs_f64();
        Ok(FluidStepReport {
            dt,
            time: self.time,
            courant,
            courant_cell,
            viscous_number,
            pressure,
            velocity_scale: uref,
            continuity_residual,
            closed_volume_defect: defect,
            time_momentum_s: (t1 - t0).as_secs_f64() + (t4 - t3).as_secs_f64(),
            time_pressure_s: (t2 - t1).as_secs_f64(),
        })
    }
}
