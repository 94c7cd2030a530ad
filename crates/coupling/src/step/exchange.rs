//! The momentum book-keeping of particles inserted or removed during a step.

use super::*;

impl CoupledSystem {
    /// Makes particles inserted or removed in the DEM advance that just ended
    /// no volume source for the next fluid step.
    ///
    /// The next step's d(alpha_c)/dt compares its alpha_c with the fluid's
    /// `alpha_c_prev` (this step's). A rock that appears (or vanishes) within
    /// one step would enter it as a source V_p / dt at one place: in a closed
    /// domain (pipe and tank without a free surface) the projection must then
    /// drive the whole fluid, which showed as pressure pulses of 1-5 kPa and a
    /// continuity residual 70x the converged one at every insertion and
    /// removal (docs/verification.md). Here `alpha_c_prev` is rebuilt as if
    /// the inserted particles had already been where they are now and the
    /// removed ones had not been there, so d(alpha_c)/dt sees only the motion
    /// of particles present in both steps. The fluid the new rock displaces
    /// (and the water that fills a removed rock's place) is deleted (created)
    /// instead of pushed away: what a free surface far from the pipe would
    /// absorb, and what a feeder and a tank outlet do in the lab.
    pub(super) fn discount_inserted_and_removed(
        &mut self,
        ids_before: &[u64],
        spread_at: &[Vec<Real>; 4],
    ) -> Result<(), CouplingError> {
        let p = self.dem.particles();
        let before: std::collections::HashSet<u64> = ids_before.iter().copied().collect();
        let after: std::collections::HashSet<u64> = p.id.as_slice().iter().copied().collect();
        // inserted particles at their present positions count +V, removed ones at
        // the positions this step spread them at count -V
        let (mut x, mut y, mut z, mut d, mut v) = (vec![], vec![], vec![], vec![], vec![]);
        for (i, id) in p.id.as_slice().iter().enumerate() {
            if !before.contains(id) {
                x.push(p.x[i]);
                y.push(p.y[i]);
                z.push(p.z[i]);
                d.push(p.diameter[i]);
                v.push(ifprs_core::math::sphere_volume(p.diameter[i]));
            }
        }
        for (j, id) in ids_before.iter().enumerate() {
            if !after.contains(id) {
                x.push(spread_at[0][j]);
                y.push(spread_at[1][j]);
                z.push(spread_at[2][j]);
                d.push(spread_at[3][j]);
                v.push(-ifprs_core::math::sphere_volume(spread_at[3][j]));
            }
        }
        // a scratch field of its own: the cell fields stay zero outside the spread's ranges
        let ap = &self.cell[0];
        let corr = &mut self.scratch;
        corr.clear();
        corr.resize(self.geom.cells(), 0.0);
        let view = ParticleView {
            x: &x,
            y: &y,
            z: &z,
            diameter: &d,
        };
        spread(
            &self.geom,
            &self.params.kernel,
            &view,
            &[&v],
            &mut [corr.as_mut_slice()],
        )?;
        // alpha_c_prev as the spread of this step's alpha_p with the change applied,
        // bounded as in `spread_volume_and_forces`
        let alpha_min = self.fluid.params().alpha_min;
        let kappa = &self.geom.fluid_fraction;
        let prev = self.fluid.alpha_c_prev_mut();
        for c in 0..prev.len() {
            if kappa[c] <= crate::geometry::MIN_FLUID_FRACTION || corr[c] == 0.0 {
                continue;
            }
            prev[c] = (1.0 - (ap[c] + corr[c])).clamp(alpha_min, 1.0);
        }
        Ok(())
    }
}
