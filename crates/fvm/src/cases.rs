//! Ready-made geometries for verification and benchmarks.
//!
//! Owns [`IfpScene`] / [`ifp_scene`]: the thesis's inclined-fall-pipe domain
//! (section 5.3.2 and appendix C: a 120 mm pipe, 2.88 m long, 7.5 mm cells
//! inside the pipe, its lower end in a tank) on a uniform rectilinear grid.
//! It must not know about particles or the engine's scene format; the engine
//! builds production scenes itself.

use crate::error::FvmError;
use crate::geometry::{CutCellOptions, Geometry};
use crate::grid::Grid;
use crate::params::{Boundaries, BoundaryCondition, Side};
use crate::sdf::{BoxShape, Cylinder, Difference, PipeInterior, Union};
use ifprs_core::{Real, Vec3};

/// The inclined-fall-pipe domain of the thesis.
///
/// The pipe mouth sits at the origin, the centre of a cubic tank of edge
/// `tank_size`; the pipe rises from it at `angle_deg` above the horizontal
/// in the x-z plane (gravity along -z). The pipe wall (thickness
/// `wall_thickness`) is solid where it crosses the tank; the pipe's upper
/// end is closed. The tank's side faces at x_min, y_min and y_max are open
/// (hydrostatic pressure: the tank is a cut-out of a larger basin), its
/// bottom is a wall. The grid is uniform with cell edge `cell` and covers
/// the bounding box of tank and pipe, so most cells are solid (80 % at 90
/// deg, 95 % at 60 deg); the loops and the multigrid visit only the per-row
/// ranges of fluid cells, so the cost follows the fluid.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct IfpScene {
    /// Pipe inclination above the horizontal [deg].
    pub angle_deg: Real,
    /// Cell edge [m] (thesis: 7.5 mm inside the pipe).
    pub cell: Real,
    /// Pipe length [m] (thesis: 2.88 m).
    pub pipe_length: Real,
    /// Inner pipe diameter [m] (thesis: 0.12 m).
    pub pipe_diameter: Real,
    /// Pipe wall thickness [m] (thesis, appendix C: 15 mm).
    pub wall_thickness: Real,
    /// Edge of the cubic tank around the mouth [m].
    pub tank_size: Real,
}

impl Default for IfpScene {
    fn default() -> Self {
        IfpScene {
            angle_deg: 60.0,
            cell: 0.0075,
            pipe_length: 2.88,
            pipe_diameter: 0.12,
            wall_thickness: 0.015,
            tank_size: 0.36,
        }
    }
}

impl IfpScene {
    /// The scene with another inclination.
    pub fn with_angle(mut self, angle_deg: Real) -> IfpScene {
        self.angle_deg = angle_deg;
        self
    }
    /// The scene with another cell edge [m].
    pub fn with_cell(mut self, cell: Real) -> IfpScene {
        self.cell = cell;
        self
    }
    /// The scene with another pipe length [m].
    pub fn with_length(mut self, length: Real) -> IfpScene {
        self.pipe_length = length;
        self
    }
}

/// Grid, cut-cell geometry and boundary conditions of `scene`.
pub fn ifp_scene(scene: &IfpScene) -> Result<(Grid, Geometry, Boundaries), FvmError> {
    crate::error::check_param("angle_deg", scene.angle_deg, 0.0, 90.0)?;
    let th = scene.angle_deg.to_radians();
    let e = Vec3::new(th.cos(), 0.0, th.sin());
    let r = 0.5 * scene.pipe_diameter;
    let ro = r + scene.wall_thickness;
    let top = e * scene.pipe_length;
    let half = 0.5 * scene.tank_size;
    // bounding box of tank and pipe (outer radius around the axis)
    let ext_x = top.x + ro * th.sin();
    let ext_z = top.z + ro * th.cos();
    let lo = Vec3::new(-half, -half, -half);
    let hi = Vec3::new(half.max(ext_x), half, half.max(ext_z));
    let grid = Grid::with_cell_size(lo, hi, scene.cell)?;
    let inner = PipeInterior::new(Vec3::zeros(), top, r);
    let wall = Cylinder::new(Vec3::zeros(), top, ro);
    let tank = BoxShape::new(lo - Vec3::new(1.0, 1.0, 1.0), Vec3::new(half, half + 1.0, half));
    let fluid = Union(inner, Difference(tank, wall));
    let geo = Geometry::from_sdf(&grid, &fluid, CutCellOptions::default())?;
    let bnd = Boundaries::default()
        .with(Side::XMin, BoundaryCondition::OPEN)
        .with(Side::YMin, BoundaryCondition::OPEN)
        .with(Side::YMax, BoundaryCondition::OPEN);
    Ok((grid, geo, bnd))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coarse_ifp_scene_has_pipe_and_tank_volume() {
        let s = IfpScene::default().with_cell(0.02).with_length(1.0);
        let (grid, geo, _) = ifp_scene(&s).unwrap();
        let vol = geo.fluid_volume();
        let pipe = std::f64::consts::PI * 0.06 * 0.06 * 1.0;
        let tank = 0.36_f64.powi(3);
        // tank minus the wall cylinder inside it, plus the pipe beyond the tank: roughly
        assert!(vol > 0.8 * tank && vol < tank + pipe, "fluid volume {vol}");
        assert!(geo.fluid_cells() < grid.cells());
    }
}
