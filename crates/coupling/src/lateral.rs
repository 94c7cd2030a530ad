//! Lateral and shape force models the thesis's solver lacked (thesis
//! sections 3.1.5-3.1.9, 3.2.5, 3.4, 7.1.2; issue 8). All are off by
//! default ([`LateralModels::default`]), so a scene without them runs
//! exactly as before. Each is a pure function of the sampled fluid and the
//! particle, documented with its equation and source here and in
//! `docs/formulation.md` ("Lateral and shape models"):
//!
//! * [`magnus_force`] with [`magnus_lift_coefficient`] (Rubinow & Keller
//!   1961; Lukerchenko et al. 2012 as quoted in thesis section 3.1.6;
//!   Oesterle & Bui Dinh 1998) and the rotational drag torque
//!   [`rotational_drag_torque`] (Rubinow & Keller 1961 at low Re, Dennis,
//!   Singh & Ingham 1980 above), using the particle's rotation relative to
//!   half the local fluid vorticity;
//! * [`saffman_force`] (Saffman 1965 with the Mei 1992 correction);
//! * turbulent dispersion by a discrete random walk (Gosman & Ioannides
//!   1983, thesis 3.1.8): [`eddy_scales`], [`crossing_time`],
//!   [`eddy_velocity`];
//! * vortex shedding: [`strouhal`] (thesis table 3.1, Sakamoto & Haniu
//!   1990) and [`shedding_force`];
//! * rock shape: [`wu_wang_cd`] (Wu & Wang 2006, thesis table 3.2), a Corey
//!   shape factor per particle ([`corey_factor`]) and a random shape lift
//!   ([`shape_lift`], thesis 3.4.2 and 7.1.2);
//! * wall-proximity drag [`wall_drag_factor`] (Chhabra, Kumar & Prasad 2000,
//!   thesis 3.2.5).
//!
//! Random draws are counter-based: every draw is a fresh
//! [`ifprs_core::rng::Rng`] stream keyed by (scene seed, model tag,
//! particle id, counter) ([`draw_stream`]), so results do not depend on the
//! thread count or the particle order. The only persistent state is
//! [`LateralState`] (eddy counter and end time, shedding phase per
//! particle id), which implements [`ifprs_core::bytes::Checkpoint`].

use ifprs_core::bytes::{ByteReader, ByteWriter, BytesError, Checkpoint};
use ifprs_core::rng::{splitmix64, Rng};
use ifprs_core::{Real, Vec3};

use crate::forces::{DragLaw, FluidProps};
use crate::CouplingError;

use std::f64::consts::PI;

// --------------------------------------------------------------------------
// Parameters
// --------------------------------------------------------------------------

/// Magnus lift coefficient model, `C_L(Gamma, Re)` with the dimensionless
/// spin `Gamma = |Omega_rel| d / (2 |w|)` (thesis eq. 3.9).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MagnusCoefficient {
    /// Lukerchenko et al. (2012) as quoted in thesis section 3.1.6, in the
    /// thesis's volume form `F = C_M rho_f V_p (w x Omega)` (eq. 3.8):
    /// `C_M` from 0.048 at Gamma = 0 to 0.023 at Gamma = 3.5, 0.014 at 5
    /// (linear in between: our reading of "varies from 0.023 to 0.048"),
    /// `C_M = 0.07 / Gamma` from Gamma = 5 on (quoted for 5-12, continued
    /// above). As a lift coefficient `C_L = (8/3) Gamma C_M`.
    Lukerchenko,
    /// Rubinow & Keller (1961), `Re << 1`: `F = (pi/8) d^3 rho_f (w x Omega)`, i.e. `C_L = 2 Gamma`.
    RubinowKeller,
    /// Oesterle & Bui Dinh (1998): `C_L = 0.45 + (2 Gamma - 0.45) exp(-0.075 Gamma^0.4 Re^0.7)`
    /// (fitted for Re < 140; tends to 0.45 at high Re).
    OesterleBuiDinh,
}

impl MagnusCoefficient {
    /// Every variant, in the order scene references list them.
    pub const ALL: [MagnusCoefficient; 3] = [
        MagnusCoefficient::Lukerchenko,
        MagnusCoefficient::RubinowKeller,
        MagnusCoefficient::OesterleBuiDinh,
    ];

    /// Name used in scenes.
    pub fn name(self) -> &'static str {
        match self {
            MagnusCoefficient::Lukerchenko => "lukerchenko",
            MagnusCoefficient::RubinowKeller => "rubinow_keller",
            MagnusCoefficient::OesterleBuiDinh => "oesterle_bui_dinh",
        }
    }

    /// Parses [`MagnusCoefficient::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// Turbulent dispersion (discrete random walk) parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Dispersion {
    /// Background turbulent kinetic energy added to the sub-grid k [m^2/s^2]
    /// (a resolved-fluctuation or inflow estimate; 0 = sub-grid only).
    pub background_k: Real,
    /// Integral length scale of the background turbulence [m] (its
    /// dissipation is `C_mu^(3/4) k^(3/2) / L`).
    pub background_length: Real,
}

impl Default for Dispersion {
    fn default() -> Self {
        Dispersion {
            background_k: 0.0,
            background_length: 0.06,
        }
    }
}

/// Which Strouhal-Reynolds branch of thesis table 3.1 drives the shedding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SheddingMode {
    /// Lower mode (large vortices, St ~ 0.16-0.24).
    Lower,
    /// Higher mode (small vortices, St up to 4.2 at Re 2.5e4).
    Higher,
}

/// Vortex-shedding lateral force parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Shedding {
    /// Strouhal branch.
    pub mode: SheddingMode,
    /// Amplitude of the lateral force coefficient `C_vs` [-].
    pub lift_coefficient: Real,
}

impl Default for Shedding {
    fn default() -> Self {
        Shedding {
            mode: SheddingMode::Lower,
            lift_coefficient: 0.1,
        }
    }
}

/// Rock-shape parameters (drag factor and shape lift).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Shape {
    /// Mean of the Corey shape factor `S_f = c / sqrt(a b)` [-].
    pub corey_mean: Real,
    /// Standard deviation of `S_f` (normal, truncated to [`COREY_RANGE`]) [-].
    pub corey_std: Real,
    /// Largest shape-lift coefficient; `C_L` is uniform in `[0, lift_max]` [-].
    pub lift_max: Real,
    /// Orientation time scale: a new orientation (lift coefficient and direction) every `orientation_time` [s].
    pub orientation_time: Real,
}

impl Default for Shape {
    fn default() -> Self {
        Shape {
            corey_mean: 0.7,
            corey_std: 0.1,
            lift_max: 0.3,
            orientation_time: 0.1,
        }
    }
}

/// Truncation of the Corey shape factor draws [-].
pub const COREY_RANGE: (Real, Real) = (0.2, 1.0);

/// A straight pipe for the wall-distance drag factor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PipeAxis {
    /// Centre of one end [m].
    pub start: Vec3,
    /// Centre of the other end [m].
    pub end: Vec3,
    /// Inner radius [m].
    pub radius: Real,
}

impl PipeAxis {
    /// Distance from `p` to the pipe axis (infinite line) [m].
    pub fn axis_distance(&self, p: Vec3) -> Real {
        let a = self.end - self.start;
        let l2 = a.norm_squared();
        let r = p - self.start;
        let t = r.dot(&a) / l2;
        (r - t * a).norm()
    }
}

/// Wall-proximity drag parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct WallDrag {
    /// Drag factor of a sphere touching the wall [-] (Chhabra et al. 2000: about 3 at 250 <= Re <= 3000).
    pub contact_factor: Real,
    /// Exponent m of the decay `((d/2) / l)^m` with the distance l of the centre to the wall [-].
    pub decay_exponent: Real,
    /// The pipe (from the scene's first pipe wall).
    pub pipe: Option<PipeAxis>,
}

impl Default for WallDrag {
    fn default() -> Self {
        WallDrag {
            contact_factor: 3.0,
            decay_exponent: 3.0,
            pipe: None,
        }
    }
}

/// The lateral and shape models of a scene (all off by default).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
#[non_exhaustive]
pub struct LateralModels {
    /// Seed of every stochastic draw (the scene seed).
    pub seed: u64,
    /// Magnus lift with this coefficient model.
    pub magnus: Option<MagnusCoefficient>,
    /// Rotational drag torque on spinning particles.
    pub rotational_drag: bool,
    /// Saffman lift; `Some(true)` with the Mei (1992) correction.
    pub saffman: Option<bool>,
    /// Turbulent dispersion.
    pub dispersion: Option<Dispersion>,
    /// Vortex-shedding lateral force.
    pub shedding: Option<Shedding>,
    /// Rock shape: drag factor and shape lift.
    pub shape: Option<Shape>,
    /// Wall-proximity drag factor.
    pub wall_drag: Option<WallDrag>,
}

fn check(field: &'static str, v: Real, min: Real, max: Real) -> Result<(), CouplingError> {
    if v >= min && v <= max {
        Ok(())
    } else {
        Err(CouplingError::OutOfRange {
            field,
            value: v,
            min,
            max,
        })
    }
}

impl LateralModels {
    /// True when any model is on.
    pub fn any(&self) -> bool {
        self.magnus.is_some()
            || self.rotational_drag
            || self.saffman.is_some()
            || self.dispersion.is_some()
            || self.shedding.is_some()
            || self.shape.is_some()
            || self.wall_drag.is_some()
    }

    /// True when a model needs the fluid vorticity at the particles.
    pub fn needs_vorticity(&self) -> bool {
        self.magnus.is_some() || self.rotational_drag || self.saffman.is_some()
    }

    /// True when a model needs the sub-grid kinetic energy at the particles.
    pub fn needs_k(&self) -> bool {
        self.dispersion.is_some()
    }

    /// Checks every enabled model against its allowed ranges (the scene keys in the messages).
    pub fn validate(&self) -> Result<(), CouplingError> {
        if let Some(d) = &self.dispersion {
            check(
                "forces.dispersion_background_k_m2_s2",
                d.background_k,
                0.0,
                10.0,
            )?;
            check(
                "forces.dispersion_background_length_m",
                d.background_length,
                1e-6,
                10.0,
            )?;
        }
        if let Some(s) = &self.shedding {
            check(
                "forces.shedding_lift_coefficient",
                s.lift_coefficient,
                0.0,
                2.0,
            )?;
        }
        if let Some(s) = &self.shape {
            check("forces.shape_corey_mean", s.corey_mean, COREY_RANGE.0, 1.0)?;
            check("forces.shape_corey_std", s.corey_std, 0.0, 0.5)?;
            check("forces.shape_lift_max", s.lift_max, 0.0, 2.0)?;
            check(
                "forces.shape_orientation_time_s",
                s.orientation_time,
                1e-6,
                100.0,
            )?;
        }
        if let Some(w) = &self.wall_drag {
            check(
                "forces.wall_drag_contact_factor",
                w.contact_factor,
                1.0,
                20.0,
            )?;
            check(
                "forces.wall_drag_decay_exponent",
                w.decay_exponent,
                0.5,
                10.0,
            )?;
            match &w.pipe {
                None => {
                    return Err(CouplingError::Grid(
                        "forces.wall_drag needs a pipe wall (dem.walls[] with shape = \"pipe\")"
                            .into(),
                    ))
                }
                Some(p) => {
                    if !(p.radius > 0.0) || (p.end - p.start).norm() == 0.0 {
                        return Err(CouplingError::Grid(
                            "forces.wall_drag: the pipe wall has zero radius or length".into(),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

// --------------------------------------------------------------------------
// Counter-based random draws
// --------------------------------------------------------------------------

/// Model tags of the random streams.
const TAG_EDDY: u64 = 0x00ed_d1e5;
const TAG_SHED_PHASE: u64 = 0x005e_ed01;
const TAG_SHED_DIR: u64 = 0x005e_ed02;
const TAG_COREY: u64 = 0x00c0_7e11;
const TAG_ORIENT: u64 = 0x0001_2e47;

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
fn perpendicular(e: Vec3, w_hat: Vec3) -> Option<Vec3> {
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
fn orientation(seed: u64, id: u64, n: u64, lift_max: Real) -> (Real, Vec3) {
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

/// Persistent state of the lateral models, one [`ParticleState`] per
/// particle, kept in the DEM's particle order and re-aligned by id.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LateralState {
    ids: Vec<u64>,
    states: Vec<ParticleState>,
}

impl LateralState {
    /// Re-aligns with the particle ids `ids` (kept by id; new ids start fresh).
    pub fn align(&mut self, ids: &[u64]) {
        if ids == self.ids.as_slice() {
            return;
        }
        let old: std::collections::HashMap<u64, ParticleState> = self
            .ids
            .iter()
            .copied()
            .zip(self.states.iter().copied())
            .collect();
        self.states = ids
            .iter()
            .map(|id| old.get(id).copied().unwrap_or_default())
            .collect();
        self.ids = ids.to_vec();
    }

    /// The state of particle index `i` (after [`LateralState::align`]).
    pub fn get_mut(&mut self, i: usize) -> &mut ParticleState {
        &mut self.states[i]
    }

    /// Particle ids the state is aligned with.
    pub fn ids(&self) -> &[u64] {
        &self.ids
    }

    /// Per-particle states, in the order of [`LateralState::ids`].
    pub fn states(&self) -> &[ParticleState] {
        &self.states
    }
}

impl Checkpoint for LateralState {
    type Error = BytesError;

    /// Layout: tag `LATS`, the ids (`u64s`), then per particle `started`
    /// (bool), `eddy` (u64), `eddy_end` (f64), `phase` (f64).
    fn save(&self, w: &mut ByteWriter) {
        w.tag(b"LATS");
        w.u64s(&self.ids);
        for s in &self.states {
            w.bool(s.started);
            w.u64(s.eddy);
            w.f64(s.eddy_end);
            w.f64(s.phase);
        }
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), BytesError> {
        r.expect_tag(b"LATS", "lateral model state")?;
        let ids = r.u64s("lateral state ids")?;
        let mut states = Vec::with_capacity(ids.len());
        for _ in 0..ids.len() {
            states.push(ParticleState {
                started: r.bool("lateral state started")?,
                eddy: r.u64("lateral state eddy")?,
                eddy_end: r.f64("lateral state eddy end")?,
                phase: r.f64("lateral state phase")?,
            });
        }
        self.ids = ids;
        self.states = states;
        Ok(())
    }
}

// --------------------------------------------------------------------------
// Vorticity of the cell velocity
// --------------------------------------------------------------------------

/// Curl of the cell-centred velocity `(u, v, w)` into `out` [1/s], by
/// central differences between fluid neighbours (one-sided next to solid
/// cells and non-periodic domain ends; zero in solid cells and, in 2D, for
/// derivatives along y). Parallel over z-slabs, each cell independent.
pub fn curl(geom: &crate::geometry::CellGeometry, vel: [&[Real]; 3], out: [&mut [Real]; 3]) {
    use rayon::prelude::*;
    let [nx, ny, _] = geom.n;
    let slab = nx * ny;
    let stride = [1usize, nx, slab];
    let fluid: Vec<bool> = geom
        .fluid_fraction
        .iter()
        .map(|&k| k > crate::geometry::MIN_FLUID_FRACTION)
        .collect();
    // per axis and index: (lower neighbour, its coordinate), (upper neighbour, its coordinate)
    type Nb = Option<(usize, Real)>;
    let nbs: Vec<Vec<(Nb, Nb)>> = (0..3)
        .map(|a| {
            let n = geom.n[a];
            let x = &geom.centres[a];
            let per = geom.periodic[a] && n > 1;
            (0..n)
                .map(|i| {
                    if a == 1 && geom.two_d {
                        return (None, None);
                    }
                    let lo = if i > 0 {
                        Some((i - 1, x[i - 1]))
                    } else if per {
                        Some((n - 1, x[n - 1] - geom.length(a)))
                    } else {
                        None
                    };
                    let hi = if i + 1 < n {
                        Some((i + 1, x[i + 1]))
                    } else if per {
                        Some((0, x[0] + geom.length(a)))
                    } else {
                        None
                    };
                    (lo, hi)
                })
                .collect()
        })
        .collect();
    let [u, v, w] = vel;
    let [o0, o1, o2] = out;
    o0.par_chunks_mut(slab)
        .zip(o1.par_chunks_mut(slab))
        .zip(o2.par_chunks_mut(slab))
        .enumerate()
        .for_each(|(k, ((a0, a1), a2))| {
            for j in 0..ny {
                for i in 0..nx {
                    let l = i + nx * j;
                    let c = l + slab * k;
                    if !fluid[c] {
                        a0[l] = 0.0;
                        a1[l] = 0.0;
                        a2[l] = 0.0;
                        continue;
                    }
                    let idx = [i, j, k];
                    // d(field)/dx_a for the three fields at once
                    let deriv = |a: usize| -> [Real; 3] {
                        let ia = idx[a];
                        let (lo, hi) = nbs[a][ia];
                        let x0 = geom.centres[a][ia];
                        let at = |q: usize| c - ia * stride[a] + q * stride[a];
                        let lo = lo.map(|(q, x)| (at(q), x)).filter(|&(cc, _)| fluid[cc]);
                        let hi = hi.map(|(q, x)| (at(q), x)).filter(|&(cc, _)| fluid[cc]);
                        let (cl, xl, cu, xu) = match (lo, hi) {
                            (Some((cl, xl)), Some((cu, xu))) => (cl, xl, cu, xu),
                            (None, Some((cu, xu))) => (c, x0, cu, xu),
                            (Some((cl, xl)), None) => (cl, xl, c, x0),
                            (None, None) => return [0.0; 3],
                        };
                        let inv = 1.0 / (xu - xl);
                        [
                            (u[cu] - u[cl]) * inv,
                            (v[cu] - v[cl]) * inv,
                            (w[cu] - w[cl]) * inv,
                        ]
                    };
                    let dx = deriv(0);
                    let dy = deriv(1);
                    let dz = deriv(2);
                    a0[l] = dy[2] - dz[1];
                    a1[l] = dz[0] - dx[2];
                    a2[l] = dx[1] - dy[0];
                }
            }
        });
}

#[cfg(test)]
mod tests;
