//! The elliptic pipe wall ([`Wall::EllipticPipe`]) against geometry worked
//! out by hand:
//! * a rock pressed against the flank is pushed back along the ellipse's
//!   normal `(x / a^2, y / b^2)` at the contact point, not towards the axis;
//! * a rock dropped into a horizontal pipe whose short semi-axis is vertical
//!   comes to rest on the lowest line (up to where rolling resistance can
//!   hold it), its centre the radius less the Hertz overlap under its weight
//!   from the wall (the distance to the ellipse found by brute force);
//! * with equal semi-axes it is the circular pipe, contact for contact.

mod common;
use common::{init, material, params};
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

const D: Real = 0.014;
const A: Real = 0.06; // along y
const B: Real = 0.04; // along z

/// A horizontal pipe along x, semi-axis A along y and B along z, both ends closed.
fn elliptic(a: Real, b: Real) -> Wall {
    Wall::EllipticPipe {
        a: Vec3::new(0.0, 0.0, 0.0),
        b: Vec3::new(1.0, 0.0, 0.0),
        semi_axes: [a, b],
        major: Vec3::new(0.3, 1.0, 0.0), // its part across the axis is y
        cap_a: true,
        cap_b: true,
    }
}

#[test]
fn a_rock_on_the_flank_is_pushed_back_along_the_ellipse_normal() {
    for t in [0.3f64, 0.9, 1.3, 2.2] {
        // wall point at parameter t, its outward unit normal
        let (qy, qz) = (A * t.cos(), B * t.sin());
        let n = Vec3::new(0.0, qy / (A * A), qz / (B * B)).normalize();
        let overlap = 2e-5;
        let x0 = Vec3::new(0.5, qy, qz) - (0.5 * D - overlap) * n;
        let mut p = Particles::new();
        p.push(init(x0, Vec3::zeros(), D, 2650.0));
        let mut sys = DemSystem::new(
            p,
            vec![material(0.5)],
            vec![elliptic(A, B).with_material(0)],
            params(ContactModel::Hertz),
        )
        .unwrap();
        sys.advance(1e-6).unwrap();
        let v = sys.particles().velocity(0);
        assert!(v.norm() > 0.0, "the overlap must push (t = {t})");
        let dir = v.normalize();
        // pushed inwards along -n; the radial direction differs by up to 25 degrees here
        assert!(
            (dir + n).norm() < 1e-9,
            "t = {t}: pushed along {dir:?}, normal {n:?}"
        );
        let radial = Vec3::new(0.0, qy, qz).normalize();
        if (n - radial).norm() > 1e-3 {
            assert!((dir + radial).norm() > 1e-4);
        }
    }
}

#[test]
fn a_rock_dropped_into_a_horizontal_elliptic_pipe_rests_on_its_lowest_line() {
    let mu_r = 0.02;
    let mut m = Material::new(6e7, 0.25, 0.5, 0.5, mu_r);
    m.normal_stiffness_n_per_m = None;
    let x0 = Vec3::new(0.5, 0.03, 0.0); // off to the side, at the axis height
    let mut p = Particles::new();
    p.push(init(x0, Vec3::zeros(), D, 2650.0));
    let mut sys = DemSystem::new(
        p,
        vec![m],
        vec![elliptic(A, B).with_material(0)],
        DemParams::default(),
    )
    .unwrap();
    for _ in 0..4000 {
        sys.advance(1e-3).unwrap();
    }
    let x = sys.particles().position(0);
    let v = sys.particles().velocity(0);
    assert!(v.norm() < 1e-3, "at rest: {v:?}");
    // rolling resistance holds a rock where the wall's slope b y / a^2 is below about mu_r R* / r
    let y_max = 2.0 * mu_r * A * A / B;
    assert!(
        x.y.abs() < y_max,
        "on the lowest line: y = {} (rolling friction holds it within {y_max:.2e})",
        x.y
    );
    // Its centre is r less the Hertz overlap under its weight from the wall (wall contacts
    // take R* = r: ifprs_dem::material); the distance to the ellipse by brute force over 200k points
    let r = 0.5 * D;
    let e_star = 6e7 / (2.0 * (1.0 - 0.25 * 0.25));
    let weight = 2650.0 * std::f64::consts::PI / 6.0 * D.powi(3) * 9.81;
    let delta = (weight / (4.0 / 3.0 * e_star * r.sqrt())).powf(2.0 / 3.0);
    let dist = (0..200_000)
        .map(|k| {
            let t = k as Real / 200_000.0 * std::f64::consts::TAU;
            (x.y - A * t.cos()).hypot(x.z - B * t.sin())
        })
        .fold(Real::INFINITY, Real::min);
    assert!(
        x.z < -(B - r) + 1e-4,
        "below the axis on the lower wall: z = {}",
        x.z
    );
    assert!(
        (dist - (r - delta)).abs() < 0.1 * delta,
        "distance to the wall {dist:.6e} against r - overlap {:.6e} (overlap {delta:.3e})",
        r - delta
    );
}

#[test]
fn equal_semi_axes_give_the_circular_pipe() {
    let circle = Wall::Pipe {
        a: Vec3::new(0.0, 0.0, 0.0),
        b: Vec3::new(1.0, 0.0, 0.0),
        radius: A,
        cap_a: true,
        cap_b: true,
        openings: Vec::new(),
    };
    let mut rng = ifprs_core::rng::Rng::new(2);
    let mut init_p = Vec::new();
    for _ in 0..200 {
        let th = rng.uniform_in(0.0, std::f64::consts::TAU);
        let rr = rng.uniform_in(0.0, A - 0.5 * D);
        let x = rng.uniform_in(0.5 * D, 1.0 - 0.5 * D);
        init_p.push(Vec3::new(x, rr * th.cos(), rr * th.sin()));
    }
    let run = |w: Wall| {
        let mut p = Particles::new();
        for (k, &x) in init_p.iter().enumerate() {
            // spread along x so that they do not touch each other
            let x = Vec3::new(k as Real * 0.9 / 200.0 + 0.05, x.y, x.z);
            p.push(init(x, Vec3::new(0.0, 0.3, -0.2), 0.004, 2650.0));
        }
        let mut sys = DemSystem::new(
            p,
            vec![material(0.5)],
            vec![w.with_material(0)],
            DemParams::default(),
        )
        .unwrap();
        for _ in 0..300 {
            sys.advance(1e-3).unwrap();
        }
        (0..init_p.len())
            .map(|i| sys.particles().position(i))
            .collect::<Vec<_>>()
    };
    let (c, e) = (run(circle), run(elliptic(A, A)));
    for (p, q) in c.iter().zip(&e) {
        assert!((p - q).norm() < 1e-9, "{p:?} {q:?}");
    }
}
