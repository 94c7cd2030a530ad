//! Fluid-particle force models (thesis chapter 3, eq. 3.1-3.15, 4.2, 4.4, 5.4).
//!
//! Every model is a separate switch in [`ForceModels`]. The formulation is
//! the "pressure on the fluid fraction" form (model A, see
//! `docs/formulation.md`): a particle feels
//!
//! ```text
//! m_p du_p/dt = m_p g                                 (gravity, applied by the DEM)
//!             - rho_f V_p g                           (buoyancy: hydrostatic part of -V_p grad p)
//!             - V_p grad p_dyn + V_p div(tau)         (pressure-gradient + viscous force, eq. 3.7)
//!             + beta (u_f - u_p)                      (drag, eq. 3.3-3.5, 3.13-3.15, 5.4)
//!             + C_AM rho_f V_p (Du_f/Dt - du_p/dt)    (added mass, eq. 3.6)
//!             + contact forces
//! ```
//!
//! with `u_f` the *undisturbed* fluid velocity sampled at the particle. The
//! fluid receives the reaction of drag and added mass (the interaction
//! force of eq. 4.2 without the pressure and viscous parts, which the fluid
//! momentum equation already carries through its alpha_c factor). A particle
//! of the fluid's density at rest in still water therefore feels exactly
//! `m_p g - rho_f V_p g = 0`.
//!
//! Drag with hindered settling follows Di Felice (1994) in its original
//! form (reference-data note b, convention V1): with the interstitial slip
//! `w = u_f - u_p` and the superficial Reynolds number
//! `Re_p = alpha |w| d / nu` (thesis eq. 3.15),
//! `F_d = M 3 pi mu d f(Re_p) alpha^(1 - beta(Re_p)) w` (eq. 3.13-3.14, 5.4),
//! where `f = C_d Re / 24` of the chosen drag law and `M` the Cd factor.
//! For a single particle (alpha = 1) this is eq. 3.3 with the Brown & Lawler
//! C_d of eq. 3.5.

use ifprs_core::{Real, Vec3};

use crate::CouplingError;

/// Standard drag law of an isolated sphere, as `f(Re) = C_d Re / 24`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DragLaw {
    /// Brown & Lawler (2003), thesis eq. 3.5: `C_d = 24/Re (1 + 0.150 Re^0.681) + 0.407 / (1 + 8710/Re)`, Re <= 2e5.
    BrownLawler,
    /// Schiller & Naumann (1933): `C_d = 24/Re (1 + 0.15 Re^0.687)` for Re < 1000, 0.44 above.
    SchillerNaumann,
    /// Stokes drag, `C_d = 24/Re` (for verification at Re << 1).
    Stokes,
}

impl DragLaw {
    /// Every variant, in the order scene references list them.
    pub const ALL: [DragLaw; 3] = [
        DragLaw::BrownLawler,
        DragLaw::SchillerNaumann,
        DragLaw::Stokes,
    ];

    /// Name used in scenes.
    pub fn name(self) -> &'static str {
        match self {
            DragLaw::BrownLawler => "brown_lawler",
            DragLaw::SchillerNaumann => "schiller_naumann",
            DragLaw::Stokes => "stokes",
        }
    }

    /// Parses [`DragLaw::name`].
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// Drag correction `f = C_d Re / 24` [-]; finite as Re -> 0 (f -> 1).
    #[inline]
    pub fn f(self, re: Real) -> Real {
        let re = re.max(0.0);
        match self {
            DragLaw::BrownLawler => {
                1.0 + 0.150 * re.powf(0.681) + 0.407 * re * re / (24.0 * (re + 8710.0))
            }
            DragLaw::SchillerNaumann => {
                if re < 1000.0 {
                    1.0 + 0.15 * re.powf(0.687)
                } else {
                    0.44 * re / 24.0
                }
            }
            DragLaw::Stokes => 1.0,
        }
    }

    /// Drag coefficient C_d(Re) [-] (infinite at Re = 0).
    pub fn cd(self, re: Real) -> Real {
        24.0 / re * self.f(re)
    }
}

/// Di Felice (1994) voidage exponent, thesis eq. 3.14:
/// `beta = 3.7 - 0.65 exp(-(1.5 - log10 Re_p)^2 / 2)` [-].
#[inline]
pub fn di_felice_beta(re_p: Real) -> Real {
    let l = re_p.max(1e-12).log10();
    3.7 - 0.65 * (-(1.5 - l) * (1.5 - l) / 2.0).exp()
}

/// Drag model of a material.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct DragModel {
    /// Single-sphere drag law.
    pub law: DragLaw,
    /// Multiplier M on C_d for shape and wall effects (thesis eq. 5.4, `C_factor`) [-].
    pub cd_factor: Real,
    /// Apply the Di Felice hindered-settling correction (eq. 3.13-3.15).
    pub hindered: bool,
}

impl Default for DragModel {
    fn default() -> Self {
        DragModel {
            law: DragLaw::BrownLawler,
            cd_factor: 1.0,
            hindered: true,
        }
    }
}

/// Allowed range of the Cd factor [-].
pub const CD_FACTOR_RANGE: (Real, Real) = (0.1, 20.0);

/// Fluid properties the forces need.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FluidProps {
    /// Density rho_f [kg/m^3].
    pub density: Real,
    /// Kinematic viscosity nu [m^2/s].
    pub kinematic_viscosity: Real,
}

impl FluidProps {
    /// Dynamic viscosity mu = rho nu [Pa s].
    #[inline]
    pub fn dynamic_viscosity(&self) -> Real {
        self.density * self.kinematic_viscosity
    }
}

impl DragModel {
    /// Checks the parameters against their allowed ranges.
    pub fn validate(&self) -> Result<(), CouplingError> {
        if !(self.cd_factor >= CD_FACTOR_RANGE.0 && self.cd_factor <= CD_FACTOR_RANGE.1) {
            return Err(CouplingError::OutOfRange {
                field: "forces.drag.cd_factor",
                value: self.cd_factor,
                min: CD_FACTOR_RANGE.0,
                max: CD_FACTOR_RANGE.1,
            });
        }
        Ok(())
    }

    /// Drag coefficient `beta` [kg/s] such that `F_d = beta (u_f - u_p)`,
    /// for slip speed `slip` = |u_f - u_p| [m/s], diameter `d` [m] and fluid
    /// fraction at the particle `alpha` [-] (clamped to [0.01, 1] as in the
    /// thesis's solver, appendix B).
    pub fn coefficient(&self, fluid: &FluidProps, d: Real, slip: Real, alpha: Real) -> Real {
        let mu = fluid.dynamic_viscosity();
        let (alpha, re_p) = if self.hindered {
            let a = alpha.clamp(0.01, 1.0);
            (a, a * slip * d / fluid.kinematic_viscosity)
        } else {
            (1.0, slip * d / fluid.kinematic_viscosity)
        };
        let voidage = if self.hindered {
            alpha.powf(1.0 - di_felice_beta(re_p))
        } else {
            1.0
        };
        self.cd_factor * 3.0 * std::f64::consts::PI * mu * d * self.law.f(re_p) * voidage
    }
}

/// How the force of the fluid's stresses on a particle is evaluated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StressForm {
    /// `-V_p grad p_dyn + V_p div(tau)` from the fluid's own pressure and
    /// viscous stress (consistent with the model-A momentum equation; gives
    /// the mixture buoyancy in suspensions).
    PressureAndViscous,
    /// `V_p rho_f Du_f/Dt` (thesis eq. 3.7, Maxey & Riley 1983), exact for a
    /// particle in an undisturbed single-phase flow.
    MaterialDerivative,
}

/// The switchable force models of a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct ForceModels {
    /// Buoyancy `-rho_f V_p g` (eq. 3.2).
    pub buoyancy: bool,
    /// Pressure-gradient and viscous force (eq. 3.7), in the chosen form.
    pub fluid_stress: Option<StressForm>,
    /// Drag (eq. 3.3-3.5, 3.13-3.15, 5.4).
    pub drag: Option<DragModel>,
    /// Added mass with coefficient C_AM (eq. 3.6; 0.5 for a sphere).
    pub added_mass: Option<Real>,
    /// Lateral and shape models (Magnus, rotational drag, Saffman, turbulent
    /// dispersion, vortex shedding, rock shape, wall drag; all off by default),
    /// evaluated by [`crate::lateral::evaluate`] on top of [`assemble`].
    pub lateral: crate::lateral::LateralModels,
}

impl Default for ForceModels {
    fn default() -> Self {
        ForceModels {
            buoyancy: true,
            fluid_stress: Some(StressForm::PressureAndViscous),
            drag: Some(DragModel::default()),
            added_mass: Some(ifprs_core::consts::ADDED_MASS_COEFFICIENT),
            lateral: crate::lateral::LateralModels::default(),
        }
    }
}

impl ForceModels {
    /// Checks every enabled model.
    pub fn validate(&self) -> Result<(), CouplingError> {
        if let Some(d) = &self.drag {
            d.validate()?;
        }
        if let Some(c) = self.added_mass {
            if !(0.0..=2.0).contains(&c) {
                return Err(CouplingError::OutOfRange {
                    field: "forces.added_mass.coefficient",
                    value: c,
                    min: 0.0,
                    max: 2.0,
                });
            }
        }
        self.lateral.validate()?;
        Ok(())
    }
}

/// The fluid state sampled at one particle.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SampledFluid {
    /// Undisturbed fluid velocity u_f [m/s].
    pub velocity: Vec3,
    /// Fluid fraction alpha_c at the particle [-].
    pub alpha: Real,
    /// Dynamic pressure gradient grad p_dyn (full gradient minus rho_f g) [Pa/m].
    pub grad_p_dyn: Vec3,
    /// Viscous stress divergence div(tau) [N/m^3].
    pub div_tau: Vec3,
    /// Fluid material acceleration Du_f/Dt [m/s^2].
    pub dudt: Vec3,
}

/// What the coupling hands to the DEM for one particle over one fluid step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ParticleCoupling {
    /// Explicit force (buoyancy, fluid stresses, explicit part of added mass) [N].
    pub force: Vec3,
    /// Added translational inertia C_AM rho_f V_p [kg].
    pub added_mass: Real,
    /// Implicit drag coefficient beta [kg/s].
    pub drag_coeff: Real,
    /// Velocity the drag relaxes towards (the undisturbed fluid velocity) [m/s].
    pub drag_velocity: Vec3,
    /// Explicit part of the added-mass force C_AM rho_f V_p Du_f/Dt [N] (its reaction goes to the fluid).
    pub added_mass_explicit: Vec3,
}

/// Assembles the fluid forces on one particle of diameter `d` [m] and
/// velocity `u_p` [m/s] in gravity `g` [m/s^2].
pub fn assemble(
    models: &ForceModels,
    fluid: &FluidProps,
    g: Vec3,
    d: Real,
    u_p: Vec3,
    s: &SampledFluid,
) -> ParticleCoupling {
    let v_p = ifprs_core::math::sphere_volume(d);
    let rho = fluid.density;
    let mut out = ParticleCoupling {
        drag_velocity: s.velocity,
        ..Default::default()
    };
    if models.buoyancy {
        out.force -= rho * v_p * g;
    }
    match models.fluid_stress {
        Some(StressForm::PressureAndViscous) => out.force += v_p * (s.div_tau - s.grad_p_dyn),
        Some(StressForm::MaterialDerivative) => out.force += v_p * rho * s.dudt,
        None => {}
    }
    if let Some(c_am) = models.added_mass {
        out.added_mass = c_am * rho * v_p;
        out.added_mass_explicit = out.added_mass * s.dudt;
        out.force += out.added_mass_explicit;
    }
    if let Some(drag) = &models.drag {
        let slip = (s.velocity - u_p).norm();
        out.drag_coeff = drag.coefficient(fluid, d, slip, s.alpha);
    }
    out
}

/// Terminal settling speed [m/s] of an isolated sphere under the given
/// drag law and Cd factor (the root of `M C_d(Re) Re^2 = 4/3 Ar`, solved by
/// bisection on the speed).
pub fn terminal_velocity(
    law: DragLaw,
    cd_factor: Real,
    fluid: &FluidProps,
    d: Real,
    rho_p: Real,
    g: Real,
) -> Real {
    let v_p = ifprs_core::math::sphere_volume(d);
    let weight = (rho_p - fluid.density) * v_p * g;
    let model = DragModel {
        law,
        cd_factor,
        hindered: false,
    };
    let (mut lo, mut hi) = (0.0, 100.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if model.coefficient(fluid, d, mid, 1.0) * mid > weight {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ifprs_core::math::vec3;

    const WATER: FluidProps = FluidProps {
        density: 998.2,
        kinematic_viscosity: 1.0035e-6,
    };

    fn reference(name: &str) -> Vec<Vec<Real>> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../python/ifprs/reference_data")
            .join(name);
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        text.lines()
            .filter(|l| !l.starts_with('#'))
            .skip(1)
            .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
            .collect()
    }

    #[test]
    fn brown_lawler_matches_the_reference_table() {
        // reference-data/brown_lawler_cd.csv (ANALYTIC, printed to 6 significant digits)
        let rows = reference("brown_lawler_cd.csv");
        assert!(rows.len() >= 5);
        for r in rows {
            let (re, cd, f) = (r[0], r[1], r[2]);
            assert!(
                (DragLaw::BrownLawler.cd(re) - cd).abs() / cd < 1e-5,
                "Re {re}"
            );
            assert!((DragLaw::BrownLawler.f(re) - f).abs() / f < 1e-5, "Re {re}");
        }
    }

    #[test]
    fn terminal_velocity_of_ten_mm_rock_matches_reference_data() {
        // refdata a: d = 10 mm, M = 1, 2, 3 -> 0.73577, 0.52557, 0.43029 m/s
        for (m, ut) in [(1.0, 0.73577), (2.0, 0.52557), (3.0, 0.43029)] {
            let v = terminal_velocity(DragLaw::BrownLawler, m, &WATER, 0.01, 2650.0, 9.81);
            assert!(((v - ut) / ut).abs() < 2e-4, "M={m}: {v} vs {ut}");
        }
    }

    #[test]
    fn di_felice_exponent_has_its_documented_extremes() {
        assert!((di_felice_beta(10f64.powf(1.5)) - 3.05).abs() < 1e-12);
        assert!((di_felice_beta(1e-6) - 3.7).abs() < 1e-3);
        assert!((di_felice_beta(1e6) - 3.7).abs() < 1e-3);
    }

    #[test]
    fn neutrally_buoyant_particle_at_rest_in_still_water_feels_no_net_force() {
        let g = vec3(0.0, 0.0, -9.81);
        let d = 0.014;
        let s = SampledFluid {
            alpha: 0.97,
            ..Default::default()
        };
        let c = assemble(&ForceModels::default(), &WATER, g, d, Vec3::zeros(), &s);
        let weight = WATER.density * ifprs_core::math::sphere_volume(d) * g;
        let net = weight + c.force + c.drag_coeff * (c.drag_velocity - Vec3::zeros());
        assert_eq!(net, Vec3::zeros());
    }

    #[test]
    fn hindered_drag_reduces_to_the_single_particle_drag_at_alpha_one() {
        let m = DragModel::default();
        let free = DragModel {
            hindered: false,
            ..m
        };
        for slip in [1e-4, 0.01, 0.5, 2.0] {
            let a = m.coefficient(&WATER, 0.01, slip, 1.0);
            let b = free.coefficient(&WATER, 0.01, slip, 1.0);
            assert!((a - b).abs() <= 1e-14 * b);
        }
    }

    #[test]
    fn out_of_range_cd_factor_is_rejected_with_its_range() {
        let m = DragModel {
            cd_factor: 0.0,
            ..Default::default()
        };
        let e = m.validate().unwrap_err().to_string();
        assert!(e.contains("cd_factor") && e.contains("0.1"), "{e}");
    }
}
