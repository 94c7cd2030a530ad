//! Materials ([`Material`]) and the pair properties of a contact
//! ([`PairProperties`], mixing rules).
//!
//! Particles and walls both refer to entries of one material table by index.
//! A contact between material `a` and material `b` uses:
//!
//! * effective Young's modulus (Hertz 1882, Johnson 1985 eq. 4.22):
//!   `1/E* = (1 - nu_a^2)/E_a + (1 - nu_b^2)/E_b`;
//! * effective shear modulus (Mindlin 1949, as in LIGGGHTS/EDEM):
//!   `1/G* = 2 (2 - nu_a)(1 + nu_a)/E_a + 2 (2 - nu_b)(1 + nu_b)/E_b`;
//! * restitution `e = min(e_a, e_b)` (the more dissipative partner governs);
//! * sliding and rolling friction: arithmetic means `(mu_a + mu_b)/2`;
//! * linear normal stiffness (only for [`crate::ContactModel::LinearSpringDashpot`]):
//!   the harmonic mean `2 k_a k_b/(k_a + k_b)` when both materials give
//!   `normal_stiffness_n_per_m` (springs of equal stiffness in a like-like
//!   contact keep their value), the one given when only one does, and otherwise
//!   derived per contact from `E*` ([`linear_stiffness_from_modulus`]).
//!
//! Geometry and mass of a pair: reduced radius `R* = R_i R_j/(R_i + R_j)` (wall:
//! `R_i`), reduced mass `m* = m_i m_j/(m_i + m_j)` (wall: `m_i`), both with the
//! translational inertia `m + added_mass` where the dynamics is concerned.

use crate::contact::{hertz_damping_coefficient, linear_damping_ratio};
use crate::error::{ensure, DemError};
use ifprs_core::Real;

/// Material parameters of particles and walls (SI units).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct Material {
    /// Young's modulus E [Pa], > 0. DEM practice softens rock (real: ~5e10 Pa).
    pub youngs_modulus_pa: Real,
    /// Poisson ratio nu, in (-1, 0.5).
    pub poisson_ratio: Real,
    /// Dry normal coefficient of restitution e, in (0, 1].
    pub restitution: Real,
    /// Coulomb sliding friction coefficient mu_f, >= 0.
    pub sliding_friction: Real,
    /// Rolling friction coefficient mu_r (dimensionless, rolling torque limit
    /// `mu_r R* F_n`), >= 0.
    pub rolling_friction: Real,
    /// Linear-model normal stiffness [N/m], > 0 when given. When `None` the
    /// linear model derives the stiffness from E ([`linear_stiffness_from_modulus`]).
    /// Ignored by the Hertz model.
    pub normal_stiffness_n_per_m: Option<Real>,
    /// Typical density of bodies of this material [kg/m^3]; informative only
    /// (scene builders use it as a default), never used by the contact law.
    pub density_hint: Option<Real>,
}

impl Default for Material {
    /// Softened rock as in the peer benchmark: E = 6e7 Pa, nu = 0.25, e = 0.5,
    /// mu_f = 0.5, mu_r = 0, density hint 2650 kg/m^3.
    fn default() -> Self {
        Material {
            youngs_modulus_pa: 6.0e7,
            poisson_ratio: 0.25,
            restitution: 0.5,
            sliding_friction: 0.5,
            rolling_friction: 0.0,
            normal_stiffness_n_per_m: None,
            density_hint: Some(ifprs_core::consts::ROCK_DENSITY),
        }
    }
}

impl Material {
    /// A material from its five main parameters (no direct stiffness, no density hint).
    pub fn new(
        youngs_modulus_pa: Real,
        poisson_ratio: Real,
        restitution: Real,
        sliding_friction: Real,
        rolling_friction: Real,
    ) -> Self {
        Material {
            youngs_modulus_pa,
            poisson_ratio,
            restitution,
            sliding_friction,
            rolling_friction,
            normal_stiffness_n_per_m: None,
            density_hint: None,
        }
    }

    /// Same material with a direct linear normal stiffness `k` [N/m].
    pub fn with_normal_stiffness(mut self, k: Real) -> Self {
        self.normal_stiffness_n_per_m = Some(k);
        self
    }

    /// Checks every field; `index` names the material in the error.
    pub fn validate(&self, index: usize) -> Result<(), DemError> {
        let bad =
            |field: &'static str, value: Real, allowed: &'static str| DemError::InvalidMaterial {
                index,
                field,
                value,
                allowed,
            };
        let e = self.youngs_modulus_pa;
        ensure!(
            e.is_finite() && e > 0.0,
            bad("youngs_modulus_pa", e, "finite and > 0 Pa")
        );
        let nu = self.poisson_ratio;
        ensure!(
            nu.is_finite() && nu > -1.0 && nu < 0.5,
            bad("poisson_ratio", nu, "-1 < nu < 0.5")
        );
        let r = self.restitution;
        ensure!(
            r.is_finite() && r > 0.0 && r <= 1.0,
            bad("restitution", r, "0 < e <= 1")
        );
        let mf = self.sliding_friction;
        ensure!(
            mf.is_finite() && mf >= 0.0,
            bad("sliding_friction", mf, "finite and >= 0")
        );
        let mr = self.rolling_friction;
        ensure!(
            mr.is_finite() && mr >= 0.0,
            bad("rolling_friction", mr, "finite and >= 0")
        );
        if let Some(k) = self.normal_stiffness_n_per_m {
            ensure!(
                k.is_finite() && k > 0.0,
                bad("normal_stiffness_n_per_m", k, "finite and > 0 N/m")
            );
        }
        if let Some(rho) = self.density_hint {
            ensure!(
                rho.is_finite() && rho > 0.0,
                bad("density_hint", rho, "finite and > 0 kg/m^3")
            );
        }
        Ok(())
    }

    /// Shear modulus `G = E / (2 (1 + nu))` [Pa].
    pub fn shear_modulus_pa(&self) -> Real {
        self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
    }
}

/// Contact properties of a material pair (see the module docs for the mixing rules).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairProperties {
    /// Effective Young's modulus E* [Pa].
    pub e_star: Real,
    /// Effective shear modulus G* [Pa].
    pub g_star: Real,
    /// Dry restitution coefficient.
    pub restitution: Real,
    /// Sliding friction coefficient.
    pub sliding_friction: Real,
    /// Rolling friction coefficient.
    pub rolling_friction: Real,
    /// Direct linear stiffness [N/m], if the materials give one.
    pub normal_stiffness: Option<Real>,
    /// Linear model: damping ratio zeta of the dry restitution (exact relation, see
    /// [`linear_damping_ratio`]).
    pub linear_damping_ratio: Real,
    /// Hertz model: dimensionless Tsuji-type damping coefficient of the dry
    /// restitution (see [`hertz_damping_coefficient`]).
    pub hertz_damping: Real,
    /// `sqrt(2 E*)` [Pa^0.5] (kernel shortcut).
    pub sqrt_2e_star: Real,
    /// `sqrt(8 G*)` [Pa^0.5] (kernel shortcut).
    pub sqrt_8g_star: Real,
}

/// Mixes materials `a` and `b` into pair properties.
pub fn pair_properties(a: &Material, b: &Material) -> PairProperties {
    let inv_e = (1.0 - a.poisson_ratio * a.poisson_ratio) / a.youngs_modulus_pa
        + (1.0 - b.poisson_ratio * b.poisson_ratio) / b.youngs_modulus_pa;
    let inv_g = 2.0 * (2.0 - a.poisson_ratio) * (1.0 + a.poisson_ratio) / a.youngs_modulus_pa
        + 2.0 * (2.0 - b.poisson_ratio) * (1.0 + b.poisson_ratio) / b.youngs_modulus_pa;
    let restitution = a.restitution.min(b.restitution);
    let normal_stiffness = match (a.normal_stiffness_n_per_m, b.normal_stiffness_n_per_m) {
        (Some(ka), Some(kb)) => Some(2.0 * ka * kb / (ka + kb)),
        (Some(k), None) | (None, Some(k)) => Some(k),
        (None, None) => None,
    };
    PairProperties {
        e_star: 1.0 / inv_e,
        g_star: 1.0 / inv_g,
        sqrt_2e_star: (2.0 / inv_e).sqrt(),
        sqrt_8g_star: (8.0 / inv_g).sqrt(),
        restitution,
        sliding_friction: 0.5 * (a.sliding_friction + b.sliding_friction),
        rolling_friction: 0.5 * (a.rolling_friction + b.rolling_friction),
        normal_stiffness,
        linear_damping_ratio: linear_damping_ratio(restitution),
        hertz_damping: hertz_damping_coefficient(restitution),
    }
}

/// Linear spring stiffness equivalent to Hertz at impact speed `v_ref` [m/s]:
/// the stiffness for which a linear spring and a Hertz contact of the same
/// `E*` [Pa], `R*` [m] and `m*` [kg] reach the same maximum overlap
/// `delta_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5)` (Johnson 1985, sec. 11.4),
/// i.e. `k = m* v^2 / delta_max^2 = 16/15 sqrt(R*) E* (15 m* v^2/(16 sqrt(R*) E*))^(1/5)`
/// (the `characteristicVelocity` rule of LIGGGHTS' Hooke model).
pub fn linear_stiffness_from_modulus(
    e_star: Real,
    r_star: Real,
    m_star: Real,
    v_ref: Real,
) -> Real {
    let sr = r_star.sqrt();
    16.0 / 15.0 * sr * e_star * (15.0 * m_star * v_ref * v_ref / (16.0 * sr * e_star)).powf(0.2)
}

/// Contact properties of one material pair set directly instead of mixed
/// (a rock-on-steel friction measured for that pair, a raised wall friction):
/// each field that is `Some` replaces the mixed value for the pair, both ways
/// round; the damping follows a set restitution. The moduli stay mixed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PairOverride {
    /// The two material indices (equal for a like-like pair).
    pub materials: [u32; 2],
    /// Sliding friction coefficient, >= 0.
    pub sliding_friction: Option<Real>,
    /// Rolling friction coefficient, >= 0.
    pub rolling_friction: Option<Real>,
    /// Dry restitution, in [`crate::MIN_RESTITUTION`], 1].
    pub restitution: Option<Real>,
}

/// The pair table of a material list: entry `a * n + b`, with `overrides`
/// applied in order (a later one wins for a field both set). An override
/// naming a material beyond the list is an error.
pub(crate) fn pair_table(
    materials: &[Material],
    overrides: &[PairOverride],
) -> Result<Vec<PairProperties>, DemError> {
    let n = materials.len();
    let mut t = Vec::with_capacity(n * n);
    for a in materials {
        for b in materials {
            t.push(pair_properties(a, b));
        }
    }
    for (k, o) in overrides.iter().enumerate() {
        for &m in &o.materials {
            ensure!(
                (m as usize) < n,
                DemError::InvalidMaterial {
                    index: k,
                    field: "pair_overrides.materials",
                    value: m as Real,
                    allowed: "an index into the material table",
                }
            );
        }
        let [a, b] = o.materials.map(|m| m as usize);
        for idx in [a * n + b, b * n + a] {
            let p = &mut t[idx];
            if let Some(f) = o.sliding_friction {
                p.sliding_friction = f;
            }
            if let Some(f) = o.rolling_friction {
                p.rolling_friction = f;
            }
            if let Some(e) = o.restitution {
                p.restitution = e;
                p.linear_damping_ratio = linear_damping_ratio(e);
                p.hertz_damping = hertz_damping_coefficient(e);
            }
        }
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn like_materials_give_textbook_effective_moduli() {
        let m = Material::new(6e7, 0.25, 0.5, 0.5, 0.1);
        let p = pair_properties(&m, &m);
        assert!((p.e_star - 6e7 / (2.0 * (1.0 - 0.0625))).abs() < 1e-6);
        let g = m.shear_modulus_pa();
        // G* = G / (2 (2 - nu)) for like materials.
        assert!((p.g_star - g / (2.0 * (2.0 - 0.25))).abs() < 1e-6);
        assert_eq!(p.restitution, 0.5);
        assert_eq!(p.rolling_friction, 0.1);
    }

    #[test]
    fn mixing_takes_min_restitution_mean_friction_and_harmonic_stiffness() {
        let a = Material::new(1e8, 0.3, 0.9, 0.2, 0.0).with_normal_stiffness(1e5);
        let b = Material::new(2e8, 0.2, 0.4, 0.6, 0.2).with_normal_stiffness(3e5);
        let p = pair_properties(&a, &b);
        assert_eq!(p.restitution, 0.4);
        assert!((p.sliding_friction - 0.4).abs() < 1e-15);
        assert!((p.rolling_friction - 0.1).abs() < 1e-15);
        assert!((p.normal_stiffness.unwrap() - 1.5e5).abs() < 1e-9);
        assert_eq!(
            pair_properties(&a, &b).e_star,
            pair_properties(&b, &a).e_star
        );
    }

    #[test]
    fn validation_rejects_each_out_of_range_field() {
        let ok = Material::default();
        ok.validate(0).unwrap();
        let cases: Vec<(Material, &str)> = vec![
            (
                Material {
                    youngs_modulus_pa: 0.0,
                    ..ok.clone()
                },
                "youngs_modulus_pa",
            ),
            (
                Material {
                    poisson_ratio: 0.5,
                    ..ok.clone()
                },
                "poisson_ratio",
            ),
            (
                Material {
                    poisson_ratio: -1.0,
                    ..ok.clone()
                },
                "poisson_ratio",
            ),
            (
                Material {
                    restitution: 0.0,
                    ..ok.clone()
                },
                "restitution",
            ),
            (
                Material {
                    restitution: 1.01,
                    ..ok.clone()
                },
                "restitution",
            ),
            (
                Material {
                    sliding_friction: -0.1,
                    ..ok.clone()
                },
                "sliding_friction",
            ),
            (
                Material {
                    rolling_friction: Real::NAN,
                    ..ok.clone()
                },
                "rolling_friction",
            ),
            (
                Material {
                    normal_stiffness_n_per_m: Some(-5.0),
                    ..ok.clone()
                },
                "normal_stiffness_n_per_m",
            ),
        ];
        for (m, f) in cases {
            match m.validate(3) {
                Err(DemError::InvalidMaterial {
                    index: 3, field, ..
                }) => assert_eq!(field, f),
                other => panic!("{f}: {other:?}"),
            }
        }
    }

    #[test]
    fn linear_stiffness_from_modulus_matches_hertz_max_overlap() {
        let (e, r, m, v) = (3.2e7, 3.5e-3, 1.9e-3, 0.7);
        let k = linear_stiffness_from_modulus(e, r, m, v);
        let d_hertz = (15.0 * m * v * v / (16.0 * e * r.sqrt())).powf(0.4);
        let d_lin = v * (m / k).sqrt();
        assert!((d_lin / d_hertz - 1.0).abs() < 1e-12);
    }
}
