//! Physical constants and reference material values (SI).

use crate::Real;

/// Standard gravitational acceleration used throughout the thesis [m/s^2].
pub const G: Real = 9.81;

/// Fresh water at 20 degC, density [kg/m^3] (thesis table 5.1).
pub const WATER_DENSITY: Real = 998.2;

/// Fresh water at 20 degC, kinematic viscosity [m^2/s] (thesis table 5.1).
pub const WATER_KINEMATIC_VISCOSITY: Real = 1.0035e-6;

/// Rock (quartz) density [kg/m^3] (thesis table 5.6).
pub const ROCK_DENSITY: Real = 2650.0;

/// Added-mass coefficient of a sphere, C_AM (thesis eq. 3.6).
pub const ADDED_MASS_COEFFICIENT: Real = 0.5;

/// Legendre's wet-restitution constant beta_L (thesis eq. 3.12).
pub const LEGENDRE_BETA: Real = 35.0;
