//! Determinism: the same input gives bitwise the same run whatever the number
//! of rayon threads (the one-thread path scatters pair forces in pair order,
//! the parallel path gathers them per particle; both must agree bit for bit),
//! and an inserter with the same seed repeats itself while another seed does not.

use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

fn scene(seed: u64) -> DemSystem {
    let mut rng = Rng::new(seed);
    let l = 0.1;
    let mut p = Particles::new();
    let mut placed: Vec<(Vec3, Real)> = Vec::new();
    while placed.len() < 3000 {
        let d = rng.uniform_in(0.004, 0.007);
        let r = 0.5 * d;
        let c = Vec3::new(
            rng.uniform_in(r, l - r),
            rng.uniform_in(r, l - r),
            rng.uniform_in(0.02 + r, 0.2 - r),
        );
        if placed
            .iter()
            .any(|(q, rq)| (q - c).norm_squared() < (r + rq) * (r + rq))
        {
            continue;
        }
        placed.push((c, r));
        p.push(ParticleInit {
            position: c,
            velocity: Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.2,
            angular_velocity: Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 10.0,
            diameter: d,
            density: rng.uniform_in(2000.0, 3000.0),
            material: (placed.len() % 2) as u32,
        });
    }
    let mats = vec![
        Material::new(2e7, 0.25, 0.5, 0.5, 0.05),
        Material::new(4e7, 0.3, 0.7, 0.3, 0.0),
    ];
    let ramp = TriMeshWall::rectangle(
        Vec3::new(0.05, 0.05, 0.01),
        Vec3::new(0.05, 0.0, 0.005),
        Vec3::new(0.0, 0.05, 0.0),
        6,
        6,
    )
    .unwrap();
    let walls = vec![
        Wall::Box {
            min: Vec3::zeros(),
            max: Vec3::new(l, l, 1.0),
            inside: true,
        }
        .with_material(1),
        Wall::Mesh(ramp).with_material(0),
    ];
    let mut prm = DemParams::default();
    prm.wet_restitution = Some(WetRestitution::default());
    prm.impact_velocity_ref_m_s = 0.5;
    let mut sys = DemSystem::new(p, mats, walls, prm).unwrap();
    sys.add_inserter(Inserter::new(
        Region::Box {
            min: Vec3::new(0.0, 0.0, 0.22),
            max: Vec3::new(l, l, 0.3),
        },
        0.05,
        SizeDistribution::Uniform {
            min: 0.004,
            max: 0.007,
        },
        2500.0,
        0,
        Vec3::new(0.0, 0.0, -0.5),
        seed + 1,
    ))
    .unwrap();
    sys
}

fn run(threads: usize, seed: u64, steps: usize) -> Vec<Vec<u64>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut s = scene(seed);
        for _ in 0..steps {
            s.advance(2e-3).unwrap();
        }
        let p = s.particles();
        let bits = |c: &ifprs_core::Column<Real>| {
            c.as_slice()
                .iter()
                .map(|v| v.to_bits())
                .collect::<Vec<u64>>()
        };
        vec![
            p.id.as_slice().to_vec(),
            bits(&p.x),
            bits(&p.y),
            bits(&p.z),
            bits(&p.u),
            bits(&p.v),
            bits(&p.w),
            bits(&p.omega_x),
            bits(&p.omega_y),
            bits(&p.omega_z),
            bits(&p.diameter),
        ]
    })
}

#[test]
fn results_are_bitwise_identical_for_one_two_and_three_threads() {
    let one = run(1, 5, 60);
    assert!(one[0].len() > 3000, "the inserter added particles");
    assert_eq!(one, run(2, 5, 60), "1 vs 2 threads");
    assert_eq!(one, run(3, 5, 60), "1 vs 3 threads");
}

#[test]
fn the_same_seed_repeats_the_run_and_another_seed_does_not() {
    let a = run(2, 11, 30);
    let b = run(2, 11, 30);
    let c = run(2, 12, 30);
    assert_eq!(a, b);
    assert_ne!(a, c);
}
