//! # ifprs-coupling
//!
//! Semi-resolved coupling (thesis section 4.3): kernels that spread particle
//! volume and force to the grid and sample the undisturbed fluid at particles
//! ([`kernel`], [`transfer`]), the fluid-particle force models (thesis eq.
//! 3.1-3.15, 4.2, 4.4, 5.4; [`forces`]) and the coupled time step.
//!
//! It owns no state of its own beyond kernel scratch: particle state lives in
//! `ifprs-dem`, fluid state in `ifprs-fvm`. The grid is seen through the
//! read-only [`geometry::CellGeometry`] view.

pub mod forces;
pub mod geometry;
pub mod kernel;
pub mod lateral;
pub mod step;
pub mod transfer;

use ifprs_core::Real;

/// Errors of the coupling. Each variant names the offending value and,
/// where one exists, the allowed range.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CouplingError {
    /// A parameter lies outside its allowed range.
    #[error("{field} = {value} is outside the allowed range [{min}, {max}]")]
    OutOfRange {
        /// Parameter name (scene key).
        field: &'static str,
        /// Offending value.
        value: Real,
        /// Smallest allowed value.
        min: Real,
        /// Largest allowed value.
        max: Real,
    },
    /// The grid view is inconsistent.
    #[error("invalid grid for coupling: {0}")]
    Grid(String),
    /// No fluid cell near a particle (it sits inside a solid).
    #[error(
        "no fluid cell within 4 cells of the particle at ({x}, {y}, {z}) m: is it inside a wall?"
    )]
    NoFluidNearParticle {
        /// x [m]
        x: Real,
        /// y [m]
        y: Real,
        /// z [m]
        z: Real,
    },
    /// A particle is larger than the domain.
    #[error("particle {index} has diameter {diameter} m, larger than the domain length {length} m along axis {axis}")]
    ParticleLargerThanDomain {
        /// Particle index.
        index: usize,
        /// Diameter [m].
        diameter: Real,
        /// Axis (0 = x, 1 = y, 2 = z).
        axis: usize,
        /// Domain length [m].
        length: Real,
    },
    /// The kernel support is wider than a non-periodic domain.
    #[error(
        "kernel support 6 gamma d_p = {support} m (gamma = {gamma}, d_p = {diameter} m) is wider than the domain length {length} m along axis {axis}; reduce gamma"
    )]
    SupportWiderThanDomain {
        /// Diameter [m].
        diameter: Real,
        /// Distance factor.
        gamma: Real,
        /// Support width [m].
        support: Real,
        /// Axis.
        axis: usize,
        /// Domain length [m].
        length: Real,
    },
    /// gamma d_p / dx below the accuracy threshold in strict mode.
    #[error(
        "gamma d_p / dx = {ratio:.3} is below the threshold {threshold} (gamma = {gamma}, d_p = {diameter} m, dx = {dx} m): the kernel covers too few cells and the settling velocity error exceeds 2%; raise gamma to at least {gamma_min:.3} or refine the grid"
    )]
    KernelTooNarrow {
        /// gamma d_p / dx.
        ratio: Real,
        /// Threshold.
        threshold: Real,
        /// Distance factor.
        gamma: Real,
        /// Diameter [m].
        diameter: Real,
        /// Cell size [m].
        dx: Real,
        /// Smallest gamma passing the threshold.
        gamma_min: Real,
    },
    /// The spread particle fraction of a fluid cell would leave alpha_c below the
    /// fluid's alpha_min (docs/stability.md, "alpha_c approaching packing": in every
    /// mapped run a clamped cell blew the run up within a few hundred steps). Raised
    /// before the step changes any state.
    #[error(
        "alpha_c approaching packing: the spread particle fraction alpha_p = {alpha_p:.3} in the cell at ({x:.4}, {y:.4}, {z:.4}) m ({cells} cells above the limit) would leave alpha_c below the engine's floor alpha_min = {alpha_min} (limit alpha_p <= {limit:.6}; no bed of spheres is denser than 0.74): the {kernel} kernel (gamma = {gamma}) puts particles of up to d_p = {d_max} m into cells of dx = {dx:.4} m there (d_p / dx = {ratio:.3}); use a Gaussian kernel (coupling.kernel = \"gaussian_polynomial\"), a larger coupling.gamma, or coarser cells (docs/stability.md, \"alpha_c approaching packing\")"
    )]
    PackingExceeded {
        /// Largest spread alpha_p of a fluid cell [-].
        alpha_p: Real,
        /// Centre of that cell [m].
        x: Real,
        /// Centre of that cell [m].
        y: Real,
        /// Centre of that cell [m].
        z: Real,
        /// Fluid cells above the limit.
        cells: usize,
        /// The fluid's alpha_min [-].
        alpha_min: Real,
        /// 1 - alpha_min [-].
        limit: Real,
        /// Kernel name.
        kernel: &'static str,
        /// Distance factor [-].
        gamma: Real,
        /// Largest particle diameter [m].
        d_max: Real,
        /// Cell size at that cell [m].
        dx: Real,
        /// d_max / dx [-].
        ratio: Real,
    },
    /// A checkpoint could not be restored (truncated or inconsistent data, or
    /// saved from a different scene).
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// The DEM failed inside a coupled step (e.g. a non-finite particle state, a
    /// too-large sub-step).
    #[error(transparent)]
    Dem(#[from] ifprs_dem::DemError),
    /// The fluid failed inside a coupled step (e.g. the Courant limit, a pressure
    /// solve that did not converge).
    #[error(transparent)]
    Fluid(#[from] ifprs_fvm::FvmError),
}

impl From<ifprs_core::BytesError> for CouplingError {
    fn from(e: ifprs_core::BytesError) -> Self {
        CouplingError::Checkpoint(e.to_string())
    }
}
