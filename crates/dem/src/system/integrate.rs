//! Velocity-Verlet kicks and drifts with the implicit drag, on the packed state,
//! and the write-back to the particle columns.

use super::*;

impl DemSystem {
    /// Refreshes the packed kernel state from the particle columns.
    pub(super) fn pack_state(&mut self) {
        let p = &self.particles;
        let n = p.len();
        self.st.resize(n, PState::default());
        let st = SharedMut::new(&mut self.st);
        (0..n_chunks(n, PARTICLE_CHUNK))
            .into_par_iter()
            .for_each(|c| {
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let d = p.diameter[i];
                    let m = p.density[i] * (std::f64::consts::PI / 6.0) * d * d * d;
                    let s = PState {
                        p: p.position(i),
                        r: 0.5 * d,
                        v: p.velocity(i),
                        me: m + p.added_mass[i],
                        w: p.angular_velocity(i),
                        m,
                    };
                    // SAFETY: particle i belongs to chunk c only.
                    unsafe { st.write(i, s) };
                }
            });
    }

    /// Per-advance kick coefficients from the coupling slots (constant over
    /// the sub-steps), refreshing masses in the packed state, and the drag
    /// data for the impulse accumulation when some `drag_coeff > 0`. Returns
    /// the first particle with an invalid coupling slot.
    pub(super) fn prepare_kicks(&mut self, dt: Real) -> Option<usize> {
        let n = self.particles.len();
        let g = self.params.gravity;
        let rot = self.params.rotation;
        let h = 0.5 * dt;
        self.drag_on = self
            .particles
            .drag_coeff
            .as_slice()
            .iter()
            .any(|&b| b > 0.0);
        self.reset_drag_impulse();
        let drag_on = self.drag_on;
        if drag_on {
            self.drag.resize(n, DragCoef::default());
        }
        let p = &self.particles;
        self.kick.resize(n, KickCoef::default());
        let kick = SharedMut::new(&mut self.kick);
        let drag = SharedMut::new(&mut self.drag);
        let st = SharedMut::new(&mut self.st);
        (0..n_chunks(n, PARTICLE_CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut bad = None;
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let d = p.diameter[i];
                    let m = p.density[i] * (std::f64::consts::PI / 6.0) * d * d * d;
                    let am = p.added_mass[i];
                    let beta = p.drag_coeff[i];
                    let me = m + am;
                    let ud = Vec3::new(p.drag_u[i], p.drag_v[i], p.drag_w[i]);
                    let f = m * g + Vec3::new(p.force_x[i], p.force_y[i], p.force_z[i]) + beta * ud;
                    let t = Vec3::new(p.torque_x[i], p.torque_y[i], p.torque_z[i]);
                    let inv = 1.0 / (me + h * beta);
                    let ok = (f.x + f.y + f.z + t.x + t.y + t.z).is_finite()
                        && beta >= 0.0
                        && beta.is_finite()
                        && am >= 0.0
                        && am.is_finite();
                    if !ok && bad.is_none() {
                        bad = Some(i);
                    }
                    let c_rot = if rot { h / (0.1 * m * d * d) } else { 0.0 };
                    // SAFETY: particle i belongs to chunk c only.
                    unsafe {
                        kick.write(
                            i,
                            KickCoef {
                                f,
                                t,
                                a: me * inv,
                                b: h * inv,
                                c: c_rot,
                            },
                        );
                        if drag_on {
                            drag.write(i, DragCoef { ud, hb: h * beta });
                        }
                        let s = st.get_mut(i);
                        s.m = m;
                        s.me = me;
                    }
                }
                bad
            })
            .reduce(
                || None,
                |a, b| match (a, b) {
                    (Some(x), Some(y)) => Some(x.min(y)),
                    (x, y) => x.or(y),
                },
            )
    }

    /// Kick(s) and drift on the packed state. Returns (max squared
    /// displacement since the last build, max squared speed, first particle
    /// with a non-finite state).
    pub(super) fn kick_drift(
        &mut self,
        dt: Real,
        double_kick: bool,
    ) -> (Real, Real, Option<usize>) {
        if self.drag_on {
            self.kick_drift_impl::<true>(dt, double_kick)
        } else {
            self.kick_drift_impl::<false>(dt, double_kick)
        }
    }

    /// [`DemSystem::kick_drift`]; `DRAG` accumulates the implicit-drag impulse
    /// `h beta (u_drag - u')` of every kick.
    pub(super) fn kick_drift_impl<const DRAG: bool>(
        &mut self,
        dt: Real,
        double_kick: bool,
    ) -> (Real, Real, Option<usize>) {
        let n = self.particles.len();
        let fct = &self.fct;
        let kick = &self.kick;
        let drag = &self.drag;
        let x0 = &self.list.x0;
        let st = SharedMut::new(&mut self.st);
        let [jx, jy, jz] = &mut self.drag_imp;
        let (jx, jy, jz) = (SharedMut::new(jx), SharedMut::new(jy), SharedMut::new(jz));
        (0..n_chunks(n, PARTICLE_CHUNK))
            .into_par_iter()
            .map(|c| {
                let (mut dmax, mut vmax, mut bad) = (0.0 as Real, 0.0 as Real, None);
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let k = &kick[i];
                    let fc = &fct[i];
                    let f = Vec3::new(fc[0], fc[1], fc[2]) + k.f;
                    let t = Vec3::new(fc[3], fc[4], fc[5]) + k.t;
                    // SAFETY: particle i belongs to chunk c only.
                    let s = unsafe { st.get_mut(i) };
                    let mut u = k.a * s.v + k.b * f;
                    let mut w = s.w + k.c * t;
                    let mut imp = Vec3::zeros();
                    if DRAG {
                        imp = drag[i].hb * (drag[i].ud - u);
                    }
                    if double_kick {
                        u = k.a * u + k.b * f;
                        w += k.c * t;
                        if DRAG {
                            imp += drag[i].hb * (drag[i].ud - u);
                        }
                    }
                    if DRAG {
                        // SAFETY: particle i belongs to chunk c only.
                        unsafe {
                            *jx.get_mut(i) += imp.x;
                            *jy.get_mut(i) += imp.y;
                            *jz.get_mut(i) += imp.z;
                        }
                    }
                    let x = s.p + dt * u;
                    s.v = u;
                    s.w = w;
                    s.p = x;
                    let e =
                        Vec3::new(x.x - x0[0][i], x.y - x0[1][i], x.z - x0[2][i]).norm_squared();
                    if e > dmax {
                        dmax = e;
                    }
                    let s2 = u.norm_squared();
                    if s2 > vmax {
                        vmax = s2;
                    }
                    if !(x.x + x.y + x.z + s2 + w.x + w.y + w.z).is_finite() && bad.is_none() {
                        bad = Some(i);
                    }
                }
                (dmax, vmax, bad)
            })
            .reduce(
                || (0.0, 0.0, None),
                |a, b| {
                    let bad = match (a.2, b.2) {
                        (Some(x), Some(y)) => Some(x.min(y)),
                        (x, y) => x.or(y),
                    };
                    (a.0.max(b.0), a.1.max(b.1), bad)
                },
            )
    }

    /// The last half kick of an advance, writing the state back to the
    /// columns. Returns (kinetic energy, max squared speed, first particle
    /// with a non-finite state).
    pub(super) fn final_kick(&mut self) -> (Real, Real, Option<usize>) {
        if self.drag_on {
            self.final_kick_impl::<true>()
        } else {
            self.final_kick_impl::<false>()
        }
    }

    pub(super) fn final_kick_impl<const DRAG: bool>(&mut self) -> (Real, Real, Option<usize>) {
        let n = self.particles.len();
        let fct = &self.fct;
        let kick = &self.kick;
        let drag = &self.drag;
        let st = SharedMut::new(&mut self.st);
        let [jx, jy, jz] = &mut self.drag_imp;
        let (jx, jy, jz) = (SharedMut::new(jx), SharedMut::new(jy), SharedMut::new(jz));
        let mv = kin_cols(&mut self.particles);
        let parts: Vec<(Real, Real, Option<usize>)> = (0..n_chunks(n, PARTICLE_CHUNK))
            .into_par_iter()
            .map(|c| {
                let (mut ke, mut vmax, mut bad) = (0.0 as Real, 0.0 as Real, None);
                for i in chunk_range(c, PARTICLE_CHUNK, n) {
                    let k = &kick[i];
                    let fc = &fct[i];
                    // SAFETY: particle i belongs to chunk c only.
                    unsafe {
                        let s = st.get_mut(i);
                        let u = k.a * s.v + k.b * (Vec3::new(fc[0], fc[1], fc[2]) + k.f);
                        let w = s.w + k.c * (Vec3::new(fc[3], fc[4], fc[5]) + k.t);
                        if DRAG {
                            let imp = drag[i].hb * (drag[i].ud - u);
                            *jx.get_mut(i) += imp.x;
                            *jy.get_mut(i) += imp.y;
                            *jz.get_mut(i) += imp.z;
                        }
                        s.v = u;
                        s.w = w;
                        mv.x.write(i, s.p.x);
                        mv.y.write(i, s.p.y);
                        mv.z.write(i, s.p.z);
                        mv.u.write(i, u.x);
                        mv.v.write(i, u.y);
                        mv.w.write(i, u.z);
                        mv.ox.write(i, w.x);
                        mv.oy.write(i, w.y);
                        mv.oz.write(i, w.z);
                        let s2 = u.norm_squared();
                        ke += 0.5 * s.m * s2 + 0.2 * s.m * s.r * s.r * w.norm_squared();
                        if s2 > vmax {
                            vmax = s2;
                        }
                        if bad.is_none() && !(s2 + w.x + w.y + w.z).is_finite() {
                            bad = Some(i);
                        }
                    }
                }
                (ke, vmax, bad)
            })
            .collect();
        let mut out = (0.0, 0.0, None);
        for (ke, v, b) in parts {
            out.0 += ke;
            out.1 = Real::max(out.1, v);
            if out.2.is_none() {
                out.2 = b;
            }
        }
        self.state_valid = true;
        out
    }

    /// Copies the packed state to the columns (positions, velocities, spins).
    pub(super) fn write_back(&mut self) {
        let st = &self.st;
        let mv = kin_cols(&mut self.particles);
        for (i, s) in st.iter().enumerate() {
            // SAFETY: sequential, i < n.
            unsafe {
                mv.x.write(i, s.p.x);
                mv.y.write(i, s.p.y);
                mv.z.write(i, s.p.z);
                mv.u.write(i, s.v.x);
                mv.v.write(i, s.v.y);
                mv.w.write(i, s.v.z);
                mv.ox.write(i, s.w.x);
                mv.oy.write(i, s.w.y);
                mv.oz.write(i, s.w.z);
            }
        }
    }
}

/// Mutable columns for the integration loops.
pub(super) struct MutCols<'a> {
    pub(super) x: SharedMut<'a, Real>,
    pub(super) y: SharedMut<'a, Real>,
    pub(super) z: SharedMut<'a, Real>,
    pub(super) u: SharedMut<'a, Real>,
    pub(super) v: SharedMut<'a, Real>,
    pub(super) w: SharedMut<'a, Real>,
    pub(super) ox: SharedMut<'a, Real>,
    pub(super) oy: SharedMut<'a, Real>,
    pub(super) oz: SharedMut<'a, Real>,
}

/// Mutable kinematic columns for the integration loops.
pub(super) fn kin_cols(p: &mut Particles) -> MutCols<'_> {
    let Particles {
        x,
        y,
        z,
        u,
        v,
        w,
        omega_x,
        omega_y,
        omega_z,
        ..
    } = p;
    MutCols {
        x: SharedMut::new(x.as_mut_slice()),
        y: SharedMut::new(y.as_mut_slice()),
        z: SharedMut::new(z.as_mut_slice()),
        u: SharedMut::new(u.as_mut_slice()),
        v: SharedMut::new(v.as_mut_slice()),
        w: SharedMut::new(w.as_mut_slice()),
        ox: SharedMut::new(omega_x.as_mut_slice()),
        oy: SharedMut::new(omega_y.as_mut_slice()),
        oz: SharedMut::new(omega_z.as_mut_slice()),
    }
}
