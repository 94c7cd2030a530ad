//! Head-on normal collisions reproduce the set coefficient of restitution
//! within 1 % for both contact models, particle-particle and particle-wall,
//! at impact speeds 0.01-5 m/s, resolved with the default 20 sub-steps per
//! collision (at the impact speed), for several contact phases (where in a
//! step the contact starts).

mod common;
use common::*;
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

const SPEEDS: [Real; 4] = [0.01, 0.1, 1.0, 5.0];
const RESTITUTIONS: [Real; 4] = [0.3, 0.5, 0.9, 0.97];
const PHASES: [Real; 3] = [0.0, 0.37, 0.81];

/// Sphere (d 10 mm) hitting a plane at speed `v`; returns the measured e.
fn wall_collision(model: ContactModel, e: Real, v: Real, phase: Real) -> Real {
    let d = 0.01;
    let mut prm = params(model);
    prm.impact_velocity_ref_m_s = v;
    // First find the sub-step, then place the sphere so the contact starts at `phase` of a step.
    let probe = {
        let mut p = Particles::new();
        p.push(init(
            Vec3::new(0.0, 0.0, 0.1),
            Vec3::new(0.0, 0.0, -v),
            d,
            2650.0,
        ));
        let wall = Wall::Plane {
            point: Vec3::zeros(),
            normal: Vec3::z(),
        }
        .with_material(0);
        DemSystem::new(p, vec![material(e)], vec![wall], prm.clone()).unwrap()
    };
    let dt = probe.contact_time_step();
    let gap = v * dt * (3.0 + phase);
    let mut p = Particles::new();
    p.push(init(
        Vec3::new(0.0, 0.0, 0.5 * d + gap),
        Vec3::new(0.0, 0.0, -v),
        d,
        2650.0,
    ));
    let wall = Wall::Plane {
        point: Vec3::zeros(),
        normal: Vec3::z(),
    }
    .with_material(0);
    let mut sys = DemSystem::new(p, vec![material(e)], vec![wall], prm).unwrap();
    let mut touched = false;
    run_until(&mut sys, dt, 100_000, |s, r| {
        touched |= r.n_contacts > 0;
        touched && r.n_contacts == 0 && s.particles().z[0] > 0.5 * d + 2.0 * v * dt
    });
    let w = sys.particles().w[0];
    assert!(w > 0.0);
    w / v
}

/// Two spheres (different sizes and densities) approaching at relative speed `v`.
fn pair_collision(model: ContactModel, e: Real, v: Real, phase: Real) -> Real {
    let (d1, d2) = (0.01, 0.014);
    let (r1, r2) = (2650.0, 1800.0);
    let m1 = r1 * d1 * d1 * d1;
    let m2 = r2 * d2 * d2 * d2;
    // Centre of mass at rest.
    let v1 = v * m2 / (m1 + m2);
    let v2 = -v * m1 / (m1 + m2);
    let mut prm = params(model);
    prm.impact_velocity_ref_m_s = v;
    let build = |gap: Real| {
        let mut p = Particles::new();
        p.push(init(Vec3::zeros(), Vec3::new(v1, 0.0, 0.0), d1, r1));
        p.push(init(
            Vec3::new(0.5 * (d1 + d2) + gap, 0.0, 0.0),
            Vec3::new(v2, 0.0, 0.0),
            d2,
            r2,
        ));
        DemSystem::new(p, vec![material(e)], vec![], prm.clone()).unwrap()
    };
    let dt = build(1.0).contact_time_step();
    let mut sys = build(v * dt * (3.0 + phase));
    let mut touched = false;
    run_until(&mut sys, dt, 100_000, |s, r| {
        touched |= r.n_contacts > 0;
        let p = s.particles();
        touched && r.n_contacts == 0 && p.x[1] - p.x[0] > 0.5 * (d1 + d2) + 2.0 * v * dt
    });
    let p = sys.particles();
    (p.u[1] - p.u[0]) / v
}

fn check(name: &str, model: ContactModel, f: fn(ContactModel, Real, Real, Real) -> Real) {
    let mut worst: Real = 0.0;
    for e in RESTITUTIONS {
        for v in SPEEDS {
            for ph in PHASES {
                let got = f(model, e, v, ph);
                let err = (got / e - 1.0).abs();
                worst = worst.max(err);
                assert!(
                    err < 0.01,
                    "{name} {model:?}: e {e}, v {v}, phase {ph}: measured {got} (error {err})"
                );
            }
        }
    }
    eprintln!("{name} {model:?}: worst relative error of e = {worst:.2e}");
}

#[test]
fn hertz_wall_collision_reproduces_restitution_within_one_percent() {
    check("wall", ContactModel::Hertz, wall_collision);
}

#[test]
fn hertz_pair_collision_reproduces_restitution_within_one_percent() {
    check("pair", ContactModel::Hertz, pair_collision);
}

#[test]
fn linear_wall_collision_reproduces_restitution_within_one_percent() {
    check("wall", ContactModel::LinearSpringDashpot, wall_collision);
}

#[test]
fn linear_pair_collision_reproduces_restitution_within_one_percent() {
    check("pair", ContactModel::LinearSpringDashpot, pair_collision);
}

#[test]
fn linear_collision_with_direct_stiffness_reproduces_restitution() {
    // Stiffness given directly instead of derived from E.
    for e in [0.3, 0.9] {
        let mut m = material(e);
        m.normal_stiffness_n_per_m = Some(2.0e4);
        let mut p = Particles::new();
        p.push(init(
            Vec3::new(0.0, 0.0, 0.0051),
            Vec3::new(0.0, 0.0, -0.5),
            0.01,
            2650.0,
        ));
        let wall = Wall::Plane {
            point: Vec3::zeros(),
            normal: Vec3::z(),
        }
        .with_material(0);
        let mut sys = DemSystem::new(
            p,
            vec![m],
            vec![wall],
            params(ContactModel::LinearSpringDashpot),
        )
        .unwrap();
        let dt = sys.contact_time_step();
        let mut touched = false;
        run_until(&mut sys, dt, 100_000, |s, r| {
            touched |= r.n_contacts > 0;
            touched && r.n_contacts == 0 && s.particles().z[0] > 0.006
        });
        let got = sys.particles().w[0] / 0.5;
        assert!((got / e - 1.0).abs() < 0.01, "e {e}: {got}");
    }
}
