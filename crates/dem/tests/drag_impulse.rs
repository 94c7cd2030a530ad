//! The exact implicit-drag impulse of [`DemSystem::drag_impulse`]:
//! * a free particle with constant `beta`, `u_drag`, external force, added
//!   mass and gravity: the impulse equals an independent integration of the
//!   kicks and `m_eff (u_end - u_start) - (F_ext + m g) dt` to round-off;
//! * colliding particles (pair contacts): the total momentum change equals
//!   the external plus drag impulses (contacts cancel);
//! * removed particles are dropped, inserted ones start at zero, and nothing
//!   is reported without drag.

mod common;
use common::{init, material};
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

fn imp(sys: &DemSystem, i: usize) -> Vec3 {
    let j = sys.drag_impulse();
    Vec3::new(j[0][i], j[1][i], j[2][i])
}

/// One 10 mm rock with constant coupling slots.
fn free_particle(dt_fixed: Real) -> (DemSystem, Real, Real, Vec3, Vec3) {
    let d = 0.01;
    let mut p = Particles::new();
    p.push(init(
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(0.3, -0.1, 0.2),
        d,
        2650.0,
    ));
    let m = p.mass(0);
    let am = 0.5 * 998.2 * std::f64::consts::PI / 6.0 * d.powi(3);
    let beta = (m + am) / 0.004;
    let ud = Vec3::new(0.05, 0.4, -0.25);
    let fext = Vec3::new(1e-3, -2e-3, 4e-3);
    p.added_mass.as_mut_slice()[0] = am;
    p.drag_coeff.as_mut_slice()[0] = beta;
    p.drag_u.as_mut_slice()[0] = ud.x;
    p.drag_v.as_mut_slice()[0] = ud.y;
    p.drag_w.as_mut_slice()[0] = ud.z;
    p.force_x.as_mut_slice()[0] = fext.x;
    p.force_y.as_mut_slice()[0] = fext.y;
    p.force_z.as_mut_slice()[0] = fext.z;
    let mut prm = DemParams::default();
    prm.dt_fixed = Some(dt_fixed);
    let sys = DemSystem::new(p, vec![Material::default()], vec![], prm).unwrap();
    (sys, m, am, ud, fext)
}

#[test]
fn free_particle_impulse_matches_independent_kicks_and_momentum_balance() {
    let (mut sys, m, am, ud, fext) = free_particle(2.3e-5);
    let me = m + am;
    let beta = sys.particles().drag_coeff[0];
    let g = sys.params().gravity;
    let dt_outer = 1e-3;
    let mut u_ref = sys.particles().velocity(0);
    for step in 0..20 {
        let u0 = sys.particles().velocity(0);
        let r = sys.advance(dt_outer).unwrap();
        let u1 = sys.particles().velocity(0);
        let j = imp(&sys, 0);
        // Independent integration: 2 n implicit half kicks of h = dt/2.
        let h = 0.5 * r.dt_sub;
        let f = fext + m * g;
        let mut j_ref = Vec3::zeros();
        for _ in 0..2 * r.substeps {
            u_ref = (me * u_ref + h * (f + beta * ud)) / (me + h * beta);
            j_ref += h * beta * (ud - u_ref);
        }
        let scale = me * u1.norm().max(u0.norm()) + f.norm() * dt_outer + j.norm();
        assert!(
            (u1 - u_ref).norm() < 1e-13 * u1.norm().max(1.0),
            "step {step}: velocity {u1:?} vs {u_ref:?}"
        );
        assert!(
            (j - j_ref).norm() < 1e-13 * scale,
            "step {step}: impulse {j:?} vs independent {j_ref:?}"
        );
        let balance = me * (u1 - u0) - f * dt_outer;
        assert!(
            (j - balance).norm() < 1e-13 * scale,
            "step {step}: impulse {j:?} vs momentum balance {balance:?}"
        );
        assert!(j.norm() > 1e-6 * scale, "drag acted: {j:?}");
    }
}

#[test]
fn colliding_particles_total_momentum_is_external_plus_drag_impulse() {
    // A row of particles with different sizes, densities, drag and added mass,
    // pushed together by their drag targets; many pair contacts, no walls.
    let mut p = Particles::new();
    let n = 12;
    for k in 0..n {
        let d = 0.008 + 0.0005 * (k % 5) as Real;
        let rho = 2000.0 + 150.0 * (k % 3) as Real;
        let x = 0.0105 * k as Real;
        let vx = if k % 2 == 0 { 0.2 } else { -0.2 };
        p.push(init(
            Vec3::new(x, 0.0003 * (k % 4) as Real, 0.0),
            Vec3::new(vx, 0.01 * k as Real, 0.0),
            d,
            rho,
        ));
    }
    let mut masses = Vec::new();
    for k in 0..n {
        let m = p.mass(k);
        let am = 0.5 * 998.2 * p.volume(k);
        masses.push(m + am);
        p.added_mass.as_mut_slice()[k] = am;
        p.drag_coeff.as_mut_slice()[k] = if k % 4 == 3 {
            0.0
        } else {
            m / (0.002 + 0.001 * k as Real)
        };
        let c = 0.0105 * 0.5 * (n - 1) as Real;
        p.drag_u.as_mut_slice()[k] = 2.0 * (c - p.x[k]);
        p.drag_v.as_mut_slice()[k] = -0.05;
        p.force_z.as_mut_slice()[k] = 1e-4 * k as Real;
    }
    let mut prm = DemParams::default();
    prm.gravity = Vec3::new(0.0, -3.0, -9.81);
    let mut mat = material(0.5);
    mat.sliding_friction = 0.4;
    let mut sys = DemSystem::new(p, vec![mat], vec![], prm).unwrap();
    let g = sys.params().gravity;
    let (mut contacts, mut active, mut worst) = (0usize, 0usize, 0.0 as Real);
    let c = 0.0105 * 0.5 * (n - 1) as Real;
    for _ in 0..60 {
        // Drag targets towards the middle of the row, updated like the coupling would.
        let xs = sys.particles().x.as_slice().to_vec();
        let slots = sys.coupling_mut();
        for (u, x) in slots.drag_u.as_mut_slice().iter_mut().zip(&xs) {
            *u = 20.0 * (c - x);
        }
        let q = sys.particles();
        let p0: Vec3 = (0..n).map(|i| masses[i] * q.velocity(i)).sum();
        let fext: Vec3 = (0..n)
            .map(|i| q.mass(i) * g + Vec3::new(q.force_x[i], q.force_y[i], q.force_z[i]))
            .sum();
        let dt = 1e-3;
        let r = sys.advance(dt).unwrap();
        contacts += r.n_new_contacts;
        active += r.n_particle_contacts;
        let q = sys.particles();
        let p1: Vec3 = (0..n).map(|i| masses[i] * q.velocity(i)).sum();
        let jd: Vec3 = (0..n).map(|i| imp(&sys, i)).sum();
        let jabs: Real = (0..n).map(|i| imp(&sys, i).norm()).sum();
        let scale = (0..n)
            .map(|i| masses[i] * q.velocity(i).norm())
            .sum::<Real>()
            + jabs;
        let err = (p1 - p0 - fext * dt - jd).norm();
        worst = worst.max(err / scale);
        assert!(
            err < 1e-12 * scale,
            "momentum balance off by {err:e} (scale {scale:e})"
        );
    }
    eprintln!("{contacts} collisions, {active} contact-steps, worst relative balance {worst:.1e}");
    assert!(
        contacts >= 5 && active >= 100,
        "the particles collided ({contacts} collisions, {active} contact-steps)"
    );
}

#[test]
fn impulse_follows_removal_and_insertion_and_is_zero_without_drag() {
    let mut p = Particles::new();
    for k in 0..3 {
        p.push(init(
            Vec3::new(0.1 * k as Real, 0.0, 0.5),
            Vec3::zeros(),
            0.01,
            2650.0,
        ));
    }
    for k in 0..3 {
        p.drag_coeff.as_mut_slice()[k] = 0.01 * (k + 1) as Real;
    }
    let mut sys =
        DemSystem::new(p, vec![Material::default()], vec![], DemParams::default()).unwrap();
    // Remove the middle particle at the end of the advance, insert one.
    sys.add_remover(Remover {
        region: Region::Box {
            min: Vec3::new(0.05, -1.0, -1.0),
            max: Vec3::new(0.15, 1.0, 1.0),
        },
    })
    .unwrap();
    let mut ins = Inserter::new(
        Region::Box {
            min: Vec3::new(1.0, 0.0, 0.0),
            max: Vec3::new(1.1, 0.1, 0.1),
        },
        1e3,
        SizeDistribution::Constant(0.01),
        2650.0,
        0,
        Vec3::zeros(),
        7,
    );
    ins.end_time = Some(1.5e-3);
    sys.add_inserter(ins).unwrap();
    let u0: Vec<Vec3> = (0..3).map(|i| sys.particles().velocity(i)).collect();
    let r = sys.advance(1e-3).unwrap();
    assert_eq!(r.removed, 1);
    assert!(r.inserted >= 1);
    let q = sys.particles();
    let j = sys.drag_impulse();
    assert!(j.iter().all(|c| c.len() == q.len()));
    let g = sys.params().gravity;
    for (new, old) in [(0usize, 0usize), (1, 2)] {
        let m = q.mass(new);
        let expect = m * (q.velocity(new) - u0[old]) - m * g * 1e-3;
        let got = imp(&sys, new);
        assert!(
            (got - expect).norm() < 1e-12 * (m * 9.81e-3),
            "particle {new}: {got:?} vs {expect:?}"
        );
        assert!(got.z > 0.0, "drag opposes the fall");
    }
    for i in 2..q.len() {
        assert_eq!(imp(&sys, i), Vec3::zeros(), "inserted particle {i}");
    }
    // Without any drag the impulse is zero (and nothing is accumulated).
    sys.coupling_mut()
        .drag_coeff
        .as_mut_slice()
        .iter_mut()
        .for_each(|b| *b = 0.0);
    sys.advance(1e-3).unwrap();
    let n = sys.particles().len();
    let j = sys.drag_impulse();
    assert!(j
        .iter()
        .all(|c| c.len() == n && c.iter().all(|&v| v == 0.0)));
}
