//! The one error type of `ifprs-fvm`.
//!
//! Owns [`FvmError`]: every fallible entry point of the crate (grid and
//! geometry construction, solver construction, a time step, a pressure
//! solve) returns it instead of panicking or producing NaN-filled fields.
//! Variants carry the offending value, the allowed range and, where one
//! exists, the cell `[i, j, k]` so the message says where a run stands
//! against its limits. It must not know about Python: the binding converts
//! it once.

use crate::Real;

/// Errors of the finite-volume fluid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FvmError {
    /// Face coordinates along `axis` are not strictly increasing: the cell
    /// `index` has width `width` [m], which must be > 0.
    #[error("grid spacing along axis {axis} at cell {index} is {width} m; it must be > 0 (face coordinates strictly increasing and finite)")]
    NonPositiveSpacing {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// Cell index along that axis.
        index: usize,
        /// The width found [m].
        width: Real,
    },
    /// A grid axis has fewer than one cell.
    #[error("grid axis {axis} has {cells} cells; at least 1 is required")]
    EmptyAxis {
        /// 0 = x, 1 = y, 2 = z.
        axis: usize,
        /// Number of cells given.
        cells: usize,
    },
    /// The geometry leaves no fluid cell in the grid.
    /// (With a hand-written [`crate::sdf::Sdf`], check its sign: the signed distance is
    /// negative in fluid.)
    #[error("the geometry leaves no fluid cell in the {cells}-cell grid")]
    NoFluidCells {
        /// Number of cells of the grid.
        cells: usize,
    },
    /// Grid and geometry (or another field) disagree in size.
    #[error("size mismatch for {what}: expected {expected}, got {got}")]
    SizeMismatch {
        /// What was checked.
        what: &'static str,
        /// Expected length or cell count.
        expected: usize,
        /// Length found.
        got: usize,
    },
    /// A scalar parameter is outside its allowed range.
    #[error("parameter `{name}` = {value} is outside its allowed range [{min}, {max}]")]
    InvalidParameter {
        /// Parameter name (as in [`crate::FluidParams`]).
        name: &'static str,
        /// The value given.
        value: Real,
        /// Smallest allowed value.
        min: Real,
        /// Largest allowed value.
        max: Real,
    },
    /// The boundary conditions are inconsistent (e.g. periodic on one side only).
    #[error("invalid boundary conditions: {reason}")]
    InvalidBoundaries {
        /// What is wrong.
        reason: &'static str,
    },
    /// A coupling input field (alpha_c, force density, drag coefficient) has an
    /// out-of-range or non-finite value in a fluid cell.
    #[error("input field `{field}` has value {value} in fluid cell {cell:?}; allowed range [{min}, {max}]")]
    InvalidField {
        /// Field name (`alpha_c`, `alpha_c_prev`, `force_density_x`, `drag_coeff`, ...).
        field: &'static str,
        /// Cell `[i, j, k]`.
        cell: [usize; 3],
        /// The value found.
        value: Real,
        /// Smallest allowed value.
        min: Real,
        /// Largest allowed value.
        max: Real,
    },
    /// A fixed time step exceeds the advective stability limit of the scheme
    /// in some cell.
    #[error(
        "Courant number {courant:.4} in cell {cell:?} exceeds the stability limit {limit} of the scheme (dt = {dt} s)"
    )]
    CourantAboveLimit {
        /// Cell `[i, j, k]` with the largest Courant number.
        cell: [usize; 3],
        /// Its Courant number `dt * sum_a |u_a| / dx_a`.
        courant: Real,
        /// The scheme's limit.
        limit: Real,
        /// The time step asked for [s].
        dt: Real,
    },
    /// A fixed time step exceeds the explicit-viscosity stability limit.
    #[error("viscous number {number:.4} in cell {cell:?} exceeds the stability limit {limit} of the explicit (AB2) viscous term (dt = {dt} s)")]
    ViscousNumberAboveLimit {
        /// Cell `[i, j, k]` with the largest viscous number.
        cell: [usize; 3],
        /// Its viscous number `dt * nu_eff * sum_a 4 / dx_a^2`.
        number: Real,
        /// The scheme's limit.
        limit: Real,
        /// The time step asked for [s].
        dt: Real,
    },
    /// The time step is not a positive finite number.
    #[error("time step {dt} s must be positive and finite")]
    InvalidTimeStep {
        /// The time step asked for [s].
        dt: Real,
    },
    /// The pressure solver did not reach its tolerance.
    #[error("pressure solver did not converge: {iterations} cycles, residual {residual:.3e} (relative to the velocity scale), tolerance {tolerance:.3e}")]
    SolverNotConverged {
        /// Cycles performed.
        iterations: usize,
        /// Final continuity residual relative to the velocity scale.
        residual: Real,
        /// Tolerance asked for.
        tolerance: Real,
    },
    /// A NaN or infinity appeared in a computed field; the step was not committed.
    #[error("non-finite value in `{field}` at cell {cell:?}; the step was rolled back")]
    NonFinite {
        /// Field name.
        field: &'static str,
        /// Cell `[i, j, k]` (face index for face fields).
        cell: [usize; 3],
    },
    /// A checkpoint could not be restored (truncated or inconsistent data, or
    /// saved from a different grid).
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// A data file (e.g. a captured [`crate::PressureSystem`]) could not be read.
    #[error("{what}: {why}")]
    InvalidData {
        /// What was being read.
        what: &'static str,
        /// Why it was refused.
        why: String,
    },
}

impl From<ifprs_core::BytesError> for FvmError {
    fn from(e: ifprs_core::BytesError) -> Self {
        FvmError::Checkpoint(e.to_string())
    }
}

/// Returns early with `$err` unless `$cond` holds (one-line checks).
macro_rules! ensure {
    ($cond:expr, $err:expr) => {
        if !$cond {
            return Err($err);
        }
    };
}
pub(crate) use ensure;

/// Checks a scalar parameter against `[min, max]` (finite).
pub(crate) fn check_param(name: &'static str, value: Real, min: Real, max: Real) -> Result<(), FvmError> {
    ensure!(value.is_finite() && value >= min && value <= max, FvmError::InvalidParameter { name, value, min, max });
    Ok(())
}
