//! The force laws of the lateral and shape models, each a pure function of the
//! sampled fluid and the particle, and the counter-based random draws they use.

use super::*;

// --------------------------------------------------------------------------
// Counter-based random draws
// --------------------------------------------------------------------------

/// Model tags of the random streams.
pub(super) const TAG_EDDY: u64 = 0x00ed_d1e5;
pub(super) const TAG_SHED_PHASE: u64 = 0x005e_ed01;
pub(super) const TAG_SHED_DIR: u64 = 0x005e_ed02;
pub(super) const TAG_COREY: u64 = 0x00c0_7e11;
pub(super) const TAG_ORIENT: u64 = 0x0001_2e47;

/// The random stream of draw number `n` of model `tag` for particle `id`
/// under scene seed `seed`: a pure function of its four keys, so no state
/// is needed to reproduce it.
pub fn draw_stream(seed: u64, tag: u64, id: u64, n: u64) -> Rng {
    let mut s = id
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(tag.rotate_left(32));
    let a = splitmix64(&mut s);
    let mut t = a ^ n.wrapping_mul(0xD1B5_4A32_D192_ED03);
    let key = splitmix64(&mut t);
    Rng::stream(seed, key)
}

/// A unit vector uniform on the sphere (normalised normal deviates).
pub fn random_unit(r: &mut Rng) -> Vec3 {
    loop {
        let v = Vec3::new(r.normal(), r.normal(), r.normal());
        let n = v.norm();
        if n > 1e-12 {
            return v / n;
        }
    }
}

/// Component of `e` perpendicular to the unit vector `w_hat`, normalised
/// (None when `e` is parallel to it).
pub(super) fn perpendicular(e: Vec3, w_hat: Vec3) -> Option<Vec3> {
    let p = e - e.dot(&w_hat) * w_hat;
    let n = p.norm();
    (n > 1e-9).then(|| p / n)
}

// --------------------------------------------------------------------------
// 1. Magnus lift and rotational drag
// --------------------------------------------------------------------------

/// Magnus lift coefficient `C_L` [-] at dimensionless spin
/// `gamma = |Omega_rel| d / (2 |w|)` and slip Reynolds number `re = |w| d / nu`.
pub fn magnus_lift_coefficient(kind: MagnusCoefficient, gamma: Real, re: Real) -> Real {
    let g = gamma.max(0.0);
    match kind {
        MagnusCoefficient::RubinowKeller => 2.0 * g,
        MagnusCoefficient::OesterleBuiDinh => {
            0.45 + (2.0 * g - 0.45) * (-0.075 * g.powf(0.4) * re.max(0.0).powf(0.7)).exp()
        }
        MagnusCoefficient::Lukerchenko => 8.0 / 3.0 * g * lukerchenko_cm(g),
    }
}

/// The volume-form Magnus coefficient `C_M(Gamma)` of Lukerchenko et al.
/// as quoted in thesis section 3.1.6 (see [`MagnusCoefficient::Lukerchenko`]).
pub fn lukerchenko_cm(gamma: Real) -> Real {
    let g = gamma.max(0.0);
    if g <= 3.5 {
        0.048 - (0.048 - 0.023) * g / 3.5
    } else if g < 5.0 {
        0.023 - (0.023 - 0.014) * (g - 3.5) / 1.5
    } else {
        0.07 / g
    }
}

/// Magnus lift [N] on a sphere of diameter `d` with slip `w = u_f - u_p`
/// and rotation relative to the fluid `omega_rel = omega_p - curl(u_f)/2`:
///
/// `F_M = 1/2 C_L rho_f (pi d^2 / 4) |w| (w x Omega_rel) / |Omega_rel|`
///
/// (thesis eq. 3.8-3.9; direction of Rubinow & Keller 1961, `Omega x V`
/// with `V = u_p - u_f`; with `C_L = 2 Gamma` it is exactly their
/// `(pi/8) d^3 rho_f (w x Omega_rel)`). Perpendicular to both slip and spin.
pub fn magnus_force(
    kind: MagnusCoefficient,
    fluid: &FluidProps,
    d: Real,
    w: Vec3,
    omega_rel: Vec3,
) -> Vec3 {
    let ws = w.norm();
    let om = omega_rel.norm();
    if ws <= 0.0 || om <= 0.0 {
        return Vec3::zeros();
    }
    let gamma = om * d / (2.0 * ws);
    let re = ws * d / fluid.kinematic_viscosity;
    let cl = magnus_lift_coefficient(kind, gamma, re);
    0.5 * cl * fluid.density * (PI * d * d / 4.0) * ws * w.cross(&omega_rel) / om
}

/// Rotational drag coefficient `C_R(Re_w)` [-] of a sphere spinning at
/// `Re_w = |Omega_rel| d^2 / nu`, defined by
/// `T = -(rho_f / 2) (d/2)^5 C_R |Omega_rel| Omega_rel`:
/// `C_R = 64 pi / Re_w` for `Re_w <= 32` (exactly Rubinow & Keller's
/// `T = -pi mu d^3 Omega`), `C_R = 12.9 / sqrt(Re_w) + 128.4 / Re_w` above
/// (Dennis, Singh & Ingham 1980, as given for 32 < Re_w < 1000 in Crowe et
/// al. 2011; continued above with its boundary-layer `Re_w^(-1/2)` law).
pub fn rotational_drag_coefficient(re_w: Real) -> Real {
    let r = re_w.max(1e-300);
    if r <= 32.0 {
        64.0 * PI / r
    } else {
        12.9 / r.sqrt() + 128.4 / r
    }
}

/// Rotational drag torque [N m] on a sphere spinning at `omega_rel`
/// relative to half the fluid vorticity (see [`rotational_drag_coefficient`]).
pub fn rotational_drag_torque(fluid: &FluidProps, d: Real, omega_rel: Vec3) -> Vec3 {
    let om = omega_rel.norm();
    if om <= 0.0 {
        return Vec3::zeros();
    }
    let re_w = om * d * d / fluid.kinematic_viscosity;
    let r = 0.5 * d;
    -0.5 * fluid.density * r.powi(5) * rotational_drag_coefficient(re_w) * om * omega_rel
}

// --------------------------------------------------------------------------
// 2. Saffman lift
// --------------------------------------------------------------------------

/// Mei (1992) correction `f = F_S / F_Saffman` of the Saffman lift at slip
/// Reynolds number `re_p = |w| d / nu` and shear Reynolds number
/// `re_s = |omega_f| d^2 / nu`, with `beta = re_s / (2 re_p)`:
/// `(1 - 0.3314 beta^0.5) exp(-re_p / 10) + 0.3314 beta^0.5` for `re_p <= 40`,
/// `0.0524 (beta re_p)^0.5` above.
pub fn mei_factor(re_p: Real, re_s: Real) -> Real {
    if re_p <= 0.0 {
        return 1.0;
    }
    let beta = re_s / (2.0 * re_p);
    if re_p <= 40.0 {
        (1.0 - 0.3314 * beta.sqrt()) * (-re_p / 10.0).exp() + 0.3314 * beta.sqrt()
    } else {
        0.0524 * (beta * re_p).sqrt()
    }
}

/// Saffman (1965) shear lift [N] with the optional Mei (1992) correction:
///
/// `F_S = 1.615 rho_f nu^(1/2) d^2 |omega_f|^(-1/2) f_Mei (w x omega_f)`
///
/// with `w = u_f - u_p` and `omega_f = curl(u_f)`; perpendicular to the slip
/// (and to the vorticity). A particle lagging the flow moves towards the
/// faster fluid.
pub fn saffman_force(fluid: &FluidProps, d: Real, w: Vec3, vorticity: Vec3, mei: bool) -> Vec3 {
    let om = vorticity.norm();
    if om <= 0.0 {
        return Vec3::zeros();
    }
    let nu = fluid.kinematic_viscosity;
    let f = if mei {
        mei_factor(w.norm() * d / nu, om * d * d / nu)
    } else {
        1.0
    };
    1.615 * fluid.density * nu.sqrt() * d * d / om.sqrt() * f * w.cross(&vorticity)
}

// --------------------------------------------------------------------------
// 3. Turbulent dispersion (discrete random walk)
// --------------------------------------------------------------------------

/// Yoshizawa's dissipation constant of the sub-grid k equation, `eps = C_e k^(3/2) / Delta` [-].
pub const C_EPS: Real = 1.048;
/// `C_mu` of the eddy length scale `l_e = C_mu^(3/4) k^(3/2) / eps` [-].
pub const C_MU: Real = 0.09;

/// Dissipation rate [m^2/s^3] of sub-grid k (`C_e k^(3/2) / Delta`, filter width `delta`)
/// plus background k (`C_mu^(3/4) k^(3/2) / L`).
pub fn dissipation(k_sgs: Real, delta: Real, k_bg: Real, l_bg: Real) -> Real {
    let mut eps = 0.0;
    if k_sgs > 0.0 && delta > 0.0 {
        eps += C_EPS * k_sgs.powf(1.5) / delta;
    }
    if k_bg > 0.0 && l_bg > 0.0 {
        eps += C_MU.powf(0.75) * k_bg.powf(1.5) / l_bg;
    }
    eps
}

/// Eddy lifetime `tau_e = k / eps` [s] and size `l_e = C_mu^(3/4) k^(3/2) / eps` [m]
/// (the scales of OpenFOAM's StochasticDispersionRAS, thesis 3.1.8). None without turbulence.
pub fn eddy_scales(k: Real, eps: Real) -> Option<(Real, Real)> {
    (k > 0.0 && eps > 0.0).then(|| (k / eps, C_MU.powf(0.75) * k.powf(1.5) / eps))
}

/// Eddy crossing time [s] of a particle with response time `tau_p` [s] and
/// slip `slip` [m/s] through an eddy of size `l_e` [m] (Gosman & Ioannides
/// 1983): `-tau_p ln(1 - l_e / (tau_p |w|))`, infinite when
/// `l_e >= tau_p |w|` (the particle is trapped), `l_e / |w|` without drag.
pub fn crossing_time(l_e: Real, tau_p: Real, slip: Real) -> Real {
    if slip <= 0.0 {
        return Real::INFINITY;
    }
    if !tau_p.is_finite() {
        return l_e / slip;
    }
    let x = l_e / (tau_p * slip);
    if x >= 1.0 {
        Real::INFINITY
    } else {
        -tau_p * (1.0 - x).ln()
    }
}

/// Fluctuating velocity of eddy number `n` seen by particle `id` [m/s]:
/// each component `zeta sqrt(2k/3)` with `zeta` standard normal from the
/// counter-based stream (mean 0, variance `2k/3` per component).
pub fn eddy_velocity(seed: u64, id: u64, n: u64, k: Real) -> Vec3 {
    if k <= 0.0 {
        return Vec3::zeros();
    }
    let mut r = draw_stream(seed, TAG_EDDY, id, n);
    let s = (2.0 * k / 3.0).sqrt();
    Vec3::new(r.normal(), r.normal(), r.normal()) * s
}

// --------------------------------------------------------------------------
// 4. Vortex shedding
// --------------------------------------------------------------------------

/// Thesis table 3.1 (from Sakamoto & Haniu 1990, their figure 3.3): Re and
/// the Strouhal numbers of the lower and higher modes.
pub const STROUHAL_TABLE: [(Real, Real, Real); 6] = [
    (308.0, 0.16, 0.16),
    (2800.0, 0.24, 0.3),
    (7000.0, 0.18, 1.6),
    (9800.0, 0.18, 2.0),
    (14000.0, 0.19, 2.5),
    (25200.0, 0.19, 4.2),
];

/// Reynolds range of periodic shedding from a sphere (thesis 3.1.9).
pub const SHEDDING_RE_RANGE: (Real, Real) = (300.0, 3.7e5);

/// Strouhal number `St = f d / |w|` at slip Reynolds number `re` (thesis
/// eq. 3.10, table 3.1): linear in log Re between the table's points,
/// constant outside them; None outside [`SHEDDING_RE_RANGE`] (no periodic shedding).
pub fn strouhal(re: Real, mode: SheddingMode) -> Option<Real> {
    if !(re >= SHEDDING_RE_RANGE.0 && re <= SHEDDING_RE_RANGE.1) {
        return None;
    }
    let pick = |r: &(Real, Real, Real)| match mode {
        SheddingMode::Lower => r.1,
        SheddingMode::Higher => r.2,
    };
    let t = &STROUHAL_TABLE;
    if re <= t[0].0 {
        return Some(pick(&t[0]));
    }
    for k in 1..t.len() {
        if re <= t[k].0 {
            let s = (re.ln() - t[k - 1].0.ln()) / (t[k].0.ln() - t[k - 1].0.ln());
            return Some(pick(&t[k - 1]) + s * (pick(&t[k]) - pick(&t[k - 1])));
        }
    }
    Some(pick(&t[t.len() - 1]))
}

/// Shedding force [N] at phase `phase` [rad] along the unit direction `e`
/// (perpendicular to the slip): `1/2 C_vs rho_f (pi d^2/4) |w|^2 sin(phase) e`.
pub fn shedding_force(
    c_vs: Real,
    fluid: &FluidProps,
    d: Real,
    slip: Real,
    phase: Real,
    e: Vec3,
) -> Vec3 {
    0.5 * c_vs * fluid.density * (PI * d * d / 4.0) * slip * slip * phase.sin() * e
}

/// Initial shedding phase of particle `id`, uniform in [0, 2 pi).
pub fn shedding_initial_phase(seed: u64, id: u64) -> Real {
    2.0 * PI * draw_stream(seed, TAG_SHED_PHASE, id, 0).uniform()
}

/// Shedding direction of cycle `n` of particle `id`: a random unit vector
/// (projected perpendicular to the slip when used).
pub fn shedding_direction(seed: u64, id: u64, n: u64) -> Vec3 {
    random_unit(&mut draw_stream(seed, TAG_SHED_DIR, id, n))
}

// --------------------------------------------------------------------------
// 5. Rock shape
// --------------------------------------------------------------------------

/// Wu & Wang (2006) drag coefficient of natural sediment with Corey shape
/// factor `sf` at `Re = |w| d / nu`: `C_d = M / Re + N` with
/// `M = 53.5 exp(-0.65 S_f)`, `N = 5.65 exp(-2.5 S_f)` (reproduces thesis
/// table 3.2).
pub fn wu_wang_cd(sf: Real, re: Real) -> Real {
    let m = 53.5 * (-0.65 * sf).exp();
    let n = 5.65 * (-2.5 * sf).exp();
    m / re.max(1e-12) + n
}

/// Drag factor of a rock against a sphere under `law` [-]:
/// `C_d,WuWang(S_f, Re) / C_d,law(Re)`.
pub fn shape_drag_factor(sf: Real, re: Real, law: DragLaw) -> Real {
    let re = re.max(1e-9);
    wu_wang_cd(sf, re) / law.cd(re)
}

/// Corey shape factor of particle `id`: normal (`mean`, `std`) truncated to
/// [`COREY_RANGE`] by redrawing, from its own stream.
pub fn corey_factor(seed: u64, id: u64, mean: Real, std: Real) -> Real {
    let mut r = draw_stream(seed, TAG_COREY, id, 0);
    for _ in 0..1000 {
        let s = mean + std * r.normal();
        if (COREY_RANGE.0..=COREY_RANGE.1).contains(&s) {
            return s;
        }
    }
    mean.clamp(COREY_RANGE.0, COREY_RANGE.1)
}

/// Shape-lift coefficient and raw direction of orientation number `n` of particle `id`.
pub(super) fn orientation(seed: u64, id: u64, n: u64, lift_max: Real) -> (Real, Vec3) {
    let mut r = draw_stream(seed, TAG_ORIENT, id, n);
    let cl = lift_max * r.uniform();
    (cl, random_unit(&mut r))
}

/// Shape lift [N] at time `t` (thesis eq. 3.16, perpendicular to the slip
/// as a lift is): `1/2 C_L rho_f (pi d^2/4) |w|^2 e_perp`. The particle's
/// orientation changes every `orientation_time`, with an offset per particle;
/// `C_L` (uniform in `[0, lift_max]`) and the direction are drawn per
/// orientation and interpolated linearly between consecutive orientations
/// so the force is continuous in time.
pub fn shape_lift(
    shape: &Shape,
    seed: u64,
    id: u64,
    t: Real,
    fluid: &FluidProps,
    d: Real,
    w: Vec3,
) -> Vec3 {
    let ws = w.norm();
    if ws <= 0.0 || shape.lift_max <= 0.0 {
        return Vec3::zeros();
    }
    let offset = draw_stream(seed, TAG_ORIENT, id, u64::MAX).uniform();
    let s = (t / shape.orientation_time + offset).max(0.0);
    let n = s.floor();
    let f = s - n;
    let n = n as u64;
    let (c0, e0) = orientation(seed, id, n, shape.lift_max);
    let (c1, e1) = orientation(seed, id, n + 1, shape.lift_max);
    let cl = (1.0 - f) * c0 + f * c1;
    let e = (1.0 - f) * e0 + f * e1;
    match perpendicular(e, w / ws) {
        Some(e) => 0.5 * cl * fluid.density * (PI * d * d / 4.0) * ws * ws * e,
        None => Vec3::zeros(),
    }
}

// --------------------------------------------------------------------------
// 7. Wall-proximity drag
// --------------------------------------------------------------------------

/// Drag factor [-] of a sphere of diameter `d` whose centre is `l` from the
/// wall: `1 + (f_c - 1) ((d/2) / l)^m`, `f_c` at contact (`l = d/2`,
/// Chhabra, Kumar & Prasad 2000, thesis 3.2.5) decaying to 1 away from it.
pub fn wall_drag_factor(w: &WallDrag, d: Real, l: Real) -> Real {
    let r = 0.5 * d;
    let x = (r / l.max(r)).min(1.0);
    1.0 + (w.contact_factor - 1.0) * x.powf(w.decay_exponent)
}
