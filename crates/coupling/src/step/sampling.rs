//! Steps 3-4 of the coupled step: the fluid sampled at the particles
//! (thesis eq. 4.10-4.12) and the particle forces assembled, with the lateral
//! models' fields.

use super::*;

/// Scratch of the lateral models: cell vorticity, and per particle the
/// sampled vorticity and sub-grid k and the explicit lateral force.
#[derive(Clone, Debug, Default)]
pub(super) struct LateralScratch {
    pub(super) cell_vorticity: [Vec<Real>; 3],
    pub(super) vorticity: [Vec<Real>; 3],
    pub(super) k: Vec<Real>,
    pub(super) force: [Vec<Real>; 3],
}

impl CoupledSystem {
    /// Prepares the lateral models' fields: sizes the per-particle arrays and,
    /// when a model needs it, the fluid vorticity (curl of the cell velocity)
    /// on the cells; they are sampled together with the other fields.
    pub(super) fn prepare_lateral_fields(&mut self, n: usize) {
        let models = self.params.forces.lateral;
        let lat = &mut self.lat;
        for a in 0..3 {
            lat.vorticity[a].clear();
            lat.vorticity[a].resize(n, 0.0);
            lat.force[a].clear();
            lat.force[a].resize(n, 0.0);
        }
        lat.k.clear();
        lat.k.resize(n, 0.0);
        if models.needs_vorticity() {
            let cells = self.geom.cells();
            for c in &mut lat.cell_vorticity {
                c.resize(cells, 0.0);
            }
            let f = &self.fluid;
            let [c0, c1, c2] = &mut lat.cell_vorticity;
            crate::geometry::curl(
                &self.geom,
                [f.u().as_slice(), f.v().as_slice(), f.w().as_slice()],
                [c0, c1, c2],
            );
        }
    }

    /// Filter width at `pos`: cube root of the containing cell's volume (square root of its x-z area in 2D) [m].
    pub(super) fn filter_width(&self, pos: [Real; 3]) -> Real {
        let h = |a: usize| self.geom.width(a, self.geom.locate(a, pos[a]));
        if self.geom.two_d {
            (h(0) * h(2)).sqrt()
        } else {
            (h(0) * h(1) * h(2)).cbrt()
        }
    }

    /// Step 3-4: sample the fluid and fill the DEM's coupling slots.
    pub(super) fn sample_and_assemble(&mut self, dt: Real) -> Result<(), CouplingError> {
        let n = self.dem.particles().len();
        self.pp.resize(n);
        let lateral_on = self.params.forces.lateral.any();
        let (need_w, need_k) = {
            let m = &self.params.forces.lateral;
            (lateral_on && m.needs_vorticity(), lateral_on && m.needs_k())
        };
        if lateral_on {
            self.prepare_lateral_fields(n);
        }
        {
            let p = self.dem.particles();
            let view = ParticleView::of(p);
            let f = &self.fluid;
            let pp = &mut self.pp;
            let [u0, u1, u2] = &mut pp.u;
            let [g0, g1, g2] = &mut pp.grad_p;
            let [v0, v1, v2] = &mut pp.visc;
            let [d0, d1, d2] = &mut pp.dudt;
            let mut fields: Vec<&[Real]> = vec![
                f.u().as_slice(),
                f.v().as_slice(),
                f.w().as_slice(),
                f.alpha_c().as_slice(),
                f.grad_p(0).as_slice(),
                f.grad_p(1).as_slice(),
                f.grad_p(2).as_slice(),
                f.visc(0).as_slice(),
                f.visc(1).as_slice(),
                f.visc(2).as_slice(),
                f.dudt(0).as_slice(),
                f.dudt(1).as_slice(),
                f.dudt(2).as_slice(),
            ];
            let mut outputs: Vec<&mut [Real]> = vec![
                u0,
                u1,
                u2,
                &mut pp.alpha,
                g0,
                g1,
                g2,
                v0,
                v1,
                v2,
                d0,
                d1,
                d2,
            ];
            // the lateral models' fields ride on the same weights (each output is
            // computed independently, so the baseline fields do not change)
            let lat = &mut self.lat;
            if need_w {
                fields.extend(lat.cell_vorticity.iter().map(|c| c.as_slice()));
                outputs.extend(lat.vorticity.iter_mut().map(|v| v.as_mut_slice()));
            }
            if need_k {
                fields.push(f.k_sgs().as_slice());
                outputs.push(lat.k.as_mut_slice());
            }
            // the weights this step's spread kept (the particles have not moved since)
            let sampled = sample_cached(
                &self.geom,
                &self.params.kernel,
                &view,
                &fields,
                &mut outputs,
                &self.samples,
            );
            self.samples.invalidate();
            sampled?;
        }
        let mut lateral_inputs = Vec::new();
        if lateral_on {
            let ids = self.dem.particles().id.as_slice().to_vec();
            self.lateral_state.align(&ids);
            let p = self.dem.particles();
            lateral_inputs = (0..n)
                .map(|i| ParticleInput {
                    id: p.id[i],
                    d: p.diameter[i],
                    density: p.density[i],
                    position: Vec3::new(p.x[i], p.y[i], p.z[i]),
                    velocity: Vec3::new(p.u[i], p.v[i], p.w[i]),
                    omega: Vec3::new(p.omega_x[i], p.omega_y[i], p.omega_z[i]),
                    fluid_velocity: Vec3::new(self.pp.u[0][i], self.pp.u[1][i], self.pp.u[2][i]),
                    vorticity: Vec3::new(
                        self.lat.vorticity[0][i],
                        self.lat.vorticity[1][i],
                        self.lat.vorticity[2][i],
                    ),
                    k_sgs: self.lat.k[i],
                    delta: self.filter_width([p.x[i], p.y[i], p.z[i]]),
                })
                .collect();
        }
        let time = self.time;
        let g = self.dem.params().gravity;
        let rho = self.props.density;
        let models = self.params.forces;
        let props = self.props;
        let law = models
            .drag
            .map(|d| d.law)
            .unwrap_or(crate::forces::DragLaw::BrownLawler);
        let mut torques = Vec::new();
        let pp = &mut self.pp;
        let (d, u, v, w) = {
            let p = self.dem.particles();
            (
                p.diameter.as_slice().to_vec(),
                p.u.as_slice().to_vec(),
                p.v.as_slice().to_vec(),
                p.w.as_slice().to_vec(),
            )
        };
        let slots = self.dem.coupling_mut();
        let fx = slots.force_x.as_mut_slice();
        let mut out = Vec::with_capacity(n);
        for i in 0..n {
            let s = SampledFluid {
                velocity: Vec3::new(pp.u[0][i], pp.u[1][i], pp.u[2][i]),
                alpha: pp.alpha[i],
                grad_p_dyn: Vec3::new(
                    pp.grad_p[0][i] - rho * g.x,
                    pp.grad_p[1][i] - rho * g.y,
                    pp.grad_p[2][i] - rho * g.z,
                ),
                div_tau: Vec3::new(pp.visc[0][i], pp.visc[1][i], pp.visc[2][i]),
                dudt: Vec3::new(pp.dudt[0][i], pp.dudt[1][i], pp.dudt[2][i]),
            };
            let mut c = assemble(&models, &props, g, d[i], Vec3::new(u[i], v[i], w[i]), &s);
            if lateral_on {
                // lateral and shape models on top of the baseline forces (crate::lateral)
                let lo = crate::lateral::evaluate(
                    &models.lateral,
                    &props,
                    law,
                    time,
                    dt,
                    &lateral_inputs[i],
                    c.drag_coeff,
                    c.added_mass,
                    self.lateral_state.get_mut(i),
                );
                c.drag_coeff *= lo.drag_factor;
                c.drag_velocity += lo.fluctuation;
                c.force += lo.force;
                for a in 0..3 {
                    self.lat.force[a][i] = lo.force[a];
                }
                torques.push(lo.torque);
            }
            pp.beta[i] = c.drag_coeff;
            out.push(c);
        }
        for i in 0..n {
            fx[i] = out[i].force.x;
        }
        let fy = slots.force_y.as_mut_slice();
        for i in 0..n {
            fy[i] = out[i].force.y;
        }
        let fz = slots.force_z.as_mut_slice();
        for i in 0..n {
            fz[i] = out[i].force.z;
        }
        let am = slots.added_mass.as_mut_slice();
        for i in 0..n {
            am[i] = out[i].added_mass;
        }
        let dc = slots.drag_coeff.as_mut_slice();
        for i in 0..n {
            dc[i] = out[i].drag_coeff;
        }
        let du = slots.drag_u.as_mut_slice();
        for i in 0..n {
            du[i] = out[i].drag_velocity.x;
        }
        let dv = slots.drag_v.as_mut_slice();
        for i in 0..n {
            dv[i] = out[i].drag_velocity.y;
        }
        let dw = slots.drag_w.as_mut_slice();
        for i in 0..n {
            dw[i] = out[i].drag_velocity.z;
        }
        if lateral_on {
            let tx = slots.torque_x.as_mut_slice();
            for i in 0..n {
                tx[i] = torques[i].x;
            }
            let ty = slots.torque_y.as_mut_slice();
            for i in 0..n {
                ty[i] = torques[i].y;
            }
            let tz = slots.torque_z.as_mut_slice();
            for i in 0..n {
                tz[i] = torques[i].z;
            }
        }
        Ok(())
    }
}
