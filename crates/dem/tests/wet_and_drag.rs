//! Coupling-facing physics: wet restitution (Legendre et al. 2006, thesis eq.
//! 3.11-3.12), the implicit drag slot (Su/Sp split) and added mass.

mod common;
use common::init;
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

const RHO_P: Real = 7800.0;
const RHO_F: Real = 935.0;
const MU: Real = 0.0100;
const D: Real = 0.003;
const E_DRY: Real = 0.97;

fn wet_params(model: ContactModel, v: Real) -> DemParams {
    let mut p = DemParams::default();
    p.gravity = Vec3::zeros();
    p.contact_model = model;
    p.impact_velocity_ref_m_s = v;
    p.wet_restitution = Some(WetRestitution::new(RHO_F, MU));
    p
}

fn steel() -> Material {
    Material::new(2.4e11, 0.3, E_DRY, 0.0, 0.0)
}

/// Wall collision at speed `v`, optionally with the added mass in the slot.
fn wall_bounce(model: ContactModel, v: Real, added_mass: bool) -> Real {
    let mut p = Particles::new();
    p.push(init(
        Vec3::new(0.0, 0.0, 0.5 * D + 1e-5),
        Vec3::new(0.0, 0.0, -v),
        D,
        RHO_P,
    ));
    if added_mass {
        p.added_mass.as_mut_slice()[0] = 0.5 * RHO_F * std::f64::consts::PI / 6.0 * D.powi(3);
    }
    let wall = Wall::Plane {
        point: Vec3::zeros(),
        normal: Vec3::z(),
    }
    .with_material(0);
    let mut sys = DemSystem::new(p, vec![steel()], vec![wall], wet_params(model, v)).unwrap();
    let dt = sys.contact_time_step();
    let mut touched = false;
    for _ in 0..1_000_000 {
        let r = sys.advance(dt).unwrap();
        touched |= r.n_contacts > 0;
        if touched && r.n_contacts == 0 && sys.particles().z[0] > 0.5 * D + 2.0 * v * dt {
            return sys.particles().w[0] / v;
        }
    }
    panic!("no rebound");
}

#[test]
fn wall_collisions_in_a_viscous_fluid_follow_legendres_relation() {
    for model in [ContactModel::Hertz, ContactModel::LinearSpringDashpot] {
        for st in [20.0, 50.0, 161.1, 1000.0] {
            // St* = (rho_p + C_AM rho_f) d U / (9 mu)
            let v = st * 9.0 * MU / ((RHO_P + 0.5 * RHO_F) * D);
            let expected = E_DRY * (-35.0 / st).exp();
            for am in [false, true] {
                let e = wall_bounce(model, v, am);
                assert!(
                    (e / expected - 1.0).abs() < 0.01,
                    "{model:?} St* {st} (v {v:.4} m/s, added mass {am}): e = {e}, Legendre {expected}"
                );
            }
        }
    }
}

#[test]
fn gondret_case_gives_the_tabulated_wet_to_dry_ratio() {
    // refdata.md c: St* = 161.1 at u = 0.585 m/s, e/e_dry = 0.805.
    let e = wall_bounce(ContactModel::Hertz, 0.585, false);
    assert!(
        (e / E_DRY / 0.805 - 1.0).abs() < 0.01,
        "e/e_dry = {}",
        e / E_DRY
    );
}

#[test]
fn particle_pair_collisions_use_the_pair_stokes_number() {
    // Two equal spheres at relative speed u: St* = m*_AM u / (6 pi mu R*^2)
    // = 2 (rho_p + C_AM rho_f) d u / (9 mu).
    for st in [30.0, 200.0] {
        let u = st * 9.0 * MU / (2.0 * (RHO_P + 0.5 * RHO_F) * D);
        let mut p = Particles::new();
        p.push(init(Vec3::zeros(), Vec3::new(0.5 * u, 0.0, 0.0), D, RHO_P));
        p.push(init(
            Vec3::new(D + 2e-5, 0.0, 0.0),
            Vec3::new(-0.5 * u, 0.0, 0.0),
            D,
            RHO_P,
        ));
        let mut sys =
            DemSystem::new(p, vec![steel()], vec![], wet_params(ContactModel::Hertz, u)).unwrap();
        let dt = sys.contact_time_step();
        let mut touched = false;
        loop {
            let r = sys.advance(dt).unwrap();
            touched |= r.n_contacts > 0;
            let q = sys.particles();
            if touched && r.n_contacts == 0 && q.x[1] - q.x[0] > D + 2.0 * u * dt {
                break;
            }
        }
        let q = sys.particles();
        let e = (q.u[1] - q.u[0]) / u;
        let expected = E_DRY * (-35.0 / st).exp();
        assert!(
            (e / expected - 1.0).abs() < 0.01,
            "St* {st}: e = {e}, Legendre {expected}"
        );
    }
}

#[test]
fn implicit_drag_is_stable_when_the_response_time_is_far_below_the_step() {
    // Particle response time m/beta = 1e-6 s, step 1e-3 s: an explicit update
    // would explode; the implicit one relaxes monotonically to
    // u_drag + (m g + F)/beta.
    let d = 0.01;
    let mut p = Particles::new();
    p.push(init(
        Vec3::new(0.0, 0.0, 1.0),
        Vec3::new(3.0, 0.0, 0.0),
        d,
        2650.0,
    ));
    let m = p.mass(0);
    let beta = m / 1e-6;
    p.drag_coeff.as_mut_slice()[0] = beta;
    p.drag_u.as_mut_slice()[0] = 0.5;
    p.drag_w.as_mut_slice()[0] = -0.2;
    p.force_x.as_mut_slice()[0] = 0.1 * beta;
    let mut sys =
        DemSystem::new(p, vec![Material::default()], vec![], DemParams::default()).unwrap();
    let target = Vec3::new(0.5 + 0.1, 0.0, -0.2 - 9.81 * 1e-6);
    let mut u_prev = sys.particles().velocity(0);
    for _ in 0..5 {
        sys.advance(1e-3).unwrap();
        let u = sys.particles().velocity(0);
        // Each implicit kick is a convex combination of the old velocity and
        // the drag target: no overshoot, no growth.
        for k in 0..3 {
            let (lo, hi) = (u_prev[k].min(target[k]), u_prev[k].max(target[k]));
            assert!(
                u[k] >= lo - 1e-12 && u[k] <= hi + 1e-12,
                "component {k}: {} outside [{lo}, {hi}]",
                u[k]
            );
        }
        u_prev = u;
    }
    assert!(
        (u_prev - target).norm() < 1e-12,
        "steady drag velocity reached: {u_prev:?}"
    );
}

#[test]
fn drag_relaxation_converges_to_the_exponential_at_first_order() {
    // m_eff du/dt = beta (u_d - u) with added mass: u = u_d + (u0 - u_d) exp(-beta t / m_eff).
    // Each half kick is an implicit Euler step, so the error is first order in dt.
    let run = |dt: Real| -> Real {
        let d = 0.01;
        let mut p = Particles::new();
        p.push(init(Vec3::zeros(), Vec3::new(1.0, 0.0, 0.0), d, 2650.0));
        let m = p.mass(0);
        let am = 0.5 * 998.2 * std::f64::consts::PI / 6.0 * d.powi(3);
        p.added_mass.as_mut_slice()[0] = am;
        p.drag_coeff.as_mut_slice()[0] = (m + am) / 0.05;
        let mut prm = DemParams::default();
        prm.gravity = Vec3::zeros();
        prm.dt_fixed = Some(dt);
        let mut sys = DemSystem::new(p, vec![Material::default()], vec![], prm).unwrap();
        for _ in 0..100 {
            sys.advance(1e-3).unwrap();
        }
        sys.particles().u[0]
    };
    let exact = (-0.1f64 / 0.05).exp();
    let e1 = (run(2e-5) / exact - 1.0).abs();
    let e2 = (run(1e-5) / exact - 1.0).abs();
    assert!(e1 < 1e-3, "error {e1}");
    assert!(
        (e1 / e2 - 2.0).abs() < 0.05,
        "first-order convergence: {e1:e} -> {e2:e}"
    );
}

#[test]
fn added_mass_slows_the_response_to_a_force() {
    let d = 0.01;
    let mut p = Particles::new();
    p.push(init(Vec3::zeros(), Vec3::zeros(), d, 2650.0));
    let m = p.mass(0);
    p.added_mass.as_mut_slice()[0] = m;
    p.force_x.as_mut_slice()[0] = 2.0 * m;
    let mut prm = DemParams::default();
    prm.gravity = Vec3::zeros();
    let mut sys = DemSystem::new(p, vec![Material::default()], vec![], prm).unwrap();
    sys.advance(0.5).unwrap();
    // a = F / (m + m_a) = 1 m/s^2; gravity acts on m only (here zero).
    assert!((sys.particles().u[0] - 0.5).abs() < 1e-12);
    assert!((sys.particles().x[0] - 0.125).abs() < 1e-12);
}
