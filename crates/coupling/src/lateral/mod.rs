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
//!
//! This file holds the models' parameters and their validation
//! ([`LateralModels`]); `laws` the force laws and the random draws,
//! `evaluate` all models of one particle, `state` the persistent state and
//! its checkpoint. The vorticity they read is the coupling grid's
//! ([`crate::geometry::curl`]).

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

mod evaluate;
mod laws;
mod state;

pub use evaluate::*;
pub use laws::*;
pub use state::*;

#[cfg(test)]
mod tests;
