//! Cut-cell geometry: signed distances turned into cell fluid fractions,
//! face apertures and a fluid/solid mask.
//!
//! Owns [`Geometry`] and [`CutCellOptions`]. For every cell the *fluid volume
//! fraction* `theta` (0 solid .. 1 fluid) and for every face the *aperture*
//! `A` (open area fraction) are integrated from the [`Sdf`] by sub-sampling:
//! each of `s^3` (cells) or `s^2` (faces) sub-boxes contributes the fraction of
//! itself on the fluid side of the local tangent plane,
//! `clamp(1/2 - d / w, 0, 1)`, where `d` is the signed distance at the
//! sub-box centre and `w = sum_a |n_a| h_a` the sub-box extent along the wall
//! normal `n = grad d` (central differences). This is exact for planar walls
//! aligned with the sub-boxes and second order in the sub-box size otherwise.
//! Cells and faces farther than their half-diagonal from the wall are
//! classified from the centre value alone (the SDF is 1-Lipschitz).
//!
//! A face carries a velocity unknown (its *effective* aperture is `A`) only if
//! its centre, where the MAC velocity lives, is in fluid; slivers whose centre
//! lies in the solid are closed. A cell is fluid (active) iff at least one of
//! its faces is open. The SDF values at the velocity nodes are kept: the
//! embedded-boundary viscous stencil uses them to place the wall between a
//! fluid node and a solid neighbour (linear interpolation of the distance).
//!
//! It must not know about boundary conditions, the equations or the solver.

use crate::error::{ensure, FvmError};
use crate::grid::Grid;
use crate::sdf::Sdf;
use ifprs_core::{Column, Real, Vec3};
use rayon::prelude::*;

/// Options of the cut-cell integration.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct CutCellOptions {
    /// Sub-samples per axis in a cut cell or face (`s`; cost `s^3` SDF calls per cut cell).
    pub subsamples: usize,
    /// Apertures below this are closed (the face carries no velocity).
    pub min_aperture: Real,
}

impl Default for CutCellOptions {
    fn default() -> Self {
        CutCellOptions { subsamples: 8, min_aperture: 1e-6 }
    }
}

/// Flat index of face `(i, j, k)` normal to `axis` in a face array of dims `n + e_axis`.
#[inline]
pub fn face_index(n: [usize; 3], axis: usize, i: usize, j: usize, k: usize) -> usize {
    let mut m = n;
    m[axis] += 1;
    i + m[0] * (j + m[1] * k)
}

/// Cut-cell data of a grid: cell fluid fractions, face apertures, the
/// fluid/solid mask and the wall distance at velocity nodes.
#[derive(Clone, Debug)]
pub struct Geometry {
    grid: Grid,
    theta: Column<Real>,
    solid: Vec<bool>,
    aperture: [Vec<Real>; 3],
    node_distance: [Vec<Real>; 3],
    cut_cells: usize,
}

fn sdf_normal(sdf: &dyn Sdf, p: Vec3, eps: Real, is2d: bool) -> Vec3 {
    let mut g = Vec3::zeros();
    for a in 0..3 {
        if a == 1 && is2d {
            continue;
        }
        let mut e = Vec3::zeros();
        e[a] = eps;
        g[a] = sdf.distance(p + e) - sdf.distance(p - e);
    }
    let n = g.norm();
    if n > 0.0 && n.is_finite() {
        g / n
    } else {
        Vec3::new(1.0, 1.0, 1.0) / (3.0 as Real).sqrt()
    }
}

/// Fluid fraction of the box `center +- half` (axes with `half == 0` are not
/// sampled) from `s` sub-samples per sampled axis.
fn box_fraction(sdf: &dyn Sdf, center: Vec3, half: Vec3, s: usize, is2d: bool) -> Result<Real, ()> {
    let d0 = sdf.distance(center);
    if d0.is_nan() {
        return Err(());
    }
    let r = half.norm();
    if d0 <= -r {
        return Ok(1.0);
    }
    if d0 >= r {
        return Ok(0.0);
    }
    let eps = 1e-4 * half.max().max(1e-300);
    let n = sdf_normal(sdf, center, eps, is2d);
    let cnt = [if half.x > 0.0 { s } else { 1 }, if half.y > 0.0 { s } else { 1 }, if half.z > 0.0 { s } else { 1 }];
    let sub = Vec3::new(2.0 * half.x / cnt[0] as Real, 2.0 * half.y / cnt[1] as Real, 2.0 * half.z / cnt[2] as Real);
    let w = n.x.abs() * sub.x + n.y.abs() * sub.y + n.z.abs() * sub.z;
    let mut acc = 0.0;
    for c in 0..cnt[2] {
        for b in 0..cnt[1] {
            for a in 0..cnt[0] {
                let p = Vec3::new(
                    center.x - half.x + (a as Real + 0.5) * sub.x,
                    center.y - half.y + (b as Real + 0.5) * sub.y,
                    center.z - half.z + (c as Real + 0.5) * sub.z,
                );
                let d = sdf.distance(p);
                if d.is_nan() {
                    return Err(());
                }
                acc += if w > 0.0 {
                    (0.5 - d / w).clamp(0.0, 1.0)
                } else if d < 0.0 {
                    1.0
                } else {
                    0.0
                };
            }
        }
    }
    Ok(acc / (cnt[0] * cnt[1] * cnt[2]) as Real)
}

impl Geometry {
    /// Everything fluid (no embedded solid).
    pub fn all_fluid(grid: &Grid) -> Geometry {
        Geometry::from_sdf(grid, &crate::sdf::AllFluid, CutCellOptions::default()).expect("all-fluid geometry is valid")
    }

    /// Cut-cell data of `grid` for the fluid region `sdf` (negative in fluid).
    ///
    /// Errors: [`FvmError::NoFluidCells`] when nothing is fluid,
    /// [`FvmError::NonFinite`] when the SDF returns NaN (cell named),
    /// [`FvmError::InvalidParameter`] for zero sub-samples.
    pub fn from_sdf(grid: &Grid, sdf: &dyn Sdf, opts: CutCellOptions) -> Result<Geometry, FvmError> {
        crate::error::check_param("subsamples", opts.subsamples as Real, 1.0, 64.0)?;
        crate::error::check_param("min_aperture", opts.min_aperture, 0.0, 0.5)?;
        let n = grid.n();
        let is2d = grid.is_2d();
        let s = opts.subsamples;
        let yc0 = grid.centers(1)[0];
        let nan_at = |c: [usize; 3]| FvmError::NonFinite { field: "sdf", cell: c };

        // Cell fractions.
        let mut theta = vec![0.0; grid.cells()];
        let slab = n[0] * n[1];
        let bad: Option<[usize; 3]> = theta
            .par_chunks_mut(slab)
            .enumerate()
            .map(|(k, out)| {
                for j in 0..n[1] {
                    for i in 0..n[0] {
                        let mut c = grid.cell_center(i, j, k);
                        let mut half = Vec3::new(grid.widths(0)[i], grid.widths(1)[j], grid.widths(2)[k]) * 0.5;
                        if is2d {
                            c.y = yc0;
                            half.y = 0.0;
                        }
                        match box_fraction(sdf, c, half, s, is2d) {
                            Ok(f) => out[i + n[0] * j] = f,
                            Err(()) => return Some([i, j, k]),
                        }
                    }
                }
                None
            })
            .reduce(|| None, |a, b| a.or(b));
        if let Some(c) = bad {
            return Err(nan_at(c));
        }

        // Face apertures and node distances.
        let mut aperture: [Vec<Real>; 3] = Default::default();
        let mut node_distance: [Vec<Real>; 3] = Default::default();
        for a in 0..3 {
            let mut m = n;
            m[a] += 1;
            let len = m[0] * m[1] * m[2];
            let mut ap = vec![0.0; len];
            let mut nd = vec![0.0; len];
            if a == 1 && is2d {
                // no flow across y in 2D mode; distances still useful
                for k in 0..m[2] {
                    for j in 0..m[1] {
                        for i in 0..m[0] {
                            let p = Vec3::new(grid.centers(0)[i.min(n[0] - 1)], yc0, grid.centers(2)[k.min(n[2] - 1)]);
                            nd[i + m[0] * (j + m[1] * k)] = sdf.distance(p);
                        }
                    }
                }
                aperture[a] = ap;
                node_distance[a] = nd;
                continue;
            }
            let slab = m[0] * m[1];
            let bad: Option<[usize; 3]> = ap
                .par_chunks_mut(slab)
                .zip(nd.par_chunks_mut(slab))
                .enumerate()
                .map(|(k, (ao, no))| {
                    for j in 0..m[1] {
                        for i in 0..m[0] {
                            let ijk = [i, j, k];
                            let mut c = Vec3::zeros();
                            let mut half = Vec3::zeros();
                            for b in 0..3 {
                                if b == a {
                                    c[b] = grid.faces(b)[ijk[b]];
                                } else {
                                    c[b] = grid.centers(b)[ijk[b]];
                                    half[b] = 0.5 * grid.widths(b)[ijk[b]];
                                }
                            }
                            if is2d {
                                c.y = yc0;
                                half.y = 0.0;
                            }
                            let d = sdf.distance(c);
                            if d.is_nan() {
                                return Some(ijk);
                            }
                            no[i + m[0] * j] = d;
                            match box_fraction(sdf, c, half, s, is2d) {
                                Ok(f) => {
                                    ao[i + m[0] * j] = if d < 0.0 && f > opts.min_aperture { f } else { 0.0 };
                                }
                                Err(()) => return Some(ijk),
                            }
                        }
                    }
                    None
                })
                .reduce(|| None, |x, y| x.or(y));
            if let Some(c) = bad {
                return Err(nan_at(c));
            }
            aperture[a] = ap;
            node_distance[a] = nd;
        }

        // Active cells: at least one open face.
        let mut solid = vec![true; grid.cells()];
        let mut fluid = 0usize;
        let mut cut = 0usize;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let c = grid.index(i, j, k);
                    let mut open = false;
                    let mut full = true;
                    for a in 0..3 {
                        if a == 1 && is2d {
                            continue;
                        }
                        let mut lo = [i, j, k];
                        let f0 = face_index(n, a, lo[0], lo[1], lo[2]);
                        lo[a] += 1;
                        let f1 = face_index(n, a, lo[0], lo[1], lo[2]);
                        let (a0, a1) = (aperture[a][f0], aperture[a][f1]);
                        open |= a0 > 0.0 || a1 > 0.0;
                        full &= a0 >= 1.0 && a1 >= 1.0;
                    }
                    if open {
                        solid[c] = false;
                        fluid += 1;
                        theta[c] = theta[c].clamp(1e-3, 1.0);
                        if !(full && theta[c] >= 1.0) {
                            cut += 1;
                        }
                    } else {
                        theta[c] = 0.0;
                    }
                }
            }
        }
        ensure!(fluid > 0, FvmError::NoFluidCells { cells: grid.cells() });
        Ok(Geometry {
            grid: grid.clone(),
            theta: Column::from_vec(theta),
            solid,
            aperture,
            node_distance,
            cut_cells: cut,
        })
    }

    /// The grid this geometry was built on.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }
    /// Cell fluid volume fraction `theta` (0 solid .. 1 fluid), flat cell index.
    pub fn cell_fluid_fraction(&self) -> &[Real] {
        self.theta.as_slice()
    }
    /// The same as a shareable column (zero copy).
    pub fn cell_fluid_fraction_column(&self) -> &Column<Real> {
        &self.theta
    }
    /// Solid mask: `true` where the cell carries no fluid unknown.
    pub fn solid_mask(&self) -> &[bool] {
        &self.solid
    }
    /// True when cell `c` (flat index) is fluid.
    #[inline]
    pub fn is_fluid(&self, c: usize) -> bool {
        !self.solid[c]
    }
    /// Effective aperture (open area fraction, 0..1) of the faces normal to
    /// `axis`, flat face index [`face_index`]. Zero where the face carries no
    /// velocity unknown.
    pub fn face_aperture(&self, axis: usize) -> &[Real] {
        &self.aperture[axis]
    }
    /// Signed distance at the velocity nodes (face centres) normal to `axis` [m].
    pub fn node_distance(&self, axis: usize) -> &[Real] {
        &self.node_distance[axis]
    }
    /// Number of fluid cells.
    pub fn fluid_cells(&self) -> usize {
        self.solid.iter().filter(|s| !**s).count()
    }
    /// Number of fluid cells touched by the wall (partial fraction or aperture).
    pub fn cut_cells(&self) -> usize {
        self.cut_cells
    }
    /// Total fluid volume `sum theta V` [m^3].
    pub fn fluid_volume(&self) -> Real {
        let g = &self.grid;
        let mut v = 0.0;
        for c in 0..g.cells() {
            let [i, j, k] = g.ijk(c);
            v += self.theta[c] * g.cell_volume(i, j, k);
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdf::{BoxShape, HalfSpace, PipeInterior};

    #[test]
    fn pipe_cross_section_area_is_accurate() {
        // Pipe along z, 16 cells across the diameter.
        let r = 0.5;
        let h = 2.0 * r / 16.0;
        let grid =
            Grid::uniform([20, 20, 2], Vec3::new(-10.0 * h, -10.0 * h, 0.0), Vec3::new(10.0 * h, 10.0 * h, 2.0 * h))
                .unwrap();
        let pipe = PipeInterior::new(Vec3::new(0.0, 0.0, -1.0), Vec3::new(0.0, 0.0, 1.0), r).closed_ends(false, false);
        let g = Geometry::from_sdf(&grid, &pipe, CutCellOptions::default()).unwrap();
        let area_cells: Real = (0..20 * 20).map(|c| g.cell_fluid_fraction()[c] * h * h).sum();
        let exact = std::f64::consts::PI * r * r;
        assert!((area_cells / exact - 1.0).abs() < 2e-3, "cell area {area_cells} vs {exact}");
        let ap = g.face_aperture(2);
        let area_faces: Real = (0..20 * 20).map(|c| ap[c] * h * h).sum();
        // closed slivers lose a little area
        assert!((area_faces / exact - 1.0).abs() < 1e-2, "face area {area_faces} vs {exact}");
        assert!(g.cut_cells() > 0);
    }

    #[test]
    fn planar_wall_is_exact_and_no_fluid_is_an_error() {
        let grid = Grid::uniform([4, 4, 4], Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)).unwrap();
        let hs = HalfSpace::new(Vec3::new(0.0, 0.0, 0.6), Vec3::new(0.0, 0.0, 1.0));
        let g = Geometry::from_sdf(&grid, &hs, CutCellOptions::default()).unwrap();
        // cells k = 2 span z in [0.5, 0.75]: fraction 0.4
        assert!((g.cell_fluid_fraction()[grid.index(1, 1, 2)] - 0.4).abs() < 1e-12);
        assert!(g.is_fluid(grid.index(1, 1, 2)));
        assert!(!g.is_fluid(grid.index(1, 1, 3)));
        assert!((g.fluid_volume() - 0.6).abs() < 1e-12);
        let none = BoxShape::new(Vec3::new(5.0, 5.0, 5.0), Vec3::new(6.0, 6.0, 6.0));
        let e = Geometry::from_sdf(&grid, &none, CutCellOptions::default()).unwrap_err();
        assert_eq!(e, FvmError::NoFluidCells { cells: 64 });
        let nan = crate::sdf::FnSdf(|_p: Vec3| Real::NAN);
        assert!(matches!(Geometry::from_sdf(&grid, &nan, CutCellOptions::default()), Err(FvmError::NonFinite { .. })));
    }
}
