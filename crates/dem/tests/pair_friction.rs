//! A friction set for one material pair ([`PairOverride`]) instead of the mixed
//! mean: a sphere on a plane inclined at 30 degrees, released at rest.
//! Rigid-body mechanics (e.g. Goldstein, or any dynamics text): it rolls without
//! slipping when `tan th <= 7/2 mu`, accelerating at `5/7 g sin th` along the slope;
//! otherwise it slides at `g (sin th - mu cos th)`. With rock and wall both at
//! mu = 0.5 the mixed pair rolls (0.577 <= 1.75); with the pair's friction set to
//! 0.1 it slides (0.577 > 0.35). Criterion: the acceleration along the slope
//! between 0.1 and 0.4 s within 1 % of the analytic one.

mod common;
use common::init;
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

const TH_DEG: Real = 30.0;
const D: Real = 0.014;

/// Acceleration along the slope of a sphere released on the inclined plane.
fn slope_acceleration(overrides: Vec<PairOverride>) -> Real {
    let th = TH_DEG.to_radians();
    let g = 9.81;
    let mut params = DemParams::default();
    params.gravity = Vec3::new(g * th.sin(), 0.0, -g * th.cos());
    params.pair_overrides = overrides;
    let rock = Material::new(6e7, 0.25, 0.5, 0.5, 0.0);
    let wall = Material::new(6e7, 0.25, 0.5, 0.5, 0.0);
    let mut p = Particles::new();
    p.push(init(Vec3::new(0.0, 0.0, 0.5 * D), Vec3::zeros(), D, 2650.0));
    let floor = Wall::Plane {
        point: Vec3::zeros(),
        normal: Vec3::z(),
    }
    .with_material(1);
    let mut sys = DemSystem::new(p, vec![rock, wall], vec![floor], params).unwrap();
    let mut u = [0.0; 2];
    for k in 1..=400 {
        sys.advance(1e-3).unwrap();
        if k == 100 {
            u[0] = sys.particles().velocity(0).x;
        }
    }
    u[1] = sys.particles().velocity(0).x;
    assert!(
        (sys.particles().position(0).z - 0.5 * D).abs() < 1e-3 * D,
        "stays on the plane (within the Hertz overlap under its weight)"
    );
    (u[1] - u[0]) / 0.3
}

#[test]
fn a_pair_friction_below_the_mixed_one_turns_rolling_into_sliding_at_the_analytic_rates() {
    let th = TH_DEG.to_radians();
    let g = 9.81;
    let rolling = 5.0 / 7.0 * g * th.sin();
    let mixed = slope_acceleration(Vec::new());
    assert!(
        (mixed / rolling - 1.0).abs() < 0.01,
        "mixed mu = 0.5 rolls: {mixed} against {rolling}"
    );
    let set = PairOverride {
        materials: [0, 1],
        sliding_friction: Some(0.1),
        ..Default::default()
    };
    let sliding = g * (th.sin() - 0.1 * th.cos());
    let slid = slope_acceleration(vec![set.clone()]);
    eprintln!("rolling {mixed:.5} (analytic {rolling:.5}), sliding {slid:.5} (analytic {sliding:.5}) m/s^2");
    assert!(
        (slid / sliding - 1.0).abs() < 0.01,
        "pair mu = 0.1 slides: {slid} against {sliding}"
    );
    // the same pair named the other way round is the same pair
    let reversed = PairOverride {
        materials: [1, 0],
        ..set
    };
    assert_eq!(slope_acceleration(vec![reversed]), slid);
}

#[test]
fn a_pair_override_naming_an_unknown_material_or_a_bad_value_is_refused() {
    let mut p = Particles::new();
    p.push(init(Vec3::new(0.0, 0.0, 0.5), Vec3::zeros(), D, 2650.0));
    for (o, field) in [
        (
            PairOverride {
                materials: [0, 2],
                ..Default::default()
            },
            "pair_overrides.materials",
        ),
        (
            PairOverride {
                materials: [0, 0],
                sliding_friction: Some(-0.1),
                ..Default::default()
            },
            "pair_overrides.sliding_friction",
        ),
        (
            PairOverride {
                materials: [0, 0],
                restitution: Some(1.5),
                ..Default::default()
            },
            "pair_overrides.restitution",
        ),
    ] {
        let mut params = DemParams::default();
        params.pair_overrides = vec![o];
        let e = DemSystem::new(p.clone(), vec![Material::default()], vec![], params)
            .err()
            .expect("refused");
        let msg = e.to_string();
        assert!(msg.contains(field), "{field}: {msg}");
    }
}
