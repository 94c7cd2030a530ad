//! Contact laws: normal force (linear spring-dashpot or Hertz with Tsuji-type
//! damping), tangential spring with Coulomb limit (Mindlin stiffness for
//! Hertz), spring-limited rolling resistance, the restitution -> damping maps
//! and the wet-restitution correction (Legendre et al. 2006).
//!
//! # Sign conventions
//! For a contact between body `i` and body `j` (a particle or a wall), `n` is
//! the unit vector from the centre of `i` towards `j` (towards the wall's
//! contact point), the overlap is `delta = R_i + R_j - |x_j - x_i|` (wall:
//! `R_i - dist`), and the approach rate is `delta_dot = (v_c . n)` with `v_c` the
//! velocity of `i` relative to `j` at the contact point. Forces returned act on
//! `i`; `j` receives the opposite force.
//!
//! # Normal force
//! * Linear spring-dashpot: `F_n = k_n delta + c delta_dot`, `c = 2 zeta sqrt(m* k_n)`.
//!   With `zeta = -ln e / sqrt(pi^2 + ln^2 e)` a head-on collision returns exactly
//!   `e` (damped harmonic oscillator; e.g. Schwager & Poeschel 2008). The force may
//!   become slightly tensile at the end of the contact, as the exact relation
//!   requires (LIGGGHTS' default Hooke model does the same).
//! * Hertz (1882) with Tsuji et al. (1992)-type damping:
//!   `F_n = 4/3 E* sqrt(R*) delta^(3/2) + c_H sqrt(m* S_n) delta_dot`, with the
//!   tangent stiffness `S_n = 2 E* sqrt(R* delta)`, clipped at `F_n >= 0`.
//!   In units of the maximal overlap and contact time the collision obeys
//!   `x'' + c_H sqrt(3/2) x^(1/4) x' + x^(3/2) = 0` (clipped), independent of
//!   speed, sizes and moduli, so `e` depends on `c_H` only. The map `e(c_H)` is
//!   integrated accurately once (RK4 with a resolved start and the exit located
//!   by bisection, [`hertz_restitution_of_damping`]), tabulated and inverted by
//!   cubic interpolation ([`hertz_damping_coefficient`]), instead of the
//!   approximate textbook fit `c = -2 sqrt(5/6) ln e / sqrt(ln^2 e + pi^2)`
//!   (which misses e = 0.3 by ~30 % once the force is clipped).
//!
//! # Time discretisation of the contact (what makes `e` exact at 20 steps)
//! Two details keep the discrete collision close to the continuous one:
//! 1. *Window average.* The force used in a kick is the average over the kick
//!    window `[t - dt/2, t + dt/2]` of the force along the linearly extrapolated
//!    overlap `delta(s) = delta + delta_dot s`, with the force zero where
//!    `delta(s) < 0`. Inside a contact this is the usual point value (linear
//!    model exactly, Hertz to `O((delta_dot dt / delta)^2)`); at the first and the
//!    last step of a contact it removes the `O(dt)` error of a contact that starts
//!    or ends part-way through a step. Contacts are therefore evaluated as soon
//!    as `delta + |delta_dot| dt/2 > 0`.
//! 2. *Pair-local exponential damping.* The normal force is
//!    `F_n = phi(z) (F_el + c delta_dot)` with `z = c dt / m*` and
//!    `phi(z) = (1 - exp(-z)) / z` ([`dashpot_factor`]): the two half kicks it
//!    acts in then give the exact approach rate of the frozen pair
//!    `m* r' = -(F_el + c r)` over the step, however large `c dt / m*` is
//!    (heavily damped wet contacts, target e down to 0.001). It is still one
//!    force acting equal and opposite on both bodies, so momentum is conserved
//!    exactly.
//!
//! With both, head-on collisions resolved over 20 sub-steps reproduce `e` within
//! ~0.5 % for e = 0.3 ... 1 (tests in `tests/restitution.rs`), and e = 0.001 ...
//! 0.5 within 0.01 at 12 and 20 sub-steps, with the coupling's drag and added
//! mass in the slots (`tests/damped_restitution.rs`).
//!
//! # Tangential force
//! An elastic spring `xi` (tangential displacement, kept in the contact history
//! across steps) with damping and a Coulomb limit: `F_t = -k_t xi - eta_t v_t`,
//! `|F_t| <= mu_f F_n`; when the limit is hit `F_t` is scaled to the limit and
//! the spring reset to `xi = -F_t / k_t` (Cundall & Strack 1979). Each step the
//! stored spring is first rotated into the current tangent plane (projected and
//! rescaled to its old length). Stiffness: linear `k_t = ratio k_n`
//! ([`crate::DemParams::tangential_stiffness_ratio`], default 2/7); Hertz-Mindlin
//! `k_t = 8 G* sqrt(R* delta)` (Mindlin 1949). Damping `eta_t = 2 zeta sqrt(m* k_t)`
//! (linear) or `c_H sqrt(m* k_t)` (Hertz), as in LIGGGHTS' Hertz-Mindlin.
//!
//! # Rolling resistance
//! Elastic-plastic spring-dashpot rolling torque (model "C"/EPSD of Ai, Chen,
//! Rotter & Ooi 2011, Iwashita & Oda 1998): a rolling spring on the relative
//! rolling rotation `theta_r` (`omega_i - omega_j` projected on the tangent plane,
//! history kept like `xi`), `M_r = -k_r theta_r - C_r omega_r`, with
//! `k_r = 2.25 k_n mu_r^2 R*^2` (`k_n` the normal tangent stiffness),
//! `C_r = eta_r 2 sqrt(I_r k_r)`, `eta_r` = [`crate::DemParams::rolling_damping_ratio`],
//! limited at `|M_r| <= mu_r R* F_n`. Being a spring it does not chatter when the
//! body comes to rest, unlike a constant torque opposing `omega`.
//!
//! # Twisting friction
//! Relative spin about the normal is resisted by the friction over the
//! contact patch of radius `a = sqrt(R* delta)`: a torsion spring
//! `k_tw = 16/3 G* a^3` (Mindlin 1949 torsional stiffness of a circular
//! contact, with the Mindlin `G*`) with damping `eta_r 2 sqrt(I_tw k_tw)`,
//! limited at the full-slip moment `3 pi/16 mu_f F_n a` (Lubkin 1951). It uses
//! no extra parameter ([`crate::DemParams::twisting_friction`] switches it off)
//! and stops spheres that would otherwise spin forever on a floor.
//!
//! # Wet restitution
//! [`WetRestitution`] replaces `e` of each new contact by
//! `e_wet = e_dry exp(-beta_L / St*)` (thesis eq. 3.12, Legendre et al. 2006),
//! with the pair Stokes number `St* = m*_AM |delta_dot_0| / (6 pi mu R*^2)`
//! computed once at first touch from the impact normal velocity
//! `delta_dot_0`, where `m*_AM` is the reduced mass of `m + C_AM rho_f V` of both
//! bodies and `R*` the reduced radius. For a wall contact (`m*_AM = m + C_AM rho_f V`,
//! `R* = d/2`) this is exactly `(rho_p + C_AM rho_f) d |u_n| / (9 mu)`, the
//! consistent form of thesis eq. 3.11 (which misses a factor rho_f, see
//! `refdata.md` c). For two equal spheres (`m* = m/2`, `R* = R/2`) it is twice
//! the wall value at the same relative normal speed, `2 (rho_p + C_AM rho_f) d u / (9 mu)`
//! (the "binary Stokes number" of Yang & Hunt 2006, as quoted unverified in
//! `refdata.md` c). The damping found
//! for `e_wet` is stored in the contact's history for the rest of that contact.

use crate::material::{linear_stiffness_from_modulus, PairProperties};
use ifprs_core::{Real, Vec3};
use std::f64::consts::PI;
use std::sync::OnceLock;

/// Normal contact model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum ContactModel {
    /// Linear spring-dashpot (Cundall & Strack 1979) with tangential stiffness
    /// `ratio * k_n`.
    LinearSpringDashpot,
    /// Hertz-Mindlin with Tsuji-type damping (default).
    #[default]
    Hertz,
}

/// The smallest restitution coefficient the damping maps handle. Smaller
/// targets (wet contacts with `St* < ~5`, where Legendre's relation gives
/// `e/e_dry < 1e-3`) are raised to it.
pub const MIN_RESTITUTION: Real = 1e-3;

/// Legendre's wet restitution (thesis eq. 3.11-3.12, Legendre et al. 2006),
/// applied per contact at first touch. See the module docs for the pair
/// Stokes number.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct WetRestitution {
    /// Fluid density rho_f [kg/m^3].
    pub fluid_density: Real,
    /// Fluid dynamic viscosity mu [Pa s].
    pub fluid_dynamic_viscosity: Real,
    /// Added-mass coefficient C_AM in the Stokes number (0.5 for a sphere).
    pub added_mass_coeff: Real,
    /// Legendre's constant beta_L (35).
    pub beta_l: Real,
}

impl Default for WetRestitution {
    /// Fresh water at 20 degC (thesis table 5.1), C_AM = 0.5, beta_L = 35.
    fn default() -> Self {
        use ifprs_core::consts::*;
        WetRestitution {
            fluid_density: WATER_DENSITY,
            fluid_dynamic_viscosity: WATER_DENSITY * WATER_KINEMATIC_VISCOSITY,
            added_mass_coeff: ADDED_MASS_COEFFICIENT,
            beta_l: LEGENDRE_BETA,
        }
    }
}

impl WetRestitution {
    /// Fluid of density `rho_f` [kg/m^3] and dynamic viscosity `mu` [Pa s], with C_AM = 0.5 and beta_L = 35.
    pub fn new(fluid_density: Real, fluid_dynamic_viscosity: Real) -> Self {
        WetRestitution {
            fluid_density,
            fluid_dynamic_viscosity,
            ..Default::default()
        }
    }

    /// Pair Stokes number `St* = m*_AM |u_n| / (6 pi mu R*^2)` from the reduced mass
    /// including added mass `m_am_star` [kg], the impact normal speed `u_n` [m/s]
    /// and the reduced radius `r_star` [m].
    pub fn stokes_number(&self, m_am_star: Real, u_n: Real, r_star: Real) -> Real {
        m_am_star * u_n.abs() / (6.0 * PI * self.fluid_dynamic_viscosity * r_star * r_star)
    }

    /// `e_wet / e_dry = exp(-beta_L / St*)` (thesis eq. 3.12).
    pub fn factor(&self, stokes: Real) -> Real {
        if self.beta_l == 0.0 {
            1.0
        } else {
            (-self.beta_l / stokes).exp()
        }
    }

    /// Wet restitution of a contact, floored at [`MIN_RESTITUTION`].
    pub fn restitution(&self, e_dry: Real, m_am_star: Real, u_n: Real, r_star: Real) -> Real {
        (e_dry * self.factor(self.stokes_number(m_am_star, u_n, r_star))).max(MIN_RESTITUTION)
    }

    /// Added mass of a body of volume `volume` [m^3]: `C_AM rho_f V` [kg].
    #[inline]
    pub fn added_mass(&self, volume: Real) -> Real {
        self.added_mass_coeff * self.fluid_density * volume
    }
}

/// Damping ratio `zeta` of the linear spring-dashpot that gives restitution `e`
/// in a head-on collision: `zeta = -ln e / sqrt(pi^2 + ln^2 e)` (exact).
/// `e` is clamped to `[MIN_RESTITUTION, 1]`.
pub fn linear_damping_ratio(e: Real) -> Real {
    let e = e.clamp(MIN_RESTITUTION, 1.0);
    if e >= 1.0 {
        return 0.0;
    }
    let l = e.ln();
    -l / (PI * PI + l * l).sqrt()
}

/// Restitution of a linear spring-dashpot of damping ratio `zeta` < 1:
/// `e = exp(-pi zeta / sqrt(1 - zeta^2))`.
pub fn linear_restitution(zeta: Real) -> Real {
    (-PI * zeta / (1.0 - zeta * zeta).sqrt()).exp()
}

/// Duration of a linear spring-dashpot collision [s]:
/// `t_c = pi / sqrt(k/m* - (c/(2 m*))^2) = pi / (sqrt(k/m*) sqrt(1 - zeta^2))`.
pub fn linear_collision_time(k: Real, m_star: Real, zeta: Real) -> Real {
    PI / ((k / m_star) * (1.0 - zeta * zeta)).sqrt()
}

/// Duration of an elastic Hertz collision at impact speed `v` [s]:
/// `t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5)` (Johnson 1985, eq. 11.24).
pub fn hertz_collision_time(m_star: Real, r_star: Real, e_star: Real, v: Real) -> Real {
    2.87 * (m_star * m_star / (r_star * e_star * e_star * v)).powf(0.2)
}

/// Restitution of the dimensionless clipped Hertz-Tsuji collision
/// `x'' = -max(0, x^(3/2) + c_H sqrt(3/2) x^(1/4) x')`, `x(0) = 0`, `x'(0) = 1`,
/// returned as `-x'` when the contact ends (force back to zero while
/// separating, or `x = 0`). Integrated with RK4 (dimensionless step 1e-3, a
/// geometrically growing start from 1e-12 to resolve the `x^(1/4)` singularity,
/// the exit located by bisection of the last step); relative accuracy ~1e-9.
pub fn hertz_restitution_of_damping(c_h: Real) -> Real {
    hertz_restitution_rk4(c_h, 1e-3)
}

fn hertz_restitution_rk4(c_h: Real, h: Real) -> Real {
    let k = c_h * 1.5f64.sqrt();
    let force = |x: Real, v: Real| -> Real {
        if x <= 0.0 {
            0.0
        } else {
            let s = x.sqrt();
            x * s + k * s.sqrt() * v
        }
    };
    let acc = |x: Real, v: Real| -> Real { -force(x, v).max(0.0) };
    let step = |x: Real, v: Real, h: Real| -> (Real, Real) {
        let (k1x, k1v) = (v, acc(x, v));
        let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
        let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
        let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
        (
            x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
            v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
        )
    };
    let done = |x: Real, v: Real| x <= 0.0 || (v < 0.0 && force(x, v) <= 0.0);
    let (mut x, mut v) = (0.0, 1.0);
    let mut hs = 1e-9 * h;
    for _ in 0..50_000_000u64 {
        let hh = h.min(hs);
        hs *= 1.3;
        let (xn, vn) = step(x, v, hh);
        if done(xn, vn) {
            let (mut lo, mut hi) = (0.0, hh);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                let (xm, vm) = step(x, v, mid);
                if done(xm, vm) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            return -step(x, v, hi).1;
        }
        x = xn;
        v = vn;
    }
    0.0
}

/// Tabulated `ln e(c_H)`: nodes `c_H = 0, 0.05, ..., 2`, then growing by 3 %
/// until `e < MIN_RESTITUTION / 2`.
struct HertzTable {
    cd: Vec<Real>,
    ln_e: Vec<Real>,
}

fn hertz_table() -> &'static HertzTable {
    static TABLE: OnceLock<HertzTable> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut cd = Vec::new();
        let mut ln_e = Vec::new();
        let mut c: Real = 0.0;
        loop {
            let e = hertz_restitution_of_damping(c);
            cd.push(c);
            ln_e.push(e.max(1e-300).ln().min(0.0));
            if e < 0.5 * MIN_RESTITUTION {
                break;
            }
            c = if c < 2.0 - 1e-12 { c + 0.05 } else { c * 1.03 };
        }
        HertzTable { cd, ln_e }
    })
}

/// Dimensionless Hertz-Tsuji damping coefficient `c_H` that gives restitution
/// `e` in a head-on collision, by cubic (4-point Lagrange) interpolation of the
/// tabulated inverse of [`hertz_restitution_of_damping`]; `e` is clamped to
/// `[MIN_RESTITUTION, 1]`. Interpolation error < 1e-6 in `e` (unit-tested
/// against direct bisection).
pub fn hertz_damping_coefficient(e: Real) -> Real {
    let e = if e.is_nan() {
        1.0
    } else {
        e.clamp(MIN_RESTITUTION, 1.0)
    };
    if e >= 1.0 {
        return 0.0;
    }
    let t = hertz_table();
    let l = e.ln();
    // ln_e is strictly decreasing; find k with ln_e[k] >= l > ln_e[k+1].
    let n = t.ln_e.len();
    let k = t.ln_e.partition_point(|&v| v >= l).clamp(1, n - 1) - 1;
    let s = k.saturating_sub(1).min(n - 4);
    let xs = &t.ln_e[s..s + 4];
    let ys = &t.cd[s..s + 4];
    let mut out = 0.0;
    for a in 0..4 {
        let mut w = 1.0;
        for b in 0..4 {
            if a != b {
                w *= (l - xs[b]) / (xs[a] - xs[b]);
            }
        }
        out += w * ys[a];
    }
    out
}

/// History of one contact, kept across steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct ContactHist {
    /// Tangential spring displacement [m].
    pub xi: Vec3,
    /// Rolling spring rotation [rad].
    pub roll: Vec3,
    /// Damping parameter fixed at first touch: zeta (linear) or c_H (Hertz);
    /// negative when no contact is active.
    pub damp: Real,
    /// Linear model: normal stiffness fixed at first touch [N/m].
    pub kn: Real,
    /// Twisting spring rotation about the normal [rad].
    pub twist: Real,
}

impl ContactHist {
    pub(crate) const INACTIVE: ContactHist = ContactHist {
        xi: Vec3::new(0.0, 0.0, 0.0),
        roll: Vec3::new(0.0, 0.0, 0.0),
        damp: -1.0,
        kn: 0.0,
        twist: 0.0,
    };

    #[inline(always)]
    pub(crate) fn is_active(&self) -> bool {
        self.damp >= 0.0
    }
}

impl Default for ContactHist {
    fn default() -> Self {
        ContactHist::INACTIVE
    }
}

/// Settings of the contact kernel for one sub-step.
#[derive(Clone, Copy, Debug)]
pub(crate) struct KernelCfg {
    /// Sub-step [s]: the force acts over the kick window of this length
    /// (window average, dashpot factor).
    pub dt: Real,
    /// Time step of the history increments (tangential, rolling and twisting
    /// springs) [s]: `dt`, or 0 when the force is evaluated again at a state
    /// whose increments were already made.
    pub dt_hist: Real,
    pub kt_ratio: Real,
    pub tangential_damping: bool,
    pub rolling_damping_ratio: Real,
    pub twisting: bool,
    pub v_ref: Real,
    pub wet: Option<WetRestitution>,
}

/// Geometry and kinematics of one contact.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ContactInput {
    /// Unit normal from `i` towards `j`.
    pub n: Vec3,
    /// Overlap [m] (negative: gap, inside the kick window).
    pub delta: Real,
    /// Velocity of `i` relative to `j` at the contact point [m/s].
    pub v_c: Vec3,
    /// `omega_i - omega_j` [rad/s].
    pub w_rel: Vec3,
    /// Reduced radius [m].
    pub r_star: Real,
    /// Reduced translational inertia (with added mass) [kg].
    pub m_star: Real,
    /// `1 / m_star` [1/kg].
    pub inv_m_star: Real,
    /// Reduced mass of the bodies alone [kg]; only read at first touch of a
    /// linear contact whose stiffness comes from E.
    pub m_star_dry: Real,
    /// Reduced rolling inertia [kg m^2]; only read when rolling friction > 0.
    pub i_roll: Real,
    /// Reduced polar inertia `I_i I_j / (I_i + I_j)` [kg m^2]; only read with twisting friction.
    pub i_twist: Real,
    /// Reduced mass including `C_AM rho_f V` [kg]; only read at first touch of a wet contact.
    pub m_am_star: Real,
}

/// Force and torques of one contact.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ContactOutput {
    /// Force on `i` [N].
    pub f: Vec3,
    /// Tangential force on `i` [N] (for the torques).
    pub f_t: Vec3,
    /// Rolling torque on `i` [N m] (`j` gets the opposite).
    pub m_roll: Vec3,
    /// True when this call started the contact.
    pub new_contact: bool,
}

/// Window half-width below which [`hertz_window_terms`] takes its Taylor branch (per unit overlap).
pub(crate) const WIN_TAYLOR: Real = 0.02;

/// Second Taylor coefficient of the window average of `delta^p`.
#[inline(always)]
pub(crate) fn c2(p: Real) -> Real {
    p * (p - 1.0) / 6.0
}
/// Fourth Taylor coefficient of the window average of `delta^p`.
#[inline(always)]
pub(crate) fn c4(p: Real) -> Real {
    p * (p - 1.0) * (p - 2.0) * (p - 3.0) / 120.0
}

/// Window averages of `max(delta(s), 0)^p` for p = 3/2, 1/2, 1/4 and the
/// fraction `phi` of the window in contact, `delta(s) = d + s`, `s` uniform in
/// `[-w, w]`. Requires `d + w > 0`.
#[cfg(test)]
pub(crate) fn window_hertz(d: Real, w: Real) -> (Real, Real, Real, Real) {
    let t = hertz_window_terms(d, w, 1.0, 1.0);
    (t.sa15, t.sa05, t.smr0, t.phi)
}

/// The window averages of [`contact`]'s Hertz branch, premultiplied by the
/// pair's constants so that a contact inside its window costs two square
/// roots (`sqrt(R* d)`, `sqrt(m* sqrt(R* d))`) instead of four.
#[derive(Clone, Copy, Debug)]
pub(crate) struct HertzTerms {
    /// `sqrt(R*) <max(delta, 0)^(3/2)>` [m^2].
    pub sa15: Real,
    /// `sqrt(R*) <max(delta, 0)^(1/2)>` [m] (the contact radius `a`).
    pub sa05: Real,
    /// `sqrt(m* sqrt(R*)) <max(delta, 0)^(1/4)>` [kg^(1/2) m^(1/2)].
    pub smr0: Real,
    /// Fraction of the window in contact.
    pub phi: Real,
}

/// [`HertzTerms`] of the overlap `d` over the window half-width `w` for the
/// reduced radius `r_star` [m] and reduced mass `m_star` [kg]. Requires `d + w > 0`.
#[inline(always)]
pub(crate) fn hertz_window_terms(d: Real, w: Real, r_star: Real, m_star: Real) -> HertzTerms {
    if w <= WIN_TAYLOR * d {
        // sqrt(R*) d^(1/2) = sqrt(R* d) and sqrt(m* sqrt(R*)) d^(1/4) = sqrt(m* sqrt(R* d)).
        let t = (r_star * d).sqrt();
        let u = (m_star * t).sqrt();
        let x2 = (w / d) * (w / d);
        let x4 = x2 * x2;
        HertzTerms {
            sa15: d * t * (1.0 + c2(1.5) * x2 + c4(1.5) * x4),
            sa05: t * (1.0 + c2(0.5) * x2 + c4(0.5) * x4),
            smr0: u * (1.0 + c2(0.25) * x2 + c4(0.25) * x4),
            phi: 1.0,
        }
    } else {
        let hi = d + w;
        let lo = (d - w).max(0.0);
        let inv = 0.5 / w;
        let (shi, slo) = (hi.sqrt(), lo.sqrt());
        let (qhi, qlo) = (shi.sqrt(), slo.sqrt());
        let sr = r_star.sqrt();
        HertzTerms {
            sa15: sr * (hi * hi * shi - lo * lo * slo) / 2.5 * inv,
            sa05: sr * (hi * shi - lo * slo) / 1.5 * inv,
            smr0: (m_star * sr).sqrt() * (hi * qhi - lo * qlo) / 1.25 * inv,
            phi: (hi - lo) * inv,
        }
    }
}

/// Window average of `max(delta(s), 0)` and the contact fraction (linear model).
#[inline(always)]
pub(crate) fn window_linear(d: Real, w: Real) -> (Real, Real) {
    if d >= w {
        (d, 1.0)
    } else {
        let hi = d + w;
        (hi * hi / (4.0 * w), hi / (2.0 * w))
    }
}

/// `phi(z) = (1 - exp(-z)) / z`: the factor of the normal force
/// `F = phi(z) (F_el + c delta_dot)`, `z = c dt / m*`, that makes the two half
/// kicks it acts in give the exact approach rate of the frozen pair
/// `m* r' = -(F_el + c r)` over the step (see the module docs).
#[inline(always)]
pub(crate) fn dashpot_factor(z: Real) -> Real {
    if z < 0.1 {
        // Taylor series sum_k (-z)^k / (k+1)!, k <= 5: error < z^6/7! < 2e-10
        // (resolved dry contacts have z ~ 0.01-0.1). Evaluated in Estrin's
        // form: the factor sits on the longest dependency chain of the
        // contact kernel, and this form halves its latency against Horner's.
        let z2 = z * z;
        (1.0 - 0.5 * z)
            + z2 * ((1.0 / 6.0 - z * (1.0 / 24.0)) + z2 * (1.0 / 120.0 - z * (1.0 / 720.0)))
    } else {
        -(-z).exp_m1() / z
    }
}

/// Rotates `v` into the plane normal to `n`, keeping its length. When the
/// normal component is below 1e-8 of the length the rescaling would change
/// the length by less than 1e-16 and is skipped.
#[inline(always)]
fn to_tangent_plane(v: Vec3, n: &Vec3) -> Vec3 {
    let a = v.dot(n);
    let p = v - a * n;
    let old2 = v.norm_squared();
    if a * a <= 1e-16 * old2 {
        return p;
    }
    // |v| / |p| = (1 - x)^(-1/2), x = a^2 / |v|^2 (the normal share).
    let x = a * a / old2;
    if x < 1e-4 {
        // Series to x^2: error 5/16 x^3 < 1e-12 (the stored spring turns by
        // less than 0.6 degrees per step inside a resolved contact).
        return p * (1.0 + x * (0.5 + 0.375 * x));
    }
    let new2 = p.norm_squared();
    if new2 > 0.0 {
        p * (old2 / new2).sqrt()
    } else {
        p
    }
}

/// True when bodies at overlap `delta` [m] (negative: gap) with the normal
/// relative velocity `rate = v_c . n` [m/s] do not touch within the kick
/// window of a sub-step `dt` [s]: `delta + |rate| dt / 2 <= 0`. The first
/// test of [`contact`]; the kernels make it before they assemble the rest of
/// a [`ContactInput`].
#[inline(always)]
pub(crate) fn apart_over_window(rate: Real, delta: Real, dt: Real) -> bool {
    delta + rate.abs() * (0.5 * dt) <= 0.0
}

/// Evaluates one contact and updates its history. Returns `None` (and clears
/// the history) when the bodies do not touch within the kick window.
#[inline(always)]
pub(crate) fn contact<const HERTZ: bool>(
    inp: &ContactInput,
    pp: &PairProperties,
    cfg: &KernelCfg,
    h: &mut ContactHist,
) -> Option<ContactOutput> {
    let n = inp.n;
    let rate = inp.v_c.dot(&n);
    let w = rate.abs() * (0.5 * cfg.dt);
    let d = inp.delta;
    if apart_over_window(rate, d, cfg.dt) {
        if h.is_active() {
            *h = ContactHist::INACTIVE;
        }
        return None;
    }
    let mut new_contact = false;
    if !h.is_active() {
        new_contact = true;
        let e = match &cfg.wet {
            None => pp.restitution,
            Some(wet) => wet.restitution(pp.restitution, inp.m_am_star, rate, inp.r_star),
        };
        *h = ContactHist::INACTIVE;
        match HERTZ {
            false => {
                h.damp = if cfg.wet.is_some() {
                    linear_damping_ratio(e)
                } else {
                    pp.linear_damping_ratio
                };
                h.kn = pp.normal_stiffness.unwrap_or_else(|| {
                    linear_stiffness_from_modulus(pp.e_star, inp.r_star, inp.m_star_dry, cfg.v_ref)
                });
            }
            true => {
                h.damp = if cfg.wet.is_some() {
                    hertz_damping_coefficient(e)
                } else {
                    pp.hertz_damping
                };
            }
        }
    }
    let m = inp.m_star;
    // Normal elastic force, normal damping coefficient, tangential stiffness and
    // damping, normal tangent stiffness (for rolling), contact fraction.
    let (f_el, c_n, k_t, eta_t, k_n_tan, phi, a_c) = match HERTZ {
        false => {
            let (a1, phi) = window_linear(d, w);
            let a_c = if cfg.twisting {
                (inp.r_star * a1.max(0.0)).sqrt()
            } else {
                0.0
            };
            let kn = h.kn;
            let zeta = h.damp;
            let kt = cfg.kt_ratio * kn;
            let smk = (m * kn).sqrt();
            let eta = if cfg.tangential_damping {
                2.0 * zeta * cfg.kt_ratio.sqrt() * smk * phi
            } else {
                0.0
            };
            (
                kn * a1,
                2.0 * zeta * smk * phi,
                kt * phi,
                eta,
                kn * phi,
                phi,
                a_c,
            )
        }
        true => {
            let t = hertz_window_terms(d, w, inp.r_star, m);
            // sqrt(m* S) = sqrt(stiffness modulus) * sqrt(m* sqrt(R*)) * delta^(1/4)
            let smr = t.smr0 * h.damp;
            let eta = if cfg.tangential_damping {
                pp.sqrt_8g_star * smr
            } else {
                0.0
            };
            (
                4.0 / 3.0 * pp.e_star * t.sa15,
                pp.sqrt_2e_star * smr,
                8.0 * pp.g_star * t.sa05,
                eta,
                2.0 * pp.e_star * t.sa05,
                t.phi,
                t.sa05,
            )
        }
    };
    let mut f_n = dashpot_factor(c_n * cfg.dt * inp.inv_m_star) * (f_el + c_n * rate);
    if HERTZ && f_n < 0.0 {
        f_n = 0.0;
    }
    let f_push = f_n.max(0.0);

    // Tangential spring with Coulomb limit.
    let v_t = inp.v_c - rate * n;
    let mut xi = to_tangent_plane(h.xi, &n) + v_t * (cfg.dt_hist * phi);
    let mut f_t = -k_t * xi - eta_t * v_t;
    let lim = pp.sliding_friction * f_push;
    let ft2 = f_t.norm_squared();
    if ft2 > lim * lim {
        f_t *= lim / ft2.sqrt();
        xi = if k_t > 0.0 { -f_t / k_t } else { Vec3::zeros() };
    }
    h.xi = xi;

    // Rolling resistance (spring-limited torque).
    let mut m_roll = Vec3::zeros();
    let mu_r = pp.rolling_friction;
    if mu_r > 0.0 {
        let wr = inp.w_rel - inp.w_rel.dot(&n) * n;
        let mut th = to_tangent_plane(h.roll, &n) + wr * (cfg.dt_hist * phi);
        let k_r = 2.25 * k_n_tan * mu_r * mu_r * inp.r_star * inp.r_star;
        let c_r = cfg.rolling_damping_ratio * 2.0 * (inp.i_roll * k_r).sqrt();
        let mut mr = -k_r * th - c_r * wr;
        let mlim = mu_r * inp.r_star * f_push;
        let m2 = mr.norm_squared();
        if m2 > mlim * mlim {
            mr *= mlim / m2.sqrt();
            th = if k_r > 0.0 { -mr / k_r } else { Vec3::zeros() };
        }
        h.roll = th;
        m_roll = mr;
    }

    // Twisting friction (spring-limited torque about the normal).
    if cfg.twisting && pp.sliding_friction > 0.0 && a_c > 0.0 {
        let wn = inp.w_rel.dot(&n);
        let k_tw = 16.0 / 3.0 * pp.g_star * a_c * a_c * a_c;
        let c_tw = cfg.rolling_damping_ratio * 2.0 * (inp.i_twist * k_tw).sqrt();
        let mut th = h.twist + wn * (cfg.dt_hist * phi);
        let mut mt = -k_tw * th - c_tw * wn;
        let lim = 3.0 * std::f64::consts::PI / 16.0 * pp.sliding_friction * f_push * a_c;
        if mt.abs() > lim {
            mt = lim.copysign(mt);
            th = -mt / k_tw;
        }
        h.twist = th;
        m_roll += mt * n;
    }
    Some(ContactOutput {
        f: -f_n * n + f_t,
        f_t,
        m_roll,
        new_contact,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_damping_ratio_inverts_the_analytic_restitution() {
        for e in [0.01, 0.3, 0.5, 0.9, 0.97, 0.999] {
            let z = linear_damping_ratio(e);
            assert!((linear_restitution(z) - e).abs() < 1e-13, "e {e}");
        }
        assert_eq!(linear_damping_ratio(1.0), 0.0);
    }

    #[test]
    fn undamped_hertz_collision_is_elastic_and_converged() {
        assert!((hertz_restitution_of_damping(0.0) - 1.0).abs() < 1e-9);
        for c in [0.3, 1.0, 4.0] {
            let a = hertz_restitution_rk4(c, 1e-3);
            let b = hertz_restitution_rk4(c, 5e-4);
            assert!((a / b - 1.0).abs() < 1e-8, "c {c}: {a} vs {b}");
        }
    }

    #[test]
    fn hertz_map_is_monotone_and_table_inverse_matches_direct_bisection() {
        let mut last = 1.0 + 1e-9;
        for k in 0..40 {
            let e = hertz_restitution_of_damping(0.1 * k as Real);
            assert!(e < last);
            last = e;
        }
        for e in [0.002, 0.05, 0.3, 0.5, 0.7, 0.9, 0.97, 0.995] {
            let c = hertz_damping_coefficient(e);
            let (mut lo, mut hi) = (0.0, 30.0);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if hertz_restitution_of_damping(mid) > e {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let direct = 0.5 * (lo + hi);
            let e_back = hertz_restitution_of_damping(c);
            assert!(
                (e_back / e - 1.0).abs() < 1e-6,
                "e {e}: table c {c}, direct {direct}, e_back {e_back}"
            );
        }
    }

    #[test]
    fn textbook_fit_is_not_what_we_use() {
        // The approximate fit of Tsuji/LIGGGHTS differs from the exact map by
        // far more than 1 % at low e; this documents why the map is integrated.
        let e: Real = 0.3;
        let fit = -2.0 * (5.0f64 / 6.0).sqrt() * e.ln() / (e.ln().powi(2) + PI * PI).sqrt();
        let e_fit = hertz_restitution_of_damping(fit);
        assert!((e_fit / e - 1.0).abs() > 0.1, "fit gives {e_fit}");
    }

    #[test]
    fn window_averages_are_continuous_across_the_taylor_switch() {
        for d in [1e-6, 1e-4, 1.0] {
            let w = WIN_TAYLOR * d;
            let a = window_hertz(d, w * (1.0 - 1e-9));
            let b = window_hertz(d, w * (1.0 + 1e-9));
            for (x, y) in [(a.0, b.0), (a.1, b.1), (a.2, b.2)] {
                assert!((x / y - 1.0).abs() < 1e-10, "{x} {y}");
            }
        }
        // Partial window: only the overlapping part counts.
        let (a15, _, _, phi) = window_hertz(0.0, 1.0);
        assert!((phi - 0.5).abs() < 1e-15);
        assert!((a15 - 0.5 / 2.5).abs() < 1e-15);
        let (a1, phi) = window_linear(-0.5, 1.0);
        assert!((phi - 0.25).abs() < 1e-15 && (a1 - 0.0625).abs() < 1e-15);
        assert_eq!(window_linear(2.0, 1.0), (2.0, 1.0));
    }

    #[test]
    fn dashpot_factor_matches_the_exponential_form_on_both_sides_of_the_series_switch() {
        let zs: [Real; 10] = [1e-8, 1e-4, 0.01, 0.05, 0.0999, 0.1, 0.1001, 0.5, 3.0, 50.0];
        for z in zs {
            let exact = -(-z).exp_m1() / z;
            let got = dashpot_factor(z);
            assert!(
                (got / exact - 1.0).abs() < 3e-10,
                "z = {z}: {got} vs {exact}"
            );
        }
    }

    #[test]
    fn tangent_plane_rotation_keeps_the_spring_length_and_removes_the_normal_part() {
        let n = Vec3::new(0.0, 0.0, 1.0);
        // Normal shares x = sin^2 of the turn from 1e-14 (skipped) through the
        // series range (< 1e-4) to large turns (exact rescale).
        let shares: [Real; 8] = [1e-14, 1e-9, 1e-6, 5e-5, 9.9e-5, 1e-4, 1e-2, 0.5];
        for x in shares {
            let v = Vec3::new((1.0 - x).sqrt(), 0.0, x.sqrt()) * 3e-4;
            let p = to_tangent_plane(v, &n);
            assert!(p.dot(&n).abs() <= 1e-20, "x = {x}: normal part left");
            let rel = p.norm() / v.norm() - 1.0;
            assert!(rel.abs() < 1e-12, "x = {x}: length changed by {rel}");
        }
    }

    #[test]
    fn wall_stokes_number_is_the_consistent_legendre_form() {
        let wet = WetRestitution::new(935.0, 0.0100);
        let (d, rho, u): (Real, Real, Real) = (0.003, 7800.0, 0.585);
        let v = PI / 6.0 * d.powi(3);
        let m_am = rho * v + wet.added_mass(v);
        let st = wet.stokes_number(m_am, u, 0.5 * d);
        let expected = (rho + 0.5 * 935.0) * d * u / (9.0 * 0.0100);
        assert!((st / expected - 1.0).abs() < 1e-12);
        assert!((wet.factor(st) - (-35.0 / expected).exp()).abs() < 1e-15);
    }
}
