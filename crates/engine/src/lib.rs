//! # ifprs-engine
//!
//! The engine layer between the physics crates and the Python binding. It
//! owns the assembled simulation ([`Engine`]: DEM system, fluid solver and
//! coupling settings built from a resolved [`spec::SceneSpec`] by [`build`]),
//! advances it, and produces snapshots ([`arrow`]: Arrow C data interface,
//! zero-copy) and checkpoints ([`checkpoint`]: [`Engine::checkpoint`],
//! [`Engine::from_checkpoint`], bit-for-bit restart).
//!
//! It must not contain physics (that lives in `ifprs-dem`, `ifprs-fvm`,
//! `ifprs-coupling`) nor Python types (those live in `ifprs-py`).

pub mod arrow;
pub mod build;
pub mod checkpoint;
pub mod engine;
pub mod placement;
pub mod spec;

pub use engine::{AdvanceReport, Engine, Physics, StepSummary};

use ifprs_coupling::CouplingError;
use ifprs_dem::DemError;
use ifprs_fvm::FvmError;

/// What kind of failure an [`EngineError`] is (maps to the Python exception tree).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ErrorKind {
    /// Invalid scene or input.
    Scene,
    /// A stability limit was crossed during a run.
    Stability,
    /// A solver did not converge.
    Solver,
    /// Reading or writing failed.
    Output,
}

/// Errors of the engine.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EngineError {
    /// The scene is inconsistent.
    #[error("{0}")]
    Scene(String),
    /// A scene key has a value the engine refuses (an unknown key or enum
    /// value, a missing key, a value of the wrong type).
    #[error("{message}")]
    SceneKey {
        /// The key path, e.g. `fluid.turbulence`.
        key: String,
        /// The value given, as written (absent for a missing key).
        value: Option<String>,
        /// What is allowed, in words (e.g. the enum values).
        limit: Option<String>,
        /// The whole message.
        message: String,
    },
    /// Initial placement failed.
    #[error("{0}")]
    Placement(String),
    /// A run crossed a stability limit.
    #[error("{0}")]
    Stability(String),
    /// A checkpoint could not be read.
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// From the DEM.
    #[error(transparent)]
    Dem(#[from] DemError),
    /// From the fluid (with the scene keys that remedy it, where there are).
    #[error("{inner}{remedy}", inner = .0, remedy = fluid_remedy(.0))]
    Fluid(#[from] FvmError),
    /// From the coupling (never its `Dem` or `Fluid` variants: those convert to the two above).
    #[error(transparent)]
    Coupling(CouplingError),
}

/// `x` rounded down to three significant digits (a bound quoted to a user must still pass).
fn floor_3_digits(x: f64) -> f64 {
    if !(x.is_finite() && x > 0.0) {
        return x;
    }
    let m = 10f64.powf(x.log10().floor() - 2.0);
    (x / m).floor() * m
}

/// The scene keys to change, and a value that passes, for the fluid errors a scene can
/// cause (the fluid crate knows no scene; its messages name the numbers only).
fn fluid_remedy(e: &FvmError) -> String {
    match e {
        FvmError::CourantAboveLimit { courant, limit, dt, .. } => format!(
            "; set time.adaptive = true (the step then follows fluid.courant_max) or lower time.dt_s to at most {:.2e} s (the largest step this state allows)",
            floor_3_digits(dt * limit / courant)
        ),
        FvmError::ViscousNumberAboveLimit { number, limit, dt, .. } => format!(
            "; set time.adaptive = true or lower time.dt_s to at most {:.2e} s (the limit grows with the square of the cell size: a coarser fluid.grid passes too)",
            floor_3_digits(dt * limit / number)
        ),
        FvmError::NoFluidCells { cells: 1 } => "; a single cell has no face between two fluid cells: give fluid.grid at least 2 cells (fluid.grid.cells, or a smaller fluid.grid.spacing_m)".into(),
        FvmError::NoFluidCells { .. } => "; check that fluid.geometry (its pipes and cylinders) lies inside fluid.grid's box (lower_m to upper_m) and leaves fluid at least a cell wide".into(),
        _ => String::new(),
    }
}

/// A coupled step's DEM and fluid failures keep their own variants (with their details,
/// kinds and the fluid's remedies).
impl From<CouplingError> for EngineError {
    fn from(e: CouplingError) -> Self {
        match e {
            CouplingError::Dem(e) => EngineError::Dem(e),
            CouplingError::Fluid(e) => EngineError::Fluid(e),
            other => EngineError::Coupling(other),
        }
    }
}

/// A number or a text, as an [`ErrorDetail`] carries it.
#[derive(Clone, Debug, PartialEq)]
pub enum DetailValue {
    Number(f64),
    Text(String),
}

/// The structured part of an error, where it has one: the scene key to change,
/// the value that was refused (or that crossed a limit) and the limit or the
/// allowed values. The binding hands these to the Python exception as its
/// `key`, `value` and `limit` attributes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ErrorDetail {
    pub key: Option<String>,
    pub value: Option<DetailValue>,
    pub limit: Option<DetailValue>,
}

fn detail(key: impl Into<String>, value: DetailValue, limit: DetailValue) -> ErrorDetail {
    ErrorDetail {
        key: Some(key.into()),
        value: Some(value),
        limit: Some(limit),
    }
}

impl EngineError {
    /// The key, value and limit of this error where they apply (empty otherwise).
    pub fn detail(&self) -> ErrorDetail {
        use DetailValue::{Number as N, Text as T};
        let text = |s: &str| T(s.to_owned());
        match self {
            EngineError::SceneKey {
                key, value, limit, ..
            } => ErrorDetail {
                key: Some(key.clone()),
                value: value.clone().map(T),
                limit: limit.clone().map(T),
            },
            EngineError::Fluid(e) => match e {
                FvmError::CourantAboveLimit { courant, limit, .. } => {
                    detail("time.dt_s", N(*courant), N(*limit))
                }
                FvmError::ViscousNumberAboveLimit { number, limit, .. } => {
                    detail("time.dt_s", N(*number), N(*limit))
                }
                FvmError::SolverNotConverged {
                    residual,
                    tolerance,
                    ..
                } => detail("fluid.pressure_tolerance", N(*residual), N(*tolerance)),
                FvmError::InvalidParameter {
                    name,
                    value,
                    min,
                    max,
                } => detail(*name, N(*value), T(format!("[{min}, {max}]"))),
                _ => ErrorDetail::default(),
            },
            EngineError::Dem(e) => match e {
                DemError::InvalidMaterial {
                    index,
                    field,
                    value,
                    allowed,
                } => detail(
                    format!("materials[{index}].{field}"),
                    N(*value),
                    text(allowed),
                ),
                DemError::InvalidWall {
                    index,
                    field,
                    value,
                    allowed,
                } => detail(
                    format!("dem.walls[{index}].{field}"),
                    N(*value),
                    text(allowed),
                ),
                DemError::InvalidParameter {
                    field,
                    value,
                    allowed,
                } => detail(format!("dem.{field}"), N(*value), text(allowed)),
                DemError::InvalidParticle {
                    field,
                    value,
                    allowed,
                    ..
                } => detail(*field, N(*value), text(allowed)),
                DemError::TimeStepTooLarge {
                    dt_fixed, dt_max, ..
                } => detail("dem.dt_s", N(*dt_fixed), N(*dt_max)),
                _ => ErrorDetail::default(),
            },
            EngineError::Coupling(e) => match e {
                CouplingError::OutOfRange {
                    field,
                    value,
                    min,
                    max,
                } => detail(*field, N(*value), T(format!("[{min}, {max}]"))),
                CouplingError::PackingExceeded { alpha_p, limit, .. } => {
                    detail("coupling.gamma", N(*alpha_p), N(*limit))
                }
                _ => ErrorDetail::default(),
            },
            _ => ErrorDetail::default(),
        }
    }

    /// The kind of failure.
    pub fn kind(&self) -> ErrorKind {
        match self {
            EngineError::Scene(_) | EngineError::SceneKey { .. } | EngineError::Placement(_) => {
                ErrorKind::Scene
            }
            EngineError::Stability(_) => ErrorKind::Stability,
            EngineError::Checkpoint(_) => ErrorKind::Output,
            EngineError::Dem(e) => match e {
                DemError::NonFiniteState { .. } => ErrorKind::Stability,
                DemError::Stl { .. } => ErrorKind::Output,
                _ => ErrorKind::Scene,
            },
            EngineError::Fluid(e) => match e {
                FvmError::CourantAboveLimit { .. }
                | FvmError::ViscousNumberAboveLimit { .. }
                | FvmError::NonFinite { .. } => ErrorKind::Stability,
                FvmError::SolverNotConverged { .. } => ErrorKind::Solver,
                _ => ErrorKind::Scene,
            },
            EngineError::Coupling(e) => match e {
                CouplingError::PackingExceeded { .. } => ErrorKind::Stability,
                _ => ErrorKind::Scene,
            },
        }
    }
}
