//! Checkpoint and restart, bit for bit: 2N steps uninterrupted against N
//! steps, checkpoint, restore, N steps, with the same seed and thread count;
//! every particle column and every fluid field compared through `to_bits`.
//! The scenes are the resolved scene files `tests/scenes/checkpoint_*.toml`.

use ifprs_core::Real;
use ifprs_engine::spec::*;
use ifprs_engine::{Engine, EngineError};

/// A scene of `tests/scenes/` (resolved scene files, read by the engine
/// itself) with each `(from, to)` edit applied once; every `from` must occur.
fn scene_file(name: &str, edits: &[(&str, &str)]) -> SceneSpec {
    let path = format!("{}/tests/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    let mut text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    for (from, to) in edits {
        assert!(text.contains(from), "{from:?} not in {path}");
        text = text.replacen(from, to, 1);
    }
    SceneSpec::from_toml(&text, "test").unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A bed of rocks at the bottom of a box (lasting contacts), rocks falling
/// onto it and rocks thrown up through an outlet at the top (removal), and a
/// pour from an inserter that starts at `insert_from` [s].
fn dem_scene(insert_from: Real) -> SceneSpec {
    let start = format!("start_s = {insert_from:?}");
    scene_file("checkpoint_dem", &[("start_s = 0.0", &start)])
}

/// A few rocks settling in a small box of water, some on the floor from the
/// start (contacts), with the drag reaction `drag` and optionally an open top.
fn coupled_scene(drag: FluidSideDragSpec, open_top: bool) -> SceneSpec {
    let mut edits = vec![];
    if drag == FluidSideDragSpec::SemiImplicit {
        edits.push((
            "fluid_side_drag = \"auto\"",
            "fluid_side_drag = \"semi_implicit\"",
        ));
    }
    if open_top {
        edits.push(("z_hi = \"no_slip\"", "z_hi = \"open\""));
        edits.push(("x_lo = \"no_slip\"", "x_lo = \"free_slip\""));
    }
    let s = scene_file("checkpoint_coupled", &edits);
    assert_eq!(s.coupling.fluid_side_drag, drag);
    s
}

fn pool() -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap()
}

fn steps(e: &mut Engine, n: u64) {
    let rep = e
        .advance(n, Real::INFINITY, f64::INFINITY, Real::INFINITY)
        .unwrap();
    assert_eq!(rep.steps, n);
}

fn bits(v: &[Real]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Every particle column and (with a fluid) every field, bit for bit.
fn assert_same_state(a: &Engine, b: &Engine) {
    assert_eq!(a.time().to_bits(), b.time().to_bits());
    assert_eq!(a.steps(), b.steps());
    let (pa, pb) = (a.dem().particles(), b.dem().particles());
    assert_eq!(pa.id.as_slice(), pb.id.as_slice());
    assert_eq!(pa.material.as_slice(), pb.material.as_slice());
    assert_eq!(pa.next_id(), pb.next_id());
    let cols = |p: &ifprs_dem::Particles| -> Vec<(&'static str, Vec<u64>)> {
        vec![
            ("x", bits(p.x.as_slice())),
            ("y", bits(p.y.as_slice())),
            ("z", bits(p.z.as_slice())),
            ("u", bits(p.u.as_slice())),
            ("v", bits(p.v.as_slice())),
            ("w", bits(p.w.as_slice())),
            ("omega_x", bits(p.omega_x.as_slice())),
            ("omega_y", bits(p.omega_y.as_slice())),
            ("omega_z", bits(p.omega_z.as_slice())),
            ("diameter", bits(p.diameter.as_slice())),
            ("density", bits(p.density.as_slice())),
            ("force_x", bits(p.force_x.as_slice())),
            ("force_y", bits(p.force_y.as_slice())),
            ("force_z", bits(p.force_z.as_slice())),
            ("torque_x", bits(p.torque_x.as_slice())),
            ("torque_y", bits(p.torque_y.as_slice())),
            ("torque_z", bits(p.torque_z.as_slice())),
            ("added_mass", bits(p.added_mass.as_slice())),
            ("drag_coeff", bits(p.drag_coeff.as_slice())),
            ("drag_u", bits(p.drag_u.as_slice())),
            ("drag_v", bits(p.drag_v.as_slice())),
            ("drag_w", bits(p.drag_w.as_slice())),
        ]
    };
    for ((name, x), (_, y)) in cols(pa).into_iter().zip(cols(pb)) {
        assert_eq!(x, y, "particle column {name} differs");
    }
    let (da, db) = (a.dem(), b.dem());
    for k in 0..3 {
        assert_eq!(bits(da.drag_impulse()[k]), bits(db.drag_impulse()[k]));
    }
    assert_eq!(da.exchange_totals(), db.exchange_totals());
    assert_eq!(da.neighbor_builds(), db.neighbor_builds());
    assert_eq!(da.neighbor_pairs(), db.neighbor_pairs());
    assert_eq!(a.last().dem, b.last().dem);
    match (a.coupled(), b.coupled()) {
        (None, None) => {}
        (Some(ca), Some(cb)) => {
            let (fa, fb) = (&ca.fluid, &cb.fluid);
            let fields = |f: &ifprs_fvm::FluidSolver| -> Vec<(String, Vec<u64>)> {
                let mut out = vec![
                    ("u".to_string(), bits(f.u().as_slice())),
                    ("v".into(), bits(f.v().as_slice())),
                    ("w".into(), bits(f.w().as_slice())),
                    ("p".into(), bits(f.p().as_slice())),
                    ("p_dyn".into(), bits(f.p_dyn().as_slice())),
                    ("alpha_c".into(), bits(f.alpha_c().as_slice())),
                    ("alpha_c_prev".into(), bits(f.alpha_c_prev().as_slice())),
                    ("drag_coeff".into(), bits(f.drag_coeff().as_slice())),
                    ("nu_sgs".into(), bits(f.nu_sgs().as_slice())),
                    ("k_sgs".into(), bits(f.k_sgs().as_slice())),
                ];
                for ax in 0..3 {
                    out.push((format!("face velocity {ax}"), bits(&f.face_velocity(ax))));
                    out.push((format!("grad_p {ax}"), bits(f.grad_p(ax).as_slice())));
                    out.push((format!("visc {ax}"), bits(f.visc(ax).as_slice())));
                    out.push((format!("dudt {ax}"), bits(f.dudt(ax).as_slice())));
                    out.push((format!("force {ax}"), bits(f.force_density(ax).as_slice())));
                }
                out
            };
            for ((name, x), (_, y)) in fields(fa).into_iter().zip(fields(fb)) {
                assert_eq!(x, y, "fluid field {name} differs");
            }
            assert_eq!(fa.time().to_bits(), fb.time().to_bits());
            assert_eq!(fa.steps(), fb.steps());
            for ax in 0..3 {
                assert_eq!(bits(ca.sampled_velocity(ax)), bits(cb.sampled_velocity(ax)));
                assert_eq!(
                    bits(ca.interaction_force(ax)),
                    bits(cb.interaction_force(ax))
                );
            }
            assert_eq!(bits(ca.sampled_alpha()), bits(cb.sampled_alpha()));
            assert_eq!(ca.time().to_bits(), cb.time().to_bits());
            assert_eq!(ca.steps(), cb.steps());
            let (ra, rb) = (
                a.last().coupled.as_ref().unwrap(),
                b.last().coupled.as_ref().unwrap(),
            );
            assert_eq!(
                ra.momentum_from_particles, rb.momentum_from_particles,
                "momentum from particles"
            );
            assert_eq!(ra.momentum_to_fluid, rb.momentum_to_fluid);
            assert_eq!(ra.fluid.pressure.cycles, rb.fluid.pressure.cycles);
        }
        _ => panic!("one engine has a fluid, the other not"),
    }
}

/// 2N steps straight against N + checkpoint + restore + N.
fn restart_is_bit_identical(spec: SceneSpec, n: u64) -> (Engine, Engine) {
    pool().install(|| {
        let mut straight = Engine::build(spec.clone()).unwrap();
        steps(&mut straight, 2 * n);

        let mut first = Engine::build(spec.clone()).unwrap();
        steps(&mut first, n);
        let data = first.checkpoint().unwrap();
        let mut resumed = Engine::from_checkpoint(&data).unwrap();
        // The checkpoint carries the scene as a file, which reads back to the spec.
        assert_eq!(resumed.spec(), &spec);
        assert_eq!(resumed.scene_toml().unwrap(), spec.to_toml().unwrap());
        // The restored engine holds exactly the saved state.
        assert!(
            resumed.checkpoint().unwrap() == data,
            "re-saving a restored engine changes the bytes"
        );
        assert_same_state(&first, &resumed);
        drop(first);
        steps(&mut resumed, n);
        assert_same_state(&straight, &resumed);
        (straight, resumed)
    })
}

#[test]
fn dem_pour_with_insertion_and_removal_restarts_bit_for_bit() {
    let (straight, resumed) = restart_is_bit_identical(dem_scene(0.0), 40);
    let ((ins, _), (rem, _)) = resumed.dem().exchange_totals();
    assert!(ins > 5, "the test must insert particles (inserted {ins})");
    assert!(rem > 3, "the test must remove particles (removed {rem})");
    assert!(
        straight.last().dem.n_contacts > 0,
        "the test must have contacts"
    );
    // A checkpoint at a step where the pair list waits for a rebuild after
    // insertion (pending index map) is covered too: every step inserts.
    assert!(straight.last().dem.inserted > 0 || straight.last().dem.removed > 0);
}

#[test]
fn dem_restart_at_several_points_matches_the_straight_run() {
    // Checkpoints at step 0 (nothing computed yet), with cached contact
    // forces and no topology change (before insertion starts at 0.03 s,
    // step 15), and with pending insertions and removals.
    // A step that removes particles while the bed below holds contacts: its
    // checkpoint holds the index map the next rebuild must apply to the
    // contact history.
    let n_removal = pool().install(|| {
        let mut probe = Engine::build(dem_scene(0.03)).unwrap();
        (1..=80u64)
            .find(|&k| {
                steps(&mut probe, 1);
                k >= 30 && probe.last().dem.removed > 0 && probe.last().dem.n_particle_contacts > 0
            })
            .expect("the scene removes particles within 80 steps")
    });
    for n in [0u64, 1, 9, 14, 16, 25, n_removal] {
        pool().install(|| {
            let spec = dem_scene(0.03);
            let mut straight = Engine::build(spec.clone()).unwrap();
            steps(&mut straight, n + 6);
            let mut first = Engine::build(spec).unwrap();
            if n > 0 {
                steps(&mut first, n);
            }
            let mut resumed = Engine::from_checkpoint(&first.checkpoint().unwrap()).unwrap();
            steps(&mut resumed, 6);
            assert_same_state(&straight, &resumed);
        });
    }
}

#[test]
fn coupled_settling_restarts_bit_for_bit() {
    for (drag, open_top, n) in [
        (FluidSideDragSpec::Auto, false, 12),
        (FluidSideDragSpec::SemiImplicit, true, 9),
    ] {
        let (straight, _) = restart_is_bit_identical(coupled_scene(drag, open_top), n);
        let c = straight.coupled().unwrap();
        assert!(
            c.fluid.u().as_slice().iter().any(|&u| u != 0.0),
            "the fluid must move"
        );
        assert!(
            straight.last().dem.n_contacts > 0,
            "the test must have contacts"
        );
        assert_eq!(
            straight.last().coupled.as_ref().unwrap().semi_implicit,
            drag == FluidSideDragSpec::SemiImplicit
        );
    }
}

#[test]
fn damaged_checkpoints_are_refused_with_a_clear_error() {
    let data = pool().install(|| {
        let mut e = Engine::build(coupled_scene(FluidSideDragSpec::Auto, false)).unwrap();
        steps(&mut e, 2);
        e.checkpoint().unwrap()
    });
    let refuse = |bytes: &[u8]| -> String {
        match pool().install(|| Engine::from_checkpoint(bytes)) {
            Err(e @ EngineError::Checkpoint(_)) => e.to_string(),
            Err(e) => panic!("wrong error kind: {e}"),
            Ok(_) => panic!("damaged checkpoint accepted"),
        }
    };
    // Truncated anywhere.
    for cut in [
        0,
        3,
        8,
        11,
        20,
        40,
        data.len() / 2,
        data.len() - 9,
        data.len() - 1,
    ] {
        let msg = refuse(&data[..cut]);
        assert!(
            msg.contains("truncated") || msg.contains("not an ifprs checkpoint"),
            "cut {cut}: {msg}"
        );
    }
    // One flipped bit in the body.
    let mut bad = data.clone();
    let k = bad.len() / 3;
    bad[k] ^= 0x10;
    assert!(refuse(&bad).contains("corrupted"));
    // Wrong magic.
    let mut bad = data.clone();
    bad[0] = b'X';
    assert!(refuse(&bad).contains("not an ifprs checkpoint"));
    // A newer format version.
    let mut bad = data.clone();
    bad[8..12].copy_from_slice(&99u32.to_le_bytes());
    let msg = refuse(&bad);
    assert!(msg.contains("version 99") && msg.contains("newer"), "{msg}");
    // Trailing garbage.
    let mut bad = data.clone();
    bad.extend_from_slice(b"xx");
    assert!(refuse(&bad).contains("unexpected bytes"));
}

/// A binary STL of an inclined square ramp (two triangles per cell of a
/// `k x k` subdivision) from (0, 0, z0) to (0.1, 0.1, z1) rising along x.
fn ramp_stl(path: &std::path::Path, k: usize, z0: f32, z1: f32) {
    let mut tris: Vec<[[f32; 3]; 3]> = Vec::new();
    let h = 0.1 / k as f32;
    let z = |x: f32| z0 + (z1 - z0) * x / 0.1;
    for i in 0..k {
        for j in 0..k {
            let (x0, x1, y0, y1) = (
                i as f32 * h,
                (i + 1) as f32 * h,
                j as f32 * h,
                (j + 1) as f32 * h,
            );
            let a = [x0, y0, z(x0)];
            let b = [x1, y0, z(x1)];
            let c = [x1, y1, z(x1)];
            let d = [x0, y1, z(x0)];
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    let mut bytes = vec![0u8; 80];
    bytes.extend_from_slice(&(tris.len() as u32).to_le_bytes());
    for t in &tris {
        bytes.extend_from_slice(&[0u8; 12]);
        for p in t {
            for c in p {
                bytes.extend_from_slice(&c.to_le_bytes());
            }
        }
        bytes.extend_from_slice(&[0u8; 2]);
    }
    std::fs::write(path, bytes).unwrap();
}

#[test]
fn dem_rocks_on_a_mesh_ramp_restart_bit_for_bit() {
    let dir = std::env::temp_dir().join(format!("ifprs-ckpt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let stl = dir.join("ramp.stl");
    ramp_stl(&stl, 4, 0.0, 0.03);
    let s = scene_file(
        "checkpoint_mesh",
        &[("RAMP_STL", &stl.to_string_lossy().replace('\\', "/"))],
    );
    let (straight, _) = restart_is_bit_identical(s.clone(), 25);
    assert!(
        straight.last().dem.n_wall_contacts > 0,
        "the test must touch the ramp"
    );
    // A changed STL file is refused instead of continuing on other geometry.
    let data = pool().install(|| Engine::build(s).unwrap().checkpoint().unwrap());
    ramp_stl(&stl, 4, 0.0, 0.031);
    match pool().install(|| Engine::from_checkpoint(&data)) {
        Err(e @ EngineError::Checkpoint(_)) => assert!(e.to_string().contains("mesh"), "{e}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a changed mesh was accepted"),
    }
    std::fs::remove_dir_all(&dir).ok();
}
