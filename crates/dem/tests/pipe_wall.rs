//! The analytic pipe is a thin wall seen from inside ([`Wall::Pipe`]):
//! * a particle beside the pipe, outside it (centre outside the radius, the
//!   sphere reaching across the wall surface), feels nothing: free flight,
//!   no contact, never pulled in (as in the tank around the immersed end of
//!   the inclined fall pipe);
//! * inside, collisions with the cylinder are unchanged: a radial collision
//!   returns the set restitution;
//! * the rim of the open mouth acts from outside too: a particle in the tank
//!   moving along the pipe into the lip bounces off it.

mod common;
use common::{init, material, params};
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

const R_PIPE: Real = 0.06;
const D: Real = 0.014;

/// The pipe of the inclined fall pipe scene: 60 degrees from the horizontal,
/// mouth (open, lower end) at `b`.
fn pipe(cap_a: bool) -> (Wall, Vec3, Vec3) {
    let th = 60f64.to_radians();
    let e = Vec3::new(th.cos(), 0.0, -th.sin());
    let a = Vec3::new(0.0, 0.0, 1.0);
    let b = a + 1.2 * e;
    (
        Wall::Pipe {
            a,
            b,
            radius: R_PIPE,
            cap_a,
            cap_b: false,
            openings: Vec::new(),
        },
        a,
        e,
    )
}

#[test]
fn particle_beside_the_pipe_outside_feels_nothing() {
    for cap_a in [false, true] {
        let (wall, a, e) = pipe(cap_a);
        // Below the pipe's lowest line, centre 0.3 R_p outside the radius (the
        // sphere reaches 0.7 R_p across the wall surface), mid-length.
        let down = {
            let g = Vec3::new(0.0, 0.0, -1.0);
            (g - g.dot(&e) * e).normalize()
        };
        let x0 = a + 0.6 * e + (R_PIPE + 0.15 * D) * down;
        let v0 = Vec3::new(0.02, 0.05, 0.1);
        let mut p = Particles::new();
        p.push(init(x0, v0, D, 2650.0));
        let mut sys = DemSystem::new(
            p,
            vec![Material::default()],
            vec![wall.with_material(0)],
            DemParams::default(),
        )
        .expect("a particle beside the pipe is valid");
        let g = sys.params().gravity;
        let mut t = 0.0;
        for _ in 0..50 {
            let r = sys.advance(1e-3).unwrap();
            t += 1e-3;
            assert_eq!(r.n_contacts, 0);
            let x = sys.particles().position(0);
            let free = x0 + v0 * t + 0.5 * g * t * t;
            assert!((x - free).norm() < 1e-12, "free flight: {x:?} vs {free:?}");
        }
    }
}

#[test]
fn radial_collision_inside_the_pipe_returns_the_set_restitution() {
    for e_set in [0.5, 0.9] {
        let (wall, a, e) = pipe(false);
        let side = Vec3::new(0.0, 1.0, 0.0);
        let v = 0.5;
        let x0 = a + 0.6 * e + (R_PIPE - 0.5 * D - 1e-4) * side;
        let mut p = Particles::new();
        p.push(init(x0, v * side, D, 2650.0));
        let mut sys = DemSystem::new(
            p,
            vec![material(e_set)],
            vec![wall.with_material(0)],
            params(ContactModel::Hertz),
        )
        .unwrap();
        let dt = sys.contact_time_step();
        let mut touched = false;
        for _ in 0..100_000 {
            let r = sys.advance(dt).unwrap();
            touched |= r.n_contacts > 0;
            let y = sys.particles().position(0).dot(&side);
            if touched && r.n_contacts == 0 && y < R_PIPE - 0.5 * D - 2.0 * v * dt {
                break;
            }
        }
        let got = -sys.particles().velocity(0).dot(&side) / v;
        assert!(
            (got / e_set - 1.0).abs() < 0.01,
            "e {e_set}: measured {got}"
        );
        // The rebound is radial: nothing along the axis.
        assert!(sys.particles().velocity(0).dot(&e).abs() < 1e-9 * v);
    }
}

#[test]
fn particle_outside_next_to_the_mouth_bounces_off_the_lip() {
    let (wall, a, e) = pipe(false);
    let b = a + 1.2 * e;
    let side = Vec3::new(0.0, 1.0, 0.0);
    // Beyond the mouth, just outside the radius (the rim at the sphere's
    // centre line), moving back along the pipe into the lip.
    let v = 0.3;
    let x0 = b + 0.5 * D * 1.01 * e + (R_PIPE + 0.2 * D) * side;
    let mut p = Particles::new();
    p.push(init(x0, -v * e, D, 2650.0));
    let mut sys = DemSystem::new(
        p,
        vec![material(0.5)],
        vec![wall.with_material(0)],
        params(ContactModel::Hertz),
    )
    .unwrap();
    let mut touched = false;
    for _ in 0..200 {
        let r = sys.advance(1e-4).unwrap();
        touched |= r.n_contacts > 0;
    }
    assert!(touched, "the lip was hit");
    let u = sys.particles().velocity(0);
    assert!(u.dot(&e) > 0.0, "bounced back out of the lip: {u:?}");
    assert!(u.dot(&side) > 0.0, "and away from the pipe: {u:?}");
    let x = sys.particles().position(0) - a;
    let r = (x - x.dot(&e) * e).norm();
    assert!(r > R_PIPE, "never pulled into the pipe");
}
