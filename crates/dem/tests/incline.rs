//! A sphere on a 30 degree incline (gravity rotated, plane z = 0):
//! * block-like sliding (rotation switched off, or rolling locked by a large
//!   rolling-resistance coefficient) accelerates at g (sin t - mu cos t);
//! * rolling without slip (mu large enough, no rolling resistance) accelerates
//!   at 5/7 g sin t, with omega R = u;
//!
//! within 1 %, for both contact models.

mod common;
use common::init;
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

const THETA_DEG: Real = 30.0;
const G: Real = 9.81;

/// Returns (acceleration along the slope, omega_y R / u at the end).
fn incline(model: ContactModel, mu: Real, mu_r: Real, rotation: bool) -> (Real, Real) {
    let th = THETA_DEG.to_radians();
    let d = 0.01;
    let mut p = Particles::new();
    p.push(init(Vec3::new(0.0, 0.0, 0.5 * d), Vec3::zeros(), d, 2650.0));
    let m = Material::new(1e8, 0.25, 0.5, mu, mu_r);
    let wall = Wall::Plane {
        point: Vec3::zeros(),
        normal: Vec3::z(),
    }
    .with_material(0);
    let mut prm = DemParams::default();
    prm.gravity = G * Vec3::new(th.sin(), 0.0, -th.cos());
    prm.contact_model = model;
    prm.rotation = rotation;
    prm.impact_velocity_ref_m_s = 0.1;
    let mut sys = DemSystem::new(p, vec![m], vec![wall], prm).unwrap();
    let dt = 1e-3;
    let mut u = Vec::new();
    for _ in 0..250 {
        sys.advance(dt).unwrap();
        u.push(sys.particles().u[0]);
    }
    let a = (u[249] - u[49]) / (200.0 * dt);
    let ratio = sys.particles().omega_y[0] * 0.5 * d / sys.particles().u[0];
    assert!(
        sys.particles().z[0] < 0.5 * d && sys.particles().z[0] > 0.49 * d,
        "stays on the plane"
    );
    eprintln!("{model:?} mu {mu} mu_r {mu_r} rotation {rotation}: a = {a:.5} m/s^2, omega R / u = {ratio:.5}");
    (a, ratio)
}

#[test]
fn block_sliding_without_rotation_accelerates_at_g_sin_minus_mu_cos() {
    let th = THETA_DEG.to_radians();
    let mu = 0.3;
    let expected = G * (th.sin() - mu * th.cos());
    for model in [ContactModel::Hertz, ContactModel::LinearSpringDashpot] {
        let (a, _) = incline(model, mu, 0.0, false);
        assert!(
            (a / expected - 1.0).abs() < 0.01,
            "{model:?}: a = {a}, expected {expected}"
        );
    }
}

#[test]
fn sliding_with_rolling_locked_by_rolling_resistance_accelerates_at_g_sin_minus_mu_cos() {
    let th = THETA_DEG.to_radians();
    let mu = 0.3;
    let expected = G * (th.sin() - mu * th.cos());
    for model in [ContactModel::Hertz, ContactModel::LinearSpringDashpot] {
        let (a, ratio) = incline(model, mu, 1.0, true);
        assert!(
            (a / expected - 1.0).abs() < 0.01,
            "{model:?}: a = {a}, expected {expected}"
        );
        assert!(
            ratio.abs() < 0.01,
            "{model:?}: the sphere must not roll (omega R / u = {ratio})"
        );
    }
}

#[test]
fn rolling_without_slip_accelerates_at_five_sevenths_g_sin() {
    let th = THETA_DEG.to_radians();
    let expected = 5.0 / 7.0 * G * th.sin();
    for model in [ContactModel::Hertz, ContactModel::LinearSpringDashpot] {
        let (a, ratio) = incline(model, 0.5, 0.0, true);
        assert!(
            (a / expected - 1.0).abs() < 0.01,
            "{model:?}: a = {a}, expected {expected}"
        );
        assert!(
            (ratio - 1.0).abs() < 0.01,
            "{model:?}: omega R / u = {ratio}"
        );
    }
}

#[test]
fn friction_too_small_to_roll_gives_slip_and_the_kinetic_friction_acceleration() {
    // mu < 2/7 tan(theta): the sphere slips while it spins up; its centre then
    // accelerates at g (sin t - mu cos t) too, which distinguishes slip from rolling.
    let th = THETA_DEG.to_radians();
    let mu = 0.1;
    let expected = G * (th.sin() - mu * th.cos());
    let (a, ratio) = incline(ContactModel::Hertz, mu, 0.0, true);
    assert!(
        (a / expected - 1.0).abs() < 0.01,
        "a = {a}, expected {expected}"
    );
    assert!(ratio < 0.9, "slipping: omega R / u = {ratio}");
}
