//! The one error type of `ifprs-dem`, [`DemError`].
//!
//! Every variant names the offending field, its value and the allowed range (or
//! the particles / walls involved), so that a Python user sees an actionable
//! message once the binding turns it into an exception. No input makes the
//! crate panic: validation happens in [`crate::DemSystem::new`], on every
//! [`crate::DemSystem::advance`] after the particles were edited, and when an
//! inserter or wall is added.

use ifprs_core::Real;

/// Errors reported by the DEM.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DemError {
    /// A particle property is out of its allowed range (non-positive diameter or
    /// density, negative added mass, non-finite force slot, ...).
    #[error("particle id {id} (index {index}): {field} = {value} is invalid (allowed: {allowed})")]
    InvalidParticle {
        /// Index of the particle in the columns.
        index: usize,
        /// Its id.
        id: u64,
        /// Column name, e.g. `"diameter"`.
        field: &'static str,
        /// The offending value.
        value: Real,
        /// The allowed range, in words.
        allowed: &'static str,
    },
    /// A particle refers to a material that does not exist.
    #[error("particle id {id} (index {index}): material = {material} does not exist (allowed: 0..{n_materials})")]
    UnknownMaterial {
        /// Index of the particle.
        index: usize,
        /// Its id.
        id: u64,
        /// The material index it names.
        material: u32,
        /// Number of materials in the table.
        n_materials: usize,
    },
    /// A material property is out of range.
    #[error("material {index}: {field} = {value} is invalid (allowed: {allowed})")]
    InvalidMaterial {
        /// Index in the material table.
        index: usize,
        /// Field name, e.g. `"poisson_ratio"`.
        field: &'static str,
        /// The offending value.
        value: Real,
        /// The allowed range.
        allowed: &'static str,
    },
    /// A wall definition is invalid (zero normal, empty box, bad material, ...).
    #[error("wall {index}: {field} = {value} is invalid (allowed: {allowed})")]
    InvalidWall {
        /// Index of the wall.
        index: usize,
        /// Field name.
        field: &'static str,
        /// The offending value (a length, a count or an index, as a real).
        value: Real,
        /// The allowed range.
        allowed: &'static str,
    },
    /// A simulation parameter ([`crate::DemParams`], a time step) is out of range.
    #[error("parameter {field} = {value} is invalid (allowed: {allowed})")]
    InvalidParameter {
        /// Parameter name, e.g. `"collision_resolution_steps"`.
        field: &'static str,
        /// The offending value.
        value: Real,
        /// The allowed range.
        allowed: &'static str,
    },
    /// An inserter or remover definition is invalid.
    #[error("inserter/remover {index}: {field} = {value} is invalid (allowed: {allowed})")]
    InvalidInserter {
        /// Index of the inserter (or remover).
        index: usize,
        /// Field name.
        field: &'static str,
        /// The offending value.
        value: Real,
        /// The allowed range.
        allowed: &'static str,
    },
    /// Two initial particles overlap by more than the allowed tolerance.
    #[error(
        "particles id {id_a} and id {id_b} overlap by {overlap_m} m = {ratio} of the smaller diameter \
         (allowed: at most {allowed_ratio}, DemParams::initial_overlap_tolerance)"
    )]
    OverlappingParticles {
        /// Id of the first particle.
        id_a: u64,
        /// Id of the second particle.
        id_b: u64,
        /// Overlap (sum of radii minus centre distance) [m].
        overlap_m: Real,
        /// Overlap divided by the smaller diameter.
        ratio: Real,
        /// Allowed ratio.
        allowed_ratio: Real,
    },
    /// A particle centre lies on the forbidden side of a wall: outside the domain
    /// (plane, box or pipe interior) or inside a solid block.
    #[error(
        "particle id {id} is outside wall {wall} (or inside the solid): its centre is {signed_distance_m} m \
         from the wall surface (allowed: > 0 on the fluid side)"
    )]
    ParticleOutsideWall {
        /// Particle id.
        id: u64,
        /// Wall index.
        wall: usize,
        /// Signed distance of the centre from the wall surface, negative on the forbidden side [m].
        signed_distance_m: Real,
    },
    /// A particle overlaps a wall by more than the allowed tolerance.
    #[error(
        "particle id {id} overlaps wall {wall} by {overlap_m} m (allowed: at most {allowed_m} m)"
    )]
    ParticleWallOverlap {
        /// Particle id.
        id: u64,
        /// Wall index.
        wall: usize,
        /// Overlap [m].
        overlap_m: Real,
        /// Allowed overlap (tolerance times the diameter) [m].
        allowed_m: Real,
    },
    /// Two particles share an id.
    #[error("particle id {id} appears twice (indices {first} and {second}); ids must be unique")]
    DuplicateId {
        /// The repeated id.
        id: u64,
        /// First index.
        first: usize,
        /// Second index.
        second: usize,
    },
    /// The columns of [`crate::Particles`] do not all have the same length.
    #[error("particle column {column} has length {len}, expected {expected} (all columns must have the same length)")]
    ColumnLengthMismatch {
        /// Column name.
        column: &'static str,
        /// Its length.
        len: usize,
        /// The length of the `id` column.
        expected: usize,
    },
    /// NaN or infinity appeared in the state during a step (usually a time step
    /// far too large for the stiffness, or a non-finite coupling force).
    #[error(
        "non-finite state at t = {time} s: particle id {id} (index {index}) has {field} = {value}"
    )]
    NonFiniteState {
        /// Particle index.
        index: usize,
        /// Particle id.
        id: u64,
        /// The first non-finite quantity found.
        field: &'static str,
        /// Its value.
        value: Real,
        /// Simulation time at the start of the failing sub-step [s].
        time: Real,
    },
    /// The fixed time step is larger than the contact resolution allows.
    #[error(
        "dt_fixed = {dt_fixed} s is larger than the collision resolution allows: dt_max = {dt_max} s \
         (collision time {collision_time} s / collision_resolution_steps = {steps})"
    )]
    TimeStepTooLarge {
        /// The requested fixed sub-step [s].
        dt_fixed: Real,
        /// The largest allowed sub-step [s].
        dt_max: Real,
        /// Shortest collision time in the scene [s].
        collision_time: Real,
        /// `collision_resolution_steps`.
        steps: u32,
    },
    /// A triangle mesh is invalid (empty, index out of range, non-finite vertex).
    #[error("triangle mesh: {0}")]
    Mesh(String),
    /// An STL file could not be read or parsed.
    #[error("STL {path}: {message}")]
    Stl {
        /// Path (or `"<bytes>"`).
        path: String,
        /// What went wrong, with the line or triangle number.
        message: String,
    },
    /// A checkpoint could not be restored (truncated or inconsistent data, or
    /// saved from a different scene).
    #[error("checkpoint: {0}")]
    Checkpoint(String),
}

impl From<ifprs_core::BytesError> for DemError {
    fn from(e: ifprs_core::BytesError) -> Self {
        DemError::Checkpoint(e.to_string())
    }
}

/// Returns `Err($err)` from the enclosing function unless `$cond` holds.
macro_rules! ensure {
    ($cond:expr, $err:expr) => {{
        let ok: bool = $cond;
        if !ok {
            return Err($err);
        }
    }};
}
pub(crate) use ensure;

/// True when `v` is finite and strictly positive.
#[inline]
pub(crate) fn positive(v: Real) -> bool {
    v.is_finite() && v > 0.0
}

/// The error maker of inserter (or remover) `index`'s checks:
/// `bad(field, value, allowed)`.
pub(crate) fn inserter_error(
    index: usize,
) -> impl Fn(&'static str, Real, &'static str) -> DemError {
    move |field, value, allowed| DemError::InvalidInserter {
        index,
        field,
        value,
        allowed,
    }
}

/// True when `v` is finite and non-negative.
#[inline]
pub(crate) fn non_negative(v: Real) -> bool {
    v.is_finite() && v >= 0.0
}
