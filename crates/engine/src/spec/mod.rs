//! The resolved scene as plain Rust data ([`SceneSpec`]), read from a
//! resolved scene file by [`SceneSpec::from_toml`] ([`file`]: the file's keys,
//! every enum value checked by name) and written back by
//! [`SceneSpec::to_toml`]. The Python scene schema
//! (`python/ifprs/scene_schema.py`) stays the source of defaults, ranges and
//! the scene reference; it resolves a scene and passes its TOML here. The
//! engine builder ([`crate::build`]) turns the spec into DEM, fluid and
//! coupling state and re-checks what only the assembled scene can tell
//! (overlaps, particles outside walls, stability limits).

use ifprs_core::{Real, Vec3};
use serde::{Deserialize, Serialize};

pub mod file;

/// Regions and size distributions are the DEM's own types: a scene's region
/// or distribution means the same for placement at the start, insertion and
/// removal, and one sampler draws every diameter.
pub use ifprs_dem::{Region, SizeDistribution};

/// Rock Manual (CIRIA/CUR/CETMEF 2007) factor from the sieve size to the
/// equivalent-sphere diameter, thesis eq. 5.1-5.3:
/// `D_n50 = 0.84 D_50`, `D_n = (pi/6)^(1/3) D_s`, so
/// `D_s50 = 0.84 / (pi/6)^(1/3) D_50 = 1.042 D_50`.
pub fn rock_manual_sieve_to_sphere() -> Real {
    0.84 / (std::f64::consts::PI / 6.0).cbrt()
}

/// How the sizes spread between the sieve limits of a gradation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradationSpread {
    /// Normal with mean `D_50 = (min + max) / 2` and standard deviation
    /// `(max - min) / 4` (the limits at two standard deviations), truncated to
    /// the limits (the thesis's assumption, section 5.3).
    Normal,
    /// Uniform between the limits.
    Uniform,
}

impl GradationSpread {
    /// Every variant.
    pub const ALL: [GradationSpread; 2] = [GradationSpread::Normal, GradationSpread::Uniform];

    /// Name used in scenes.
    pub fn name(self) -> &'static str {
        match self {
            GradationSpread::Normal => "normal",
            GradationSpread::Uniform => "uniform",
        }
    }
}

/// A sieve gradation `sieve_min`-`sieve_max` [m] (e.g. 12-16 mm) as a
/// distribution of equivalent-sphere diameters: every size times
/// `sieve_to_sphere` ([`rock_manual_sieve_to_sphere`] for the Rock
/// Manual relation, 1 to use sieve sizes directly).
pub fn gradation(
    sieve_min: Real,
    sieve_max: Real,
    spread: GradationSpread,
    sieve_to_sphere: Real,
) -> SizeDistribution {
    let (lo, hi) = (sieve_min * sieve_to_sphere, sieve_max * sieve_to_sphere);
    match spread {
        GradationSpread::Normal => SizeDistribution::Normal {
            mean: 0.5 * (lo + hi),
            std_dev: 0.25 * (hi - lo),
            min: lo,
            max: hi,
        },
        GradationSpread::Uniform => SizeDistribution::Uniform { min: lo, max: hi },
    }
}

/// A material.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialSpec {
    pub name: String,
    pub density: Real,
    pub youngs_modulus: Real,
    pub poisson_ratio: Real,
    pub restitution: Real,
    pub sliding_friction: Real,
    pub rolling_friction: Real,
    pub normal_stiffness: Option<Real>,
    pub cd_factor: Real,
}

/// How initial particles are placed.
#[derive(Clone, Debug, PartialEq)]
pub enum PlacementSpec {
    /// Non-overlapping at random (seeded) in the region.
    Random,
    /// An even lattice in the region.
    Lattice,
    /// Given positions (and optionally diameters).
    Explicit {
        positions: Vec<Vec3>,
        diameters: Option<Vec<Real>>,
    },
}

/// A group of particles present at t = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct ParticleGroupSpec {
    pub material: usize,
    pub placement: PlacementSpec,
    pub count: Option<usize>,
    pub volume_fraction: Option<Real>,
    pub region: Option<Region>,
    pub size: SizeDistribution,
    pub velocity: Vec3,
    pub wall_clearance: Real,
}

/// Insertion during the run.
#[derive(Clone, Debug, PartialEq)]
pub struct InsertionSpec {
    pub material: usize,
    pub region: Region,
    pub mass_rate: Real,
    pub size: SizeDistribution,
    pub velocity: Vec3,
    pub start: Real,
    pub end: Real,
}

/// A window cut out of a pipe wall (`dem.walls[].openings[]`): the wall
/// between `along[0]` and `along[1]` metres from the pipe's start, within
/// `half_angle_deg` of the azimuth of `toward` (see `ifprs_dem::PipeOpening`).
#[derive(Clone, Debug, PartialEq)]
pub struct PipeOpeningSpec {
    pub along: [Real; 2],
    pub toward: Vec3,
    pub half_angle_deg: Real,
}

/// A DEM wall.
#[derive(Clone, Debug, PartialEq)]
pub enum WallShapeSpec {
    Plane {
        point: Vec3,
        normal: Vec3,
    },
    Box {
        lower: Vec3,
        upper: Vec3,
        inside: bool,
    },
    Pipe {
        start: Vec3,
        end: Vec3,
        radius: Real,
        cap_start: bool,
        cap_end: bool,
        /// Windows cut out of the wall (checked against the pipe's length).
        openings: Vec<PipeOpeningSpec>,
    },
    /// Semi-axes `[along major, across]` [m]; `major` not parallel to the axis.
    EllipticPipe {
        start: Vec3,
        end: Vec3,
        semi_axes: [Real; 2],
        major: Vec3,
        cap_start: bool,
        cap_end: bool,
    },
    Mesh {
        stl_path: String,
        scale: Real,
    },
}

/// A DEM wall with its material index.
#[derive(Clone, Debug, PartialEq)]
pub struct WallSpec {
    pub shape: WallShapeSpec,
    pub material: usize,
}

/// Fluid-domain shape.
#[derive(Clone, Debug, PartialEq)]
pub enum FluidShapeSpec {
    Box {
        lower: Vec3,
        upper: Vec3,
    },
    Cylinder {
        start: Vec3,
        end: Vec3,
        radius: Real,
    },
    TubeWall {
        start: Vec3,
        end: Vec3,
        inner_radius: Real,
        outer_radius: Real,
    },
    /// Semi-axes `[along major, across]` [m]; `major` not parallel to the axis.
    EllipticCylinder {
        start: Vec3,
        end: Vec3,
        semi_axes: [Real; 2],
        major: Vec3,
    },
    /// The solid between two coaxial elliptic pipes (inner semi-axes below the outer ones).
    EllipticTubeWall {
        start: Vec3,
        end: Vec3,
        inner_semi_axes: [Real; 2],
        outer_semi_axes: [Real; 2],
        major: Vec3,
    },
}

/// What a fluid-domain shape does: the fluid is the union of the `Fluid`
/// shapes minus the `Solid` ones, plus the `Opening` ones (an opening is
/// fluid even inside a solid: a hole through a pipe wall).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FluidRole {
    Fluid,
    Solid,
    Opening,
}

impl FluidRole {
    pub const ALL: [FluidRole; 3] = [FluidRole::Fluid, FluidRole::Solid, FluidRole::Opening];
    /// The name in a scene file (`fluid.geometry[].role`).
    pub fn name(self) -> &'static str {
        match self {
            FluidRole::Fluid => "fluid",
            FluidRole::Solid => "solid",
            FluidRole::Opening => "opening",
        }
    }
}

/// A fluid-domain shape and what it does.
#[derive(Clone, Debug, PartialEq)]
pub struct FluidGeometrySpec {
    pub shape: FluidShapeSpec,
    pub role: FluidRole,
}

/// Domain-boundary condition.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundarySpec {
    NoSlip,
    FreeSlip,
    Open,
    Periodic,
    /// Water entering at the velocity of `GridSpec::inflow`.
    Inflow,
}

/// A refinement band.
#[derive(Clone, Debug, PartialEq)]
pub struct RefineSpec {
    pub lower: Vec3,
    pub upper: Vec3,
    pub spacing: Real,
}

/// The fluid grid.
#[derive(Clone, Debug, PartialEq)]
pub struct GridSpec {
    pub lower: Vec3,
    pub upper: Vec3,
    pub cells: Option<[usize; 3]>,
    pub spacing: Option<Real>,
    pub refine: Vec<RefineSpec>,
    pub two_d: bool,
    /// x_lo, x_hi, y_lo, y_hi, z_lo, z_hi
    pub boundaries: [BoundarySpec; 6],
    /// The velocity [m/s] of the water entering through each inflow face
    /// (read where `boundaries` is [`BoundarySpec::Inflow`]; the schema gives
    /// one exactly there).
    pub inflow: [Option<Vec3>; 6],
}

/// LES closure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TurbulenceSpec {
    Laminar,
    Smagorinsky(Real),
    Wale(Real),
}

/// What happens to a particle whose centre leaves the fluid grid's box
/// (`fluid.particles_leaving`); it is never coupled to a clamped edge cell.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LeavingSpec {
    /// Removed at the end of the DEM advance it left in, and counted with the removed ones.
    #[default]
    Remove,
    /// The run stops before the next step ([`crate::AdvanceReport::stopped`] says why).
    Stop,
}

/// The fluid.
#[derive(Clone, Debug, PartialEq)]
pub struct FluidSpec {
    pub density: Real,
    pub kinematic_viscosity: Real,
    pub turbulence: TurbulenceSpec,
    pub geometry: Vec<FluidGeometrySpec>,
    pub grid: GridSpec,
    pub courant_max: Real,
    pub pressure_tolerance: Real,
    pub particles_leaving: LeavingSpec,
}

/// Contact model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactModelSpec {
    Hertz,
    Linear,
}

/// Wet restitution switch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WetRestitutionSpec {
    Auto,
    On,
    Off,
}

/// DEM settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DemSpec {
    pub contact_model: ContactModelSpec,
    pub collision_resolution_steps: u32,
    pub impact_velocity: Real,
    pub wet_restitution: WetRestitutionSpec,
    pub dt: Option<Real>,
    pub walls: Vec<WallSpec>,
    /// Contact properties set for material pairs instead of mixed.
    pub pairs: Vec<PairSpec>,
}

/// `[[dem.pairs]]`: contact properties of one material pair (indices into
/// the materials), each `Some` replacing the mixed value.
#[derive(Clone, Debug, PartialEq)]
pub struct PairSpec {
    pub materials: [usize; 2],
    pub sliding_friction: Option<Real>,
    pub rolling_friction: Option<Real>,
    pub restitution: Option<Real>,
}

/// Drag reaction on the fluid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FluidSideDragSpec {
    Auto,
    Explicit,
    SemiImplicit,
}

/// Coupling settings.
#[derive(Clone, Debug, PartialEq)]
pub struct CouplingSpec {
    pub kernel: ifprs_coupling::kernel::KernelKind,
    pub gamma: Real,
    pub cutoff_sigmas: Real,
    pub sampling: ifprs_coupling::kernel::SamplingKind,
    pub strict: bool,
    pub fluid_side_drag: FluidSideDragSpec,
}

/// Force-model switches.
#[derive(Clone, Debug, PartialEq)]
pub struct ForcesSpec {
    pub buoyancy: bool,
    pub fluid_stress: Option<ifprs_coupling::forces::StressForm>,
    pub drag: bool,
    pub drag_law: ifprs_coupling::forces::DragLaw,
    pub hindered_settling: bool,
    pub added_mass: bool,
    pub added_mass_coefficient: Real,
    /// Lateral and shape models (issue 8; all off by default). The builder
    /// sets their seed from the scene and the wall-drag pipe from the first
    /// pipe wall.
    pub lateral: ifprs_coupling::lateral::LateralModels,
}

/// Time stepping.
#[derive(Clone, Debug, PartialEq)]
pub struct TimeSpec {
    pub end: Real,
    pub dt: Real,
    pub adaptive: bool,
    pub dt_min: Real,
}

/// A whole resolved scene.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneSpec {
    pub name: String,
    pub seed: u64,
    pub gravity: Vec3,
    pub materials: Vec<MaterialSpec>,
    pub particles: Vec<ParticleGroupSpec>,
    pub insertion: Vec<InsertionSpec>,
    pub removal: Vec<Region>,
    pub fluid: Option<FluidSpec>,
    pub dem: DemSpec,
    pub coupling: CouplingSpec,
    pub forces: ForcesSpec,
    pub time: TimeSpec,
    /// SHA-256 of the canonical scene (computed in Python), carried into snapshot metadata.
    pub scene_hash: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rock_manual_factor_is_thesis_eq_5_3() {
        // D_s50 = 0.84 / (pi/6)^(1/3) D_50 ~ 1.04 D_50
        assert!((rock_manual_sieve_to_sphere() - 1.042188824710992).abs() < 1e-12);
    }

    #[test]
    fn a_12_16_mm_gradation_has_its_d50_at_the_mid_sieve_size_times_the_factor() {
        let f = rock_manual_sieve_to_sphere();
        match gradation(0.012, 0.016, GradationSpread::Normal, f) {
            SizeDistribution::Normal {
                mean,
                std_dev,
                min,
                max,
            } => {
                assert!((mean - 0.014 * f).abs() < 1e-15);
                assert!((std_dev - 0.001 * f).abs() < 1e-15);
                assert!((min - 0.012 * f).abs() < 1e-15 && (max - 0.016 * f).abs() < 1e-15);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            gradation(0.012, 0.016, GradationSpread::Uniform, 1.0),
            SizeDistribution::Uniform {
                min: 0.012,
                max: 0.016
            }
        );
    }
}
