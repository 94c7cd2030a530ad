//! Assembly of a [`SceneSpec`] into DEM, fluid and coupling state.

use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};
use ifprs_coupling::forces::{DragModel, ForceModels};
use ifprs_coupling::kernel::KernelParams;
use ifprs_coupling::step::{CoupledSystem, CouplingParams, FluidSideDrag};
use ifprs_dem::contact::{ContactModel, WetRestitution};
use ifprs_dem::{
    DemParams, DemSystem, Inserter, Material, PairOverride, ParticleInit, Particles, PipeOpening,
    Remover, TriMeshWall, Wall, WallDef,
};
use ifprs_fvm::sdf::{BoxShape, EllipticPipeInterior, PipeInterior, Sdf};
use ifprs_fvm::{
    Boundaries, BoundaryCondition, CutCellOptions, FluidParams, FluidSolver, Geometry, Grid, Side,
    Turbulence,
};

use crate::placement::{lattice_placement, random_placement};
use crate::spec::*;
use crate::EngineError;

/// `r` as an insertion region: a half-space is refused with `what` named.
fn bounded_region(r: &Region, what: &str) -> Result<Region, EngineError> {
    if r.is_bounded() {
        Ok(r.clone())
    } else {
        Err(EngineError::Scene(format!(
            "{what}: a half-space is unbounded; use a box or cylinder"
        )))
    }
}

/// The DEM material of a material spec.
pub fn dem_material(m: &MaterialSpec) -> Material {
    let mut mat = Material::new(
        m.youngs_modulus,
        m.poisson_ratio,
        m.restitution,
        m.sliding_friction,
        m.rolling_friction,
    );
    if let Some(k) = m.normal_stiffness {
        mat = mat.with_normal_stiffness(k);
    }
    mat.density_hint = Some(m.density);
    mat
}

/// Initial particles of the scene (placement with the scene seed).
pub fn initial_particles(spec: &SceneSpec) -> Result<Particles, EngineError> {
    let mut particles = Particles::new();
    let mut rng = Rng::stream(spec.seed, 0x91ace);
    let mut placed_pos: Vec<Vec3> = Vec::new();
    let mut placed_d: Vec<Real> = Vec::new();
    for (gi, g) in spec.particles.iter().enumerate() {
        let what = format!("particles[{gi}]");
        let mat = &spec.materials[g.material];
        let (pos, diam): (Vec<Vec3>, Vec<Real>) = match &g.placement {
            PlacementSpec::Explicit {
                positions,
                diameters,
            } => {
                let d = match diameters {
                    Some(d) => d.clone(),
                    None => positions.iter().map(|_| g.size.sample(&mut rng)).collect(),
                };
                (positions.clone(), d)
            }
            PlacementSpec::Random | PlacementSpec::Lattice => {
                let region = g
                    .region
                    .as_ref()
                    .ok_or_else(|| EngineError::Scene(format!("{what}.region is required")))?;
                let n = match (g.count, g.volume_fraction) {
                    (Some(n), _) => n,
                    (None, Some(phi)) => {
                        (phi * region.volume() / g.size.mean_volume()).round() as usize
                    }
                    (None, None) => {
                        return Err(EngineError::Scene(format!(
                            "{what}: give count or volume_fraction"
                        )))
                    }
                };
                if matches!(g.placement, PlacementSpec::Random) {
                    random_placement(
                        region,
                        n,
                        &g.size,
                        g.wall_clearance,
                        (&placed_pos, &placed_d),
                        &mut rng,
                        &what,
                    )?
                } else {
                    let d = match g.size {
                        SizeDistribution::Constant(d) => d,
                        _ => g.size.max_diameter(),
                    };
                    let pos = lattice_placement(region, n, d, g.wall_clearance, &what)?;
                    let diam = pos
                        .iter()
                        .map(|_| {
                            if matches!(g.size, SizeDistribution::Constant(_)) {
                                d
                            } else {
                                g.size.sample(&mut rng)
                            }
                        })
                        .collect();
                    (pos, diam)
                }
            }
        };
        for (p, d) in pos.iter().zip(&diam) {
            let mut init = ParticleInit::at(*p, *d, mat.density);
            init.velocity = g.velocity;
            init.material = g.material as u32;
            particles.push(init);
        }
        placed_pos.extend(pos);
        placed_d.extend(diam);
    }
    Ok(particles)
}

/// The openings of the pipe wall `dem.walls[wall]` from `start` to `end`,
/// checked: each axial range inside the pipe and each direction across its
/// axis (an error names the opening's key).
fn pipe_openings(
    wall: usize,
    start: &Vec3,
    end: &Vec3,
    openings: &[PipeOpeningSpec],
) -> Result<Vec<PipeOpening>, EngineError> {
    let axis = end - start;
    let len = axis.norm();
    let bad =
        |j: usize, field: &str, value: String, limit: String, what: &str| EngineError::SceneKey {
            key: format!("dem.walls[{wall}].openings[{j}].{field}"),
            value: Some(value),
            limit: Some(limit),
            message: format!("dem.walls[{wall}].openings[{j}].{field}: {what}"),
        };
    openings
        .iter()
        .enumerate()
        .map(|(j, o)| {
            let [s0, s1] = o.along;
            if !(s0.is_finite() && s1.is_finite() && 0.0 <= s0 && s0 < s1 && s1 <= len) {
                return Err(bad(
                    j,
                    "along_m",
                    format!("{:?}", o.along),
                    format!("0 <= along_m[0] < along_m[1] <= {len} m (the pipe's length)"),
                    "the opening must lie along the pipe, its start before its end",
                ));
            }
            if !(o.half_angle_deg.is_finite()
                && o.half_angle_deg > 0.0
                && o.half_angle_deg <= 180.0)
            {
                return Err(bad(
                    j,
                    "half_angle_deg",
                    format!("{}", o.half_angle_deg),
                    "(0, 180] degrees".into(),
                    "the half-angle of an opening must lie in (0, 180] degrees",
                ));
            }
            let t = o.toward;
            let across = if len > 0.0 {
                t - axis * (t.dot(&axis) / (len * len))
            } else {
                t
            };
            if !(t.iter().all(|c| c.is_finite()) && across.norm() > 1e-9 * t.norm()) {
                return Err(bad(
                    j,
                    "toward",
                    format!("{:?}", [t.x, t.y, t.z]),
                    "a direction not parallel to end_m - start_m".into(),
                    "an opening's direction must have a part across the pipe's axis",
                ));
            }
            Ok(PipeOpening {
                along: o.along,
                toward: t,
                half_angle: o.half_angle_deg.to_radians(),
            })
        })
        .collect()
}

/// The DEM system of the scene (particles, walls, inserters, removers).
pub fn dem_system(spec: &SceneSpec) -> Result<DemSystem, EngineError> {
    let materials: Vec<Material> = spec.materials.iter().map(dem_material).collect();
    let mut walls = Vec::new();
    for (i, w) in spec.dem.walls.iter().enumerate() {
        let wall = match &w.shape {
            WallShapeSpec::Plane { point, normal } => Wall::Plane {
                point: *point,
                normal: *normal,
            },
            WallShapeSpec::Box {
                lower,
                upper,
                inside,
            } => Wall::Box {
                min: *lower,
                max: *upper,
                inside: *inside,
            },
            WallShapeSpec::Pipe {
                start,
                end,
                radius,
                cap_start,
                cap_end,
                openings,
            } => Wall::Pipe {
                a: *start,
                b: *end,
                radius: *radius,
                cap_a: *cap_start,
                cap_b: *cap_end,
                openings: pipe_openings(i, start, end, openings)?,
            },
            WallShapeSpec::EllipticPipe {
                start,
                end,
                semi_axes,
                major,
                cap_start,
                cap_end,
            } => Wall::EllipticPipe {
                a: *start,
                b: *end,
                semi_axes: *semi_axes,
                major: *major,
                cap_a: *cap_start,
                cap_b: *cap_end,
            },
            WallShapeSpec::Mesh { stl_path, scale } => {
                let mut mesh = TriMeshWall::from_stl(stl_path)
                    .map_err(|e| EngineError::Scene(format!("dem.walls[{i}].stl_path: {e}")))?;
                if *scale != 1.0 {
                    let v = mesh.vertices().iter().map(|p| p * *scale).collect();
                    mesh = TriMeshWall::new(v, mesh.indices().to_vec())
                        .map_err(|e| EngineError::Scene(format!("dem.walls[{i}].scale: {e}")))?;
                }
                Wall::Mesh(mesh)
            }
        };
        walls.push(WallDef {
            wall,
            material: w.material as u32,
        });
    }
    let wet = match (spec.dem.wet_restitution, &spec.fluid) {
        (WetRestitutionSpec::Off, _) | (WetRestitutionSpec::Auto, None) => None,
        (WetRestitutionSpec::On, None) => {
            return Err(EngineError::Scene("dem.wet_restitution = 'on' needs a fluid (the Stokes number uses its density and viscosity)".into()))
        }
        (_, Some(f)) => {
            let mut w = WetRestitution::new(f.density, f.density * f.kinematic_viscosity);
            w.added_mass_coeff = if spec.forces.added_mass { spec.forces.added_mass_coefficient } else { 0.5 };
            w.beta_l = ifprs_core::consts::LEGENDRE_BETA;
            Some(w)
        }
    };
    let mut params = DemParams::default();
    params.gravity = spec.gravity;
    params.contact_model = match spec.dem.contact_model {
        ContactModelSpec::Hertz => ContactModel::Hertz,
        ContactModelSpec::Linear => ContactModel::LinearSpringDashpot,
    };
    params.collision_resolution_steps = spec.dem.collision_resolution_steps;
    params.dt_fixed = spec.dem.dt;
    params.impact_velocity_ref_m_s = spec.dem.impact_velocity;
    params.wet_restitution = wet;
    params.pair_overrides = spec
        .dem
        .pairs
        .iter()
        .map(|p| PairOverride {
            materials: p.materials.map(|m| m as u32),
            sliding_friction: p.sliding_friction,
            rolling_friction: p.rolling_friction,
            restitution: p.restitution,
        })
        .collect();
    let particles = initial_particles(spec)?;
    let mut dem = DemSystem::new(particles, materials, walls, params)?;
    for (i, ins) in spec.insertion.iter().enumerate() {
        let what = format!("insertion[{i}].region");
        let mut inserter = Inserter::new(
            bounded_region(&ins.region, &what)?,
            ins.mass_rate,
            ins.size.clone(),
            spec.materials[ins.material].density,
            ins.material as u32,
            ins.velocity,
            Rng::stream(spec.seed, 0x1a5e47 + i as u64).next_u64(),
        );
        inserter.start_time = ins.start;
        inserter.end_time = if ins.end >= 1e29 { None } else { Some(ins.end) };
        dem.add_inserter(inserter)?;
    }
    for r in &spec.removal {
        dem.add_remover(Remover { region: r.clone() })?;
    }
    Ok(dem)
}

/// Face coordinates along one axis: base spacing `h0`, refined bands
/// `(lo, hi, h)`, with the spacing graded by at most 30% from cell to cell.
pub fn graded_faces(lo: Real, hi: Real, h0: Real, bands: &[(Real, Real, Real)]) -> Vec<Real> {
    let len = hi - lo;
    if bands.is_empty() {
        let n = (len / h0 - 1e-9).ceil().max(1.0) as usize;
        return (0..=n)
            .map(|i| {
                if i == n {
                    hi
                } else {
                    lo + len * i as Real / n as Real
                }
            })
            .collect();
    }
    let target = |x: Real| -> Real {
        let mut h = h0;
        for &(a, b, hb) in bands {
            if x >= a - 1e-12 && x <= b + 1e-12 {
                h = h.min(hb);
            }
        }
        h
    };
    // Lipschitz envelope with slope 0.3: h(x) = min_y target(y) + 0.3 |x - y|.
    let h_min = bands.iter().map(|b| b.2).fold(h0, Real::min);
    let samples = ((len / (0.25 * h_min)).ceil() as usize).clamp(2, 2_000_000);
    let xs: Vec<Real> = (0..=samples)
        .map(|i| lo + len * i as Real / samples as Real)
        .collect();
    let mut h: Vec<Real> = xs.iter().map(|&x| target(x)).collect();
    let dx = len / samples as Real;
    for i in 1..h.len() {
        h[i] = h[i].min(h[i - 1] + 0.3 * dx);
    }
    for i in (0..h.len() - 1).rev() {
        h[i] = h[i].min(h[i + 1] + 0.3 * dx);
    }
    let h_at = |x: Real| -> Real {
        let t = ((x - lo) / dx).clamp(0.0, samples as Real);
        let i = (t.floor() as usize).min(samples - 1);
        let f = t - i as Real;
        h[i] * (1.0 - f) + h[i + 1] * f
    };
    let mut faces = vec![lo];
    let mut x = lo;
    while x < hi - 1e-12 * len {
        let step = h_at(x);
        x += step;
        faces.push(x);
    }
    // rescale so the last face lands on hi
    let total = faces[faces.len() - 1] - lo;
    if faces.len() > 2 && (total - len).abs() > 0.5 * h_at(hi) {
        faces.pop();
    }
    let total = faces[faces.len() - 1] - lo;
    for f in faces.iter_mut() {
        *f = lo + (*f - lo) * len / total;
    }
    let n = faces.len() - 1;
    faces[n] = hi;
    faces
}

/// Memory of a coupled scene per fluid-grid cell [bytes]: the fluid's padded fields,
/// faces, multigrid levels and scratch, the coupling's cell fields and the cut-cell
/// geometry, measured as peak resident memory over construction and two steps: 970-1060
/// B on boxes of 64k-512k cells, 1016 on the default scene (84k cells), 883 on the thesis
/// scene (425k cells).
pub const FLUID_BYTES_PER_CELL: f64 = 1000.0;
/// Memory per particle [bytes] (columns, contact history, neighbour lists, coupling slots).
pub const BYTES_PER_PARTICLE: f64 = 2000.0;

/// Predicted memory of a scene with `cells` fluid cells and `particles` particles [bytes].
pub fn predicted_memory_bytes(cells: f64, particles: f64) -> f64 {
    cells * FLUID_BYTES_PER_CELL + particles * BYTES_PER_PARTICLE
}

/// Memory the system can give this process now [bytes]: `MemAvailable` of
/// `/proc/meminfo`, or less where a cgroup (v2) limit leaves less; `None` where neither
/// can be read.
pub fn available_memory_bytes() -> Option<f64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| {
            let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
            line.split_whitespace()
                .nth(1)?
                .parse::<f64>()
                .ok()
                .map(|kb| kb * 1024.0)
        });
    let read = |f: &str| {
        std::fs::read_to_string(format!("/sys/fs/cgroup/{f}"))
            .ok()?
            .trim()
            .parse::<f64>()
            .ok()
    };
    let cgroup = match (read("memory.max"), read("memory.current")) {
        (Some(max), Some(cur)) => Some((max - cur).max(0.0)),
        _ => None, // no limit ("max" does not parse) or no cgroup v2
    };
    match (meminfo, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// Most cells along one axis: beyond it the face list alone (8 bytes a face) would be
/// a large allocation, and no 3D grid of that many cells per axis fits in any memory.
pub const MAX_CELLS_PER_AXIS: f64 = 1e7;

/// Cells along axis `a` of the grid of `g`, bounded before any allocation: exact for
/// `cells`, else from the finest spacing along the axis (an upper bound for graded
/// grids, whose faces are then computed and counted exactly).
fn cells_bound(g: &GridSpec, a: usize) -> f64 {
    if g.two_d && a == 1 {
        return 1.0;
    }
    let len = g.upper[a] - g.lower[a];
    let h0 = match (g.spacing, g.cells) {
        (_, Some(c)) if g.refine.is_empty() => return c[a] as f64,
        (Some(h), _) => h,
        (None, Some(c)) => len / c[a] as Real,
        (None, None) => return 1.0,
    };
    let finest = g.refine.iter().fold(h0, |h, r| h.min(r.spacing));
    (len / finest).ceil().max(1.0)
}

/// Refuses a grid of `cells` cells whose predicted memory exceeds what the system has,
/// before the 3D fields are allocated (an allocation that fails aborts the process,
/// Python included).
fn check_grid_memory(cells: f64, particles: usize) -> Result<(), EngineError> {
    let need = predicted_memory_bytes(cells, particles as f64);
    // beyond 2^47 bytes (128 TiB) no machine has it, whatever /proc says
    let have = available_memory_bytes()
        .unwrap_or(f64::INFINITY)
        .min(2f64.powi(47));
    if !(need <= have) {
        return Err(EngineError::Scene(format!(
            "fluid.grid: about {cells:.3e} cells need about {:.3} GB ({FLUID_BYTES_PER_CELL} B per cell), more than the {:.3} GB of memory available; coarsen fluid.grid (a larger spacing_m or fewer cells) or shrink its box",
            need / 1e9,
            have / 1e9
        )));
    }
    Ok(())
}

/// The fluid grid of a scene.
pub fn fluid_grid(g: &GridSpec) -> Result<Grid, EngineError> {
    let bounds = [0, 1, 2].map(|a| cells_bound(g, a));
    if let Some(a) = (0..3).find(|&a| !(bounds[a] <= MAX_CELLS_PER_AXIS)) {
        return Err(EngineError::Scene(format!(
            "fluid.grid: about {:.3e} cells along {}, more than {MAX_CELLS_PER_AXIS:.0e}; coarsen fluid.grid (a larger spacing_m or fewer cells)",
            bounds[a],
            ["x", "y", "z"][a]
        )));
    }
    // the faces are 1D (small); the 3D fields are sized by their exact product, checked below
    check_grid_memory(bounds.iter().product(), 0).or_else(|e| {
        if g.refine.is_empty() {
            Err(e)
        } else {
            Ok(())
        }
    })?;
    let mut faces: [Vec<Real>; 3] = Default::default();
    for a in 0..3 {
        let (lo, hi) = (g.lower[a], g.upper[a]);
        if g.two_d && a == 1 {
            faces[a] = vec![lo, hi];
            continue;
        }
        if let Some(cells) = g.cells {
            if g.refine.is_empty() {
                let n = cells[a];
                faces[a] = (0..=n)
                    .map(|i| {
                        if i == n {
                            hi
                        } else {
                            lo + (hi - lo) * i as Real / n as Real
                        }
                    })
                    .collect();
                continue;
            }
        }
        let h0 = match (g.spacing, g.cells) {
            (Some(h), _) => h,
            (None, Some(c)) => (hi - lo) / c[a] as Real,
            (None, None) => {
                return Err(EngineError::Scene(
                    "fluid.grid: give cells or spacing_m".into(),
                ))
            }
        };
        let bands: Vec<(Real, Real, Real)> = g
            .refine
            .iter()
            .map(|r| (r.lower[a].max(lo), r.upper[a].min(hi), r.spacing))
            .filter(|b| b.1 > b.0)
            .collect();
        faces[a] = graded_faces(lo, hi, h0, &bands);
    }
    check_grid_memory(
        faces.iter().map(|f| (f.len().max(1) - 1) as f64).product(),
        0,
    )?;
    let [x, y, z] = faces;
    Ok(Grid::new(x, y, z)?)
}

/// The fluid-domain signed distance of a scene: the union of the fluid
/// shapes (everything if there are none) minus the solid shapes, plus the
/// openings (fluid even inside a solid).
pub fn fluid_sdf(geometry: &[FluidGeometrySpec]) -> Result<Box<dyn Sdf>, EngineError> {
    struct SceneSdf {
        fluid: Vec<Box<dyn Sdf>>,
        solid: Vec<Box<dyn Sdf>>,
        opening: Vec<Box<dyn Sdf>>,
    }
    impl Sdf for SceneSdf {
        fn distance(&self, p: Vec3) -> Real {
            let mut d = if self.fluid.is_empty() {
                Real::NEG_INFINITY
            } else {
                Real::INFINITY
            };
            for f in &self.fluid {
                d = d.min(f.distance(p));
            }
            for s in &self.solid {
                d = d.max(-s.distance(p));
            }
            // an opening is fluid even inside a solid (a hole through a pipe wall)
            for o in &self.opening {
                d = d.min(o.distance(p));
            }
            d
        }
    }
    /// The solid between an outer pipe and an inner one open at both ends.
    struct Annulus<S> {
        outer: S,
        inner: S,
    }
    impl<S: Sdf> Sdf for Annulus<S> {
        fn distance(&self, p: Vec3) -> Real {
            self.outer.distance(p).max(-self.inner.distance(p))
        }
    }
    let elliptic = |start: &Vec3, end: &Vec3, sa: &[Real; 2], major: &Vec3| {
        EllipticPipeInterior::new(*start, *end, sa[0], sa[1], *major).ok_or_else(|| {
            EngineError::Scene(format!(
                "an elliptic fluid shape from {start:?} to {end:?} with semi-axes {sa:?} and major axis {major:?}: the axis has zero length, a semi-axis is not > 0, or the major axis is parallel to the pipe's axis"
            ))
        })
    };
    let mut s = SceneSdf {
        fluid: Vec::new(),
        solid: Vec::new(),
        opening: Vec::new(),
    };
    for g in geometry {
        let shape: Box<dyn Sdf> = match &g.shape {
            FluidShapeSpec::Box { lower, upper } => Box::new(BoxShape::new(*lower, *upper)),
            FluidShapeSpec::Cylinder { start, end, radius } => {
                Box::new(PipeInterior::new(*start, *end, *radius))
            }
            FluidShapeSpec::TubeWall {
                start,
                end,
                inner_radius,
                outer_radius,
            } => Box::new(Annulus {
                outer: PipeInterior::new(*start, *end, *outer_radius),
                inner: PipeInterior::new(*start, *end, *inner_radius).closed_ends(false, false),
            }),
            FluidShapeSpec::EllipticCylinder {
                start,
                end,
                semi_axes,
                major,
            } => Box::new(elliptic(start, end, semi_axes, major)?),
            FluidShapeSpec::EllipticTubeWall {
                start,
                end,
                inner_semi_axes,
                outer_semi_axes,
                major,
            } => Box::new(Annulus {
                outer: elliptic(start, end, outer_semi_axes, major)?,
                inner: elliptic(start, end, inner_semi_axes, major)?.closed_ends(false, false),
            }),
        };
        match g.role {
            FluidRole::Fluid => s.fluid.push(shape),
            FluidRole::Solid => s.solid.push(shape),
            FluidRole::Opening => s.opening.push(shape),
        }
    }
    Ok(Box::new(s))
}

/// Face `face`'s condition; an inflow face without a velocity is refused.
fn boundary(
    b: BoundarySpec,
    inflow: Option<Vec3>,
    face: &str,
) -> Result<BoundaryCondition, EngineError> {
    Ok(match b {
        BoundarySpec::Inflow => BoundaryCondition::Inflow {
            velocity: inflow.ok_or_else(|| {
                EngineError::Scene(format!(
                    "fluid.grid.inflow_m_s.{face}: the inflow face needs the velocity of the water entering"
                ))
            })?,
        },
        BoundarySpec::NoSlip => BoundaryCondition::NoSlipWall {
            velocity: Vec3::zeros(),
        },
        BoundarySpec::FreeSlip => BoundaryCondition::FreeSlipWall,
        BoundarySpec::Open => BoundaryCondition::Open { p_dyn: 0.0 },
        BoundarySpec::Periodic => BoundaryCondition::Periodic,
    })
}

/// The fluid solver of a scene.
pub fn fluid_solver(spec: &SceneSpec, f: &FluidSpec) -> Result<FluidSolver, EngineError> {
    let grid = fluid_grid(&f.grid)?;
    let sdf = fluid_sdf(&f.geometry)?;
    let geometry = Geometry::from_sdf(&grid, sdf.as_ref(), CutCellOptions::default())?;
    let sides = [
        Side::XMin,
        Side::XMax,
        Side::YMin,
        Side::YMax,
        Side::ZMin,
        Side::ZMax,
    ];
    let mut bcs = Boundaries::default();
    const FACES: [&str; 6] = ["x_lo", "x_hi", "y_lo", "y_hi", "z_lo", "z_hi"];
    for (k, s) in sides.iter().enumerate() {
        bcs = bcs.with(
            *s,
            boundary(f.grid.boundaries[k], f.grid.inflow[k], FACES[k])?,
        );
    }
    if f.grid.two_d {
        bcs = bcs
            .with(Side::YMin, BoundaryCondition::Periodic)
            .with(Side::YMax, BoundaryCondition::Periodic);
    }
    // Hydrostatic pressure is zero at the highest point of the grid against gravity
    // (the tank surface when the top is open).
    let g = spec.gravity;
    let mut origin = Vec3::zeros();
    for a in 0..3 {
        origin[a] = if g[a] < 0.0 {
            f.grid.upper[a]
        } else if g[a] > 0.0 {
            f.grid.lower[a]
        } else {
            0.5 * (f.grid.lower[a] + f.grid.upper[a])
        };
    }
    let mut params = FluidParams::default();
    params.density = f.density;
    params.kinematic_viscosity = f.kinematic_viscosity;
    params.gravity = g;
    params.hydrostatic_origin = origin;
    params.turbulence = match f.turbulence {
        TurbulenceSpec::Laminar => Turbulence::Laminar,
        TurbulenceSpec::Smagorinsky(cs) => Turbulence::Smagorinsky { cs },
        TurbulenceSpec::Wale(cw) => Turbulence::Wale { cw },
    };
    params.boundaries = bcs;
    params.courant_max = f.courant_max;
    params.max_dt = spec.time.dt;
    params.pressure.tolerance = f.pressure_tolerance;
    Ok(FluidSolver::new(grid, geometry, params)?)
}

/// The lateral and shape models of a scene: the scene's models with the
/// scene seed and, for the wall-proximity drag, the first pipe wall.
pub fn lateral_models(
    spec: &SceneSpec,
) -> Result<ifprs_coupling::lateral::LateralModels, EngineError> {
    let mut m = spec.forces.lateral;
    m.seed = spec.seed;
    if let Some(w) = &mut m.wall_drag {
        w.pipe = spec.dem.walls.iter().find_map(|wall| match &wall.shape {
            WallShapeSpec::Pipe {
                start, end, radius, ..
            } => Some(ifprs_coupling::lateral::PipeAxis {
                start: *start,
                end: *end,
                radius: *radius,
            }),
            _ => None,
        });
        if w.pipe.is_none() {
            return Err(EngineError::Scene(
                "forces.wall_drag = true needs a pipe wall (dem.walls[] with shape = \"pipe\"): the drag factor depends on the distance to it".into(),
            ));
        }
    }
    Ok(m)
}

/// The coupled system of a scene with a fluid.
/// The axes along which a particle can leave the fluid grid (not periodic, not the
/// flat axis of 2D mode).
fn bounded_axes(fluid: &FluidSolver) -> [bool; 3] {
    let periodic = fluid.params().boundaries.periodic_axes();
    let flat_y = fluid.grid().is_2d();
    [0, 1, 2].map(|a| !periodic[a] && !(a == 1 && flat_y))
}

/// Every particle must start inside the fluid grid's box and in a cell with fluid:
/// outside it the coupling would read the nearest edge cell (a rock 0.4 m outside a
/// 0.1 m grid got that cell's alpha_f and velocity and drifted), in a solid cell it sits
/// inside a pipe wall or outside the pipe.
fn check_particles_in_fluid(dem: &DemSystem, fluid: &FluidSolver) -> Result<(), EngineError> {
    let (grid, geometry) = (fluid.grid(), fluid.geometry());
    let (lo, hi) = (grid.lo(), grid.hi());
    let bounded = bounded_axes(fluid);
    let p = dem.particles();
    if let Some((i, a)) = particle_outside_grid(dem, fluid) {
        return Err(EngineError::Scene(format!(
            "particle {} (id {}) starts at ({:.4}, {:.4}, {:.4}) m, outside fluid.grid's box ({:.4} to {:.4} m along {}); every particle of a coupled scene must start inside the fluid grid: move it, or enlarge fluid.grid.lower_m / upper_m",
            i, p.id[i], p.x[i], p.y[i], p.z[i], lo[a], hi[a], ["x", "y", "z"][a]
        )));
    }
    for i in 0..p.len() {
        let x = Vec3::new(p.x[i], p.y[i], p.z[i]);
        // periodic / flat axes: wrap into the box to find the cell
        let mut q = x;
        for a in 0..3 {
            if !bounded[a] {
                let l = hi[a] - lo[a];
                q[a] = if l > 0.0 {
                    lo[a] + (x[a] - lo[a]).rem_euclid(l)
                } else {
                    lo[a]
                };
            }
        }
        if let Some([ci, cj, ck]) = grid.locate(q) {
            if !geometry.is_fluid(grid.index(ci, cj, ck)) {
                return Err(EngineError::Scene(format!(
                    "particle {} (id {}) starts at ({:.4}, {:.4}, {:.4}) m in cell [{ci}, {cj}, {ck}], which holds no fluid: it lies inside a wall or outside the pipe of fluid.geometry; move it into the fluid",
                    i, p.id[i], x[0], x[1], x[2]
                )));
            }
        }
    }
    Ok(())
}

/// The first particle (index, axis) whose centre lies outside the fluid grid's box along
/// a bounded axis (periodic and flat axes wrap), or `None`.
fn particle_outside_grid(dem: &DemSystem, fluid: &FluidSolver) -> Option<(usize, usize)> {
    let (lo, hi) = (fluid.grid().lo(), fluid.grid().hi());
    let bounded = bounded_axes(fluid);
    let p = dem.particles();
    (0..p.len()).find_map(|i| {
        let x = [p.x[i], p.y[i], p.z[i]];
        (0..3)
            .find(|&a| bounded[a] && !(x[a] >= lo[a] && x[a] <= hi[a]))
            .map(|a| (i, a))
    })
}

/// With `fluid.particles_leaving = "stop"`: why the run must stop before its next step
/// (a particle outside the fluid grid's box would be coupled to a clamped edge cell), or
/// `None` while every particle is inside.
pub(crate) fn leaving_stop_reason(c: &CoupledSystem, time: Real, steps: u64) -> Option<String> {
    let (i, a) = particle_outside_grid(&c.dem, &c.fluid)?;
    let p = c.dem.particles();
    let (lo, hi) = (c.fluid.grid().lo(), c.fluid.grid().hi());
    let x = [p.x[i], p.y[i], p.z[i]];
    let face = format!(
        "{}_{}",
        ["x", "y", "z"][a],
        if x[a] < lo[a] { "lo" } else { "hi" }
    );
    Some(format!(
        "particle id {} left fluid.grid through its {face} face during step {steps} (at t = {time:.6} s it is at ({:.4}, {:.4}, {:.4}) m; the box spans {:.4} to {:.4} m along {}): the run stops, as fluid.particles_leaving = \"stop\" says (\"remove\" removes such particles and goes on)",
        p.id[i], x[0], x[1], x[2], lo[a], hi[a], ["x", "y", "z"][a]
    ))
}

/// Particles that leave the fluid grid during a run are removed (and counted with the
/// removed ones), never coupled to a clamped edge cell: one outlet half-space beyond
/// each bounded face of the grid's box (`fluid.particles_leaving = "remove"`; with
/// `"stop"` the engine stops the run instead, [`leaving_stop_reason`]).
fn remove_particles_leaving_the_grid(
    dem: &mut DemSystem,
    fluid: &FluidSolver,
) -> Result<(), EngineError> {
    let (lo, hi) = (fluid.grid().lo(), fluid.grid().hi());
    let bounded = bounded_axes(fluid);
    for a in 0..3 {
        if !bounded[a] {
            continue;
        }
        let mut e = Vec3::zeros();
        e[a] = 1.0;
        dem.add_remover(Remover {
            region: Region::HalfSpace {
                point: lo,
                normal: -e,
            },
        })?;
        dem.add_remover(Remover {
            region: Region::HalfSpace {
                point: hi,
                normal: e,
            },
        })?;
    }
    Ok(())
}

pub fn coupled_system(
    spec: &SceneSpec,
    mut dem: DemSystem,
    f: &FluidSpec,
) -> Result<CoupledSystem, EngineError> {
    let fluid = fluid_solver(spec, f)?;
    check_particles_in_fluid(&dem, &fluid)?;
    if f.particles_leaving == LeavingSpec::Remove {
        remove_particles_leaving_the_grid(&mut dem, &fluid)?;
    }
    let mut kernel = KernelParams::new(spec.coupling.kernel, spec.coupling.gamma);
    kernel.cutoff_sigmas = spec.coupling.cutoff_sigmas;
    kernel.sampling = spec.coupling.sampling;
    // One Cd factor per scene for now: materials may differ, take the (single) particle material's.
    let cd_factor = spec
        .materials
        .iter()
        .map(|m| m.cd_factor)
        .fold(Real::NAN, |a, b| if a.is_nan() { b } else { a });
    let mut forces = ForceModels::default();
    forces.buoyancy = spec.forces.buoyancy;
    forces.fluid_stress = spec.forces.fluid_stress;
    forces.drag = if spec.forces.drag {
        let mut d = DragModel::default();
        d.law = spec.forces.drag_law;
        d.cd_factor = if cd_factor.is_nan() { 1.0 } else { cd_factor };
        d.hindered = spec.forces.hindered_settling;
        Some(d)
    } else {
        None
    };
    forces.added_mass = if spec.forces.added_mass {
        Some(spec.forces.added_mass_coefficient)
    } else {
        None
    };
    forces.lateral = lateral_models(spec)?;
    let mut params = CouplingParams::default();
    params.kernel = kernel;
    params.forces = forces;
    params.strict = spec.coupling.strict;
    params.fluid_side_drag = match spec.coupling.fluid_side_drag {
        FluidSideDragSpec::Auto => FluidSideDrag::Auto,
        FluidSideDragSpec::Explicit => FluidSideDrag::Explicit,
        FluidSideDragSpec::SemiImplicit => FluidSideDrag::SemiImplicit,
    };
    Ok(CoupledSystem::new(dem, fluid, params)?)
}
