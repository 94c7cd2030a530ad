//! Triangle-mesh walls.
//! * A sphere rolling and sliding down an inclined pipe (axis in a general
//!   direction, lateral start velocity) follows the same trajectory within 1 %
//!   whether the pipe is the analytic [`Wall::Pipe`] or a fine triangle mesh.
//! * A sphere resting on a shared vertex or edge of a flat mesh gets exactly
//!   one contact and the same force as on the analytic plane.
//! * The mesh read back from binary STL gives the same trajectory.

use ifprs_core::{Real, Vec3};
use ifprs_dem::*;

fn pipe_run(wall: Wall, steps: usize) -> (Vec<Vec3>, Vec3, usize) {
    let e = Vec3::new(1.0, 0.4, -0.6).normalize();
    let r_pipe = 0.05;
    let d = 0.014;
    // Start near the upper end, resting on the lowest line of the pipe.
    let down = {
        let g = Vec3::new(0.0, 0.0, -1.0);
        (g - g.dot(&e) * e).normalize()
    };
    let side = e.cross(&down);
    let start = 0.1 * e + (r_pipe - 0.5 * d) * down;
    let mut p = Particles::new();
    p.push(ParticleInit {
        position: start,
        velocity: 0.3 * side,
        angular_velocity: Vec3::zeros(),
        diameter: d,
        density: 2650.0,
        material: 0,
    });
    let m = Material::new(5e7, 0.25, 0.5, 0.3, 0.0);
    let mut prm = DemParams::default();
    prm.impact_velocity_ref_m_s = 0.5;
    let mut sys = DemSystem::new(p, vec![m], vec![wall.with_material(0)], prm).unwrap();
    let mut traj = vec![start];
    let mut max_contacts = 0;
    for _ in 0..steps {
        let r = sys.advance(0.002).unwrap();
        max_contacts = max_contacts.max(r.n_wall_contacts);
        traj.push(sys.particles().position(0));
    }
    (traj, sys.particles().velocity(0), max_contacts)
}

fn analytic() -> Wall {
    let e = Vec3::new(1.0, 0.4, -0.6).normalize();
    Wall::Pipe {
        a: Vec3::zeros(),
        b: e,
        radius: 0.05,
        cap_a: false,
        cap_b: false,
        openings: Vec::new(),
    }
}

fn mesh() -> TriMeshWall {
    let e = Vec3::new(1.0, 0.4, -0.6).normalize();
    TriMeshWall::pipe(Vec3::zeros(), e, 0.05, 180, 40, false, false).unwrap()
}

fn compare(a: &[Vec3], b: &[Vec3]) -> Real {
    let travelled = (a.last().unwrap() - a[0]).norm();
    assert!(
        travelled > 0.05,
        "the sphere travels down the pipe ({travelled} m)"
    );
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, Real::max)
        / travelled
}

#[test]
fn sphere_in_inclined_pipe_follows_the_same_trajectory_with_analytic_and_mesh_walls() {
    let steps = 300;
    let (ta, va, _) = pipe_run(analytic(), steps);
    let (tm, vm, nc) = pipe_run(Wall::Mesh(mesh()), steps);
    let err = compare(&ta, &tm);
    let verr = (va - vm).norm() / va.norm();
    eprintln!("max position difference / distance travelled = {err:.2e}, final velocity difference {verr:.2e}");
    assert!(err < 0.01, "trajectory difference {err}");
    assert!(verr < 0.01, "final velocity difference {verr}");
    assert_eq!(nc, 1, "one contact with the faceted wall at a time");
}

#[test]
fn mesh_read_back_from_stl_gives_the_same_trajectory() {
    let m = mesh();
    let path = std::env::temp_dir().join(format!("ifprs_dem_pipe_{}.stl", std::process::id()));
    m.write_stl(&path).unwrap();
    let back = TriMeshWall::from_stl(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(back.num_triangles(), m.num_triangles());
    let (ta, _, _) = pipe_run(Wall::Mesh(m), 100);
    let (tb, _, _) = pipe_run(Wall::Mesh(back), 100);
    // Vertices were rounded to f32 in the STL: tiny differences only.
    let err = compare(&ta, &tb);
    assert!(err < 1e-3, "{err}");
}

fn resting_force(wall: Wall, at: Vec3) -> (Vec3, usize) {
    let d = 0.01;
    let mut p = Particles::new();
    p.push(ParticleInit::at(
        at + Vec3::new(0.0, 0.0, 0.5 * d),
        d,
        2650.0,
    ));
    let m = Material::new(5e7, 0.25, 0.5, 0.3, 0.0);
    let mut sys = DemSystem::new(
        p,
        vec![m],
        vec![wall.with_material(0)],
        DemParams::default(),
    )
    .unwrap();
    let mut r = sys.advance(1e-3).unwrap();
    for _ in 0..300 {
        r = sys.advance(1e-3).unwrap();
    }
    (r.wall_forces[0], r.n_wall_contacts)
}

#[test]
fn sphere_on_a_shared_vertex_or_edge_gets_one_contact_and_the_plane_force() {
    // 8 x 8 quads of 2 triangles on [-0.04, 0.04]^2; the origin is a vertex
    // shared by 6 triangles (quad diagonals), (0.005, 0) lies on an edge
    // shared by two triangles.
    let m = TriMeshWall::rectangle(
        Vec3::zeros(),
        Vec3::new(0.04, 0.0, 0.0),
        Vec3::new(0.0, 0.04, 0.0),
        8,
        8,
    )
    .unwrap();
    let plane = Wall::Plane {
        point: Vec3::zeros(),
        normal: Vec3::z(),
    };
    for at in [
        Vec3::zeros(),
        Vec3::new(0.005, 0.0, 0.0),
        Vec3::new(0.0025, 0.0012, 0.0),
    ] {
        let (fp, np) = resting_force(plane.clone(), at);
        let (fm, nm) = resting_force(Wall::Mesh(m.clone()), at);
        assert_eq!(np, 1);
        assert_eq!(nm, 1, "one contact at {at:?}");
        assert!(
            (fm - fp).norm() < 1e-6 * fp.norm(),
            "mesh force {fm:?} vs plane {fp:?} at {at:?}"
        );
        // The wall carries the weight.
        let w = 2650.0 * std::f64::consts::PI / 6.0 * 1e-6 * 9.81;
        assert!((fp.z / -w - 1.0).abs() < 1e-3, "{fp:?} vs weight {w}");
    }
}

#[test]
fn a_sphere_in_an_inner_corner_of_a_mesh_box_gets_one_contact_per_face() {
    // Two perpendicular patches (floor and wall) meeting at x = 0: a sphere in
    // the corner touches both surfaces, which must stay two contacts.
    let floor = TriMeshWall::rectangle(
        Vec3::new(0.02, 0.0, 0.0),
        Vec3::new(0.02, 0.0, 0.0),
        Vec3::new(0.0, 0.02, 0.0),
        4,
        4,
    )
    .unwrap();
    let mut v = floor.vertices();
    let mut t: Vec<[u32; 3]> = floor.indices().to_vec();
    let wall = TriMeshWall::rectangle(
        Vec3::new(0.0, 0.0, 0.02),
        Vec3::new(0.0, 0.0, 0.02),
        Vec3::new(0.0, 0.02, 0.0),
        4,
        4,
    )
    .unwrap();
    let off = v.len() as u32;
    v.extend(wall.vertices());
    t.extend(
        wall.indices()
            .iter()
            .map(|f| [f[0] + off, f[1] + off, f[2] + off]),
    );
    let both = TriMeshWall::new(v, t).unwrap();
    let d = 0.01;
    let mut p = Particles::new();
    p.push(ParticleInit {
        position: Vec3::new(0.5 * d, 0.0, 0.5 * d),
        ..ParticleInit::default()
    });
    p.diameter.as_mut_slice()[0] = d;
    let m = Material::new(5e7, 0.25, 0.5, 0.3, 0.0);
    let mut prm = DemParams::default();
    prm.gravity = Vec3::new(-1.0, 0.0, -1.0) * (9.81 / 2.0f64.sqrt());
    let mut sys = DemSystem::new(p, vec![m], vec![Wall::Mesh(both).with_material(0)], prm).unwrap();
    let mut r = sys.advance(1e-3).unwrap();
    for _ in 0..100 {
        r = sys.advance(1e-3).unwrap();
    }
    assert_eq!(r.n_wall_contacts, 2);
    assert!(r.wall_forces[0].x < 0.0 && r.wall_forces[0].z < 0.0);
}
