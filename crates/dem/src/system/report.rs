//! What an advance reports ([`StepReport`]) and the phase timers ([`PhaseTimes`]).

use super::*;

/// What one [`DemSystem::advance`] did.
#[derive(Clone, Debug, Default, PartialEq)]
#[non_exhaustive]
pub struct StepReport {
    /// Number of sub-steps.
    pub substeps: u32,
    /// Sub-step length [s].
    pub dt_sub: Real,
    /// Shortest collision time of the scene [s].
    pub collision_time: Real,
    /// Largest allowed sub-step `collision_time / collision_resolution_steps` [s].
    pub dt_max: Real,
    /// Active contacts (overlap > 0) after the last sub-step, pairs plus walls.
    pub n_contacts: usize,
    /// Particle-particle contacts among them.
    pub n_particle_contacts: usize,
    /// Particle-wall contacts among them.
    pub n_wall_contacts: usize,
    /// Contacts that started during this advance (collisions).
    pub n_new_contacts: usize,
    /// Largest overlap over all sub-steps divided by the smaller diameter of the pair.
    pub max_overlap_ratio: Real,
    /// Kinetic energy (translational + rotational, without added mass) at the end [J].
    pub kinetic_energy: Real,
    /// Particles at the end of the advance.
    pub n_particles: usize,
    /// Neighbour-list rebuilds during this advance.
    pub neighbor_rebuilds: u32,
    /// Particles inserted / removed at the end of this advance.
    pub inserted: usize,
    /// Mass inserted [kg].
    pub inserted_mass_kg: Real,
    /// Particles removed.
    pub removed: usize,
    /// Mass removed [kg].
    pub removed_mass_kg: Real,
    /// Simulation time at the end [s].
    pub time: Real,
    /// Force exerted by the particles on each wall after the last sub-step [N].
    pub wall_forces: Vec<Vec3>,
}

/// Accumulated wall time per phase [s] (for benchmarks).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PhaseTimes {
    /// Kicks and drifts.
    pub integrate_s: f64,
    /// Neighbour-list rebuilds.
    pub neighbor_s: f64,
    /// Particle-particle contact forces.
    pub pair_forces_s: f64,
    /// Wall contacts and per-particle force gather.
    pub wall_gather_s: f64,
    /// Sub-steps done.
    pub substeps: u64,
}
