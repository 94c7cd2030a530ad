//! The DEM parameters ([`DemParams`]) and their validation.

use super::*;

/// Simulation parameters.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct DemParams {
    /// Gravitational acceleration [m/s^2] (default (0, 0, -9.81)).
    pub gravity: Vec3,
    /// Normal contact model (default Hertz).
    pub contact_model: ContactModel,
    /// Sub-steps per shortest collision (default 20; the thesis used 12-20).
    pub collision_resolution_steps: u32,
    /// Fixed sub-step [s]; must not exceed the collision resolution.
    pub dt_fixed: Option<Real>,
    /// Reference impact speed [m/s] (default 1): floor of the speed in the Hertz
    /// collision time, and the speed at which the linear stiffness is derived
    /// from E when no direct stiffness is given.
    pub impact_velocity_ref_m_s: Real,
    /// Wet restitution (Legendre); `None` = dry contacts.
    pub wet_restitution: Option<WetRestitution>,
    /// Linear model: `k_t / k_n` (default 2/7).
    pub tangential_stiffness_ratio: Real,
    /// Viscous damping of the tangential spring (default true).
    pub tangential_damping: bool,
    /// Rolling damping ratio `eta_r` of the rolling spring (default 0.3, Ai et al. 2011).
    pub rolling_damping_ratio: Real,
    /// Twisting friction over the contact patch (default true; see [`crate::contact`]).
    pub twisting_friction: bool,
    /// Integrate rotation (default true). `false` locks all angular velocities
    /// (block-like particles that can only slide).
    pub rotation: bool,
    /// Verlet skin as a fraction of the largest diameter (default 0.1).
    pub skin_ratio: Real,
    /// Largest overlap accepted in the initial state, as a fraction of the
    /// smaller diameter (particles) or of the diameter (walls) (default 0.01).
    pub initial_overlap_tolerance: Real,
    /// Contact properties set for a material pair instead of mixed from the
    /// two materials (default none); see [`PairOverride`].
    pub pair_overrides: Vec<PairOverride>,
}

impl Default for DemParams {
    fn default() -> Self {
        DemParams {
            gravity: Vec3::new(0.0, 0.0, -ifprs_core::consts::G),
            contact_model: ContactModel::Hertz,
            collision_resolution_steps: 20,
            dt_fixed: None,
            impact_velocity_ref_m_s: 1.0,
            wet_restitution: None,
            tangential_stiffness_ratio: 2.0 / 7.0,
            tangential_damping: true,
            rolling_damping_ratio: 0.3,
            twisting_friction: true,
            rotation: true,
            skin_ratio: 0.1,
            initial_overlap_tolerance: 0.01,
            pair_overrides: Vec::new(),
        }
    }
}

impl DemParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), DemError> {
        let bad =
            |field: &'static str, value: Real, allowed: &'static str| DemError::InvalidParameter {
                field,
                value,
                allowed,
            };
        ensure!(
            self.gravity.iter().all(|g| g.is_finite()),
            bad("gravity", self.gravity.norm(), "finite")
        );
        ensure!(
            self.collision_resolution_steps >= 1,
            bad(
                "collision_resolution_steps",
                self.collision_resolution_steps as Real,
                ">= 1"
            )
        );
        if let Some(dt) = self.dt_fixed {
            ensure!(positive(dt), bad("dt_fixed", dt, "finite and > 0 s"));
        }
        ensure!(
            positive(self.impact_velocity_ref_m_s),
            bad(
                "impact_velocity_ref_m_s",
                self.impact_velocity_ref_m_s,
                "finite and > 0 m/s"
            )
        );
        ensure!(
            positive(self.tangential_stiffness_ratio),
            bad(
                "tangential_stiffness_ratio",
                self.tangential_stiffness_ratio,
                "finite and > 0"
            )
        );
        ensure!(
            non_negative(self.rolling_damping_ratio),
            bad(
                "rolling_damping_ratio",
                self.rolling_damping_ratio,
                "finite and >= 0"
            )
        );
        ensure!(
            non_negative(self.skin_ratio),
            bad("skin_ratio", self.skin_ratio, "finite and >= 0")
        );
        ensure!(
            non_negative(self.initial_overlap_tolerance) && self.initial_overlap_tolerance < 1.0,
            bad(
                "initial_overlap_tolerance",
                self.initial_overlap_tolerance,
                "0 <= tol < 1"
            )
        );
        if let Some(w) = &self.wet_restitution {
            ensure!(
                positive(w.fluid_density),
                bad(
                    "wet_restitution.fluid_density",
                    w.fluid_density,
                    "finite and > 0 kg/m^3"
                )
            );
            ensure!(
                positive(w.fluid_dynamic_viscosity),
                bad(
                    "wet_restitution.fluid_dynamic_viscosity",
                    w.fluid_dynamic_viscosity,
                    "finite and > 0 Pa s"
                )
            );
            ensure!(
                non_negative(w.added_mass_coeff),
                bad(
                    "wet_restitution.added_mass_coeff",
                    w.added_mass_coeff,
                    "finite and >= 0"
                )
            );
            ensure!(
                non_negative(w.beta_l),
                bad("wet_restitution.beta_l", w.beta_l, "finite and >= 0")
            );
        }
        for o in &self.pair_overrides {
            for (field, v) in [
                ("pair_overrides.sliding_friction", o.sliding_friction),
                ("pair_overrides.rolling_friction", o.rolling_friction),
            ] {
                if let Some(v) = v {
                    ensure!(non_negative(v), bad(field, v, "finite and >= 0"));
                }
            }
            if let Some(e) = o.restitution {
                ensure!(
                    e.is_finite() && (crate::MIN_RESTITUTION..=1.0).contains(&e),
                    bad("pair_overrides.restitution", e, "in [MIN_RESTITUTION, 1]")
                );
            }
        }
        Ok(())
    }
}
