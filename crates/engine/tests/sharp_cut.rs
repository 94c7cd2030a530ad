//! A step that is cut far below the one before it (a Courant cut, an exact landing)
//! must not kick the particles (issue 19, item 10; docs/verification.md, "Sliver
//! steps"): the coupled step's rate of change of the fluid fraction is the change of
//! the spread over the DEM advance that made it, not over the step being taken.

use ifprs_engine::Engine;

fn scene(name: &str) -> String {
    let path = format!("{}/tests/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn velocity(e: &Engine) -> [f64; 3] {
    let p = e.dem().particles();
    [p.u[0], p.v[0], p.w[0]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn diff(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

#[test]
fn a_step_cut_a_thousandfold_does_not_kick_a_settling_sphere() {
    let text = scene("settling_sphere");
    let mut cut = Engine::from_toml(&text, "sharp cut").unwrap();
    let mut plain = Engine::from_toml(&text, "sharp cut").unwrap();
    // 0.1 s of settling: the sphere moves at a good fraction of its terminal velocity
    for _ in 0..100 {
        cut.step_once(f64::INFINITY).unwrap();
        plain.step_once(f64::INFINITY).unwrap();
    }
    let dt = cut.last().dt;
    let before = velocity(&cut);
    assert!(norm(before) > 0.05, "the sphere moves: {before:?}");
    // one step a thousand times shorter: in 1e-6 s gravity, buoyancy and drag change the
    // velocity by ~1e-5 m/s; a kick of the order of rho du / dt would be metres per second
    cut.step_once(dt * 1e-3).unwrap();
    let after = velocity(&cut);
    assert!(
        diff(after, before) < 1e-3 * norm(before),
        "velocity {before:?} -> {after:?} in a 1e-6 s step"
    );
    // and the run goes on as the uncut one: after 20 more steps within 1 % of its velocity
    for _ in 0..20 {
        cut.step_once(f64::INFINITY).unwrap();
        plain.step_once(f64::INFINITY).unwrap();
    }
    let (a, b) = (velocity(&cut), velocity(&plain));
    assert!(
        diff(a, b) < 0.01 * norm(b),
        "after the cut {a:?}, without it {b:?}"
    );
}
