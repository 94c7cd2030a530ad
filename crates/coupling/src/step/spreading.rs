//! Step 1 of the coupled step: particle volume, forces and drag coefficients
//! spread onto the grid (thesis eq. 4.6, 4.9), and the packing guard.

use super::*;

/// What step 1 (spreading) reports.
pub(super) struct Spread {
    /// Particle volume on the grid, sum of alpha_p kappa V [m^3].
    pub(super) volume_on_grid: Real,
    /// Fluid cells where alpha_c was clamped to alpha_min.
    pub(super) clamped: usize,
    /// Largest alpha_p of any cell [-].
    pub(super) max_ap: Real,
    /// Whether the drag reaction is semi-implicit this step.
    pub(super) semi: bool,
    /// max K dt / (rho alpha_c) [-].
    pub(super) drag_number: Real,
    /// Reaction momentum given to the fluid over the step, sum f kappa V dt [kg m/s].
    pub(super) momentum_to_fluid: Vec3,
}

/// Per k-slab partial results of the spreading pass (combined in slab order).
#[derive(Default)]
pub(super) struct SlabSums {
    pub(super) max_ap: Real,
    pub(super) clamped: usize,
    pub(super) drag_number: Real,
    /// sum of alpha_p kappa V and of f_a kappa V over the slab
    pub(super) integral: [Real; 4],
}

impl CoupledSystem {
    /// Stops the step (before it changes any state) where the spread particle
    /// fraction of a fluid cell (in `self.cell[0]`) would leave alpha_c below
    /// `alpha_min`. One parallel read of the spread field; the details of the error
    /// are gathered only when it fails.
    pub(super) fn packing_guard(&self, alpha_min: Real) -> Result<(), CouplingError> {
        let ff = &self.geom.fluid_fraction;
        let over = |c: usize, ap: Real| {
            ff[c] > crate::geometry::MIN_FLUID_FRACTION && 1.0 - ap < alpha_min
        };
        let ap = &self.cell[0];
        let slab = self.geom.n[0] * self.geom.n[1];
        // alpha_p is zero outside the spread's ranges
        let any = self.touched.par_iter().enumerate().any(|(k, &(lo, hi))| {
            (lo as usize..hi as usize).any(|l| {
                let c = k * slab + l;
                over(c, ap[c])
            })
        });
        if !any {
            return Ok(());
        }
        let (cells, worst) = ap
            .iter()
            .enumerate()
            .filter(|&(c, &a)| over(c, a))
            .fold((0usize, 0usize), |(n, w), (c, &a)| {
                (n + 1, if n == 0 || a > ap[w] { c } else { w })
            });
        let [nx, ny, _] = self.geom.n;
        let (i, j, k) = (worst % nx, (worst / nx) % ny, worst / (nx * ny));
        let centre = |a: usize, q: usize| 0.5 * (self.geom.faces[a][q] + self.geom.faces[a][q + 1]);
        let (x, y, z) = (centre(0, i), centre(1, j), centre(2, k));
        let dx = self.local_spacing([x, y, z]);
        let d_max = self
            .dem
            .particles()
            .diameter
            .as_slice()
            .iter()
            .fold(0.0, |m: Real, &d| m.max(d));
        Err(CouplingError::PackingExceeded {
            alpha_p: ap[worst],
            x,
            y,
            z,
            cells,
            alpha_min,
            limit: 1.0 - alpha_min,
            kernel: self.params.kernel.kind.name(),
            gamma: self.params.kernel.gamma,
            d_max,
            dx,
            ratio: d_max / dx,
        })
    }

    /// Marks every cell as possibly touched (after construction and restores).
    pub(crate) fn touch_everything(&mut self) {
        let slab = (self.geom.n[0] * self.geom.n[1]) as u32;
        self.touched.clear();
        self.touched.resize(self.geom.n[2], (0, slab));
    }

    /// Step 1: alpha_c and the force density (and K) from the particles.
    pub(super) fn spread_volume_and_forces(&mut self, dt: Real) -> Result<Spread, CouplingError> {
        self.align();
        let n = self.dem.particles().len();
        let p = self.dem.particles();
        for i in 0..n {
            self.pp.volume[i] = ifprs_core::math::sphere_volume(p.diameter[i]);
            for a in 0..3 {
                self.pp.neg_f[a][i] = -self.pp.f_int[a][i];
            }
        }
        let view = ParticleView::of(p);
        let slab = self.geom.n[0] * self.geom.n[1];
        // the cell fields are non-zero only where the last spread wrote
        {
            let prev = &self.touched;
            for c in &mut self.cell {
                c.par_chunks_mut(slab)
                    .zip(prev.par_iter())
                    .for_each(|(v, &(lo, hi))| {
                        if lo < hi {
                            v[lo as usize..hi as usize].fill(0.0);
                        }
                    });
            }
        }
        {
            let [c0, c1, c2, c3, c4] = &mut self.cell;
            spread_tracked(
                &self.geom,
                &self.params.kernel,
                &view,
                &[
                    &self.pp.volume,
                    &self.pp.neg_f[0],
                    &self.pp.neg_f[1],
                    &self.pp.neg_f[2],
                    &self.pp.beta,
                ],
                &mut [c0, c1, c2, c3, c4],
                &mut self.touched_now,
                &mut self.samples,
            )?;
        }
        // this step visits what the last one touched (to reset it) and what this one touches
        for (prev, now) in self.touched.iter_mut().zip(&self.touched_now) {
            *prev = hull(*prev, *now);
        }
        let alpha_min = self.fluid.params().alpha_min;
        if let Err(e) = self.packing_guard(alpha_min) {
            // nothing was changed but the cell fields: keep them reset where needed next time
            self.samples.invalidate();
            return Err(e);
        }
        // One parallel pass over the k-slabs: alpha_c = 1 - alpha_p (bounded below by
        // the fluid's alpha_min), the clamped cells, the largest alpha_p, the drag
        // number, and the slab sums of the particle volume and the force density on
        // the grid (the order of `transfer::integrate`: the same bits).
        let rho = self.props.density;
        let geom = &self.geom;
        let [nx, _, _] = geom.n;
        let cell = &self.cell;
        let visit = &self.touched;
        let inputs = self.fluid.coupling_inputs_mut();
        let per_slab: Vec<SlabSums> = inputs
            .alpha_c
            .par_chunks_mut(slab)
            .enumerate()
            .map(|(k, alpha)| {
                let mut s = SlabSums::default();
                // cells outside the range hold no particle (alpha_p, forces and K zero):
                // they add exact zeros to the sums and already hold their values
                let (lo, hi) = (visit[k].0 as usize, visit[k].1 as usize);
                if lo >= hi {
                    return s;
                }
                for j in lo / nx..=(hi - 1) / nx {
                    for i in lo.saturating_sub(j * nx)..(hi - j * nx).min(nx) {
                        let l = i + nx * j;
                        let c = geom.index(i, j, k);
                        let ap = cell[0][c];
                        s.max_ap = s.max_ap.max(ap);
                        let kappa = geom.fluid_fraction[c];
                        let a = if kappa <= crate::geometry::MIN_FLUID_FRACTION {
                            1.0
                        } else if 1.0 - ap < alpha_min {
                            s.clamped += 1;
                            alpha_min
                        } else {
                            1.0 - ap
                        };
                        alpha[l] = a;
                        s.drag_number = s.drag_number.max(cell[4][c] * dt / (rho * a.max(1e-3)));
                        let v = geom.volume(i, j, k);
                        for q in 0..4 {
                            s.integral[q] += cell[q][c] * kappa * v;
                        }
                    }
                }
                s
            })
            .collect();
        let mut max_ap: Real = 0.0;
        let mut clamped = 0usize;
        let mut drag_number: Real = 0.0;
        for s in &per_slab {
            max_ap = max_ap.max(s.max_ap);
            clamped += s.clamped;
            drag_number = drag_number.max(s.drag_number);
        }
        let integral = |q: usize| -> Real { per_slab.iter().map(|s| s.integral[q]).sum() };
        let vol = integral(0);
        // the reaction part of the force density (without the semi-implicit K u^n term)
        let momentum_to_fluid = Vec3::new(integral(1), integral(2), integral(3)) * dt;
        // Drag reaction: explicit exact, or semi-implicit (the force density gains K u^n).
        let semi = match self.params.fluid_side_drag {
            FluidSideDrag::Explicit => false,
            FluidSideDrag::SemiImplicit => true,
            FluidSideDrag::Auto => drag_number > 1.0,
        };
        let k_field = &cell[4];
        let [fx, fy, fz] = inputs.force_density;
        let vel = inputs.velocity;
        let outs: [&mut [Real]; 4] = [fx, fy, fz, inputs.drag_coeff];
        // only inside the visited ranges: outside them the outputs already hold zeros
        outs.into_par_iter().enumerate().for_each(|(a, out)| {
            for (k, &(lo, hi)) in visit.iter().enumerate() {
                if lo >= hi {
                    continue;
                }
                let r = k * slab + lo as usize..k * slab + hi as usize;
                if a == 3 {
                    if semi {
                        out[r.clone()].copy_from_slice(&k_field[r]);
                    } else {
                        out[r].iter_mut().for_each(|k| *k = 0.0);
                    }
                } else if semi {
                    for c in r {
                        out[c] = cell[1 + a][c] + k_field[c] * vel[a][c];
                    }
                } else {
                    out[r.clone()].copy_from_slice(&cell[1 + a][r]);
                }
            }
        });
        std::mem::swap(&mut self.touched, &mut self.touched_now);
        Ok(Spread {
            volume_on_grid: vol,
            clamped,
            max_ap,
            semi,
            drag_number,
            momentum_to_fluid,
        })
    }
}
