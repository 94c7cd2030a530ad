//! # ifprs-core
//!
//! The small leaf crate every other ifprs crate depends on. It owns:
//! - [`math`]: the scalar type ([`Real`] = `f64`) and the small vector types used
//!   outside hot loops (hot loops use structure-of-arrays `Vec<Real>` per component);
//! - [`rng`]: a seeded, platform-independent random number generator, so a fixed
//!   seed gives the same run on every machine and every thread count;
//! - [`bytes`]: the dependency-free little-endian checkpoint format
//!   ([`bytes::ByteWriter`], [`bytes::ByteReader`], [`bytes::Checkpoint`]);
//! - [`cpu`]: run-time detection of the wider vector paths ([`cpu::wide_simd`]);
//! - [`consts`]: physical constants and the reference fluids used in verification;
//! - [`ellipse`]: the elliptic cross-section and its closest point (shared by the
//!   fluid's cut cells and the DEM's walls).
//!
//! It must not know about particles, grids or coupling: those belong to
//! `ifprs-dem`, `ifprs-fvm` and `ifprs-coupling`.

pub mod bytes;
pub mod column;
pub mod consts;
pub mod cpu;
pub mod ellipse;
pub mod math;
pub mod rng;

pub use bytes::{ByteReader, ByteWriter, BytesError, Checkpoint};
pub use column::Column;
pub use math::{Real, Vec3};
