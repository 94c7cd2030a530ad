//! Checkpoints: [`Engine::checkpoint`] and [`Engine::from_checkpoint`].
//!
//! A run continued from a checkpoint is bit-for-bit identical to the
//! uninterrupted run with the same seed and thread count. The checkpoint
//! holds the resolved scene, from which [`Engine::build`] rebuilds the
//! static parts exactly (walls, grid, cut cells, parameters, inserter and
//! remover specifications); then the dynamic state of every crate is
//! overwritten by that crate's own [`Checkpoint`] implementation (DEM in
//! `ifprs-dem`, fluid in `ifprs-fvm`, coupled step in `ifprs-coupling`).
//!
//! # Format (version 2)
//!
//! Version 2 added the drag number to the saved step report; version 1
//! files are refused with a message saying so.
//!
//! All integers little-endian, reals as IEEE-754 bits (see
//! [`ifprs_core::bytes`]):
//!
//! | field | bytes |
//! |---|---|
//! | magic `IFPRSCKP` | 8 |
//! | format version (`u32`) | 4 |
//! | ifprs version that wrote it (length-prefixed string) | 8 + n |
//! | body length (`u64`) | 8 |
//! | body | body length |
//! | FNV-1a 64 checksum of everything before it | 8 |
//!
//! The body: section `ENG1`; the resolved scene ([`SceneSpec`], binary);
//! the scene document the caller attached (the TOML of the Python scene),
//! if any; engine time, step count and last step summary; a fingerprint of
//! each mesh wall; the physics kind (0: particles only, 1: coupled) and its
//! state; section end `ENG.`.
//!
//! A file that is truncated, corrupted (checksum), not a checkpoint (magic)
//! or written by a newer format version is refused with
//! [`EngineError::Checkpoint`], never a panic. Meshes are re-read from their
//! STL paths: the files must be unchanged (a changed mesh is refused).

use ifprs_core::bytes::fnv1a64;
use ifprs_core::{ByteReader, ByteWriter, BytesError, Checkpoint, Vec3};
use ifprs_coupling::forces::{DragLaw, StressForm};
use ifprs_coupling::kernel::{KernelKind, SamplingKind};
use ifprs_coupling::step::CoupledReport;
use ifprs_dem::StepReport;

use crate::engine::{Engine, Physics, StepSummary};
use crate::spec::*;
use crate::EngineError;

/// First bytes of every checkpoint.
pub const MAGIC: &[u8; 8] = b"IFPRSCKP";
/// The format version this build writes (and the newest it reads).
pub const FORMAT_VERSION: u32 = 2;
/// The oldest format version this build reads.
pub const OLDEST_FORMAT_VERSION: u32 = 2;

fn err(msg: impl Into<String>) -> EngineError {
    EngineError::Checkpoint(msg.into())
}

impl From<BytesError> for EngineError {
    fn from(e: BytesError) -> Self {
        EngineError::Checkpoint(e.to_string())
    }
}

impl Engine {
    /// The complete state as bytes (see the module docs for the format).
    pub fn checkpoint(&self) -> Vec<u8> {
        let mut body = ByteWriter::new();
        self.save_body(&mut body);
        let body = body.into_bytes();
        let mut w = ByteWriter::new();
        w.raw(MAGIC);
        w.u32(FORMAT_VERSION);
        w.str(env!("CARGO_PKG_VERSION"));
        w.usize(body.len());
        w.raw(&body);
        let sum = fnv1a64(w.as_bytes());
        w.u64(sum);
        w.into_bytes()
    }

    /// Rebuilds the engine saved by [`Engine::checkpoint`]. Runs in the
    /// caller's thread pool; continuing with the same thread count as the
    /// saved run gives bit-for-bit the same results as the uninterrupted run.
    pub fn from_checkpoint(data: &[u8]) -> Result<Engine, EngineError> {
        let body = open(data)?;
        let mut r = ByteReader::new(body);
        r.expect_tag(b"ENG1", "engine state")?;
        let spec = get_spec(&mut r)?;
        let scene_text = if r.bool("scene document present")? {
            Some(r.str("scene document")?)
        } else {
            None
        };
        let time = r.f64("engine time")?;
        let steps = r.u64("engine steps")?;
        let last = get_summary(&mut r)?;
        let meshes = r.u64s("mesh fingerprints")?;
        let kind = r.u8("physics kind")?;
        let mut engine = Engine::build(spec)
            .map_err(|e| err(format!("rebuilding the saved scene failed: {e}")))?;
        let now = mesh_fingerprints(&engine);
        if let Some(k) = (0..meshes.len().max(now.len())).find(|&k| meshes.get(k) != now.get(k)) {
            return Err(err(format!(
                "wall {k}: the mesh read from its STL file differs from the one the checkpoint was saved with"
            )));
        }
        match (&mut engine.physics, kind) {
            (Physics::Dem(d), 0) => d
                .restore(&mut r)
                .map_err(|e| err(format!("particles: {e}")))?,
            (Physics::Coupled(c), 1) => c.restore(&mut r).map_err(|e| err(e.to_string()))?,
            (_, k) => {
                return Err(err(format!(
                "physics kind {k} does not match the saved scene (0: particles only, 1: coupled)"
            )))
            }
        }
        r.expect_tag(b"ENG.", "end of engine state")?;
        r.finish()?;
        engine.time = time;
        engine.steps = steps;
        engine.last = last;
        engine.scene_text = scene_text;
        Ok(engine)
    }

    fn save_body(&self, w: &mut ByteWriter) {
        let Engine {
            spec,
            physics,
            time,
            steps,
            last,
            scene_text,
        } = self;
        w.tag(b"ENG1");
        put_spec(w, spec);
        w.bool(scene_text.is_some());
        if let Some(t) = scene_text {
            w.str(t);
        }
        w.f64(*time);
        w.u64(*steps);
        put_summary(w, last);
        w.u64s(&mesh_fingerprints(self));
        match physics {
            Physics::Dem(d) => {
                w.u8(0);
                d.save(w);
            }
            Physics::Coupled(c) => {
                w.u8(1);
                c.save(w);
            }
        }
        w.tag(b"ENG.");
    }
}

/// One hash per DEM wall of its triangle mesh (vertices and indices, 0 for
/// analytic walls), so that a restart notices a changed STL file.
fn mesh_fingerprints(e: &Engine) -> Vec<u64> {
    e.dem()
        .walls()
        .iter()
        .map(|w| match &w.wall {
            ifprs_dem::Wall::Mesh(m) => {
                let mut b = ByteWriter::new();
                b.vec3s(&m.vertices());
                for t in m.indices() {
                    for &i in t {
                        b.u32(i);
                    }
                }
                fnv1a64(b.as_bytes())
            }
            _ => 0,
        })
        .collect()
}

/// Checks the header, length and checksum; returns the body.
fn open(data: &[u8]) -> Result<&[u8], EngineError> {
    if data.len() < MAGIC.len() || &data[..MAGIC.len()] != MAGIC {
        return Err(err(format!(
            "not an ifprs checkpoint (the file does not start with {:?}; {} bytes)",
            String::from_utf8_lossy(MAGIC),
            data.len()
        )));
    }
    let mut r = ByteReader::new(data);
    r.raw(MAGIC.len(), "magic")?;
    let version = r.u32("format version")?;
    let writer = r.str("writer version").unwrap_or_else(|_| "?".into());
    if version > FORMAT_VERSION {
        return Err(err(format!(
            "format version {version} (written by ifprs {writer}) is newer than this ifprs {} reads (version {FORMAT_VERSION}); upgrade ifprs",
            env!("CARGO_PKG_VERSION")
        )));
    }
    if version == 0 {
        return Err(err("format version 0 is not a valid checkpoint version"));
    }
    if version < OLDEST_FORMAT_VERSION {
        return Err(err(format!(
            "format version {version} (written by ifprs {writer}) is older than this ifprs {} reads (versions {OLDEST_FORMAT_VERSION}-{FORMAT_VERSION}): rerun the saved scene with this version",
            env!("CARGO_PKG_VERSION")
        )));
    }
    let body_len = r.u64("body length")?;
    let start = r.position();
    let have = data.len() - start;
    let need = usize::try_from(body_len)
        .ok()
        .and_then(|b| b.checked_add(8))
        .unwrap_or(usize::MAX);
    if have < need {
        return Err(err(format!(
            "truncated: the file has {} bytes, the header announces {} (written by ifprs {writer})",
            data.len(),
            start.saturating_add(need)
        )));
    }
    if have > need {
        return Err(err(format!(
            "{} unexpected bytes after the end of the checkpoint",
            have - need
        )));
    }
    let end = start + need - 8;
    let mut tail = ByteReader::new(&data[end..]);
    let stored = tail.u64("checksum")?;
    if fnv1a64(&data[..end]) != stored {
        return Err(err("corrupted: the checksum does not match the contents"));
    }
    Ok(&data[start..end])
}

// ----------------------------------------------------------------- summary

fn put_summary(w: &mut ByteWriter, s: &StepSummary) {
    let StepSummary { dt, dem, coupled } = s;
    w.f64(*dt);
    dem.save(w);
    w.bool(coupled.is_some());
    if let Some(c) = coupled {
        c.save(w);
    }
}

fn get_summary(r: &mut ByteReader<'_>) -> Result<StepSummary, EngineError> {
    let dt = r.f64("summary dt")?;
    let mut dem = StepReport::default();
    dem.restore(r).map_err(|e| err(e.to_string()))?;
    let coupled = if r.bool("summary coupled present")? {
        let mut c = CoupledReport::default();
        c.restore(r).map_err(|e| err(e.to_string()))?;
        Some(c)
    } else {
        None
    };
    Ok(StepSummary { dt, dem, coupled })
}

// -------------------------------------------------------------------- spec

type R<T> = Result<T, BytesError>;

fn bad(r: &ByteReader<'_>, what: &'static str, v: impl std::fmt::Display) -> BytesError {
    r.invalid(what, r.position(), format!("unknown value {v}"))
}

fn put_opt_usize(w: &mut ByteWriter, v: Option<usize>) {
    w.bool(v.is_some());
    if let Some(x) = v {
        w.usize(x);
    }
}

fn get_opt_usize(r: &mut ByteReader<'_>, what: &'static str) -> R<Option<usize>> {
    Ok(if r.bool(what)? {
        Some(r.usize(what)?)
    } else {
        None
    })
}

fn put_region(w: &mut ByteWriter, g: &RegionSpec) {
    match g {
        RegionSpec::Box { lower, upper } => {
            w.u8(0);
            w.vec3(lower);
            w.vec3(upper);
        }
        RegionSpec::Cylinder { start, end, radius } => {
            w.u8(1);
            w.vec3(start);
            w.vec3(end);
            w.f64(*radius);
        }
        RegionSpec::HalfSpace { point, normal } => {
            w.u8(2);
            w.vec3(point);
            w.vec3(normal);
        }
    }
}

fn get_region(r: &mut ByteReader<'_>) -> R<RegionSpec> {
    Ok(match r.u8("region kind")? {
        0 => RegionSpec::Box {
            lower: r.vec3("region lower")?,
            upper: r.vec3("region upper")?,
        },
        1 => RegionSpec::Cylinder {
            start: r.vec3("region start")?,
            end: r.vec3("region end")?,
            radius: r.f64("region radius")?,
        },
        2 => RegionSpec::HalfSpace {
            point: r.vec3("region point")?,
            normal: r.vec3("region normal")?,
        },
        k => return Err(bad(r, "region kind", k)),
    })
}

fn put_size(w: &mut ByteWriter, s: &SizeSpec) {
    match s {
        SizeSpec::Constant(d) => {
            w.u8(0);
            w.f64(*d);
        }
        SizeSpec::Uniform { min, max } => {
            w.u8(1);
            w.f64(*min);
            w.f64(*max);
        }
        SizeSpec::Normal {
            mean,
            std,
            min,
            max,
        } => {
            w.u8(2);
            for v in [mean, std, min, max] {
                w.f64(*v);
            }
        }
        SizeSpec::LogNormal {
            median,
            sigma_ln,
            min,
            max,
        } => {
            w.u8(3);
            for v in [median, sigma_ln, min, max] {
                w.f64(*v);
            }
        }
        SizeSpec::Sieve { diameters, passing } => {
            w.u8(4);
            w.f64s(diameters);
            w.f64s(passing);
        }
    }
}

fn get_size(r: &mut ByteReader<'_>) -> R<SizeSpec> {
    Ok(match r.u8("size kind")? {
        0 => SizeSpec::Constant(r.f64("size diameter")?),
        1 => SizeSpec::Uniform {
            min: r.f64("size min")?,
            max: r.f64("size max")?,
        },
        2 => SizeSpec::Normal {
            mean: r.f64("size mean")?,
            std: r.f64("size std")?,
            min: r.f64("size min")?,
            max: r.f64("size max")?,
        },
        3 => SizeSpec::LogNormal {
            median: r.f64("size median")?,
            sigma_ln: r.f64("size sigma_ln")?,
            min: r.f64("size min")?,
            max: r.f64("size max")?,
        },
        4 => SizeSpec::Sieve {
            diameters: r.f64s("sieve diameters")?,
            passing: r.f64s("sieve passing")?,
        },
        k => return Err(bad(r, "size kind", k)),
    })
}

fn put_material(w: &mut ByteWriter, m: &MaterialSpec) {
    let MaterialSpec {
        name,
        density,
        youngs_modulus,
        poisson_ratio,
        restitution,
        sliding_friction,
        rolling_friction,
        normal_stiffness,
        cd_factor,
    } = m;
    w.str(name);
    for v in [
        density,
        youngs_modulus,
        poisson_ratio,
        restitution,
        sliding_friction,
        rolling_friction,
    ] {
        w.f64(*v);
    }
    w.opt_f64(*normal_stiffness);
    w.f64(*cd_factor);
}

fn get_material(r: &mut ByteReader<'_>) -> R<MaterialSpec> {
    Ok(MaterialSpec {
        name: r.str("material name")?,
        density: r.f64("material density")?,
        youngs_modulus: r.f64("material youngs_modulus")?,
        poisson_ratio: r.f64("material poisson_ratio")?,
        restitution: r.f64("material restitution")?,
        sliding_friction: r.f64("material sliding_friction")?,
        rolling_friction: r.f64("material rolling_friction")?,
        normal_stiffness: r.opt_f64("material normal_stiffness")?,
        cd_factor: r.f64("material cd_factor")?,
    })
}

fn put_group(w: &mut ByteWriter, g: &ParticleGroupSpec) {
    let ParticleGroupSpec {
        material,
        placement,
        count,
        volume_fraction,
        region,
        size,
        velocity,
        wall_clearance,
    } = g;
    w.usize(*material);
    match placement {
        PlacementSpec::Random => w.u8(0),
        PlacementSpec::Lattice => w.u8(1),
        PlacementSpec::Explicit {
            positions,
            diameters,
        } => {
            w.u8(2);
            w.vec3s(positions);
            w.bool(diameters.is_some());
            if let Some(d) = diameters {
                w.f64s(d);
            }
        }
    }
    put_opt_usize(w, *count);
    w.opt_f64(*volume_fraction);
    w.bool(region.is_some());
    if let Some(g) = region {
        put_region(w, g);
    }
    put_size(w, size);
    w.vec3(velocity);
    w.f64(*wall_clearance);
}

fn get_group(r: &mut ByteReader<'_>) -> R<ParticleGroupSpec> {
    let material = r.usize("group material")?;
    let placement = match r.u8("placement kind")? {
        0 => PlacementSpec::Random,
        1 => PlacementSpec::Lattice,
        2 => PlacementSpec::Explicit {
            positions: r.vec3s("explicit positions")?,
            diameters: if r.bool("explicit diameters present")? {
                Some(r.f64s("explicit diameters")?)
            } else {
                None
            },
        },
        k => return Err(bad(r, "placement kind", k)),
    };
    Ok(ParticleGroupSpec {
        material,
        placement,
        count: get_opt_usize(r, "group count")?,
        volume_fraction: r.opt_f64("group volume_fraction")?,
        region: if r.bool("group region present")? {
            Some(get_region(r)?)
        } else {
            None
        },
        size: get_size(r)?,
        velocity: r.vec3("group velocity")?,
        wall_clearance: r.f64("group wall_clearance")?,
    })
}

fn put_insertion(w: &mut ByteWriter, s: &InsertionSpec) {
    let InsertionSpec {
        material,
        region,
        mass_rate,
        size,
        velocity,
        start,
        end,
    } = s;
    w.usize(*material);
    put_region(w, region);
    w.f64(*mass_rate);
    put_size(w, size);
    w.vec3(velocity);
    w.f64(*start);
    w.f64(*end);
}

fn get_insertion(r: &mut ByteReader<'_>) -> R<InsertionSpec> {
    Ok(InsertionSpec {
        material: r.usize("insertion material")?,
        region: get_region(r)?,
        mass_rate: r.f64("insertion mass_rate")?,
        size: get_size(r)?,
        velocity: r.vec3("insertion velocity")?,
        start: r.f64("insertion start")?,
        end: r.f64("insertion end")?,
    })
}

fn put_wall(w: &mut ByteWriter, s: &WallSpec) {
    let WallSpec { shape, material } = s;
    match shape {
        WallShapeSpec::Plane { point, normal } => {
            w.u8(0);
            w.vec3(point);
            w.vec3(normal);
        }
        WallShapeSpec::Box {
            lower,
            upper,
            inside,
        } => {
            w.u8(1);
            w.vec3(lower);
            w.vec3(upper);
            w.bool(*inside);
        }
        WallShapeSpec::Pipe {
            start,
            end,
            radius,
            cap_start,
            cap_end,
        } => {
            w.u8(2);
            w.vec3(start);
            w.vec3(end);
            w.f64(*radius);
            w.bool(*cap_start);
            w.bool(*cap_end);
        }
        WallShapeSpec::Mesh { stl_path, scale } => {
            w.u8(3);
            w.str(stl_path);
            w.f64(*scale);
        }
    }
    w.usize(*material);
}

fn get_wall(r: &mut ByteReader<'_>) -> R<WallSpec> {
    let shape = match r.u8("wall kind")? {
        0 => WallShapeSpec::Plane {
            point: r.vec3("wall point")?,
            normal: r.vec3("wall normal")?,
        },
        1 => WallShapeSpec::Box {
            lower: r.vec3("wall lower")?,
            upper: r.vec3("wall upper")?,
            inside: r.bool("wall inside")?,
        },
        2 => WallShapeSpec::Pipe {
            start: r.vec3("wall start")?,
            end: r.vec3("wall end")?,
            radius: r.f64("wall radius")?,
            cap_start: r.bool("wall cap_start")?,
            cap_end: r.bool("wall cap_end")?,
        },
        3 => WallShapeSpec::Mesh {
            stl_path: r.str("wall stl_path")?,
            scale: r.f64("wall scale")?,
        },
        k => return Err(bad(r, "wall kind", k)),
    };
    Ok(WallSpec {
        shape,
        material: r.usize("wall material")?,
    })
}

fn boundary_code(b: BoundarySpec) -> u8 {
    match b {
        BoundarySpec::NoSlip => 0,
        BoundarySpec::FreeSlip => 1,
        BoundarySpec::Open => 2,
        BoundarySpec::Periodic => 3,
    }
}

fn get_boundary(r: &mut ByteReader<'_>) -> R<BoundarySpec> {
    Ok(match r.u8("boundary")? {
        0 => BoundarySpec::NoSlip,
        1 => BoundarySpec::FreeSlip,
        2 => BoundarySpec::Open,
        3 => BoundarySpec::Periodic,
        k => return Err(bad(r, "boundary", k)),
    })
}

fn put_fluid(w: &mut ByteWriter, f: &FluidSpec) {
    let FluidSpec {
        density,
        kinematic_viscosity,
        turbulence,
        geometry,
        grid,
        courant_max,
        pressure_tolerance,
    } = f;
    w.f64(*density);
    w.f64(*kinematic_viscosity);
    match turbulence {
        TurbulenceSpec::Laminar => w.u8(0),
        TurbulenceSpec::Smagorinsky(c) => {
            w.u8(1);
            w.f64(*c);
        }
        TurbulenceSpec::Wale(c) => {
            w.u8(2);
            w.f64(*c);
        }
    }
    w.usize(geometry.len());
    for g in geometry {
        let FluidGeometrySpec { shape, is_fluid } = g;
        match shape {
            FluidShapeSpec::Box { lower, upper } => {
                w.u8(0);
                w.vec3(lower);
                w.vec3(upper);
            }
            FluidShapeSpec::Cylinder { start, end, radius } => {
                w.u8(1);
                w.vec3(start);
                w.vec3(end);
                w.f64(*radius);
            }
            FluidShapeSpec::TubeWall {
                start,
                end,
                inner_radius,
                outer_radius,
            } => {
                w.u8(2);
                w.vec3(start);
                w.vec3(end);
                w.f64(*inner_radius);
                w.f64(*outer_radius);
            }
        }
        w.bool(*is_fluid);
    }
    let GridSpec {
        lower,
        upper,
        cells,
        spacing,
        refine,
        two_d,
        boundaries,
    } = grid;
    w.vec3(lower);
    w.vec3(upper);
    w.bool(cells.is_some());
    if let Some(c) = cells {
        for &n in c {
            w.usize(n);
        }
    }
    w.opt_f64(*spacing);
    w.usize(refine.len());
    for b in refine {
        let RefineSpec {
            lower,
            upper,
            spacing,
        } = b;
        w.vec3(lower);
        w.vec3(upper);
        w.f64(*spacing);
    }
    w.bool(*two_d);
    for b in boundaries {
        w.u8(boundary_code(*b));
    }
    w.f64(*courant_max);
    w.f64(*pressure_tolerance);
}

fn get_fluid(r: &mut ByteReader<'_>) -> R<FluidSpec> {
    let density = r.f64("fluid density")?;
    let kinematic_viscosity = r.f64("fluid viscosity")?;
    let turbulence = match r.u8("turbulence kind")? {
        0 => TurbulenceSpec::Laminar,
        1 => TurbulenceSpec::Smagorinsky(r.f64("smagorinsky constant")?),
        2 => TurbulenceSpec::Wale(r.f64("wale constant")?),
        k => return Err(bad(r, "turbulence kind", k)),
    };
    let ng = r.len(2, "fluid geometry count")?;
    let mut geometry = Vec::with_capacity(ng);
    for _ in 0..ng {
        let shape = match r.u8("fluid shape kind")? {
            0 => FluidShapeSpec::Box {
                lower: r.vec3("fluid shape lower")?,
                upper: r.vec3("fluid shape upper")?,
            },
            1 => FluidShapeSpec::Cylinder {
                start: r.vec3("fluid shape start")?,
                end: r.vec3("fluid shape end")?,
                radius: r.f64("fluid shape radius")?,
            },
            2 => FluidShapeSpec::TubeWall {
                start: r.vec3("fluid shape start")?,
                end: r.vec3("fluid shape end")?,
                inner_radius: r.f64("fluid shape inner radius")?,
                outer_radius: r.f64("fluid shape outer radius")?,
            },
            k => return Err(bad(r, "fluid shape kind", k)),
        };
        geometry.push(FluidGeometrySpec {
            shape,
            is_fluid: r.bool("fluid shape is_fluid")?,
        });
    }
    let lower = r.vec3("grid lower")?;
    let upper = r.vec3("grid upper")?;
    let cells = if r.bool("grid cells present")? {
        Some([
            r.usize("grid cells")?,
            r.usize("grid cells")?,
            r.usize("grid cells")?,
        ])
    } else {
        None
    };
    let spacing = r.opt_f64("grid spacing")?;
    let nr = r.len(56, "refinement bands")?;
    let mut refine = Vec::with_capacity(nr);
    for _ in 0..nr {
        refine.push(RefineSpec {
            lower: r.vec3("refine lower")?,
            upper: r.vec3("refine upper")?,
            spacing: r.f64("refine spacing")?,
        });
    }
    let two_d = r.bool("grid two_d")?;
    let mut boundaries = [BoundarySpec::NoSlip; 6];
    for b in &mut boundaries {
        *b = get_boundary(r)?;
    }
    Ok(FluidSpec {
        density,
        kinematic_viscosity,
        turbulence,
        geometry,
        grid: GridSpec {
            lower,
            upper,
            cells,
            spacing,
            refine,
            two_d,
            boundaries,
        },
        courant_max: r.f64("fluid courant_max")?,
        pressure_tolerance: r.f64("fluid pressure_tolerance")?,
    })
}

fn put_dem(w: &mut ByteWriter, d: &DemSpec) {
    let DemSpec {
        contact_model,
        collision_resolution_steps,
        impact_velocity,
        wet_restitution,
        dt,
        walls,
    } = d;
    w.u8(match contact_model {
        ContactModelSpec::Hertz => 0,
        ContactModelSpec::Linear => 1,
    });
    w.u32(*collision_resolution_steps);
    w.f64(*impact_velocity);
    w.u8(match wet_restitution {
        WetRestitutionSpec::Auto => 0,
        WetRestitutionSpec::On => 1,
        WetRestitutionSpec::Off => 2,
    });
    w.opt_f64(*dt);
    w.usize(walls.len());
    for wall in walls {
        put_wall(w, wall);
    }
}

fn get_dem(r: &mut ByteReader<'_>) -> R<DemSpec> {
    let contact_model = match r.u8("contact model")? {
        0 => ContactModelSpec::Hertz,
        1 => ContactModelSpec::Linear,
        k => return Err(bad(r, "contact model", k)),
    };
    let collision_resolution_steps = r.u32("collision_resolution_steps")?;
    let impact_velocity = r.f64("impact_velocity")?;
    let wet_restitution = match r.u8("wet restitution")? {
        0 => WetRestitutionSpec::Auto,
        1 => WetRestitutionSpec::On,
        2 => WetRestitutionSpec::Off,
        k => return Err(bad(r, "wet restitution", k)),
    };
    let dt = r.opt_f64("dem dt")?;
    let nw = r.len(1, "wall count")?;
    let walls = (0..nw).map(|_| get_wall(r)).collect::<R<Vec<_>>>()?;
    Ok(DemSpec {
        contact_model,
        collision_resolution_steps,
        impact_velocity,
        wet_restitution,
        dt,
        walls,
    })
}

fn put_coupling(w: &mut ByteWriter, c: &CouplingSpec) {
    let CouplingSpec {
        kernel,
        gamma,
        cutoff_sigmas,
        sampling,
        strict,
        fluid_side_drag,
    } = c;
    w.str(kernel.name());
    w.f64(*gamma);
    w.f64(*cutoff_sigmas);
    w.u8(match sampling {
        SamplingKind::UndisturbedQuadratic => 0,
        SamplingKind::SameAsSpreading => 1,
    });
    w.bool(*strict);
    w.u8(match fluid_side_drag {
        FluidSideDragSpec::Auto => 0,
        FluidSideDragSpec::Explicit => 1,
        FluidSideDragSpec::SemiImplicit => 2,
    });
}

fn get_coupling(r: &mut ByteReader<'_>) -> R<CouplingSpec> {
    let name = r.str("kernel")?;
    let kernel = KernelKind::from_name(&name).ok_or_else(|| bad(r, "kernel", &name))?;
    let gamma = r.f64("gamma")?;
    let cutoff_sigmas = r.f64("cutoff_sigmas")?;
    let sampling = match r.u8("sampling")? {
        0 => SamplingKind::UndisturbedQuadratic,
        1 => SamplingKind::SameAsSpreading,
        k => return Err(bad(r, "sampling", k)),
    };
    let strict = r.bool("strict")?;
    let fluid_side_drag = match r.u8("fluid_side_drag")? {
        0 => FluidSideDragSpec::Auto,
        1 => FluidSideDragSpec::Explicit,
        2 => FluidSideDragSpec::SemiImplicit,
        k => return Err(bad(r, "fluid_side_drag", k)),
    };
    Ok(CouplingSpec {
        kernel,
        gamma,
        cutoff_sigmas,
        sampling,
        strict,
        fluid_side_drag,
    })
}

fn put_forces(w: &mut ByteWriter, f: &ForcesSpec) {
    let ForcesSpec {
        buoyancy,
        fluid_stress,
        drag,
        drag_law,
        hindered_settling,
        added_mass,
        added_mass_coefficient,
        lateral,
    } = f;
    w.bool(*buoyancy);
    w.u8(match fluid_stress {
        None => 0,
        Some(StressForm::PressureAndViscous) => 1,
        Some(StressForm::MaterialDerivative) => 2,
    });
    w.bool(*drag);
    w.str(drag_law.name());
    w.bool(*hindered_settling);
    w.bool(*added_mass);
    w.f64(*added_mass_coefficient);
    lateral.save(w);
}

fn get_forces(r: &mut ByteReader<'_>) -> R<ForcesSpec> {
    let buoyancy = r.bool("buoyancy")?;
    let fluid_stress = match r.u8("fluid_stress")? {
        0 => None,
        1 => Some(StressForm::PressureAndViscous),
        2 => Some(StressForm::MaterialDerivative),
        k => return Err(bad(r, "fluid_stress", k)),
    };
    let drag = r.bool("drag")?;
    let law = r.str("drag_law")?;
    let drag_law = DragLaw::from_name(&law).ok_or_else(|| bad(r, "drag_law", &law))?;
    let hindered_settling = r.bool("hindered_settling")?;
    let added_mass = r.bool("added_mass")?;
    let added_mass_coefficient = r.f64("added_mass_coefficient")?;
    let mut lateral = ifprs_coupling::lateral::LateralModels::default();
    lateral
        .restore(r)
        .map_err(|e| r.invalid("lateral models", r.position(), e.to_string()))?;
    Ok(ForcesSpec {
        buoyancy,
        fluid_stress,
        drag,
        drag_law,
        hindered_settling,
        added_mass,
        added_mass_coefficient,
        lateral,
    })
}

fn put_spec(w: &mut ByteWriter, s: &SceneSpec) {
    let SceneSpec {
        name,
        seed,
        gravity,
        materials,
        particles,
        insertion,
        removal,
        fluid,
        dem,
        coupling,
        forces,
        time,
        scene_hash,
    } = s;
    w.tag(b"SCN1");
    w.str(name);
    w.u64(*seed);
    w.vec3(gravity);
    w.usize(materials.len());
    for m in materials {
        put_material(w, m);
    }
    w.usize(particles.len());
    for g in particles {
        put_group(w, g);
    }
    w.usize(insertion.len());
    for i in insertion {
        put_insertion(w, i);
    }
    w.usize(removal.len());
    for g in removal {
        put_region(w, g);
    }
    w.bool(fluid.is_some());
    if let Some(f) = fluid {
        put_fluid(w, f);
    }
    put_dem(w, dem);
    put_coupling(w, coupling);
    put_forces(w, forces);
    let TimeSpec {
        end,
        dt,
        adaptive,
        dt_min,
    } = time;
    w.f64(*end);
    w.f64(*dt);
    w.bool(*adaptive);
    w.f64(*dt_min);
    w.str(scene_hash);
    w.tag(b"SCN.");
}

fn get_spec(r: &mut ByteReader<'_>) -> R<SceneSpec> {
    r.expect_tag(b"SCN1", "scene")?;
    let name = r.str("scene name")?;
    let seed = r.u64("scene seed")?;
    let gravity: Vec3 = r.vec3("scene gravity")?;
    let nm = r.len(1, "material count")?;
    let materials = (0..nm).map(|_| get_material(r)).collect::<R<Vec<_>>>()?;
    let np = r.len(1, "particle group count")?;
    let particles = (0..np).map(|_| get_group(r)).collect::<R<Vec<_>>>()?;
    let ni = r.len(1, "insertion count")?;
    let insertion = (0..ni).map(|_| get_insertion(r)).collect::<R<Vec<_>>>()?;
    let nr = r.len(1, "removal count")?;
    let removal = (0..nr).map(|_| get_region(r)).collect::<R<Vec<_>>>()?;
    let fluid = if r.bool("fluid present")? {
        Some(get_fluid(r)?)
    } else {
        None
    };
    let dem = get_dem(r)?;
    let coupling = get_coupling(r)?;
    let forces = get_forces(r)?;
    let time = TimeSpec {
        end: r.f64("time end")?,
        dt: r.f64("time dt")?,
        adaptive: r.bool("time adaptive")?,
        dt_min: r.f64("time dt_min")?,
    };
    let scene_hash = r.str("scene hash")?;
    r.expect_tag(b"SCN.", "end of scene")?;
    Ok(SceneSpec {
        name,
        seed,
        gravity,
        materials,
        particles,
        insertion,
        removal,
        fluid,
        dem,
        coupling,
        forces,
        time,
        scene_hash,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_errors_are_clear() {
        let e = Engine::from_checkpoint(b"hello").err().unwrap();
        assert!(e.to_string().contains("not an ifprs checkpoint"), "{e}");
        let mut w = ByteWriter::new();
        w.raw(MAGIC);
        w.u32(FORMAT_VERSION + 1);
        w.str("9.9.9");
        w.u64(0);
        w.u64(0);
        let e = Engine::from_checkpoint(w.as_bytes()).err().unwrap();
        assert!(e.to_string().contains("newer"), "{e}");
        assert!(e.to_string().contains("9.9.9"), "{e}");
        assert!(matches!(e, EngineError::Checkpoint(_)));
        let mut w = ByteWriter::new();
        w.raw(MAGIC);
        w.u32(OLDEST_FORMAT_VERSION - 1);
        w.str("0.0.9");
        w.u64(0);
        w.u64(0);
        let e = Engine::from_checkpoint(w.as_bytes()).err().unwrap();
        assert!(e.to_string().contains("older"), "{e}");
        assert!(e.to_string().contains("0.0.9"), "{e}");
    }
}
