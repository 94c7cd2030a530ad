//! All lateral and shape models of one particle in one step ([`evaluate`]).

use super::*;

// --------------------------------------------------------------------------
// Evaluation per particle and the persistent state
// --------------------------------------------------------------------------

/// Persistent per-particle state of the stochastic models.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParticleState {
    /// Whether the state has been initialised for this particle.
    pub started: bool,
    /// Number of the current eddy (dispersion).
    pub eddy: u64,
    /// Time the current eddy interaction ends [s].
    pub eddy_end: Real,
    /// Shedding phase, integral of 2 pi f dt [rad].
    pub phase: Real,
}

/// What one particle contributes to the coupling.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParticleInput {
    /// Particle id (key of every random draw).
    pub id: u64,
    /// Diameter [m].
    pub d: Real,
    /// Density [kg/m^3].
    pub density: Real,
    /// Centre [m].
    pub position: Vec3,
    /// Velocity [m/s].
    pub velocity: Vec3,
    /// Angular velocity [rad/s].
    pub omega: Vec3,
    /// Undisturbed fluid velocity [m/s].
    pub fluid_velocity: Vec3,
    /// Fluid vorticity curl(u_f) at the particle [1/s].
    pub vorticity: Vec3,
    /// Sub-grid kinetic energy at the particle [m^2/s^2].
    pub k_sgs: Real,
    /// Filter width (cube root of the local cell volume) [m].
    pub delta: Real,
}

/// The lateral models' contribution for one particle over one fluid step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LateralOutput {
    /// Explicit lateral force (Magnus, Saffman, shedding, shape lift) [N]; its reaction goes to the fluid.
    pub force: Vec3,
    /// External torque (rotational drag) [N m].
    pub torque: Vec3,
    /// Factor on the drag coefficient (shape x wall) [-].
    pub drag_factor: Real,
    /// Eddy velocity added to the drag target velocity [m/s].
    pub fluctuation: Vec3,
}

impl Default for LateralOutput {
    fn default() -> Self {
        LateralOutput {
            force: Vec3::zeros(),
            torque: Vec3::zeros(),
            drag_factor: 1.0,
            fluctuation: Vec3::zeros(),
        }
    }
}

/// Evaluates every enabled model for one particle over the fluid step
/// `[time, time + dt]`. `beta` is the drag coefficient before the shape and
/// wall factors [kg/s] and `added_mass` the added mass [kg] (for the
/// particle response time of the crossing time); `law` the single-sphere
/// drag law the shape factor refers to. Advances `state` (eddy, phase).
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    m: &LateralModels,
    fluid: &FluidProps,
    law: DragLaw,
    time: Real,
    dt: Real,
    p: &ParticleInput,
    beta: Real,
    added_mass: Real,
    state: &mut ParticleState,
) -> LateralOutput {
    let mut out = LateralOutput::default();
    let d = p.d;
    let nu = fluid.kinematic_viscosity;
    let w = p.fluid_velocity - p.velocity;
    let slip = w.norm();
    let re = slip * d / nu;
    let t_mid = time + 0.5 * dt;
    if !state.started {
        state.started = true;
        state.eddy = 0;
        state.eddy_end = Real::NEG_INFINITY;
        state.phase = if m.shedding.is_some() {
            shedding_initial_phase(m.seed, p.id)
        } else {
            0.0
        };
    }
    // drag factors first: they set the response time of the dispersion
    if let Some(s) = &m.shape {
        let sf = corey_factor(m.seed, p.id, s.corey_mean, s.corey_std);
        out.drag_factor *= shape_drag_factor(sf, re, law);
        out.force += shape_lift(s, m.seed, p.id, t_mid, fluid, d, w);
    }
    if let Some(wd) = &m.wall_drag {
        if let Some(pipe) = &wd.pipe {
            let l = pipe.radius - pipe.axis_distance(p.position);
            out.drag_factor *= wall_drag_factor(wd, d, l);
        }
    }
    let omega_rel = p.omega - 0.5 * p.vorticity;
    if let Some(kind) = m.magnus {
        out.force += magnus_force(kind, fluid, d, w, omega_rel);
    }
    if m.rotational_drag {
        let mut t = rotational_drag_torque(fluid, d, omega_rel);
        // explicit over the step: never reverse the relative spin within it
        let inertia = 0.1 * p.density * ifprs_core::math::sphere_volume(d) * d * d;
        let t_max = inertia * omega_rel.norm() / dt.max(1e-300);
        let tn = t.norm();
        if tn > t_max {
            t *= t_max / tn;
        }
        out.torque = t;
    }
    if let Some(mei) = m.saffman {
        out.force += saffman_force(fluid, d, w, p.vorticity, mei);
    }
    if let Some(disp) = &m.dispersion {
        let k = p.k_sgs.max(0.0) + disp.background_k;
        let eps = dissipation(p.k_sgs, p.delta, disp.background_k, disp.background_length);
        if time >= state.eddy_end {
            if state.eddy_end != Real::NEG_INFINITY {
                state.eddy = state.eddy.wrapping_add(1);
            }
            let beta_eff = beta * out.drag_factor;
            let m_eff = p.density * ifprs_core::math::sphere_volume(d) + added_mass;
            let tau_p = if beta_eff > 0.0 {
                m_eff / beta_eff
            } else {
                Real::INFINITY
            };
            let t_int = match eddy_scales(k, eps) {
                Some((tau_e, l_e)) => tau_e.min(crossing_time(l_e, tau_p, slip)),
                None => dt,
            };
            state.eddy_end = time + t_int.max(dt * 1e-6);
        }
        out.fluctuation = eddy_velocity(m.seed, p.id, state.eddy, k);
    }
    if let Some(sh) = &m.shedding {
        if let Some(st) = strouhal(re, sh.mode) {
            let f = st * slip / d;
            let mid = state.phase + PI * f * dt;
            let cycle = (mid / (2.0 * PI)).floor().max(0.0) as u64;
            if let Some(e) = perpendicular(shedding_direction(m.seed, p.id, cycle), w / slip) {
                out.force += shedding_force(sh.lift_coefficient, fluid, d, slip, mid, e);
            }
            state.phase += 2.0 * PI * f * dt;
        }
    }
    out
}
