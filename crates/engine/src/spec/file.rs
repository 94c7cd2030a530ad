//! The scene file: the keys of a resolved scene (the TOML that
//! `ifprs.Scene.to_toml()` writes) as serde types, and their conversion to
//! and from [`SceneSpec`].
//!
//! Owns the key names, which keys are optional and the names of every enum
//! value. It does not own defaults or ranges: the Python schema
//! (`python/ifprs/scene_schema.py`) resolves a scene (fills every default,
//! checks every range) before the engine reads it, and the builder
//! ([`crate::build`]) checks what the physics needs. So every key is
//! required here except those the schema marks optional, whose absence means
//! "derived by the engine" (`dem.dt_s`, `materials[].normal_stiffness_n_m`,
//! ...). An unknown key, a missing key, a value of the wrong type and an
//! unknown enum value are all refused with [`EngineError::Scene`] naming the
//! key path and, for enums, the allowed values: a typo never selects a
//! different model.
//!
//! Longer than most files on purpose: it is one concern (the scene file), and
//! each type's two conversions (file to spec, spec to file) sit next to the
//! type, so that a new key is added in one place. (Enum keys inside a `shape`/`kind`-tagged table are read
//! as strings and checked by [`named`]: serde's tagged enums lose the path
//! below the tag.)

use ifprs_coupling::forces::{DragLaw, StressForm};
use ifprs_coupling::kernel::{KernelKind, SamplingKind};
use ifprs_coupling::lateral::{
    Dispersion, LateralModels, MagnusCoefficient, Shape, Shedding, SheddingMode, WallDrag,
};

use super::*;
use crate::EngineError;

type V3 = [Real; 3];

fn v3(a: V3) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

fn a3(v: &Vec3) -> V3 {
    [v[0], v[1], v[2]]
}

fn scene_error(msg: impl std::fmt::Display) -> EngineError {
    EngineError::Scene(format!("scene file: {msg}"))
}

/// An error at `key`, with the value given and what is allowed where known.
fn key_error(key: &str, value: Option<&str>, limit: Option<&str>, msg: &str) -> EngineError {
    EngineError::SceneKey {
        key: key.to_owned(),
        value: value.map(str::to_owned),
        limit: limit.map(str::to_owned),
        message: format!("scene file: {key}: {msg}"),
    }
}

/// serde's message for `key`, split into the value it names and what it expected
/// (``unknown variant `x`, expected one of `a`, `b` ``).
fn serde_error(key: &str, msg: &str) -> EngineError {
    let value = msg
        .strip_prefix("unknown variant `")
        .and_then(|r| r.split('`').next());
    let limit = msg.split_once("expected ").map(|(_, e)| e);
    key_error(key, value, limit, msg)
}

/// A whole resolved scene file.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub name: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    pub seed: u64,
    pub gravity_m_s2: V3,
    pub materials: Vec<MaterialFile>,
    #[serde(default)]
    pub particles: Vec<GroupFile>,
    #[serde(default)]
    pub insertion: Vec<InsertionFile>,
    #[serde(default)]
    pub removal: Vec<RemovalFile>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fluid: Option<FluidFile>,
    pub dem: DemFile,
    pub coupling: CouplingFile,
    pub forces: ForcesFile,
    pub time: TimeFile,
    /// What the Python writers produce (`[output]`); kept, not read by the engine.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<toml::Table>,
}

/// `[[materials]]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialFile {
    pub name: String,
    pub density_kg_m3: Real,
    pub youngs_modulus_pa: Real,
    pub poisson_ratio: Real,
    pub restitution: Real,
    pub sliding_friction: Real,
    pub rolling_friction: Real,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_stiffness_n_m: Option<Real>,
    pub cd_factor: Real,
}

/// A region (`shape = "box" | "cylinder" | "half_space"`).
#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum RegionFile {
    Box {
        lower_m: V3,
        upper_m: V3,
    },
    Cylinder {
        start_m: V3,
        end_m: V3,
        radius_m: Real,
    },
    HalfSpace {
        point_m: V3,
        normal: V3,
    },
}

/// A size distribution (`kind = ...`).
#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SizeFile {
    Constant {
        diameter_m: Real,
    },
    Uniform {
        min_m: Real,
        max_m: Real,
    },
    Normal {
        mean_m: Real,
        std_m: Real,
        min_m: Real,
        max_m: Real,
    },
    Lognormal {
        median_m: Real,
        sigma_ln: Real,
        min_m: Real,
        max_m: Real,
    },
    Gradation {
        sieve_min_m: Real,
        sieve_max_m: Real,
        /// One of [`GradationSpread::ALL`] by name.
        spread: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        sieve_to_sphere: Option<Real>,
    },
    Sieve {
        diameters_m: Vec<Real>,
        passing: Vec<Real>,
    },
}

/// `particles[].placement`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Placement {
    Random,
    Lattice,
    Explicit,
}

/// `[[particles]]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroupFile {
    pub material: String,
    pub placement: Placement,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub volume_fraction: Option<Real>,
    pub velocity_m_s: V3,
    /// Explicit placement: x0, y0, z0, x1, ...
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub positions_m: Option<Vec<Real>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diameters_m: Option<Vec<Real>>,
    pub wall_clearance_m: Real,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region: Option<RegionFile>,
    pub diameter: SizeFile,
}

/// `[[insertion]]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InsertionFile {
    pub material: String,
    pub mass_rate_kg_s: Real,
    pub velocity_m_s: V3,
    pub start_s: Real,
    pub end_s: Real,
    pub region: RegionFile,
    pub diameter: SizeFile,
}

/// `[[removal]]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemovalFile {
    pub region: RegionFile,
}

/// `dem.walls[].openings[]` of a pipe: a window cut out of its wall
/// (`along_m` from `start_m`, within `half_angle_deg` of the azimuth of `toward`).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OpeningFile {
    along_m: [Real; 2],
    toward: V3,
    half_angle_deg: Real,
}

/// `[[dem.walls]]` (`shape = ...`); `material` absent: the first material.
#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum WallFile {
    Plane {
        point_m: V3,
        normal: V3,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        material: Option<String>,
    },
    Box {
        lower_m: V3,
        upper_m: V3,
        inside: bool,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        material: Option<String>,
    },
    Pipe {
        start_m: V3,
        end_m: V3,
        radius_m: Real,
        cap_start: bool,
        cap_end: bool,
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        openings: Vec<OpeningFile>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        material: Option<String>,
    },
    EllipticPipe {
        start_m: V3,
        end_m: V3,
        semi_axes_m: [Real; 2],
        major_axis: V3,
        cap_start: bool,
        cap_end: bool,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        material: Option<String>,
    },
    Mesh {
        stl_path: String,
        scale: Real,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        material: Option<String>,
    },
}

/// `[dem]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DemFile {
    pub contact_model: ContactModelSpec,
    pub collision_resolution_steps: u32,
    pub impact_velocity_m_s: Real,
    pub wet_restitution: WetRestitutionSpec,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt_s: Option<Real>,
    #[serde(default)]
    pub walls: Vec<WallFile>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pairs: Vec<PairFile>,
}

/// `[[dem.pairs]]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairFile {
    pub materials: [String; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sliding_friction: Option<Real>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rolling_friction: Option<Real>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub restitution: Option<Real>,
}

/// `fluid.turbulence`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Turbulence {
    Laminar,
    Smagorinsky,
    Wale,
}

/// `fluid.geometry[].role`: `"fluid"`, `"solid"` or `"opening"`.
/// The `major_axis` of an elliptic shape at `key`, checked: every semi-axis
/// finite and > 0 and `major_axis` not parallel to the axis `end - start`
/// (its part across the axis names the first semi-axis).
fn elliptic_major(
    key: &str,
    start: &V3,
    end: &V3,
    semi_axes: &[[Real; 2]],
    major: &V3,
) -> Result<Vec3, EngineError> {
    for sa in semi_axes {
        if !sa.iter().all(|r| r.is_finite() && *r > 0.0) {
            return Err(key_error(
                &format!("{key}.semi_axes_m"),
                Some(&format!("{sa:?}")),
                Some("(0, inf) m each"),
                "semi-axes must be finite and > 0 m",
            ));
        }
    }
    let axis = v3(*end) - v3(*start);
    let m = v3(*major);
    // a zero-length axis is the builders' to refuse, as for a circular pipe
    if axis.norm_squared() > 0.0 {
        let across = m - axis * (m.dot(&axis) / axis.norm_squared());
        if !(m.iter().all(|c| c.is_finite()) && across.norm() > 1e-9 * m.norm()) {
            return Err(key_error(
                &format!("{key}.major_axis"),
                Some(&format!("{major:?}")),
                Some("a direction not parallel to end_m - start_m"),
                "major_axis must have a part across the pipe's axis",
            ));
        }
    }
    Ok(m)
}

fn fluid_role(role: &str, key: &str) -> Result<FluidRole, EngineError> {
    named(key, role, &FluidRole::ALL, FluidRole::name)
}

/// `[[fluid.geometry]]` (`shape = ...`).
#[derive(Debug, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum GeometryFile {
    Box {
        lower_m: V3,
        upper_m: V3,
        role: String,
    },
    Cylinder {
        start_m: V3,
        end_m: V3,
        radius_m: Real,
        role: String,
    },
    TubeWall {
        start_m: V3,
        end_m: V3,
        inner_radius_m: Real,
        outer_radius_m: Real,
        role: String,
    },
    EllipticCylinder {
        start_m: V3,
        end_m: V3,
        semi_axes_m: [Real; 2],
        major_axis: V3,
        role: String,
    },
    EllipticTubeWall {
        start_m: V3,
        end_m: V3,
        inner_semi_axes_m: [Real; 2],
        outer_semi_axes_m: [Real; 2],
        major_axis: V3,
        role: String,
    },
}

/// `[fluid.grid.boundaries]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundariesFile {
    pub x_lo: BoundarySpec,
    pub x_hi: BoundarySpec,
    pub y_lo: BoundarySpec,
    pub y_hi: BoundarySpec,
    pub z_lo: BoundarySpec,
    pub z_hi: BoundarySpec,
}

/// `[[fluid.grid.refine]]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RefineFile {
    pub lower_m: V3,
    pub upper_m: V3,
    pub spacing_m: Real,
}

/// `[fluid.grid]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridFile {
    pub lower_m: V3,
    pub upper_m: V3,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cells: Option<[usize; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing_m: Option<Real>,
    pub two_d: bool,
    pub boundaries: BoundariesFile,
    #[serde(default, skip_serializing_if = "InflowFile::is_empty")]
    pub inflow_m_s: InflowFile,
    #[serde(default)]
    pub refine: Vec<RefineFile>,
}

/// `[fluid.grid.inflow_m_s]`: the velocity of the water entering through each
/// face whose boundary is `"inflow"`.
#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InflowFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_lo: Option<V3>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x_hi: Option<V3>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_lo: Option<V3>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_hi: Option<V3>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_lo: Option<V3>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub z_hi: Option<V3>,
}

impl InflowFile {
    fn faces(&self) -> [Option<V3>; 6] {
        [
            self.x_lo, self.x_hi, self.y_lo, self.y_hi, self.z_lo, self.z_hi,
        ]
    }

    fn is_empty(&self) -> bool {
        self.faces().iter().all(Option::is_none)
    }

    /// The inflow velocities as given (which faces need one is the schema's
    /// check; the builder refuses an inflow face without one).
    fn spec(&self) -> [Option<Vec3>; 6] {
        self.faces().map(|v| v.map(v3))
    }

    fn of(inflow: &[Option<Vec3>; 6]) -> InflowFile {
        let f = |k: usize| inflow[k].as_ref().map(a3);
        InflowFile {
            x_lo: f(0),
            x_hi: f(1),
            y_lo: f(2),
            y_hi: f(3),
            z_lo: f(4),
            z_hi: f(5),
        }
    }
}

/// `[fluid]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FluidFile {
    pub density_kg_m3: Real,
    pub kinematic_viscosity_m2_s: Real,
    pub turbulence: Turbulence,
    /// Smagorinsky C_s or WALE C_w; absent: 0.17 or 0.5.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub les_constant: Option<Real>,
    pub courant_max: Real,
    pub pressure_tolerance: Real,
    /// Absent in the scenes of older checkpoints: remove.
    #[serde(default)]
    pub particles_leaving: LeavingSpec,
    pub grid: GridFile,
    #[serde(default)]
    pub geometry: Vec<GeometryFile>,
}

/// `coupling.sampling`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sampling {
    Undisturbed,
    SameAsSpreading,
}

/// `[coupling]`; `kernel` is one of [`KernelKind::ALL`] by name.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingFile {
    pub kernel: String,
    pub gamma: Real,
    pub cutoff_sigmas: Real,
    pub sampling: Sampling,
    pub strict: bool,
    pub fluid_side_drag: FluidSideDragSpec,
}

/// `forces.fluid_stress`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FluidStress {
    PressureAndViscous,
    MaterialDerivative,
    Off,
}

/// `forces.shedding_mode`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShedMode {
    Lower,
    Higher,
}

/// `[forces]`: flat switches and their parameters; `drag_law` and
/// `magnus_coefficient` are one of [`DragLaw::ALL`] and
/// [`MagnusCoefficient::ALL`] by name.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForcesFile {
    pub buoyancy: bool,
    pub fluid_stress: FluidStress,
    pub drag: bool,
    pub drag_law: String,
    pub hindered_settling: bool,
    pub added_mass: bool,
    pub added_mass_coefficient: Real,
    pub magnus: bool,
    pub magnus_coefficient: String,
    pub rotational_drag: bool,
    pub saffman: bool,
    pub saffman_mei: bool,
    pub turbulent_dispersion: bool,
    pub dispersion_background_k_m2_s2: Real,
    pub dispersion_background_length_m: Real,
    pub vortex_shedding: bool,
    pub shedding_mode: ShedMode,
    pub shedding_lift_coefficient: Real,
    pub shape: bool,
    pub shape_corey_mean: Real,
    pub shape_corey_std: Real,
    pub shape_lift_max: Real,
    pub shape_orientation_time_s: Real,
    pub wall_drag: bool,
    pub wall_drag_contact_factor: Real,
    pub wall_drag_decay_exponent: Real,
}

/// `[time]`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeFile {
    pub end_s: Real,
    pub dt_s: Real,
    pub adaptive: bool,
    pub dt_min_s: Real,
}

// ------------------------------------------------------------ file -> spec

/// `value` as one of `all` by [`name`], or an error naming `key` and the allowed names.
fn named<T: Copy>(
    key: &str,
    value: &str,
    all: &[T],
    name: fn(T) -> &'static str,
) -> Result<T, EngineError> {
    all.iter()
        .copied()
        .find(|&t| name(t) == value)
        .ok_or_else(|| {
            let allowed: Vec<String> = all.iter().map(|&t| format!("`{}`", name(t))).collect();
            let limit = format!("one of {}", allowed.join(", "));
            key_error(
                key,
                Some(value),
                Some(&limit),
                &format!("unknown variant `{value}`, expected {limit}"),
            )
        })
}

fn material_index(names: &[String], name: &str, key: &str) -> Result<usize, EngineError> {
    names.iter().position(|n| n == name).ok_or_else(|| {
        let list = names
            .iter()
            .map(|n| format!("{n:?}"))
            .collect::<Vec<_>>()
            .join(", ");
        key_error(
            key,
            Some(name),
            Some(&list),
            &format!("{name:?} names no material (the materials are {list})"),
        )
    })
}

impl RegionFile {
    fn spec(&self) -> Region {
        match *self {
            RegionFile::Box { lower_m, upper_m } => Region::Box {
                min: v3(lower_m),
                max: v3(upper_m),
            },
            RegionFile::Cylinder {
                start_m,
                end_m,
                radius_m,
            } => Region::Cylinder {
                a: v3(start_m),
                b: v3(end_m),
                radius: radius_m,
            },
            RegionFile::HalfSpace { point_m, normal } => Region::HalfSpace {
                point: v3(point_m),
                normal: v3(normal),
            },
        }
    }

    fn of(r: &Region) -> RegionFile {
        match r {
            Region::Box { min, max } => RegionFile::Box {
                lower_m: a3(min),
                upper_m: a3(max),
            },
            Region::Cylinder { a, b, radius } => RegionFile::Cylinder {
                start_m: a3(a),
                end_m: a3(b),
                radius_m: *radius,
            },
            Region::HalfSpace { point, normal } => RegionFile::HalfSpace {
                point_m: a3(point),
                normal: a3(normal),
            },
        }
    }
}

impl SizeFile {
    fn spec(&self, key: &str) -> Result<SizeDistribution, EngineError> {
        Ok(match self {
            SizeFile::Constant { diameter_m } => SizeDistribution::Constant(*diameter_m),
            SizeFile::Uniform { min_m, max_m } => SizeDistribution::Uniform {
                min: *min_m,
                max: *max_m,
            },
            SizeFile::Normal {
                mean_m,
                std_m,
                min_m,
                max_m,
            } => SizeDistribution::Normal {
                mean: *mean_m,
                std_dev: *std_m,
                min: *min_m,
                max: *max_m,
            },
            SizeFile::Lognormal {
                median_m,
                sigma_ln,
                min_m,
                max_m,
            } => SizeDistribution::LogNormal {
                median: *median_m,
                sigma: *sigma_ln,
                min: *min_m,
                max: *max_m,
            },
            SizeFile::Gradation {
                sieve_min_m,
                sieve_max_m,
                spread,
                sieve_to_sphere,
            } => gradation(
                *sieve_min_m,
                *sieve_max_m,
                named(
                    &format!("{key}.spread"),
                    spread,
                    &GradationSpread::ALL,
                    GradationSpread::name,
                )?,
                sieve_to_sphere.unwrap_or_else(rock_manual_sieve_to_sphere),
            ),
            SizeFile::Sieve {
                diameters_m,
                passing,
            } => {
                if diameters_m.len() != passing.len() || passing.len() < 2 {
                    return Err(key_error(
                        &format!("{key}.passing"),
                        Some(&passing.len().to_string()),
                        Some("as many values as diameters_m, at least 2"),
                        &format!(
                            "diameters_m and passing need the same length (>= 2), got {} and {}",
                            diameters_m.len(),
                            passing.len()
                        ),
                    ));
                }
                SizeDistribution::SieveCurve(
                    diameters_m
                        .iter()
                        .copied()
                        .zip(passing.iter().copied())
                        .collect(),
                )
            }
        })
    }

    /// A gradation is written as the distribution it resolves to.
    fn of(s: &SizeDistribution) -> SizeFile {
        match s {
            SizeDistribution::Constant(d) => SizeFile::Constant { diameter_m: *d },
            SizeDistribution::Uniform { min, max } => SizeFile::Uniform {
                min_m: *min,
                max_m: *max,
            },
            SizeDistribution::Normal {
                mean,
                std_dev,
                min,
                max,
            } => SizeFile::Normal {
                mean_m: *mean,
                std_m: *std_dev,
                min_m: *min,
                max_m: *max,
            },
            SizeDistribution::LogNormal {
                median,
                sigma,
                min,
                max,
            } => SizeFile::Lognormal {
                median_m: *median,
                sigma_ln: *sigma,
                min_m: *min,
                max_m: *max,
            },
            SizeDistribution::SieveCurve(t) => SizeFile::Sieve {
                diameters_m: t.iter().map(|p| p.0).collect(),
                passing: t.iter().map(|p| p.1).collect(),
            },
        }
    }
}

impl SceneFile {
    /// Reads a scene file; syntax errors give the line, all others the key path.
    pub fn parse(text: &str) -> Result<SceneFile, EngineError> {
        let de = toml::Deserializer::parse(text).map_err(scene_error)?;
        serde_path_to_error::deserialize(de)
            .map_err(|e| serde_error(&e.path().to_string(), e.inner().message()))
    }

    /// The engine's spec; `scene_hash` is carried into snapshot metadata.
    pub fn spec(&self, scene_hash: &str) -> Result<SceneSpec, EngineError> {
        let names: Vec<String> = self.materials.iter().map(|m| m.name.clone()).collect();
        let materials = self
            .materials
            .iter()
            .map(|m| MaterialSpec {
                name: m.name.clone(),
                density: m.density_kg_m3,
                youngs_modulus: m.youngs_modulus_pa,
                poisson_ratio: m.poisson_ratio,
                restitution: m.restitution,
                sliding_friction: m.sliding_friction,
                rolling_friction: m.rolling_friction,
                normal_stiffness: m.normal_stiffness_n_m,
                cd_factor: m.cd_factor,
            })
            .collect();
        let mut particles = Vec::with_capacity(self.particles.len());
        for (i, g) in self.particles.iter().enumerate() {
            let key = format!("particles[{i}]");
            let placement = match g.placement {
                Placement::Random => PlacementSpec::Random,
                Placement::Lattice => PlacementSpec::Lattice,
                Placement::Explicit => {
                    let at = format!("{key}.positions_m");
                    let flat = g.positions_m.as_ref().ok_or_else(|| {
                        key_error(
                            &at,
                            None,
                            None,
                            "missing (required with placement = \"explicit\")",
                        )
                    })?;
                    if flat.len() % 3 != 0 {
                        let n = flat.len().to_string();
                        return Err(key_error(
                            &at,
                            Some(&n),
                            Some("a multiple of 3"),
                            &format!("3 numbers per particle (x0, y0, z0, x1, ...), got {n}"),
                        ));
                    }
                    PlacementSpec::Explicit {
                        positions: flat
                            .chunks_exact(3)
                            .map(|c| Vec3::new(c[0], c[1], c[2]))
                            .collect(),
                        diameters: g.diameters_m.clone(),
                    }
                }
            };
            particles.push(ParticleGroupSpec {
                material: material_index(&names, &g.material, &format!("{key}.material"))?,
                placement,
                count: g.count,
                volume_fraction: g.volume_fraction,
                region: g.region.as_ref().map(RegionFile::spec),
                size: g.diameter.spec(&format!("{key}.diameter"))?,
                velocity: v3(g.velocity_m_s),
                wall_clearance: g.wall_clearance_m,
            });
        }
        let insertion = self
            .insertion
            .iter()
            .enumerate()
            .map(|(i, g)| {
                Ok(InsertionSpec {
                    material: material_index(
                        &names,
                        &g.material,
                        &format!("insertion[{i}].material"),
                    )?,
                    region: g.region.spec(),
                    mass_rate: g.mass_rate_kg_s,
                    size: g.diameter.spec(&format!("insertion[{i}].diameter"))?,
                    velocity: v3(g.velocity_m_s),
                    start: g.start_s,
                    end: g.end_s,
                })
            })
            .collect::<Result<Vec<_>, EngineError>>()?;
        let removal = self.removal.iter().map(|r| r.region.spec()).collect();
        let walls = self
            .dem
            .walls
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let (shape, material) = match w {
                    WallFile::Plane {
                        point_m,
                        normal,
                        material,
                    } => (
                        WallShapeSpec::Plane {
                            point: v3(*point_m),
                            normal: v3(*normal),
                        },
                        material,
                    ),
                    WallFile::Box {
                        lower_m,
                        upper_m,
                        inside,
                        material,
                    } => (
                        WallShapeSpec::Box {
                            lower: v3(*lower_m),
                            upper: v3(*upper_m),
                            inside: *inside,
                        },
                        material,
                    ),
                    WallFile::Pipe {
                        start_m,
                        end_m,
                        radius_m,
                        cap_start,
                        cap_end,
                        openings,
                        material,
                    } => (
                        WallShapeSpec::Pipe {
                            start: v3(*start_m),
                            end: v3(*end_m),
                            radius: *radius_m,
                            cap_start: *cap_start,
                            cap_end: *cap_end,
                            // checked against the pipe when the DEM is built
                            openings: openings
                                .iter()
                                .map(|o| PipeOpeningSpec {
                                    along: o.along_m,
                                    toward: v3(o.toward),
                                    half_angle_deg: o.half_angle_deg,
                                })
                                .collect(),
                        },
                        material,
                    ),
                    WallFile::EllipticPipe {
                        start_m,
                        end_m,
                        semi_axes_m,
                        major_axis,
                        cap_start,
                        cap_end,
                        material,
                    } => (
                        WallShapeSpec::EllipticPipe {
                            start: v3(*start_m),
                            end: v3(*end_m),
                            semi_axes: *semi_axes_m,
                            major: elliptic_major(
                                &format!("dem.walls[{i}]"),
                                start_m,
                                end_m,
                                &[*semi_axes_m],
                                major_axis,
                            )?,
                            cap_start: *cap_start,
                            cap_end: *cap_end,
                        },
                        material,
                    ),
                    WallFile::Mesh {
                        stl_path,
                        scale,
                        material,
                    } => (
                        WallShapeSpec::Mesh {
                            stl_path: stl_path.clone(),
                            scale: *scale,
                        },
                        material,
                    ),
                };
                let material = match material {
                    Some(m) => material_index(&names, m, &format!("dem.walls[{i}].material"))?,
                    None => 0,
                };
                Ok(WallSpec { shape, material })
            })
            .collect::<Result<Vec<_>, EngineError>>()?;
        let d = &self.dem;
        let pairs = d
            .pairs
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let m = |k: usize| {
                    material_index(
                        &names,
                        &p.materials[k],
                        &format!("dem.pairs[{i}].materials[{k}]"),
                    )
                };
                Ok(PairSpec {
                    materials: [m(0)?, m(1)?],
                    sliding_friction: p.sliding_friction,
                    rolling_friction: p.rolling_friction,
                    restitution: p.restitution,
                })
            })
            .collect::<Result<Vec<_>, EngineError>>()?;
        let dem = DemSpec {
            contact_model: d.contact_model,
            collision_resolution_steps: d.collision_resolution_steps,
            impact_velocity: d.impact_velocity_m_s,
            wet_restitution: d.wet_restitution,
            dt: d.dt_s,
            walls,
            pairs,
        };
        let fluid = self.fluid.as_ref().map(FluidFile::spec).transpose()?;
        let c = &self.coupling;
        let coupling = CouplingSpec {
            kernel: named(
                "coupling.kernel",
                &c.kernel,
                &KernelKind::ALL,
                KernelKind::name,
            )?,
            gamma: c.gamma,
            cutoff_sigmas: c.cutoff_sigmas,
            sampling: match c.sampling {
                Sampling::Undisturbed => SamplingKind::UndisturbedQuadratic,
                Sampling::SameAsSpreading => SamplingKind::SameAsSpreading,
            },
            strict: c.strict,
            fluid_side_drag: c.fluid_side_drag,
        };
        let t = &self.time;
        Ok(SceneSpec {
            name: self.name.clone(),
            seed: self.seed,
            gravity: v3(self.gravity_m_s2),
            materials,
            particles,
            insertion,
            removal,
            fluid,
            dem,
            coupling,
            forces: self.forces.spec()?,
            time: TimeSpec {
                end: t.end_s,
                dt: t.dt_s,
                adaptive: t.adaptive,
                dt_min: t.dt_min_s,
            },
            scene_hash: scene_hash.to_string(),
        })
    }
}

impl FluidFile {
    fn spec(&self) -> Result<FluidSpec, EngineError> {
        let g = &self.grid;
        let b = &g.boundaries;
        let geometry = self
            .geometry
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let (shape, role) = match s {
                    &GeometryFile::Box {
                        lower_m,
                        upper_m,
                        ref role,
                    } => (
                        FluidShapeSpec::Box {
                            lower: v3(lower_m),
                            upper: v3(upper_m),
                        },
                        role,
                    ),
                    &GeometryFile::Cylinder {
                        start_m,
                        end_m,
                        radius_m,
                        ref role,
                    } => (
                        FluidShapeSpec::Cylinder {
                            start: v3(start_m),
                            end: v3(end_m),
                            radius: radius_m,
                        },
                        role,
                    ),
                    &GeometryFile::TubeWall {
                        start_m,
                        end_m,
                        inner_radius_m,
                        outer_radius_m,
                        ref role,
                    } => (
                        FluidShapeSpec::TubeWall {
                            start: v3(start_m),
                            end: v3(end_m),
                            inner_radius: inner_radius_m,
                            outer_radius: outer_radius_m,
                        },
                        role,
                    ),
                    &GeometryFile::EllipticCylinder {
                        start_m,
                        end_m,
                        semi_axes_m,
                        major_axis,
                        ref role,
                    } => (
                        FluidShapeSpec::EllipticCylinder {
                            start: v3(start_m),
                            end: v3(end_m),
                            semi_axes: semi_axes_m,
                            major: elliptic_major(
                                &format!("fluid.geometry[{i}]"),
                                &start_m,
                                &end_m,
                                &[semi_axes_m],
                                &major_axis,
                            )?,
                        },
                        role,
                    ),
                    &GeometryFile::EllipticTubeWall {
                        start_m,
                        end_m,
                        inner_semi_axes_m,
                        outer_semi_axes_m,
                        major_axis,
                        ref role,
                    } => {
                        // inner below outer: checked by the schema, as for tube_wall
                        let key = format!("fluid.geometry[{i}]");
                        (
                            FluidShapeSpec::EllipticTubeWall {
                                start: v3(start_m),
                                end: v3(end_m),
                                inner_semi_axes: inner_semi_axes_m,
                                outer_semi_axes: outer_semi_axes_m,
                                major: elliptic_major(
                                    &key,
                                    &start_m,
                                    &end_m,
                                    &[inner_semi_axes_m, outer_semi_axes_m],
                                    &major_axis,
                                )?,
                            },
                            role,
                        )
                    }
                };
                Ok(FluidGeometrySpec {
                    shape,
                    role: fluid_role(role, &format!("fluid.geometry[{i}].role"))?,
                })
            })
            .collect::<Result<Vec<_>, EngineError>>()?;
        Ok(FluidSpec {
            density: self.density_kg_m3,
            kinematic_viscosity: self.kinematic_viscosity_m2_s,
            turbulence: match self.turbulence {
                Turbulence::Laminar => TurbulenceSpec::Laminar,
                Turbulence::Smagorinsky => {
                    TurbulenceSpec::Smagorinsky(self.les_constant.unwrap_or(0.17))
                }
                Turbulence::Wale => TurbulenceSpec::Wale(self.les_constant.unwrap_or(0.5)),
            },
            geometry,
            grid: GridSpec {
                lower: v3(g.lower_m),
                upper: v3(g.upper_m),
                cells: g.cells,
                spacing: g.spacing_m,
                refine: g
                    .refine
                    .iter()
                    .map(|r| RefineSpec {
                        lower: v3(r.lower_m),
                        upper: v3(r.upper_m),
                        spacing: r.spacing_m,
                    })
                    .collect(),
                two_d: g.two_d,
                boundaries: [b.x_lo, b.x_hi, b.y_lo, b.y_hi, b.z_lo, b.z_hi],
                inflow: g.inflow_m_s.spec(),
            },
            courant_max: self.courant_max,
            pressure_tolerance: self.pressure_tolerance,
            particles_leaving: self.particles_leaving,
        })
    }

    fn of(f: &FluidSpec) -> FluidFile {
        let g = &f.grid;
        let b = g.boundaries;
        let (turbulence, les_constant) = match f.turbulence {
            TurbulenceSpec::Laminar => (Turbulence::Laminar, None),
            TurbulenceSpec::Smagorinsky(c) => (Turbulence::Smagorinsky, Some(c)),
            TurbulenceSpec::Wale(c) => (Turbulence::Wale, Some(c)),
        };
        let geometry = f
            .geometry
            .iter()
            .map(|s| {
                let role = s.role.name().to_string();
                match &s.shape {
                    FluidShapeSpec::Box { lower, upper } => GeometryFile::Box {
                        lower_m: a3(lower),
                        upper_m: a3(upper),
                        role,
                    },
                    FluidShapeSpec::Cylinder { start, end, radius } => GeometryFile::Cylinder {
                        start_m: a3(start),
                        end_m: a3(end),
                        radius_m: *radius,
                        role,
                    },
                    FluidShapeSpec::TubeWall {
                        start,
                        end,
                        inner_radius,
                        outer_radius,
                    } => GeometryFile::TubeWall {
                        start_m: a3(start),
                        end_m: a3(end),
                        inner_radius_m: *inner_radius,
                        outer_radius_m: *outer_radius,
                        role,
                    },
                    FluidShapeSpec::EllipticCylinder {
                        start,
                        end,
                        semi_axes,
                        major,
                    } => GeometryFile::EllipticCylinder {
                        start_m: a3(start),
                        end_m: a3(end),
                        semi_axes_m: *semi_axes,
                        major_axis: a3(major),
                        role,
                    },
                    FluidShapeSpec::EllipticTubeWall {
                        start,
                        end,
                        inner_semi_axes,
                        outer_semi_axes,
                        major,
                    } => GeometryFile::EllipticTubeWall {
                        start_m: a3(start),
                        end_m: a3(end),
                        inner_semi_axes_m: *inner_semi_axes,
                        outer_semi_axes_m: *outer_semi_axes,
                        major_axis: a3(major),
                        role,
                    },
                }
            })
            .collect();
        FluidFile {
            density_kg_m3: f.density,
            kinematic_viscosity_m2_s: f.kinematic_viscosity,
            turbulence,
            les_constant,
            courant_max: f.courant_max,
            pressure_tolerance: f.pressure_tolerance,
            particles_leaving: f.particles_leaving,
            grid: GridFile {
                lower_m: a3(&g.lower),
                upper_m: a3(&g.upper),
                cells: g.cells,
                spacing_m: g.spacing,
                two_d: g.two_d,
                boundaries: BoundariesFile {
                    x_lo: b[0],
                    x_hi: b[1],
                    y_lo: b[2],
                    y_hi: b[3],
                    z_lo: b[4],
                    z_hi: b[5],
                },
                inflow_m_s: InflowFile::of(&g.inflow),
                refine: g
                    .refine
                    .iter()
                    .map(|r| RefineFile {
                        lower_m: a3(&r.lower),
                        upper_m: a3(&r.upper),
                        spacing_m: r.spacing,
                    })
                    .collect(),
            },
            geometry,
        }
    }
}

impl ForcesFile {
    fn spec(&self) -> Result<ForcesSpec, EngineError> {
        let mut m = LateralModels::default();
        // Checked with the model off too: a typo is an error, not ignored.
        let magnus = named(
            "forces.magnus_coefficient",
            &self.magnus_coefficient,
            &MagnusCoefficient::ALL,
            MagnusCoefficient::name,
        )?;
        m.magnus = self.magnus.then_some(magnus);
        m.rotational_drag = self.rotational_drag;
        if self.saffman {
            m.saffman = Some(self.saffman_mei);
        }
        if self.turbulent_dispersion {
            let mut d = Dispersion::default();
            d.background_k = self.dispersion_background_k_m2_s2;
            d.background_length = self.dispersion_background_length_m;
            m.dispersion = Some(d);
        }
        if self.vortex_shedding {
            let mut v = Shedding::default();
            v.mode = match self.shedding_mode {
                ShedMode::Lower => SheddingMode::Lower,
                ShedMode::Higher => SheddingMode::Higher,
            };
            v.lift_coefficient = self.shedding_lift_coefficient;
            m.shedding = Some(v);
        }
        if self.shape {
            let mut s = Shape::default();
            s.corey_mean = self.shape_corey_mean;
            s.corey_std = self.shape_corey_std;
            s.lift_max = self.shape_lift_max;
            s.orientation_time = self.shape_orientation_time_s;
            m.shape = Some(s);
        }
        if self.wall_drag {
            let mut w = WallDrag::default();
            w.contact_factor = self.wall_drag_contact_factor;
            w.decay_exponent = self.wall_drag_decay_exponent;
            m.wall_drag = Some(w);
        }
        Ok(ForcesSpec {
            buoyancy: self.buoyancy,
            fluid_stress: match self.fluid_stress {
                FluidStress::PressureAndViscous => Some(StressForm::PressureAndViscous),
                FluidStress::MaterialDerivative => Some(StressForm::MaterialDerivative),
                FluidStress::Off => None,
            },
            drag: self.drag,
            drag_law: named(
                "forces.drag_law",
                &self.drag_law,
                &DragLaw::ALL,
                DragLaw::name,
            )?,
            hindered_settling: self.hindered_settling,
            added_mass: self.added_mass,
            added_mass_coefficient: self.added_mass_coefficient,
            lateral: m,
        })
    }

    /// Switched-off models are written with their default parameters.
    fn of(f: &ForcesSpec) -> ForcesFile {
        let l = &f.lateral;
        let d = l.dispersion.unwrap_or_default();
        let v = l.shedding.unwrap_or_default();
        let s = l.shape.unwrap_or_default();
        let w = l.wall_drag.unwrap_or_default();
        ForcesFile {
            buoyancy: f.buoyancy,
            fluid_stress: match f.fluid_stress {
                Some(StressForm::PressureAndViscous) => FluidStress::PressureAndViscous,
                Some(StressForm::MaterialDerivative) => FluidStress::MaterialDerivative,
                None => FluidStress::Off,
            },
            drag: f.drag,
            drag_law: f.drag_law.name().into(),
            hindered_settling: f.hindered_settling,
            added_mass: f.added_mass,
            added_mass_coefficient: f.added_mass_coefficient,
            magnus: l.magnus.is_some(),
            magnus_coefficient: l
                .magnus
                .unwrap_or(MagnusCoefficient::Lukerchenko)
                .name()
                .into(),
            rotational_drag: l.rotational_drag,
            saffman: l.saffman.is_some(),
            saffman_mei: l.saffman.unwrap_or(true),
            turbulent_dispersion: l.dispersion.is_some(),
            dispersion_background_k_m2_s2: d.background_k,
            dispersion_background_length_m: d.background_length,
            vortex_shedding: l.shedding.is_some(),
            shedding_mode: match v.mode {
                SheddingMode::Lower => ShedMode::Lower,
                SheddingMode::Higher => ShedMode::Higher,
            },
            shedding_lift_coefficient: v.lift_coefficient,
            shape: l.shape.is_some(),
            shape_corey_mean: s.corey_mean,
            shape_corey_std: s.corey_std,
            shape_lift_max: s.lift_max,
            shape_orientation_time_s: s.orientation_time,
            wall_drag: l.wall_drag.is_some(),
            wall_drag_contact_factor: w.contact_factor,
            wall_drag_decay_exponent: w.decay_exponent,
        }
    }
}

impl From<&SceneSpec> for SceneFile {
    /// The file of a spec (e.g. one built in Rust), so that every engine can
    /// be checkpointed as scene text. Material indices become names (an index
    /// past the materials becomes a name no material has, refused on reading).
    fn from(s: &SceneSpec) -> SceneFile {
        let name = |i: usize| {
            s.materials
                .get(i)
                .map_or_else(|| format!("#{i}"), |m| m.name.clone())
        };
        SceneFile {
            name: s.name.clone(),
            description: String::new(),
            seed: s.seed,
            gravity_m_s2: a3(&s.gravity),
            materials: s
                .materials
                .iter()
                .map(|m| MaterialFile {
                    name: m.name.clone(),
                    density_kg_m3: m.density,
                    youngs_modulus_pa: m.youngs_modulus,
                    poisson_ratio: m.poisson_ratio,
                    restitution: m.restitution,
                    sliding_friction: m.sliding_friction,
                    rolling_friction: m.rolling_friction,
                    normal_stiffness_n_m: m.normal_stiffness,
                    cd_factor: m.cd_factor,
                })
                .collect(),
            particles: s
                .particles
                .iter()
                .map(|g| {
                    let (placement, positions_m, diameters_m) = match &g.placement {
                        PlacementSpec::Random => (Placement::Random, None, None),
                        PlacementSpec::Lattice => (Placement::Lattice, None, None),
                        PlacementSpec::Explicit {
                            positions,
                            diameters,
                        } => (
                            Placement::Explicit,
                            Some(positions.iter().flat_map(|p| a3(p)).collect()),
                            diameters.clone(),
                        ),
                    };
                    GroupFile {
                        material: name(g.material),
                        placement,
                        count: g.count,
                        volume_fraction: g.volume_fraction,
                        velocity_m_s: a3(&g.velocity),
                        positions_m,
                        diameters_m,
                        wall_clearance_m: g.wall_clearance,
                        region: g.region.as_ref().map(RegionFile::of),
                        diameter: SizeFile::of(&g.size),
                    }
                })
                .collect(),
            insertion: s
                .insertion
                .iter()
                .map(|g| InsertionFile {
                    material: name(g.material),
                    mass_rate_kg_s: g.mass_rate,
                    velocity_m_s: a3(&g.velocity),
                    start_s: g.start,
                    end_s: g.end,
                    region: RegionFile::of(&g.region),
                    diameter: SizeFile::of(&g.size),
                })
                .collect(),
            removal: s
                .removal
                .iter()
                .map(|r| RemovalFile {
                    region: RegionFile::of(r),
                })
                .collect(),
            fluid: s.fluid.as_ref().map(FluidFile::of),
            dem: DemFile {
                contact_model: s.dem.contact_model,
                collision_resolution_steps: s.dem.collision_resolution_steps,
                impact_velocity_m_s: s.dem.impact_velocity,
                wet_restitution: s.dem.wet_restitution,
                dt_s: s.dem.dt,
                pairs: s
                    .dem
                    .pairs
                    .iter()
                    .map(|p| PairFile {
                        materials: p.materials.map(name),
                        sliding_friction: p.sliding_friction,
                        rolling_friction: p.rolling_friction,
                        restitution: p.restitution,
                    })
                    .collect(),
                walls: s
                    .dem
                    .walls
                    .iter()
                    .map(|w| {
                        let material = Some(name(w.material));
                        match &w.shape {
                            WallShapeSpec::Plane { point, normal } => WallFile::Plane {
                                point_m: a3(point),
                                normal: a3(normal),
                                material,
                            },
                            WallShapeSpec::Box {
                                lower,
                                upper,
                                inside,
                            } => WallFile::Box {
                                lower_m: a3(lower),
                                upper_m: a3(upper),
                                inside: *inside,
                                material,
                            },
                            WallShapeSpec::Pipe {
                                start,
                                end,
                                radius,
                                cap_start,
                                cap_end,
                                openings,
                            } => WallFile::Pipe {
                                start_m: a3(start),
                                end_m: a3(end),
                                radius_m: *radius,
                                cap_start: *cap_start,
                                cap_end: *cap_end,
                                openings: openings
                                    .iter()
                                    .map(|o| OpeningFile {
                                        along_m: o.along,
                                        toward: a3(&o.toward),
                                        half_angle_deg: o.half_angle_deg,
                                    })
                                    .collect(),
                                material,
                            },
                            WallShapeSpec::EllipticPipe {
                                start,
                                end,
                                semi_axes,
                                major,
                                cap_start,
                                cap_end,
                            } => WallFile::EllipticPipe {
                                start_m: a3(start),
                                end_m: a3(end),
                                semi_axes_m: *semi_axes,
                                major_axis: a3(major),
                                cap_start: *cap_start,
                                cap_end: *cap_end,
                                material,
                            },
                            WallShapeSpec::Mesh { stl_path, scale } => WallFile::Mesh {
                                stl_path: stl_path.clone(),
                                scale: *scale,
                                material,
                            },
                        }
                    })
                    .collect(),
            },
            coupling: CouplingFile {
                kernel: s.coupling.kernel.name().into(),
                gamma: s.coupling.gamma,
                cutoff_sigmas: s.coupling.cutoff_sigmas,
                sampling: match s.coupling.sampling {
                    SamplingKind::UndisturbedQuadratic => Sampling::Undisturbed,
                    SamplingKind::SameAsSpreading => Sampling::SameAsSpreading,
                },
                strict: s.coupling.strict,
                fluid_side_drag: s.coupling.fluid_side_drag,
            },
            forces: ForcesFile::of(&s.forces),
            time: TimeFile {
                end_s: s.time.end,
                dt_s: s.time.dt,
                adaptive: s.time.adaptive,
                dt_min_s: s.time.dt_min,
            },
            output: None,
        }
    }
}

impl SceneSpec {
    /// Reads a resolved scene file (see the [module docs](self)).
    pub fn from_toml(text: &str, scene_hash: &str) -> Result<SceneSpec, EngineError> {
        SceneFile::parse(text)?.spec(scene_hash)
    }

    /// The spec as a scene file that [`SceneSpec::from_toml`] reads back to
    /// an equal spec, or an error naming what no scene file can express
    /// (e.g. lateral-model parameters set in Rust beyond the file's keys).
    pub fn to_toml(&self) -> Result<String, EngineError> {
        let text = toml::to_string(&SceneFile::from(self)).map_err(scene_error)?;
        let back = SceneSpec::from_toml(&text, &self.scene_hash)?;
        if back != *self {
            return Err(scene_error(format!(
                "the scene {:?} holds settings that no scene file expresses (its file reads back differently)",
                self.name
            )));
        }
        Ok(text)
    }
}
