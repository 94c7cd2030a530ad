//! Bad input gives a clear error naming the field, the value and the allowed
//! range (or the particles and walls involved), never a panic.

use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

fn one(pos: Vec3, d: Real, rho: Real) -> Particles {
    let mut p = Particles::new();
    p.push(ParticleInit::at(pos, d, rho));
    p
}

fn sys(p: Particles, walls: Vec<WallDef>) -> Result<DemSystem, DemError> {
    DemSystem::new(p, vec![Material::default()], walls, DemParams::default())
}

fn floor() -> WallDef {
    Wall::Plane {
        point: Vec3::zeros(),
        normal: Vec3::z(),
    }
    .with_material(0)
}

#[test]
fn non_positive_diameter_and_density_are_rejected() {
    for d in [0.0, -0.01, Real::NAN] {
        let e = sys(one(Vec3::new(0.0, 0.0, 0.1), d, 2650.0), vec![]).unwrap_err();
        assert!(
            matches!(
                e,
                DemError::InvalidParticle {
                    field: "diameter",
                    id: 0,
                    ..
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string().contains("diameter") && e.to_string().contains("> 0"),
            "{e}"
        );
    }
    for rho in [0.0, -1.0, Real::INFINITY] {
        let e = sys(one(Vec3::new(0.0, 0.0, 0.1), 0.01, rho), vec![]).unwrap_err();
        assert!(
            matches!(
                e,
                DemError::InvalidParticle {
                    field: "density",
                    ..
                }
            ),
            "{e}"
        );
    }
    let mut p = one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0);
    p.x.as_mut_slice()[0] = Real::NAN;
    assert!(matches!(
        sys(p, vec![]),
        Err(DemError::InvalidParticle { field: "x", .. })
    ));
    let mut p = one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0);
    p.material.as_mut_slice()[0] = 3;
    assert!(matches!(
        sys(p, vec![]),
        Err(DemError::UnknownMaterial {
            material: 3,
            n_materials: 1,
            ..
        })
    ));
}

#[test]
fn bad_material_parameters_are_rejected() {
    let p = || one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0);
    let cases: Vec<(Material, &str)> = vec![
        (
            Material::default().with_normal_stiffness(-1.0),
            "normal_stiffness_n_per_m",
        ),
        (
            Material::default().with_normal_stiffness(0.0),
            "normal_stiffness_n_per_m",
        ),
        (Material::new(0.0, 0.25, 0.5, 0.5, 0.0), "youngs_modulus_pa"),
        (
            Material::new(-1e7, 0.25, 0.5, 0.5, 0.0),
            "youngs_modulus_pa",
        ),
        (Material::new(1e7, 0.5, 0.5, 0.5, 0.0), "poisson_ratio"),
        (Material::new(1e7, -1.0, 0.5, 0.5, 0.0), "poisson_ratio"),
        (Material::new(1e7, 0.25, 0.0, 0.5, 0.0), "restitution"),
        (Material::new(1e7, 0.25, 1.5, 0.5, 0.0), "restitution"),
        (Material::new(1e7, 0.25, 0.5, -0.1, 0.0), "sliding_friction"),
        (Material::new(1e7, 0.25, 0.5, 0.5, -0.1), "rolling_friction"),
    ];
    for (m, field) in cases {
        let e = DemSystem::new(p(), vec![m], vec![], DemParams::default()).unwrap_err();
        match &e {
            DemError::InvalidMaterial {
                field: f, index: 0, ..
            } => assert_eq!(*f, field),
            other => panic!("{field}: {other}"),
        }
        assert!(e.to_string().contains("allowed"), "{e}");
    }
}

#[test]
fn overlapping_initial_particles_name_both_ids_and_the_overlap() {
    let mut p = Particles::new();
    p.push(ParticleInit::at(Vec3::zeros(), 0.01, 2650.0));
    p.push(ParticleInit::at(Vec3::new(0.5, 0.0, 0.0), 0.01, 2650.0));
    p.push(ParticleInit::at(Vec3::new(0.008, 0.0, 0.0), 0.01, 2650.0));
    let e = sys(p, vec![]).unwrap_err();
    match e {
        DemError::OverlappingParticles {
            id_a,
            id_b,
            overlap_m,
            ratio,
            ..
        } => {
            assert_eq!((id_a, id_b), (0, 2));
            assert!((overlap_m - 0.002).abs() < 1e-12);
            assert!((ratio - 0.2).abs() < 1e-9);
        }
        other => panic!("{other}"),
    }
    // A tiny overlap (as in a settled bed) is accepted.
    let mut p = Particles::new();
    p.push(ParticleInit::at(Vec3::zeros(), 0.01, 2650.0));
    p.push(ParticleInit::at(Vec3::new(0.00999, 0.0, 0.0), 0.01, 2650.0));
    sys(p, vec![]).unwrap();
}

#[test]
fn particles_outside_walls_or_inside_a_solid_are_rejected() {
    let below = one(Vec3::new(0.0, 0.0, -0.1), 0.01, 2650.0);
    let e = sys(below, vec![floor()]).unwrap_err();
    assert!(
        matches!(e, DemError::ParticleOutsideWall { id: 0, wall: 0, .. }),
        "{e}"
    );
    let pipe = Wall::Pipe {
        a: Vec3::zeros(),
        b: Vec3::new(1.0, 0.0, 0.0),
        radius: 0.05,
        cap_a: true,
        cap_b: true,
        openings: Vec::new(),
    };
    // The pipe is a thin wall seen from inside: a particle beside it or
    // beyond a cap is in the space around it (tests/pipe_wall.rs), not an error.
    let outside = one(Vec3::new(0.5, 0.2, 0.0), 0.01, 2650.0);
    sys(outside, vec![pipe.clone().with_material(0)]).unwrap();
    let beyond_cap = one(Vec3::new(-0.1, 0.0, 0.0), 0.01, 2650.0);
    sys(beyond_cap, vec![pipe.with_material(0)]).unwrap();
    let solid = Wall::Box {
        min: Vec3::zeros(),
        max: Vec3::repeat(1.0),
        inside: false,
    };
    let inside = one(Vec3::repeat(0.5), 0.01, 2650.0);
    assert!(matches!(
        sys(inside, vec![solid.with_material(0)]),
        Err(DemError::ParticleOutsideWall { .. })
    ));
    let container = Wall::Box {
        min: Vec3::zeros(),
        max: Vec3::repeat(1.0),
        inside: true,
    };
    let out = one(Vec3::new(2.0, 0.5, 0.5), 0.01, 2650.0);
    assert!(matches!(
        sys(out, vec![container.with_material(0)]),
        Err(DemError::ParticleOutsideWall { .. })
    ));
    // Overlapping a wall by more than the tolerance.
    let sunk = one(Vec3::new(0.0, 0.0, 0.004), 0.01, 2650.0);
    let e = sys(sunk, vec![floor()]).unwrap_err();
    match e {
        DemError::ParticleWallOverlap { overlap_m, .. } => {
            assert!((overlap_m - 0.001).abs() < 1e-12)
        }
        other => panic!("{other}"),
    }
    // Meshes: overlap is detected too.
    let m = TriMeshWall::rectangle(Vec3::zeros(), Vec3::x(), Vec3::y(), 2, 2).unwrap();
    let sunk = one(Vec3::new(0.1, 0.1, 0.004), 0.01, 2650.0);
    assert!(matches!(
        sys(sunk, vec![Wall::Mesh(m).with_material(0)]),
        Err(DemError::ParticleWallOverlap { .. })
    ));
}

#[test]
fn a_fixed_time_step_above_the_contact_resolution_is_an_error_naming_both() {
    let mut prm = DemParams::default();
    prm.dt_fixed = Some(1e-3);
    let s = DemSystem::new(
        one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0),
        vec![Material::default()],
        vec![floor()],
        prm,
    );
    let mut s = s.unwrap();
    let dt_max = s.contact_time_step();
    let e = s.advance(1e-3).unwrap_err();
    match &e {
        DemError::TimeStepTooLarge {
            dt_fixed,
            dt_max: m,
            steps,
            ..
        } => {
            assert_eq!(*dt_fixed, 1e-3);
            assert_eq!(*m, dt_max);
            assert_eq!(*steps, 20);
        }
        other => panic!("{other}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("0.001") && msg.contains(&format!("{dt_max}")),
        "{msg}"
    );
    // Within the resolution it runs.
    let mut prm = DemParams::default();
    prm.dt_fixed = Some(0.5 * dt_max);
    let mut s = DemSystem::new(
        one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0),
        vec![Material::default()],
        vec![floor()],
        prm,
    )
    .unwrap();
    assert_eq!(s.advance(dt_max).unwrap().substeps, 2);
}

#[test]
fn non_finite_coupling_input_and_bad_parameters_are_reported() {
    let mut s = sys(one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0), vec![floor()]).unwrap();
    s.coupling_mut().force_y.as_mut_slice()[0] = Real::NAN;
    let e = s.advance(1e-3).unwrap_err();
    assert!(
        matches!(
            e,
            DemError::InvalidParticle {
                field: "force_y",
                id: 0,
                ..
            }
        ),
        "{e}"
    );
    let mut s = sys(one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0), vec![floor()]).unwrap();
    s.coupling_mut().drag_coeff.as_mut_slice()[0] = -1.0;
    assert!(matches!(
        s.advance(1e-3),
        Err(DemError::InvalidParticle {
            field: "drag_coeff",
            ..
        })
    ));
    let mut s = sys(one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0), vec![]).unwrap();
    for dt in [0.0, -1.0, Real::NAN] {
        assert!(matches!(
            s.advance(dt),
            Err(DemError::InvalidParameter {
                field: "dt_outer",
                ..
            })
        ));
    }
    let mut prm = DemParams::default();
    prm.collision_resolution_steps = 0;
    let e = DemSystem::new(Particles::new(), vec![Material::default()], vec![], prm).unwrap_err();
    assert!(matches!(
        e,
        DemError::InvalidParameter {
            field: "collision_resolution_steps",
            ..
        }
    ));
    let bad_wall = Wall::Plane {
        point: Vec3::zeros(),
        normal: Vec3::zeros(),
    }
    .with_material(0);
    assert!(matches!(
        sys(Particles::new(), vec![bad_wall]),
        Err(DemError::InvalidWall {
            field: "normal",
            ..
        })
    ));
    let bad_mat = Wall::Plane {
        point: Vec3::zeros(),
        normal: Vec3::z(),
    }
    .with_material(7);
    assert!(matches!(
        sys(Particles::new(), vec![bad_mat]),
        Err(DemError::InvalidWall {
            field: "material",
            ..
        })
    ));
    let mut p = one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0);
    p.force_x.vec_mut().push(0.0);
    assert!(matches!(
        sys(p, vec![]),
        Err(DemError::ColumnLengthMismatch {
            column: "force_x",
            ..
        })
    ));
}

#[test]
fn edits_through_particles_mut_are_revalidated() {
    let mut s = sys(one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0), vec![floor()]).unwrap();
    s.particles_mut().diameter.as_mut_slice()[0] = -2.0;
    assert!(matches!(
        s.advance(1e-3),
        Err(DemError::InvalidParticle {
            field: "diameter",
            ..
        })
    ));
    let mut s = sys(one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0), vec![floor()]).unwrap();
    s.particles_mut().z.as_mut_slice()[0] = -1.0;
    assert!(matches!(
        s.advance(1e-3),
        Err(DemError::ParticleOutsideWall { .. })
    ));
}

#[test]
fn bad_inserters_and_removers_are_rejected() {
    let mut s = sys(Particles::new(), vec![]).unwrap();
    let region = Region::Box {
        min: Vec3::zeros(),
        max: Vec3::repeat(0.1),
    };
    let ins = Inserter::new(
        region.clone(),
        -1.0,
        SizeDistribution::Constant(0.01),
        2650.0,
        0,
        Vec3::zeros(),
        1,
    );
    assert!(matches!(
        s.add_inserter(ins),
        Err(DemError::InvalidInserter {
            field: "mass_rate_kg_s",
            ..
        })
    ));
    let ins = Inserter::new(
        region.clone(),
        1.0,
        SizeDistribution::Constant(0.01),
        2650.0,
        4,
        Vec3::zeros(),
        1,
    );
    assert!(matches!(
        s.add_inserter(ins),
        Err(DemError::InvalidInserter {
            field: "material",
            ..
        })
    ));
    let ins = Inserter::new(
        region,
        1.0,
        SizeDistribution::Uniform {
            min: 0.0,
            max: 0.01,
        },
        2650.0,
        0,
        Vec3::zeros(),
        1,
    );
    assert!(matches!(
        s.add_inserter(ins),
        Err(DemError::InvalidInserter {
            field: "sizes.min",
            ..
        })
    ));
    let rem = Remover {
        region: Region::HalfSpace {
            point: Vec3::zeros(),
            normal: Vec3::zeros(),
        },
    };
    assert!(s.add_remover(rem).is_err());
    // a half-space removes particles but cannot be filled
    let ins = Inserter::new(
        Region::HalfSpace {
            point: Vec3::zeros(),
            normal: Vec3::z(),
        },
        1.0,
        SizeDistribution::Constant(0.01),
        2650.0,
        0,
        Vec3::zeros(),
        1,
    );
    assert!(matches!(
        s.add_inserter(ins),
        Err(DemError::InvalidInserter {
            field: "region",
            ..
        })
    ));
}

#[test]
fn a_state_that_blows_up_is_reported_as_non_finite_with_the_particle() {
    let mut p = one(Vec3::new(0.0, 0.0, 0.1), 0.01, 2650.0);
    p.push(ParticleInit::at(Vec3::new(0.0, 0.0, 0.2), 0.01, 2650.0));
    let mut s = sys(p, vec![floor()]).unwrap();
    s.coupling_mut().force_z.as_mut_slice()[1] = Real::MAX;
    match s.advance(1e-3).unwrap_err() {
        DemError::NonFiniteState {
            id, index, field, ..
        } => {
            assert_eq!((id, index), (1, 1));
            assert!(["w", "z", "|u|"].contains(&field), "{field}");
        }
        other => panic!("{other}"),
    }
}
