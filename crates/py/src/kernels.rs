//! Direct access to the coupling kernels, for property tests and for users
//! who want to inspect weights (`ifprs._core.kernel_weights`, `spread_volume`).

use ifprs_coupling::geometry::CellGeometry;
use ifprs_coupling::kernel::{
    sampling_weights, spreading_weights, KernelKind, KernelParams, Weights,
};
use ifprs_coupling::transfer::{integrate, spread, ParticleView};
use pyo3::prelude::*;

use crate::errors::{error, Kind};

fn geometry(
    faces: (Vec<f64>, Vec<f64>, Vec<f64>),
    fluid_fraction: Vec<f64>,
    periodic: [bool; 3],
    two_d: bool,
) -> PyResult<CellGeometry> {
    CellGeometry::new([faces.0, faces.1, faces.2], fluid_fraction, periodic, two_d)
        .map_err(|e| error(Kind::Scene, e.to_string()))
}

fn params(kernel: &str, gamma: f64) -> PyResult<KernelParams> {
    let kind = KernelKind::from_name(kernel)
        .ok_or_else(|| error(Kind::Scene, format!("kernel = {kernel:?} is not one of gaussian_polynomial, gaussian_exact, trilinear, centroid")))?;
    let p = KernelParams::new(kind, gamma);
    p.validate()
        .map_err(|e| error(Kind::Scene, e.to_string()))?;
    Ok(p)
}

/// Spreading and sampling weights of one particle: `(cells, spread_w, sample_cells, sample_w)`.
#[pyfunction]
#[pyo3(signature = (faces, fluid_fraction, position, diameter, kernel="gaussian_polynomial", gamma=1.0, periodic=[false, false, false], two_d=false))]
#[allow(clippy::too_many_arguments)]
pub fn kernel_weights(
    faces: (Vec<f64>, Vec<f64>, Vec<f64>),
    fluid_fraction: Vec<f64>,
    position: [f64; 3],
    diameter: f64,
    kernel: &str,
    gamma: f64,
    periodic: [bool; 3],
    two_d: bool,
) -> PyResult<(Vec<usize>, Vec<f64>, Vec<usize>, Vec<f64>)> {
    let g = geometry(faces, fluid_fraction, periodic, two_d)?;
    let p = params(kernel, gamma)?;
    let mut w = Weights::new();
    spreading_weights(&g, &p, position, diameter, &mut w)
        .map_err(|e| error(Kind::Scene, e.to_string()))?;
    let (c1, w1) = (w.cells.clone(), w.w.clone());
    sampling_weights(&g, &p, position, diameter, &mut w)
        .map_err(|e| error(Kind::Scene, e.to_string()))?;
    Ok((c1, w1, w.cells.clone(), w.w.clone()))
}

/// Spreads particle volumes: returns (alpha_p per cell, particle volume on the grid [m^3]).
#[pyfunction]
#[pyo3(signature = (faces, fluid_fraction, x, y, z, diameter, kernel="gaussian_polynomial", gamma=1.0, periodic=[false, false, false], two_d=false))]
#[allow(clippy::too_many_arguments)]
pub fn spread_volume(
    py: Python<'_>,
    faces: (Vec<f64>, Vec<f64>, Vec<f64>),
    fluid_fraction: Vec<f64>,
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    diameter: Vec<f64>,
    kernel: &str,
    gamma: f64,
    periodic: [bool; 3],
    two_d: bool,
) -> PyResult<(Vec<f64>, f64)> {
    let g = geometry(faces, fluid_fraction, periodic, two_d)?;
    let p = params(kernel, gamma)?;
    let n = x.len();
    if y.len() != n || z.len() != n || diameter.len() != n {
        return Err(error(
            Kind::Scene,
            "x, y, z and diameter must have the same length",
        ));
    }
    let vol: Vec<f64> = diameter
        .iter()
        .map(|&d| ifprs_core::math::sphere_volume(d))
        .collect();
    py.detach(|| {
        let view = ParticleView {
            x: &x,
            y: &y,
            z: &z,
            diameter: &diameter,
        };
        let mut out = vec![0.0; g.cells()];
        spread(&g, &p, &view, &[&vol], &mut [&mut out]).map_err(|e| e.to_string())?;
        let total = integrate(&g, &out);
        Ok::<_, String>((out, total))
    })
    .map_err(|e| error(Kind::Scene, e))
}
