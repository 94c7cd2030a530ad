//! The engine reads resolved scene files itself (`SceneSpec::from_toml`):
//! the files under `tests/scenes/` are presets written by
//! `ifprs.Scene.to_toml()` (a Python test keeps them equal to the presets).
//! A typo in a key or an enum value is refused with the key path and the
//! allowed values, never read as another model.

use ifprs_coupling::forces::DragLaw;
use ifprs_coupling::kernel::KernelKind;
use ifprs_coupling::lateral::MagnusCoefficient;
use ifprs_engine::spec::*;
use ifprs_engine::{DetailValue, Engine, EngineError, ErrorKind};

fn scene(name: &str) -> String {
    let path = format!("{}/tests/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The scene error for `text` (panics if it reads).
fn refused_error(text: &str) -> EngineError {
    match SceneSpec::from_toml(text, "test") {
        Err(e) if e.kind() == ErrorKind::Scene => e,
        Err(e) => panic!("wrong error kind: {e}"),
        Ok(_) => panic!("accepted:\n{text}"),
    }
}

fn refused(text: &str) -> String {
    refused_error(text).to_string()
}

/// `text` with the first occurrence of `from` replaced (which must exist).
fn edit(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "{from:?} not in the scene");
    text.replacen(from, to, 1)
}

#[test]
fn the_settling_sphere_file_builds_and_steps() {
    let text = scene("settling_sphere");
    let mut e = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| Engine::from_toml(&text, "h").unwrap());
    let s = e.spec();
    assert_eq!(s.name, "settling_sphere_d10mm_dx10mm");
    assert_eq!(s.scene_hash, "h");
    let f = s.fluid.as_ref().unwrap();
    assert_eq!(f.density, 998.2);
    assert_eq!(f.grid.spacing, Some(0.01));
    assert_eq!(f.grid.boundaries, [BoundarySpec::NoSlip; 6]);
    match &s.particles[0].placement {
        PlacementSpec::Explicit {
            positions,
            diameters,
        } => {
            assert_eq!(positions.len(), 1);
            assert_eq!(positions[0][2], 0.8);
            assert_eq!(diameters.as_deref(), Some(&[0.01][..]));
        }
        other => panic!("{other:?}"),
    }
    e.advance(3, f64::INFINITY, f64::INFINITY, f64::INFINITY)
        .unwrap();
    assert_eq!(e.steps(), 3);
    // The engine hands back the file it was built from, verbatim.
    assert_eq!(e.scene_toml().unwrap(), text);
}

#[test]
fn every_scene_file_reads_back_to_the_same_spec_after_writing() {
    for name in ["settling_sphere", "pipe_pour"] {
        let spec = SceneSpec::from_toml(&scene(name), "h").unwrap();
        let written = spec.to_toml().unwrap();
        assert_eq!(SceneSpec::from_toml(&written, "h").unwrap(), spec, "{name}");
    }
}

#[test]
fn an_unknown_enum_value_is_refused_with_its_key_and_the_allowed_values() {
    let sphere = scene("settling_sphere");
    let pour = scene("pipe_pour");
    let cases = [
        (
            &sphere,
            "turbulence = \"laminar\"",
            "turbulence = \"lamnar\"",
            "fluid.turbulence",
            "`smagorinsky`",
        ),
        (
            &sphere,
            "x_hi = \"no_slip\"",
            "x_hi = \"noslip\"",
            "fluid.grid.boundaries.x_hi",
            "`free_slip`",
        ),
        (
            &sphere,
            "kernel = \"gaussian_polynomial\"",
            "kernel = \"gauss\"",
            "coupling.kernel",
            "`gaussian_exact`",
        ),
        (
            &sphere,
            "drag_law = \"brown_lawler\"",
            "drag_law = \"brown\"",
            "forces.drag_law",
            "`schiller_naumann`",
        ),
        (
            &sphere,
            "fluid_stress = \"pressure_and_viscous\"",
            "fluid_stress = \"none\"",
            "forces.fluid_stress",
            "`off`",
        ),
        (
            &sphere,
            "sampling = \"undisturbed\"",
            "sampling = \"same\"",
            "coupling.sampling",
            "`same_as_spreading`",
        ),
        (
            &sphere,
            "fluid_side_drag = \"auto\"",
            "fluid_side_drag = \"implicit\"",
            "coupling.fluid_side_drag",
            "`semi_implicit`",
        ),
        (
            &sphere,
            "shedding_mode = \"lower\"",
            "shedding_mode = \"low\"",
            "forces.shedding_mode",
            "`higher`",
        ),
        (
            &sphere,
            "contact_model = \"hertz\"",
            "contact_model = \"hooke\"",
            "dem.contact_model",
            "`linear`",
        ),
        (
            &sphere,
            "wet_restitution = \"auto\"",
            "wet_restitution = \"yes\"",
            "dem.wet_restitution",
            "`on`",
        ),
        (
            &sphere,
            "placement = \"explicit\"",
            "placement = \"given\"",
            "particles[0].placement",
            "`lattice`",
        ),
        (
            &sphere,
            "shape = \"box\"",
            "shape = \"cube\"",
            "dem.walls[0]",
            "`pipe`",
        ),
        (
            &sphere,
            "kind = \"constant\"",
            "kind = \"fixed\"",
            "particles[0].diameter",
            "`lognormal`",
        ),
        (
            &pour,
            "shape = \"pipe\"",
            "shape = \"tube\"",
            "dem.walls[0]",
            "`mesh`",
        ),
    ];
    for (text, from, to, key, allowed) in cases {
        let e = refused_error(&edit(text, from, to));
        let msg = e.to_string();
        assert!(msg.contains(key) && msg.contains(allowed), "{to}: {msg}");
        // The same, structured (the Python exception's key, value and limit).
        let d = e.detail();
        let given = to.split('"').nth(1).unwrap();
        assert!(
            d.key.as_deref().is_some_and(|k| k.starts_with(key)),
            "{d:?}"
        );
        assert_eq!(d.value, Some(DetailValue::Text(given.into())), "{to}");
        assert!(
            matches!(&d.limit, Some(DetailValue::Text(l)) if l.contains(allowed)),
            "{d:?}"
        );
    }
    // Enum names the coupling crate owns are checked against its own list.
    // (with the model off too: a typo is never ignored)
    let msg = refused(&edit(
        &sphere,
        "magnus_coefficient = \"lukerchenko\"",
        "magnus_coefficient = \"magnus\"",
    ));
    for m in MagnusCoefficient::ALL {
        assert!(msg.contains(m.name()), "{msg}");
    }
    assert!(msg.contains("forces.magnus_coefficient"), "{msg}");
    let msg = refused(&edit(
        &sphere,
        "drag_law = \"brown_lawler\"",
        "drag_law = \"x\"",
    ));
    assert!(DragLaw::ALL.iter().all(|d| msg.contains(d.name())), "{msg}");
    let msg = refused(&edit(
        &sphere,
        "kernel = \"gaussian_polynomial\"",
        "kernel = \"x\"",
    ));
    assert!(
        KernelKind::ALL.iter().all(|k| msg.contains(k.name())),
        "{msg}"
    );
}

#[test]
fn unknown_and_missing_keys_and_bad_values_are_refused_with_their_key() {
    let text = scene("settling_sphere");
    let msg = refused(&edit(
        &text,
        "density_kg_m3 = 998.2",
        "densty_kg_m3 = 998.2",
    ));
    assert!(
        msg.contains("fluid.densty_kg_m3") && msg.contains("unknown field"),
        "{msg}"
    );
    let msg = refused(&edit(&text, "courant_max = 0.5\n", ""));
    assert!(
        msg.contains("fluid") && msg.contains("courant_max"),
        "{msg}"
    );
    let msg = refused(&edit(&text, "seed = 0", "seed = -1"));
    assert!(msg.contains("seed"), "{msg}");
    let msg = refused(&edit(
        &text,
        "upper_m = [0.3, 0.3, 0.9]",
        "upper_m = [0.3, 0.3]",
    ));
    assert!(
        msg.contains("fluid.grid.upper_m") && msg.contains("length 3"),
        "{msg}"
    );
    let msg = refused(&edit(&text, "gamma = 1.0", "gamma = \"one\""));
    assert!(msg.contains("coupling.gamma"), "{msg}");
    let msg = refused(&edit(
        &text,
        "positions_m = [0.15, 0.15, 0.8]",
        "positions_m = [0.15, 0.15]",
    ));
    assert!(
        msg.contains("particles[0].positions_m") && msg.contains("3 numbers"),
        "{msg}"
    );
    let msg = refused(&edit(
        &text,
        "material = \"rock\"",
        "material = \"granite\"",
    ));
    assert!(
        msg.contains("particles[0].material") && msg.contains("\"rock\""),
        "{msg}"
    );
    let msg = refused(&edit(&text, "seed = 0", "seed = = 0"));
    assert!(msg.contains("line 3"), "{msg}");
}

#[test]
fn a_spec_no_scene_file_expresses_is_refused_by_checkpoint_not_saved_wrong() {
    let mut spec = SceneSpec::from_toml(&scene("pipe_pour"), "h").unwrap();
    // An index past the materials is written as a name no material has.
    spec.particles[0].material = 5;
    let e = spec.to_toml().unwrap_err();
    assert!(e.to_string().contains("names no material"), "{e}");
}
