//! # ifprs-dem
//!
//! Soft-sphere discrete element method for polydisperse spheres. The crate
//! owns particle state (structure of arrays, [`Particles`]), neighbour search
//! ([`neighbor`]: sort-based cell binning and Verlet lists), particle-particle
//! and particle-wall contact laws ([`contact`]: linear spring-dashpot and
//! Hertz-Mindlin with exact restitution, Coulomb friction with history,
//! rolling resistance, Legendre's wet restitution), wall geometry ([`walls`],
//! [`mesh`]: planes, boxes, pipes, triangle meshes and STL), time integration
//! with sub-cycling ([`system`]: velocity Verlet with implicit drag) and
//! insertion/removal of particles ([`insert`], in a [`region`], with diameters
//! from [`sizes`]). [`scenes`] builds the
//! reference scenes of the benchmarks.
//!
//! It must not know about the fluid: fluid forces arrive through the
//! per-particle external force, torque, added-mass and implicit-drag slots that
//! `ifprs-coupling` fills ([`Particles`], [`DemSystem::coupling_mut`]).
//!
//! Physics background: thesis Verhoog (2024) sections 3.2, 3.3, 4.2 and
//! 5.2.2-5.2.3; the equations and their sources are given in each module.
//!
//! ```
//! use ifprs_dem::*;
//! use ifprs_core::Vec3;
//! let mut p = Particles::new();
//! p.push(ParticleInit::at(Vec3::new(0.0, 0.0, 0.05), 0.014, 2650.0));
//! let floor = Wall::Plane { point: Vec3::zeros(), normal: Vec3::z() }.with_material(0);
//! let mut sys = DemSystem::new(p, vec![Material::default()], vec![floor], DemParams::default()).unwrap();
//! for _ in 0..100 {
//!     sys.advance(1e-3).unwrap();
//! }
//! assert!(sys.particles().z[0] < 0.05);
//! ```

pub mod contact;
pub mod error;
pub mod insert;
pub mod material;
pub mod mesh;
pub mod neighbor;
mod par;
pub mod particles;
pub mod region;
pub mod scenes;
pub mod sizes;
pub mod system;
pub mod walls;

pub use contact::{
    hertz_damping_coefficient, hertz_restitution_of_damping, linear_damping_ratio, ContactModel,
    WetRestitution, MIN_RESTITUTION,
};
pub use error::DemError;
pub use insert::{Inserter, Remover};
pub use material::{pair_properties, Material, PairOverride, PairProperties};
pub use mesh::TriMeshWall;
pub use particles::{ParticleInit, Particles, Removed};
pub use region::Region;
pub use sizes::SizeDistribution;
pub use system::{CouplingSlots, DemParams, DemSystem, PhaseTimes, StepReport};
pub use walls::{PipeOpening, Wall, WallDef};
