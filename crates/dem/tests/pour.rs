//! 2,000 polydisperse spheres (d uniform in 4-8 mm, densities 2000-3000
//! kg/m^3) dropped from a loose random arrangement into a box settle to rest
//! without explosion: at the end the largest overlap is below 1 % of the
//! smaller diameter of the pair, every particle is inside the box, and the
//! kinetic energy is below 1e-6 of the potential-energy scale
//! `E_ref = sum m g d_mean` (lifting every particle by one mean diameter)
//! (the pour releases ~1.6 E_ref, so KE falls by more than six orders of
//! magnitude; it reaches ~1e-13 E_ref by the end thanks to rolling and
//! twisting friction). The run is 0.6 s of pouring and settling.

use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

#[test]
fn two_thousand_polydisperse_spheres_settle_in_a_box_without_explosion() {
    let mut rng = Rng::new(99);
    let (l, h) = (0.12, 0.07);
    let mut placed: Vec<(Vec3, Real)> = Vec::new();
    let mut p = Particles::new();
    while placed.len() < 2000 {
        let d = rng.uniform_in(0.004, 0.008);
        let r = 0.5 * d;
        let c = Vec3::new(
            rng.uniform_in(r, l - r),
            rng.uniform_in(r, l - r),
            rng.uniform_in(r, h - r),
        );
        if placed
            .iter()
            .any(|(q, rq)| (q - c).norm_squared() < (r + rq) * (r + rq))
        {
            continue;
        }
        placed.push((c, r));
        p.push(ParticleInit::at(c, d, rng.uniform_in(2000.0, 3000.0)));
    }
    let m = Material::new(2e7, 0.25, 0.5, 0.5, 0.05);
    let walls = vec![Wall::Box {
        min: Vec3::zeros(),
        max: Vec3::new(l, l, 1.0),
        inside: true,
    }
    .with_material(0)];
    let mut prm = DemParams::default();
    // Impacts after the first fall are slow; the collision time still uses
    // 2 max|u| when that is larger.
    prm.impact_velocity_ref_m_s = 0.3;
    let mut sys = DemSystem::new(p, vec![m], walls, prm).unwrap();
    let g = 9.81;
    let d_mean = 0.006;
    let e_ref: Real = sys.particles().total_mass() * g * d_mean;
    let mut max_ratio_all: Real = 0.0;
    let mut report = None;
    let mut ke_peak: Real = 0.0;
    for _ in 0..60 {
        let r = sys.advance(0.01).unwrap();
        max_ratio_all = max_ratio_all.max(r.max_overlap_ratio);
        ke_peak = ke_peak.max(r.kinetic_energy);
        if (sys.time() * 100.0).round() as i64 % 10 == 0 {
            eprintln!(
                "t {:.2} s: KE/E_ref {:.2e}, max overlap ratio {:.2e}",
                sys.time(),
                r.kinetic_energy / e_ref,
                r.max_overlap_ratio
            );
        }
        report = Some(r);
    }
    let r = report.unwrap();
    let ps = sys.particles();
    eprintln!(
        "t = {:.2} s: KE/E_ref = {:.2e} (peak {:.2e}), final max overlap ratio {:.2e} (whole run {:.2e}), contacts {}, dt_sub {:.2e} s",
        sys.time(),
        r.kinetic_energy / e_ref,
        ke_peak / e_ref,
        r.max_overlap_ratio,
        max_ratio_all,
        r.n_contacts,
        r.dt_sub
    );
    assert!(
        r.max_overlap_ratio < 0.01,
        "final max overlap ratio {}",
        r.max_overlap_ratio
    );
    assert!(
        max_ratio_all < 0.05,
        "no explosion: max overlap ratio during the pour {max_ratio_all}"
    );
    assert!(
        r.kinetic_energy < 1e-6 * e_ref,
        "KE {} vs E_ref {e_ref}",
        r.kinetic_energy
    );
    assert!(ke_peak > 0.5 * e_ref, "the pour really released energy");
    for i in 0..ps.len() {
        let q = ps.position(i);
        let rr = 0.5 * ps.diameter[i];
        assert!(
            q.x > 0.99 * rr
                && q.x < l - 0.99 * rr
                && q.y > 0.99 * rr
                && q.y < l - 0.99 * rr
                && q.z > 0.99 * rr
        );
    }
    assert!(
        r.n_contacts > 2 * ps.len(),
        "a settled bed has ~3 contacts per particle, got {}",
        r.n_contacts
    );
}
