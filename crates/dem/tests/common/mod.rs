//! Helpers shared by the integration tests.
#![allow(dead_code)]

use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

/// Parameters without gravity for collision tests.
pub fn params(model: ContactModel) -> DemParams {
    let mut p = DemParams::default();
    p.gravity = Vec3::zeros();
    p.contact_model = model;
    p
}

/// A material with restitution `e`, no friction.
pub fn material(e: Real) -> Material {
    let mut m = Material::new(1.0e8, 0.3, e, 0.0, 0.0);
    m.normal_stiffness_n_per_m = None;
    m
}

pub fn init(pos: Vec3, vel: Vec3, d: Real, rho: Real) -> ParticleInit {
    ParticleInit {
        position: pos,
        velocity: vel,
        angular_velocity: Vec3::zeros(),
        diameter: d,
        density: rho,
        material: 0,
    }
}

/// Advances one sub-step at a time until `done` holds or `max` calls are made.
pub fn run_until(
    sys: &mut DemSystem,
    dt: Real,
    max: usize,
    mut done: impl FnMut(&DemSystem, &StepReport) -> bool,
) {
    for _ in 0..max {
        let r = sys.advance(dt).expect("advance");
        if done(sys, &r) {
            return;
        }
    }
    panic!("condition not reached after {max} steps");
}
