//! Conservation laws.
//! * A perfectly elastic (e = 1, mu = 0) gas of polydisperse spheres in a box
//!   conserves kinetic energy to 1e-6 relative over more than 10^4 collisions.
//! * Every pair collision, with friction, rolling resistance, spin and
//!   oblique impact, conserves linear momentum and angular momentum about a
//!   fixed point (orbital r x p plus spin I omega), randomised over sizes,
//!   densities, speeds, impact parameters and spins, for both contact models,
//!   to rounding (1e-11 of the momentum scale; a missing lever-arm term or an
//!   unequal pair force shows up at 1e-5 or more).

mod common;
use common::*;
use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

#[test]
fn elastic_gas_in_a_box_conserves_kinetic_energy_over_ten_thousand_collisions() {
    let mut rng = Rng::new(2024);
    let l = 0.06;
    let mut p = Particles::new();
    let mut placed: Vec<(Vec3, Real)> = Vec::new();
    while placed.len() < 40 {
        let d = rng.uniform_in(0.006, 0.010);
        let c = Vec3::new(
            rng.uniform_in(d, l - d),
            rng.uniform_in(d, l - d),
            rng.uniform_in(d, l - d),
        );
        if placed
            .iter()
            .any(|(q, dq)| (q - c).norm() < 0.5 * (d + dq) + 1e-4)
        {
            continue;
        }
        placed.push((c, d));
        let v = Vec3::new(rng.normal(), rng.normal(), rng.normal());
        p.push(init(c, v, d, rng.uniform_in(1000.0, 3000.0)));
    }
    let mut m = Material::new(1e8, 0.3, 1.0, 0.0, 0.0);
    m.normal_stiffness_n_per_m = Some(2.0e4);
    let walls = vec![Wall::Box {
        min: Vec3::zeros(),
        max: Vec3::repeat(l),
        inside: true,
    }
    .with_material(0)];
    let mut prm = params(ContactModel::LinearSpringDashpot);
    prm.collision_resolution_steps = 300;
    let mut sys = DemSystem::new(p, vec![m], walls, prm).unwrap();
    let ke0 = sys.kinetic_energy();
    let mut collisions = 0usize;
    let dt = 2e-3;
    let mut last = None;
    while collisions < 10_000 {
        let r = sys.advance(dt).unwrap();
        collisions += r.n_new_contacts;
        last = Some(r);
    }
    // Finish at an instant without any contact (no energy stored in springs).
    let mut r = last.unwrap();
    let dt_sub = r.dt_sub;
    while r.n_contacts > 0 {
        r = sys.advance(dt_sub).unwrap();
    }
    let ke1 = sys.kinetic_energy();
    let rel = (ke1 / ke0 - 1.0).abs();
    eprintln!("{collisions} collisions, relative KE change {rel:.2e}");
    assert!(
        rel < 1e-6,
        "relative KE change {rel:e} after {collisions} collisions"
    );
    assert!(sys.particles().u.as_slice().iter().all(|u| u.is_finite()));
}

fn pair_case(rng: &mut Rng, model: ContactModel) -> (Real, Real) {
    let d1 = rng.uniform_in(0.005, 0.02);
    let d2 = rng.uniform_in(0.005, 0.02);
    let rho1 = rng.uniform_in(1000.0, 8000.0);
    let rho2 = rng.uniform_in(1000.0, 8000.0);
    let speed = rng.uniform_in(0.05, 3.0);
    let b = rng.uniform_in(0.0, 0.9) * 0.5 * (d1 + d2);
    let dir = Vec3::new(rng.normal(), rng.normal(), rng.normal()).normalize();
    let side = ifprs_core::math::any_perpendicular(dir);
    let origin = Vec3::new(
        rng.uniform_in(-1.0, 1.0),
        rng.uniform_in(-1.0, 1.0),
        rng.uniform_in(-1.0, 1.0),
    );
    let x1 = origin;
    let x2 = origin + dir * (0.5 * (d1 + d2) + 0.002) + side * b;
    let v1 =
        dir * speed * rng.uniform() + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.1;
    let v2 =
        -dir * speed * rng.uniform() + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.1;
    let w1 = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 30.0;
    let w2 = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 30.0;
    let mut p = Particles::new();
    p.push(ParticleInit {
        position: x1,
        velocity: v1 + dir * 0.2,
        angular_velocity: w1,
        diameter: d1,
        density: rho1,
        material: 0,
    });
    p.push(ParticleInit {
        position: x2,
        velocity: v2 - dir * 0.2,
        angular_velocity: w2,
        diameter: d2,
        density: rho2,
        material: 0,
    });
    let m = Material::new(
        rng.uniform_in(1e7, 1e9),
        0.25,
        rng.uniform_in(0.3, 1.0),
        0.5,
        0.2,
    );
    let mut sys = DemSystem::new(p, vec![m], vec![], params(model)).unwrap();
    let fixed = Vec3::new(0.3, -0.2, 0.1);
    let p0 = sys.particles().momentum();
    let l0 = sys.particles().angular_momentum(fixed);
    let p_scale: Real = (0..2)
        .map(|i| sys.particles().mass(i) * sys.particles().velocity(i).norm())
        .sum();
    let l_scale: Real = (0..2)
        .map(|i| {
            let q = sys.particles();
            ((q.position(i) - fixed).cross(&(q.mass(i) * q.velocity(i)))).norm()
                + q.inertia(i) * q.angular_velocity(i).norm()
        })
        .sum();
    let dt = sys.contact_time_step();
    let mut touched = false;
    for _ in 0..20_000 {
        let r = sys.advance(dt).unwrap();
        touched |= r.n_contacts > 0;
        if touched && r.n_contacts == 0 {
            break;
        }
    }
    let dp = (sys.particles().momentum() - p0).norm() / p_scale;
    let dl = (sys.particles().angular_momentum(fixed) - l0).norm() / l_scale;
    (dp, dl)
}

#[test]
fn every_pair_collision_conserves_linear_and_angular_momentum() {
    let mut rng = Rng::new(7);
    for model in [ContactModel::Hertz, ContactModel::LinearSpringDashpot] {
        let mut worst: (Real, Real) = (0.0, 0.0);
        for case in 0..150 {
            let (dp, dl) = pair_case(&mut rng, model);
            // Rounding level: the state is summed over ~10^3 steps at 1e-16 each.
            assert!(
                dp < 1e-11,
                "{model:?} case {case}: relative momentum change {dp:e}"
            );
            assert!(
                dl < 1e-11,
                "{model:?} case {case}: relative angular momentum change {dl:e}"
            );
            worst = (worst.0.max(dp), worst.1.max(dl));
        }
        eprintln!(
            "{model:?}: worst relative change of p {:.1e}, of L {:.1e}",
            worst.0, worst.1
        );
    }
}

#[test]
fn friction_changes_spin_so_the_angular_momentum_test_is_not_vacuous() {
    // An oblique frictional collision must transfer angular momentum between
    // orbit and spin; check that spin really changed.
    let mut p = Particles::new();
    p.push(init(Vec3::zeros(), Vec3::new(1.0, 0.0, 0.0), 0.01, 2500.0));
    p.push(init(
        Vec3::new(0.0105, 0.005, 0.0),
        Vec3::zeros(),
        0.01,
        2500.0,
    ));
    let m = Material::new(1e8, 0.25, 0.5, 0.5, 0.0);
    let mut sys = DemSystem::new(p, vec![m], vec![], params(ContactModel::Hertz)).unwrap();
    let dt = sys.contact_time_step();
    for _ in 0..2000 {
        sys.advance(dt).unwrap();
    }
    assert!(sys.particles().angular_velocity(0).norm() > 1.0);
}
