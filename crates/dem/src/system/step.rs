//! One advance: sub-cycling, the collision-time estimate and the buffers it
//! sizes (see the module docs of [`super`]).

use super::*;

impl DemSystem {
    pub(super) fn advance_on_worker(&mut self, dt_outer: Real) -> Result<StepReport, DemError> {
        ensure!(
            positive(dt_outer),
            DemError::InvalidParameter {
                field: "dt_outer",
                value: dt_outer,
                allowed: "finite and > 0 s"
            }
        );
        if self.dirty {
            self.revalidate()?;
        }
        self.particles.check_columns()?;
        let t_c = self.collision_time_estimate();
        let steps = self.params.collision_resolution_steps;
        let dt_max = t_c / steps as Real;
        let n_sub: u64 = match self.params.dt_fixed {
            Some(dtf) => {
                ensure!(
                    dtf <= dt_max * (1.0 + 1e-12),
                    DemError::TimeStepTooLarge {
                        dt_fixed: dtf,
                        dt_max,
                        collision_time: t_c,
                        steps
                    }
                );
                ((dt_outer / dtf) * (1.0 - 1e-12)).ceil().max(1.0) as u64
            }
            None => {
                if dt_max.is_finite() {
                    (dt_outer / dt_max).ceil().max(1.0) as u64
                } else {
                    1
                }
            }
        };
        ensure!(
            n_sub <= 1_000_000_000,
            DemError::InvalidParameter {
                field: "dt_outer",
                value: dt_outer,
                allowed: "at most 1e9 sub-steps of the contact time step",
            }
        );
        let dt = dt_outer / n_sub as Real;
        let mut report = StepReport {
            substeps: n_sub as u32,
            dt_sub: dt,
            collision_time: t_c,
            dt_max,
            ..Default::default()
        };
        let builds0 = self.list.builds;

        if !self.state_valid {
            self.pack_state();
        }
        if let Some(i) = self.prepare_kicks(dt) {
            return Err(self.non_finite_error(i, self.time));
        }
        if !self.list_valid {
            let map = self.pending_map.take();
            self.rebuild(map.as_deref());
        }
        let mut max_ratio: Real = 0.0;
        let mut new_contacts = 0usize;
        if !self.forces_valid {
            // Forces at the start state, for the first half kick: with this
            // advance's kick window and dashpot factor (as every evaluation),
            // without history increments (those of this state are made).
            let v_max = self
                .st
                .iter()
                .map(|s| s.v.norm_squared())
                .fold(0.0, Real::max)
                .sqrt();
            let (_, _, nc, mr) = self.compute_forces(dt, v_max * dt, false);
            new_contacts += nc;
            max_ratio = mr;
            self.forces_valid = true;
        }
        let mut counts = (0usize, 0usize);
        for s in 0..n_sub {
            let t0 = Instant::now();
            let (disp2, v2, bad) = self.kick_drift(dt, s > 0);
            self.timings.integrate_s += t0.elapsed().as_secs_f64();
            if let Some(i) = bad {
                self.write_back();
                self.forces_valid = false;
                return Err(self.non_finite_error(i, self.time + s as Real * dt));
            }
            if self.list.expired(disp2.sqrt(), v2.sqrt() * dt) {
                let map = self.pending_map.take();
                self.rebuild(map.as_deref());
            }
            let (pc, wc, nc, mr) = self.compute_forces(dt, v2.sqrt() * dt, true);
            counts = (pc, wc);
            new_contacts += nc;
            max_ratio = max_ratio.max(mr);
            self.timings.substeps += 1;
        }
        let t0 = Instant::now();
        let (ke, v2, bad) = self.final_kick();
        self.timings.integrate_s += t0.elapsed().as_secs_f64();
        if let Some(i) = bad {
            self.forces_valid = false;
            return Err(self.non_finite_error(i, self.time + dt_outer));
        }
        self.v_max_last = v2.sqrt();
        self.time += dt_outer;
        report.n_particle_contacts = counts.0;
        report.n_wall_contacts = counts.1;
        report.n_contacts = counts.0 + counts.1;
        report.n_new_contacts = new_contacts;
        report.max_overlap_ratio = max_ratio;
        report.kinetic_energy = ke;
        report.wall_forces = self.wall_force_sum();
        report.neighbor_rebuilds = (self.list.builds - builds0) as u32;

        // Outlets, then inlets.
        if !self.removers.is_empty() {
            let n = self.particles.len();
            let keep: Vec<bool> = (0..n)
                .map(|i| {
                    let p = self.particles.position(i);
                    !self.removers.iter().any(|r| r.region.contains(p))
                })
                .collect();
            if keep.iter().any(|k| !k) {
                let r = self.particles.retain_mask(&keep);
                report.removed = r.ids.len();
                report.removed_mass_kg = r.mass_kg;
                self.removed_total.0 += r.ids.len();
                self.removed_total.1 += r.mass_kg;
                self.topology_changed(r.kept_old_index);
            }
        }
        if !self.inserters.is_empty() {
            let n0 = self.particles.len();
            let t_start = self.time - dt_outer;
            for st in &mut self.inserters {
                let (k, m) = st.run(
                    &mut self.particles,
                    &self.walls,
                    &self.geoms,
                    t_start,
                    dt_outer,
                );
                report.inserted += k;
                report.inserted_mass_kg += m;
            }
            if self.particles.len() > n0 {
                self.inserted_total.0 += report.inserted;
                self.inserted_total.1 += report.inserted_mass_kg;
                let mut map: Vec<u32> = (0..n0 as u32).collect();
                map.resize(self.particles.len(), NO_INDEX);
                self.topology_changed(map);
            }
        }
        report.n_particles = self.particles.len();
        report.time = self.time;
        Ok(report)
    }

    // ----- internals ------------------------------------------------------

    pub(super) fn resize_buffers(&mut self) {
        let n = self.particles.len();
        self.fct.resize(n, [0.0; 6]);
        self.st.resize(n, PState::default());
        let nc = n_chunks(n, PARTICLE_CHUNK);
        self.wall_hist.resize_with(nc, WallChunk::default);
        for (c, ch) in self.wall_hist.iter_mut().enumerate() {
            let len = chunk_range(c, PARTICLE_CHUNK, n).len();
            if ch.start.len() != len + 1 {
                ch.start.clear();
                ch.start.resize(len + 1, 0);
                ch.entries.clear();
            }
        }
        self.wall_next.resize_with(nc, WallChunk::default);
        let nw = self.walls.len();
        self.stats.resize_with(nc, ChunkStats::default);
        self.mesh_hits.resize_with(nc, Vec::new);
        for s in &mut self.stats {
            s.wall_forces.resize(nw, Vec3::zeros());
        }
    }

    /// Representatives for the collision-time estimate: per material, the
    /// particle of least mass and the one of least m^2/R.
    pub(super) fn compute_reps(&mut self) {
        let nm = self.materials.len();
        let mut best: Vec<[(Real, usize); 2]> = vec![[(Real::INFINITY, usize::MAX); 2]; nm];
        let p = &self.particles;
        for i in 0..p.len() {
            let m = p.mass(i);
            let r = 0.5 * p.diameter[i];
            let b = &mut best[p.material[i] as usize];
            if m < b[0].0 {
                b[0] = (m, i);
            }
            if m * m / r < b[1].0 {
                b[1] = (m * m / r, i);
            }
        }
        self.reps = best
            .iter()
            .flat_map(|b| b.iter().map(|x| x.1))
            .filter(|&i| i != usize::MAX)
            .collect();
        self.reps.sort_unstable();
        self.reps.dedup();
    }

    pub(super) fn max_speed(&self) -> Real {
        let p = &self.particles;
        (0..p.len())
            .map(|i| p.velocity(i).norm_squared())
            .fold(0.0, Real::max)
            .sqrt()
    }

    pub(super) fn collision_time_estimate(&self) -> Real {
        let p = &self.particles;
        let prm = &self.params;
        let nm = self.materials.len();
        let v = prm.impact_velocity_ref_m_s.max(2.0 * self.v_max_last);
        let tc_pair = |m_star: Real, r_star: Real, pp: &PairProperties| -> Real {
            match prm.contact_model {
                ContactModel::LinearSpringDashpot => {
                    let k = pp.normal_stiffness.unwrap_or_else(|| {
                        linear_stiffness_from_modulus(
                            pp.e_star,
                            r_star,
                            m_star,
                            prm.impact_velocity_ref_m_s,
                        )
                    });
                    linear_collision_time(k, m_star, pp.linear_damping_ratio)
                }
                ContactModel::Hertz => hertz_collision_time(m_star, r_star, pp.e_star, v),
            }
        };
        let mut t = Real::INFINITY;
        for (ai, &a) in self.reps.iter().enumerate() {
            if a >= p.len() {
                continue;
            }
            let (ma, ra, mata) = (p.mass(a), 0.5 * p.diameter[a], p.material[a] as usize);
            for &b in &self.reps[ai..] {
                if b >= p.len() {
                    continue;
                }
                let (mb, rb, matb) = (p.mass(b), 0.5 * p.diameter[b], p.material[b] as usize);
                // b == a stands for two like particles.
                let pp = &self.table[mata * nm + matb];
                t = t.min(tc_pair(ma * mb / (ma + mb), ra * rb / (ra + rb), pp));
            }
            for &wm in &self.wall_materials {
                t = t.min(tc_pair(ma, ra, &self.table[mata * nm + wm as usize]));
            }
        }
        t
    }
}
