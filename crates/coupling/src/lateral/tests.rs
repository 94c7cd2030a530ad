//! Unit tests (formula at known values) and property tests (invariants over
//! many seeded random inputs) of the lateral and shape models.

use super::*;
use crate::forces::{DragModel, FluidProps};
use crate::geometry::{curl, CellGeometry};
use ifprs_core::math::vec3;

const WATER: FluidProps = FluidProps {
    density: 998.2,
    kinematic_viscosity: 1.0035e-6,
};

fn rel(a: Real, b: Real) -> Real {
    (a - b).abs() / b.abs().max(1e-300)
}

fn random_vec(r: &mut Rng, scale: Real) -> Vec3 {
    Vec3::new(
        r.uniform_in(-1.0, 1.0),
        r.uniform_in(-1.0, 1.0),
        r.uniform_in(-1.0, 1.0),
    ) * scale
}

fn random_vec_in(r: &mut Rng, lo: Real, hi: Real) -> Vec3 {
    let s = r.uniform_in(lo, hi);
    random_vec(r, s)
}

// ---------------------------------------------------------------- Magnus

#[test]
fn rubinow_keller_magnus_force_is_pi_over_eight_d_cubed_rho_w_cross_omega() {
    let d = 0.014;
    let w = vec3(0.3, -0.1, 0.8);
    let om = vec3(20.0, 5.0, -3.0);
    let f = magnus_force(MagnusCoefficient::RubinowKeller, &WATER, d, w, om);
    let exact = PI / 8.0 * d * d * d * WATER.density * w.cross(&om);
    assert!((f - exact).norm() <= 1e-12 * exact.norm(), "{f} vs {exact}");
}

#[test]
fn lukerchenko_coefficient_takes_the_values_quoted_in_the_thesis() {
    assert!(rel(lukerchenko_cm(0.0), 0.048) < 1e-12);
    assert!(rel(lukerchenko_cm(3.5), 0.023) < 1e-12);
    assert!(rel(lukerchenko_cm(5.0), 0.014) < 1e-12);
    assert!(rel(lukerchenko_cm(10.0), 0.007) < 1e-12);
    // C_L = (8/3) Gamma C_M: at Gamma = 1, C_M = 0.048 - 0.025/3.5
    let cm = 0.048 - 0.025 / 3.5;
    assert!(
        rel(
            magnus_lift_coefficient(MagnusCoefficient::Lukerchenko, 1.0, 1e4),
            8.0 / 3.0 * cm
        ) < 1e-12
    );
    // continuous at the joints
    for g in [3.5, 5.0] {
        assert!((lukerchenko_cm(g - 1e-9) - lukerchenko_cm(g + 1e-9)).abs() < 1e-8);
    }
}

#[test]
fn oesterle_coefficient_tends_to_rubinow_keller_at_low_re_and_to_045_at_high_re() {
    let k = MagnusCoefficient::OesterleBuiDinh;
    assert!(rel(magnus_lift_coefficient(k, 0.8, 1e-8), 1.6) < 1e-6);
    assert!((magnus_lift_coefficient(k, 0.8, 1e6) - 0.45).abs() < 1e-9);
}

#[test]
fn a_backspinning_particle_moving_forward_in_still_water_is_lifted() {
    // particle moving +x, backspin (top surface moving -x): Omega = -y, lift +z
    let f = magnus_force(
        MagnusCoefficient::Lukerchenko,
        &WATER,
        0.014,
        vec3(-0.8, 0.0, 0.0),
        vec3(0.0, -100.0, 0.0),
    );
    assert!(f.z > 0.0 && f.x.abs() < 1e-15 && f.y.abs() < 1e-15, "{f}");
}

#[test]
fn magnus_force_is_perpendicular_to_slip_and_spin_for_random_inputs() {
    let mut r = Rng::new(81);
    for kind in [
        MagnusCoefficient::Lukerchenko,
        MagnusCoefficient::RubinowKeller,
        MagnusCoefficient::OesterleBuiDinh,
    ] {
        for _ in 0..2000 {
            let d = r.uniform_in(0.001, 0.05);
            let w = random_vec_in(&mut r, 1e-3, 3.0);
            let om = random_vec_in(&mut r, 1e-2, 500.0);
            let f = magnus_force(kind, &WATER, d, w, om);
            let fn_ = f.norm();
            assert!(fn_.is_finite() && fn_ > 0.0);
            assert!(f.dot(&w).abs() <= 1e-10 * fn_ * w.norm(), "{kind:?}");
            assert!(f.dot(&om).abs() <= 1e-10 * fn_ * om.norm(), "{kind:?}");
            // the magnitude is 1/2 C_L rho A |w|^2 sin(angle between w and Omega)
            let gamma = om.norm() * d / (2.0 * w.norm());
            let cl = magnus_lift_coefficient(kind, gamma, w.norm() * d / WATER.kinematic_viscosity);
            let sin = w.cross(&om).norm() / (w.norm() * om.norm());
            let expect = 0.5 * cl * WATER.density * PI * d * d / 4.0 * w.norm_squared() * sin;
            assert!(rel(fn_, expect) < 1e-10);
        }
    }
}

// ------------------------------------------------------ rotational drag

#[test]
fn rotational_drag_at_low_spin_reynolds_number_is_rubinow_keller_torque() {
    let d = 1e-4;
    let om = vec3(10.0, -20.0, 5.0); // Re_w = 0.23
    let t = rotational_drag_torque(&WATER, d, om);
    let exact = -PI * WATER.dynamic_viscosity() * d * d * d * om;
    assert!((t - exact).norm() <= 1e-12 * exact.norm(), "{t} vs {exact}");
}

#[test]
fn rotational_drag_coefficient_follows_dennis_et_al_above_re_32() {
    assert!(rel(rotational_drag_coefficient(100.0), 2.574) < 1e-12);
    // the two branches meet at Re_w = 32 within 0.2%
    let lo = rotational_drag_coefficient(32.0);
    let hi = rotational_drag_coefficient(32.0 + 1e-9);
    assert!(rel(lo, hi) < 2e-3, "{lo} {hi}");
}

#[test]
fn rotational_drag_opposes_the_relative_spin_and_grows_with_it() {
    let mut r = Rng::new(5);
    for _ in 0..2000 {
        let d = r.uniform_in(0.001, 0.05);
        let om = random_vec_in(&mut r, 1e-3, 1e3);
        let t = rotational_drag_torque(&WATER, d, om);
        assert!(rel(t.dot(&om), -t.norm() * om.norm()) < 1e-12);
        let t2 = rotational_drag_torque(&WATER, d, 1.5 * om);
        assert!(t2.norm() > t.norm());
    }
}

#[test]
fn rotational_drag_torque_never_reverses_the_spin_within_a_step() {
    // a tiny, light particle spinning fast: the explicit torque is capped at I |Omega| / dt
    let m = LateralModels {
        rotational_drag: true,
        ..Default::default()
    };
    let p = ParticleInput {
        d: 1e-4,
        density: 1.0,
        omega: vec3(0.0, 0.0, 1e4),
        ..Default::default()
    };
    let dt = 1.0;
    let out = evaluate(
        &m,
        &WATER,
        DragLaw::BrownLawler,
        0.0,
        dt,
        &p,
        0.0,
        0.0,
        &mut ParticleState::default(),
    );
    let inertia = 0.1 * 1.0 * ifprs_core::math::sphere_volume(1e-4) * 1e-8;
    assert!(out.torque.norm() <= inertia * 1e4 / dt * (1.0 + 1e-12));
    assert!(out.torque.z < 0.0);
}

// ---------------------------------------------------------------- Saffman

#[test]
fn saffman_force_matches_its_formula_at_a_hand_computed_point() {
    let fluid = FluidProps {
        density: 1000.0,
        kinematic_viscosity: 1e-6,
    };
    // w = 0.01 x, vorticity -10 z: w x omega = 0.1 y; 1.615 rho nu^0.5 d^2 / sqrt(10) * 0.1
    let f = saffman_force(
        &fluid,
        1e-4,
        vec3(0.01, 0.0, 0.0),
        vec3(0.0, 0.0, -10.0),
        false,
    );
    assert!(
        rel(f.y, 5.107078421171932e-10) < 1e-12 && f.x == 0.0 && f.z == 0.0,
        "{f}"
    );
}

#[test]
fn mei_correction_is_one_at_vanishing_re_and_its_high_re_branch_at_100() {
    assert!(rel(mei_factor(1e-9, 1e-3), 1.0) < 1e-6);
    // Re_p = 100, Re_s = 20: beta = 0.1, f = 0.0524 sqrt(10)
    assert!(rel(mei_factor(100.0, 20.0), 0.0524 * 10f64.sqrt()) < 1e-12);
}

#[test]
fn a_particle_lagging_a_shear_flow_is_pushed_towards_the_faster_fluid() {
    // u_f = G y x: vorticity -G z; the fluid overtakes the particle (w along +x); faster fluid at +y
    let g = 5.0;
    let f = saffman_force(
        &WATER,
        0.001,
        vec3(0.02, 0.0, 0.0),
        vec3(0.0, 0.0, -g),
        true,
    );
    assert!(f.y > 0.0);
}

#[test]
fn saffman_force_is_perpendicular_to_slip_and_vorticity_for_random_inputs() {
    let mut r = Rng::new(17);
    for mei in [false, true] {
        for _ in 0..2000 {
            let d = r.uniform_in(1e-4, 0.05);
            let w = random_vec_in(&mut r, 1e-4, 2.0);
            let om = random_vec_in(&mut r, 1e-2, 100.0);
            let f = saffman_force(&WATER, d, w, om, mei);
            let n = f.norm();
            assert!(n.is_finite() && n > 0.0);
            assert!(f.dot(&w).abs() <= 1e-10 * n * w.norm());
            assert!(f.dot(&om).abs() <= 1e-10 * n * om.norm());
        }
    }
}

/// Saffman-Mei lift over drag for a 14 mm rock at the IFP slip Reynolds
/// numbers; the table in docs/formulation.md ("Saffman lift against drag")
/// prints these numbers (`cargo test --release -p ifprs-coupling saffman_against_drag -- --nocapture`).
fn saffman_over_drag(re: Real, shear_parameter: Real) -> Real {
    let d = 0.014;
    let slip = re * WATER.kinematic_viscosity / d;
    let g = shear_parameter * slip / d;
    let w = vec3(0.0, 0.0, slip);
    let f = saffman_force(&WATER, d, w, vec3(0.0, g, 0.0), true).norm();
    let drag = DragModel::default();
    let beta = drag.coefficient(&WATER, d, slip, 1.0);
    f / (beta * slip)
}

#[test]
fn saffman_against_drag_table() {
    println!("| Re | G d / w | F_Saffman-Mei / F_drag |");
    println!("|---|---|---|");
    for re in [1e3, 3e3, 1e4] {
        for s in [0.01, 0.1, 1.0] {
            println!("| {re:.0} | {s} | {:.4} |", saffman_over_drag(re, s));
        }
    }
    // Mei's high-Re branch makes F_S / F_D proportional to the shear parameter: below 1% of drag when G d / |w| <= 0.01.
    for re in [1e3, 3e3, 1e4] {
        assert!(saffman_over_drag(re, 0.01) < 0.01, "Re {re}");
        let ratio = saffman_over_drag(re, 0.1) / saffman_over_drag(re, 0.01);
        assert!(rel(ratio, 10.0) < 1e-9);
    }
}

// ------------------------------------------------------------ dispersion

#[test]
fn eddy_scales_and_crossing_time_match_hand_computed_values() {
    let (tau, l) = eddy_scales(0.01, 0.1).unwrap();
    assert!(rel(tau, 0.1) < 1e-12);
    assert!(rel(l, 0.0016431676725154984) < 1e-12);
    assert!(rel(crossing_time(0.01, 0.1, 0.5), 0.022314355131420972) < 1e-12);
    assert_eq!(crossing_time(0.1, 0.1, 0.5), Real::INFINITY); // trapped
    assert!(eddy_scales(0.0, 0.1).is_none());
    // sub-grid dissipation C_e k^1.5 / Delta
    assert!(rel(dissipation(0.04, 0.01, 0.0, 1.0), C_EPS * 0.008 / 0.01) < 1e-12);
}

#[test]
fn eddy_velocities_have_zero_mean_and_variance_two_thirds_k_per_component() {
    let k = 0.02;
    let n = 40_000u64;
    let mut sum = Vec3::zeros();
    let mut sq = Vec3::zeros();
    for id in 0..n {
        let u = eddy_velocity(7, id, id % 13, k);
        sum += u;
        sq += u.component_mul(&u);
    }
    let var_exact = 2.0 * k / 3.0;
    for a in 0..3 {
        let mean = sum[a] / n as Real;
        let var = sq[a] / n as Real - mean * mean;
        // standard error of the mean sqrt(var/n) = 5.8e-4; of the variance var sqrt(2/n) = 9.4e-5
        assert!(
            mean.abs() < 4.0 * (var_exact / n as Real).sqrt(),
            "axis {a}: mean {mean}"
        );
        assert!(
            rel(var, var_exact) < 4.0 * (2.0 / n as Real).sqrt(),
            "axis {a}: var {var}"
        );
    }
}

#[test]
fn eddy_velocities_are_reproducible_with_the_seed_and_differ_between_seeds_ids_and_eddies() {
    let a = eddy_velocity(3, 10, 4, 0.01);
    assert_eq!(a, eddy_velocity(3, 10, 4, 0.01));
    assert_ne!(a, eddy_velocity(4, 10, 4, 0.01));
    assert_ne!(a, eddy_velocity(3, 11, 4, 0.01));
    assert_ne!(a, eddy_velocity(3, 10, 5, 0.01));
}

fn dispersion_models() -> LateralModels {
    LateralModels {
        seed: 99,
        dispersion: Some(Dispersion {
            background_k: 0.01,
            background_length: 0.02,
        }),
        shedding: Some(Shedding::default()),
        shape: Some(Shape::default()),
        ..Default::default()
    }
}

fn particle(id: u64, r: &mut Rng) -> ParticleInput {
    ParticleInput {
        id,
        d: 0.014,
        density: 2650.0,
        velocity: random_vec(r, 0.5),
        fluid_velocity: random_vec(r, 0.2),
        k_sgs: r.uniform_in(0.0, 0.01),
        delta: 0.0075,
        ..Default::default()
    }
}

#[test]
fn stochastic_models_give_each_particle_the_same_history_whatever_the_particle_order() {
    let m = dispersion_models();
    let mut r = Rng::new(3);
    let parts: Vec<ParticleInput> = (0..50).map(|i| particle(1000 + 7 * i, &mut r)).collect();
    let run = |order: &[usize]| {
        let mut states = vec![ParticleState::default(); parts.len()];
        let mut out = vec![Vec::new(); parts.len()];
        for step in 0..200 {
            let t = step as Real * 2e-3;
            for &i in order {
                let o = evaluate(
                    &m,
                    &WATER,
                    DragLaw::BrownLawler,
                    t,
                    2e-3,
                    &parts[i],
                    0.05,
                    0.001,
                    &mut states[i],
                );
                out[i].push(o);
            }
        }
        out
    };
    let fwd: Vec<usize> = (0..parts.len()).collect();
    let rev: Vec<usize> = fwd.iter().rev().copied().collect();
    let a = run(&fwd);
    let b = run(&rev);
    assert_eq!(a, b);
    // the eddies did change during the run
    let first = a[0][0].fluctuation;
    assert!(a[0].iter().any(|o| o.fluctuation != first));
}

#[test]
fn an_eddy_lasts_the_shorter_of_its_lifetime_and_the_crossing_time() {
    let m = LateralModels {
        seed: 1,
        dispersion: Some(Dispersion {
            background_k: 0.01,
            background_length: 0.05,
        }),
        ..Default::default()
    };
    let p = ParticleInput {
        id: 5,
        d: 0.014,
        density: 2650.0,
        fluid_velocity: vec3(0.0, 0.0, 0.5),
        ..Default::default()
    };
    let beta = 0.05;
    let added = 0.5 * WATER.density * ifprs_core::math::sphere_volume(0.014);
    let mut s = ParticleState::default();
    let dt = 1e-4;
    evaluate(
        &m,
        &WATER,
        DragLaw::BrownLawler,
        0.0,
        dt,
        &p,
        beta,
        added,
        &mut s,
    );
    let eps = dissipation(0.0, 0.0, 0.01, 0.05);
    let (tau_e, l_e) = eddy_scales(0.01, eps).unwrap();
    let tau_p = (2650.0 * ifprs_core::math::sphere_volume(0.014) + added) / beta;
    let t_int = tau_e.min(crossing_time(l_e, tau_p, 0.5));
    assert!(rel(s.eddy_end, t_int) < 1e-12);
    // renewed (eddy 1) at the first step at or after the end
    let mut t = dt;
    while t < t_int {
        evaluate(
            &m,
            &WATER,
            DragLaw::BrownLawler,
            t,
            dt,
            &p,
            beta,
            added,
            &mut s,
        );
        assert_eq!(s.eddy, 0);
        t += dt;
    }
    evaluate(
        &m,
        &WATER,
        DragLaw::BrownLawler,
        t,
        dt,
        &p,
        beta,
        added,
        &mut s,
    );
    assert_eq!(s.eddy, 1);
}

// --------------------------------------------------------- vortex shedding

#[test]
fn strouhal_number_reproduces_thesis_table_3_1() {
    for (re, lo, hi) in STROUHAL_TABLE {
        assert!(rel(strouhal(re, SheddingMode::Lower).unwrap(), lo) < 1e-12);
        assert!(rel(strouhal(re, SheddingMode::Higher).unwrap(), hi) < 1e-12);
    }
    assert_eq!(strouhal(250.0, SheddingMode::Lower), None);
    assert_eq!(strouhal(4e5, SheddingMode::Lower), None);
    assert!(rel(strouhal(1e5, SheddingMode::Lower).unwrap(), 0.19) < 1e-12);
}

fn shedding_only() -> LateralModels {
    LateralModels {
        seed: 42,
        shedding: Some(Shedding::default()),
        ..Default::default()
    }
}

#[test]
fn shedding_force_is_perpendicular_to_the_slip_and_bounded_by_its_amplitude() {
    let m = shedding_only();
    let mut r = Rng::new(23);
    for i in 0..2000 {
        let p = ParticleInput {
            id: i,
            d: r.uniform_in(0.005, 0.03),
            density: 2650.0,
            velocity: random_vec(&mut r, 1.0),
            fluid_velocity: random_vec(&mut r, 0.5),
            ..Default::default()
        };
        let mut s = ParticleState::default();
        let o = evaluate(
            &m,
            &WATER,
            DragLaw::BrownLawler,
            0.0,
            1e-3,
            &p,
            0.0,
            0.0,
            &mut s,
        );
        let w = p.fluid_velocity - p.velocity;
        let n = o.force.norm();
        assert!(o.force.dot(&w).abs() <= 1e-10 * n * w.norm() + 1e-300);
        let amp = 0.5 * 0.1 * WATER.density * PI * p.d * p.d / 4.0 * w.norm_squared();
        assert!(n <= amp * (1.0 + 1e-12));
        assert_eq!(o.drag_factor, 1.0);
        assert_eq!(o.torque, Vec3::zeros());
    }
}

#[test]
fn shedding_force_oscillates_at_the_strouhal_frequency() {
    let m = shedding_only();
    let d = 0.014;
    let slip = 0.5; // Re = 6975, St = 0.18
    let p = ParticleInput {
        id: 3,
        d,
        density: 2650.0,
        fluid_velocity: vec3(0.0, 0.0, slip),
        ..Default::default()
    };
    let re = slip * d / WATER.kinematic_viscosity;
    let f = strouhal(re, SheddingMode::Lower).unwrap() * slip / d;
    let dt = 1e-4;
    let steps = 20_000; // 2 s, about 13 periods
    let mut s = ParticleState::default();
    let mut signs = 0usize;
    let mut prev: Option<Real> = None;
    for k in 0..steps {
        let phase_before = if s.started {
            s.phase
        } else {
            shedding_initial_phase(42, 3)
        };
        let o = evaluate(
            &m,
            &WATER,
            DragLaw::BrownLawler,
            k as Real * dt,
            dt,
            &p,
            0.0,
            0.0,
            &mut s,
        );
        let mid = phase_before + PI * f * dt;
        let cycle = (mid / (2.0 * PI)).floor() as u64;
        let e = perpendicular(shedding_direction(42, 3, cycle), vec3(0.0, 0.0, 1.0)).unwrap();
        let sig = o.force.dot(&e);
        assert!(o.force.cross(&e).norm() <= 1e-12 * o.force.norm() + 1e-300);
        if let Some(q) = prev {
            if (q > 0.0) != (sig > 0.0) {
                signs += 1;
            }
        }
        prev = Some(sig);
    }
    // two sign changes per period
    let expect = 2.0 * f * steps as Real * dt;
    assert!(
        (signs as Real - expect).abs() <= 2.0,
        "{signs} sign changes, expected {expect}"
    );
}

// ---------------------------------------------------------------- shape

#[test]
fn wu_wang_drag_coefficient_reproduces_thesis_table_3_2() {
    // thesis table 3.2, printed to two decimals (S_f = 1 prints 0.48/0.46 where the formula gives 0.492/0.467)
    let table = [
        (0.5, 1.66, 1.62),
        (0.7, 1.02, 0.98),
        (0.9, 0.62, 0.60),
        (1.0, 0.48, 0.46),
    ];
    for (sf, c3, c4) in table {
        assert!(
            (wu_wang_cd(sf, 1e3) - c3).abs() < 0.015,
            "S_f {sf}: {}",
            wu_wang_cd(sf, 1e3)
        );
        assert!(
            (wu_wang_cd(sf, 1e4) - c4).abs() < 0.01,
            "S_f {sf}: {}",
            wu_wang_cd(sf, 1e4)
        );
    }
    // exact formula at S_f = 0.7, Re = 1000
    let m = 53.5 * (-0.455f64).exp();
    let n = 5.65 * (-1.75f64).exp();
    assert!(rel(wu_wang_cd(0.7, 1e3), m / 1e3 + n) < 1e-15);
}

#[test]
fn shape_drag_factor_is_larger_for_flatter_rocks_and_near_one_for_spheres_at_high_re() {
    let mut r = Rng::new(4);
    for _ in 0..1000 {
        let re = 10f64.powf(r.uniform_in(2.0, 4.5));
        let a = r.uniform_in(0.2, 1.0);
        let b = r.uniform_in(0.2, 1.0);
        let (flat, round) = if a < b { (a, b) } else { (b, a) };
        assert!(
            shape_drag_factor(flat, re, DragLaw::BrownLawler)
                >= shape_drag_factor(round, re, DragLaw::BrownLawler)
        );
    }
    let f = shape_drag_factor(1.0, 1e3, DragLaw::BrownLawler);
    assert!((0.9..1.2).contains(&f), "{f}");
}

#[test]
fn corey_factors_are_reproducible_truncated_and_have_the_stated_mean() {
    let n = 20_000u64;
    let mut sum = 0.0;
    for id in 0..n {
        let s = corey_factor(5, id, 0.7, 0.05);
        assert_eq!(s, corey_factor(5, id, 0.7, 0.05));
        assert!((COREY_RANGE.0..=COREY_RANGE.1).contains(&s));
        sum += s;
    }
    let mean = sum / n as Real;
    assert!(
        (mean - 0.7).abs() < 4.0 * 0.05 / (n as Real).sqrt(),
        "{mean}"
    );
    assert_ne!(corey_factor(5, 1, 0.7, 0.1), corey_factor(6, 1, 0.7, 0.1));
}

#[test]
fn shape_lift_is_perpendicular_to_slip_bounded_and_continuous_in_time() {
    let shape = Shape::default();
    let mut r = Rng::new(8);
    for id in 0..500 {
        let d = r.uniform_in(0.005, 0.03);
        let w = random_vec_in(&mut r, 0.01, 2.0);
        let t = r.uniform_in(0.0, 10.0);
        let f = shape_lift(&shape, 1, id, t, &WATER, d, w);
        let n = f.norm();
        assert!(f.dot(&w).abs() <= 1e-10 * n * w.norm() + 1e-300);
        let amp = 0.5 * shape.lift_max * WATER.density * PI * d * d / 4.0 * w.norm_squared();
        assert!(n <= amp * (1.0 + 1e-12));
        // continuous: a step of 1e-6 orientation times changes it by a small fraction of the amplitude
        let g = shape_lift(
            &shape,
            1,
            id,
            t + 1e-6 * shape.orientation_time,
            &WATER,
            d,
            w,
        );
        assert!((f - g).norm() <= 1e-4 * amp, "id {id}");
        assert_eq!(f, shape_lift(&shape, 1, id, t, &WATER, d, w));
    }
}

// ---------------------------------------------------------------- wall

#[test]
fn wall_drag_factor_is_the_contact_value_at_the_wall_and_decays_away_from_it() {
    let w = WallDrag::default();
    let d = 0.014;
    assert!(rel(wall_drag_factor(&w, d, 0.5 * d), 3.0) < 1e-15);
    assert!(rel(wall_drag_factor(&w, d, d), 1.0 + 2.0 / 8.0) < 1e-15);
    let mut r = Rng::new(12);
    for _ in 0..2000 {
        let l1 = r.uniform_in(0.5 * d, 0.2);
        let l2 = l1 + r.uniform_in(0.0, 0.1);
        let (a, b) = (wall_drag_factor(&w, d, l1), wall_drag_factor(&w, d, l2));
        assert!(a >= b && b >= 1.0 && a <= 3.0);
    }
    // overlapping the wall counts as contact
    assert!(rel(wall_drag_factor(&w, d, 0.0), 3.0) < 1e-15);
}

#[test]
fn wall_drag_uses_the_distance_to_the_pipe_wall() {
    let wd = WallDrag {
        pipe: Some(PipeAxis {
            start: vec3(0.0, 0.0, 0.0),
            end: vec3(0.0, 0.0, 1.0),
            radius: 0.06,
        }),
        ..Default::default()
    };
    let m = LateralModels {
        wall_drag: Some(wd),
        ..Default::default()
    };
    let d = 0.014;
    let p = ParticleInput {
        d,
        density: 2650.0,
        position: vec3(0.06 - 0.5 * d, 0.0, 0.4),
        ..Default::default()
    };
    let o = evaluate(
        &m,
        &WATER,
        DragLaw::BrownLawler,
        0.0,
        1e-3,
        &p,
        1.0,
        0.0,
        &mut ParticleState::default(),
    );
    assert!(rel(o.drag_factor, 3.0) < 1e-12);
    let centre = ParticleInput {
        position: vec3(0.0, 0.0, 0.4),
        ..p
    };
    let o = evaluate(
        &m,
        &WATER,
        DragLaw::BrownLawler,
        0.0,
        1e-3,
        &centre,
        1.0,
        0.0,
        &mut ParticleState::default(),
    );
    assert!(rel(o.drag_factor, 1.0 + 2.0 * (0.007f64 / 0.06).powi(3)) < 1e-12);
}

// ---------------------------------------------------------------- general

#[test]
fn all_models_off_contribute_nothing() {
    let m = LateralModels::default();
    assert!(!m.any());
    let mut r = Rng::new(1);
    let p = particle(1, &mut r);
    let o = evaluate(
        &m,
        &WATER,
        DragLaw::BrownLawler,
        0.3,
        1e-3,
        &p,
        1.0,
        0.1,
        &mut ParticleState::default(),
    );
    assert_eq!(o, LateralOutput::default());
}

#[test]
fn wall_drag_without_a_pipe_and_out_of_range_parameters_are_rejected_with_their_key() {
    let m = LateralModels {
        wall_drag: Some(WallDrag::default()),
        ..Default::default()
    };
    assert!(m.validate().unwrap_err().to_string().contains("pipe"));
    let m = LateralModels {
        shedding: Some(Shedding {
            lift_coefficient: 5.0,
            ..Default::default()
        }),
        ..Default::default()
    };
    let e = m.validate().unwrap_err().to_string();
    assert!(
        e.contains("forces.shedding_lift_coefficient") && e.contains('2'),
        "{e}"
    );
}

#[test]
fn lateral_state_checkpoint_round_trip_continues_identically() {
    let m = dispersion_models();
    let mut r = Rng::new(31);
    let parts: Vec<ParticleInput> = (0..20).map(|i| particle(i * 3, &mut r)).collect();
    let ids: Vec<u64> = parts.iter().map(|p| p.id).collect();
    let mut st = LateralState::default();
    st.align(&ids);
    let advance = |st: &mut LateralState, from: usize, to: usize| -> Vec<LateralOutput> {
        let mut out = Vec::new();
        for step in from..to {
            for (i, p) in parts.iter().enumerate() {
                out.push(evaluate(
                    &m,
                    &WATER,
                    DragLaw::BrownLawler,
                    step as Real * 2e-3,
                    2e-3,
                    p,
                    0.05,
                    0.001,
                    st.get_mut(i),
                ));
            }
        }
        out
    };
    advance(&mut st, 0, 50);
    let mut w = ByteWriter::new();
    st.save(&mut w);
    let mut restored = LateralState::default();
    let bytes = w.into_bytes();
    let mut rd = ByteReader::new(&bytes);
    restored.restore(&mut rd).unwrap();
    assert!(rd.is_at_end());
    assert_eq!(restored, st);
    assert_eq!(advance(&mut st, 50, 120), advance(&mut restored, 50, 120));
    // truncated data is an error, not a panic
    let mut short = ByteReader::new(&bytes[..bytes.len() - 3]);
    assert!(LateralState::default().restore(&mut short).is_err());
}

#[test]
fn lateral_state_keeps_each_particle_state_across_reordering_and_removal() {
    let mut st = LateralState::default();
    st.align(&[1, 2, 3]);
    st.get_mut(1).eddy = 7;
    st.align(&[3, 2, 9]);
    assert_eq!(st.states()[1].eddy, 7);
    assert!(!st.states()[2].started);
}

#[test]
fn curl_of_solid_body_rotation_is_twice_the_rotation_rate() {
    let g =
        CellGeometry::uniform_box([0.0; 3], [0.1, 0.1, 0.1], [6, 7, 5], [false; 3], false).unwrap();
    let om = 3.0;
    let n = g.cells();
    let (mut u, mut v, mut w) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for k in 0..g.n[2] {
        for j in 0..g.n[1] {
            for i in 0..g.n[0] {
                let c = g.index(i, j, k);
                let (x, y, z) = (g.centres[0][i], g.centres[1][j], g.centres[2][k]);
                u[c] = -om * y + 2.0 * z;
                v[c] = om * x;
                w[c] = 0.5 * y;
            }
        }
    }
    let mut c = [vec![0.0; n], vec![0.0; n], vec![0.0; n]];
    {
        let [a, b, cc] = &mut c;
        curl(&g, [&u, &v, &w], [a, b, cc]);
    }
    // curl = (dw/dy - dv/dz, du/dz - dw/dx, dv/dx - du/dy) = (0.5, 2, 2 om)
    for i in 0..n {
        assert!(
            (c[0][i] - 0.5).abs() < 1e-12
                && (c[1][i] - 2.0).abs() < 1e-12
                && (c[2][i] - 2.0 * om).abs() < 1e-12
        );
    }
}
