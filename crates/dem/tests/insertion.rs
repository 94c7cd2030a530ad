//! Insertion at a mass rate and removal through an outlet during a run.
//! * The inserted mass tracks `rate * t` within one particle mass at every
//!   step (constant size and a sieve-curve distribution), without overlaps
//!   with particles or walls at the moment of insertion.
//! * A remover deletes what crosses the outlet; inserted - removed = present.
//! * Ids are unique and never reused; the time window of an inserter is honoured.

use ifprs_core::{Real, Vec3};
use ifprs_dem::*;
use std::collections::HashSet;

fn pipe_scene() -> DemSystem {
    // Vertical pipe (axis z, 0 .. 1 m), open at the bottom, particles fall out.
    let wall = Wall::Pipe {
        a: Vec3::zeros(),
        b: Vec3::new(0.0, 0.0, 1.0),
        radius: 0.05,
        cap_a: false,
        cap_b: true,
        openings: Vec::new(),
    };
    DemSystem::new(
        Particles::new(),
        vec![Material::default()],
        vec![wall.with_material(0)],
        DemParams::default(),
    )
    .unwrap()
}

fn check_no_overlap(sys: &DemSystem, new_from: usize) {
    let p = sys.particles();
    for i in new_from..p.len() {
        for j in 0..p.len() {
            if i != j {
                let gap =
                    (p.position(i) - p.position(j)).norm() - 0.5 * (p.diameter[i] + p.diameter[j]);
                assert!(
                    gap >= -1e-12,
                    "new particle {} overlaps {} by {}",
                    p.id[i],
                    p.id[j],
                    -gap
                );
            }
        }
        let r = (p.x[i].powi(2) + p.y[i].powi(2)).sqrt();
        assert!(r + 0.5 * p.diameter[i] <= 0.05 + 1e-12, "inside the pipe");
    }
}

fn mass_rate_case(sizes: SizeDistribution, rate: Real, d_max: Real) {
    let mut sys = pipe_scene();
    let region = Region::Cylinder {
        a: Vec3::new(0.0, 0.0, 0.8),
        b: Vec3::new(0.0, 0.0, 0.95),
        radius: 0.045,
    };
    let ins = Inserter::new(
        region,
        rate,
        sizes,
        2650.0,
        0,
        Vec3::new(0.0, 0.0, -1.0),
        42,
    );
    let k = sys.add_inserter(ins).unwrap();
    sys.add_remover(Remover {
        region: Region::HalfSpace {
            point: Vec3::zeros(),
            normal: -Vec3::z(),
        },
    })
    .unwrap();
    let m_max = 2650.0 * std::f64::consts::PI / 6.0 * d_max.powi(3);
    let dt = 2e-3;
    let mut ids = HashSet::new();
    let mut last_removed = 0.0;
    for step in 1..=400 {
        let n0 = sys.particles().len();
        let r = sys.advance(dt).unwrap();
        let (_, inserted_kg, owed) = sys.insertion_totals(k).unwrap();
        let target = rate * step as Real * dt;
        assert!(
            inserted_kg <= target + 1e-12 && target - inserted_kg <= m_max,
            "step {step}: inserted {inserted_kg} kg vs {target} kg"
        );
        assert!(
            (target - inserted_kg - owed).abs() < 1e-12,
            "owed mass is carried exactly"
        );
        check_no_overlap(&sys, n0 - r.removed);
        for &id in sys.particles().id.as_slice() {
            ids.insert(id);
        }
        last_removed += r.removed_mass_kg;
    }
    let ((n_in, m_in), (n_out, m_out)) = sys.exchange_totals();
    assert!(n_out > 0, "particles left through the outlet");
    assert_eq!(n_in - n_out, sys.particles().len());
    assert!((m_in - m_out - sys.particles().total_mass()).abs() < 1e-9 * m_in);
    assert!((m_out - last_removed).abs() < 1e-12);
    // Ids: every id seen is unique and they were issued in order 0..n_in.
    assert_eq!(ids.len(), n_in);
    assert!(ids.iter().all(|&id| (id as usize) < n_in));
}

#[test]
fn constant_size_insertion_delivers_the_mass_rate_within_one_particle() {
    mass_rate_case(SizeDistribution::Constant(0.01), 0.5, 0.01);
}

#[test]
fn sieve_curve_insertion_delivers_the_mass_rate_within_one_particle() {
    let curve = vec![(0.006, 0.0), (0.008, 0.2), (0.010, 0.7), (0.012, 1.0)];
    mass_rate_case(SizeDistribution::SieveCurve(curve), 0.4, 0.012);
}

#[test]
fn the_insertion_window_is_honoured_and_removal_by_box_works() {
    let mut sys = pipe_scene();
    let region = Region::Box {
        min: Vec3::new(-0.03, -0.03, 0.5),
        max: Vec3::new(0.03, 0.03, 0.6),
    };
    let mut ins = Inserter::new(
        region,
        1.0,
        SizeDistribution::Constant(0.008),
        2650.0,
        0,
        Vec3::zeros(),
        3,
    );
    ins.start_time = 0.1;
    ins.end_time = Some(0.2);
    let k = sys.add_inserter(ins).unwrap();
    sys.add_remover(Remover {
        region: Region::Box {
            min: Vec3::new(-1.0, -1.0, 0.0),
            max: Vec3::new(1.0, 1.0, 0.3),
        },
    })
    .unwrap();
    for _ in 0..50 {
        sys.advance(2e-3).unwrap();
    }
    assert_eq!(sys.particles().len(), 0, "nothing before start_time");
    for _ in 0..250 {
        sys.advance(2e-3).unwrap();
    }
    let (_, m, _) = sys.insertion_totals(k).unwrap();
    let m_p = 2650.0 * std::f64::consts::PI / 6.0 * 0.008f64.powi(3);
    assert!(
        m <= 0.1 + 1e-12 && 0.1 - m <= m_p,
        "inserted {m} kg in the 0.1 s window"
    );
    // Everything fell through the removal box by t = 0.6 s.
    let ((n_in, _), (n_out, _)) = sys.exchange_totals();
    assert!(n_in > 0 && n_out == n_in, "{n_in} in, {n_out} out");
}

#[test]
fn a_full_region_keeps_the_mass_owed_instead_of_overlapping() {
    // A tiny region with space for a few particles only, nothing leaves.
    let wall = Wall::Box {
        min: Vec3::zeros(),
        max: Vec3::repeat(0.03),
        inside: true,
    };
    let mut prm = DemParams::default();
    prm.gravity = Vec3::zeros();
    let mut sys = DemSystem::new(
        Particles::new(),
        vec![Material::default()],
        vec![wall.with_material(0)],
        prm,
    )
    .unwrap();
    let region = Region::Box {
        min: Vec3::zeros(),
        max: Vec3::repeat(0.03),
    };
    let k = sys
        .add_inserter(Inserter::new(
            region,
            10.0,
            SizeDistribution::Constant(0.01),
            2650.0,
            0,
            Vec3::zeros(),
            9,
        ))
        .unwrap();
    for _ in 0..20 {
        let n0 = sys.particles().len();
        sys.advance(1e-3).unwrap();
        let p = sys.particles();
        for i in n0..p.len() {
            for j in 0..p.len() {
                if i != j {
                    assert!((p.position(i) - p.position(j)).norm() >= 0.01 - 1e-12);
                }
            }
        }
    }
    let (n, _, owed) = sys.insertion_totals(k).unwrap();
    assert!(n <= 27 && n > 0, "{n}");
    assert!(owed > 0.1, "mass still owed: {owed}");
}
