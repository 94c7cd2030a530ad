//! The rectilinear grid.
//!
//! Owns [`Grid`]: per-axis face coordinates (uniform spacing is the common
//! case, any strictly increasing coordinates are allowed), cell centres,
//! widths, volumes and the flat cell index `i + nx * (j + ny * k)` used by
//! every cell [`Column`](ifprs_core::Column) of the crate. A grid with one
//! cell in `y` is the 2D mode (Oceananigans style): the flow lives in the
//! x-z plane, nothing varies along `y` and `v = 0`.
//!
//! Also owns the crate-internal padded [`Layout`] of face and cell arrays
//! (ghost layers around the interior so stencils need no branches). It must
//! not know about geometry, boundary conditions or the equations.

use crate::error::{ensure, FvmError};
use ifprs_core::{Real, Vec3};

/// A rectilinear (tensor-product) grid of `nx * ny * nz` cells.
///
/// Cell `(i, j, k)` spans `[x_i, x_{i+1}] x [y_j, y_{j+1}] x [z_k, z_{k+1}]`
/// where `x_i` are the face coordinates along x [m]. Flat cell index:
/// [`Grid::index`] = `i + nx * (j + ny * k)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    n: [usize; 3],
    faces: [Vec<Real>; 3],
    centers: [Vec<Real>; 3],
    widths: [Vec<Real>; 3],
}

impl Grid {
    /// Grid from the face coordinates of each axis [m] (`n + 1` strictly
    /// increasing finite values per axis).
    pub fn new(xf: Vec<Real>, yf: Vec<Real>, zf: Vec<Real>) -> Result<Grid, FvmError> {
        let faces = [xf, yf, zf];
        let mut n = [0usize; 3];
        let mut centers: [Vec<Real>; 3] = Default::default();
        let mut widths: [Vec<Real>; 3] = Default::default();
        for a in 0..3 {
            let f = &faces[a];
            ensure!(f.len() >= 2, FvmError::EmptyAxis { axis: a, cells: f.len().saturating_sub(1) });
            n[a] = f.len() - 1;
            for i in 0..n[a] {
                let w = f[i + 1] - f[i];
                ensure!(
                    w.is_finite() && w > 0.0 && f[i].is_finite(),
                    FvmError::NonPositiveSpacing { axis: a, index: i, width: w }
                );
            }
            widths[a] = (0..n[a]).map(|i| f[i + 1] - f[i]).collect();
            centers[a] = (0..n[a]).map(|i| 0.5 * (f[i] + f[i + 1])).collect();
        }
        Ok(Grid { n, faces, centers, widths })
    }

    /// Uniform grid of `n` cells spanning the box `[lo, hi]` [m].
    pub fn uniform(n: [usize; 3], lo: Vec3, hi: Vec3) -> Result<Grid, FvmError> {
        let mut f: [Vec<Real>; 3] = Default::default();
        for a in 0..3 {
            ensure!(n[a] >= 1, FvmError::EmptyAxis { axis: a, cells: n[a] });
            let h = (hi[a] - lo[a]) / n[a] as Real;
            ensure!(h.is_finite() && h > 0.0, FvmError::NonPositiveSpacing { axis: a, index: 0, width: h });
            f[a] = (0..=n[a]).map(|i| if i == n[a] { hi[a] } else { lo[a] + h * i as Real }).collect();
        }
        let [x, y, z] = f;
        Grid::new(x, y, z)
    }

    /// Uniform grid of cubic-ish cells of edge `h` [m] covering `[lo, hi]`
    /// (the upper corner is moved out so that a whole number of cells fits).
    pub fn with_cell_size(lo: Vec3, hi: Vec3, h: Real) -> Result<Grid, FvmError> {
        ensure!(h.is_finite() && h > 0.0, FvmError::NonPositiveSpacing { axis: 0, index: 0, width: h });
        let mut n = [0usize; 3];
        let mut top = hi;
        for a in 0..3 {
            let len = hi[a] - lo[a];
            ensure!(len.is_finite() && len > 0.0, FvmError::NonPositiveSpacing { axis: a, index: 0, width: len });
            n[a] = ((len / h) - 1e-9).ceil().max(1.0) as usize;
            top[a] = lo[a] + h * n[a] as Real;
        }
        Grid::uniform(n, lo, top)
    }

    /// 2D-mode grid: `nx * nz` uniform cells in the x-z rectangle
    /// `[x0, x1] x [z0, z1]`, one cell of `thickness` [m] in y centred on y = 0.
    pub fn uniform_2d(
        nx: usize,
        nz: usize,
        x: (Real, Real),
        z: (Real, Real),
        thickness: Real,
    ) -> Result<Grid, FvmError> {
        Grid::uniform([nx, 1, nz], Vec3::new(x.0, -0.5 * thickness, z.0), Vec3::new(x.1, 0.5 * thickness, z.1))
    }

    /// Cells per axis `[nx, ny, nz]`.
    #[inline]
    pub fn n(&self) -> [usize; 3] {
        self.n
    }
    /// Cells along x.
    #[inline]
    pub fn nx(&self) -> usize {
        self.n[0]
    }
    /// Cells along y.
    #[inline]
    pub fn ny(&self) -> usize {
        self.n[1]
    }
    /// Cells along z.
    #[inline]
    pub fn nz(&self) -> usize {
        self.n[2]
    }
    /// Total number of cells.
    #[inline]
    pub fn cells(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }
    /// True in 2D mode (one cell along y).
    #[inline]
    pub fn is_2d(&self) -> bool {
        self.n[1] == 1
    }
    /// Flat cell index `i + nx * (j + ny * k)`.
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.n[0] * (j + self.n[1] * k)
    }
    /// Inverse of [`Grid::index`].
    #[inline]
    pub fn ijk(&self, c: usize) -> [usize; 3] {
        let i = c % self.n[0];
        let r = c / self.n[0];
        [i, r % self.n[1], r / self.n[1]]
    }
    /// Face coordinates along `axis` (`n + 1` values) [m].
    #[inline]
    pub fn faces(&self, axis: usize) -> &[Real] {
        &self.faces[axis]
    }
    /// Cell-centre coordinates along `axis` [m].
    #[inline]
    pub fn centers(&self, axis: usize) -> &[Real] {
        &self.centers[axis]
    }
    /// Cell widths along `axis` [m].
    #[inline]
    pub fn widths(&self, axis: usize) -> &[Real] {
        &self.widths[axis]
    }
    /// Centre of cell `(i, j, k)` [m].
    #[inline]
    pub fn cell_center(&self, i: usize, j: usize, k: usize) -> Vec3 {
        Vec3::new(self.centers[0][i], self.centers[1][j], self.centers[2][k])
    }
    /// Volume of cell `(i, j, k)` [m^3].
    #[inline]
    pub fn cell_volume(&self, i: usize, j: usize, k: usize) -> Real {
        self.widths[0][i] * self.widths[1][j] * self.widths[2][k]
    }
    /// Lower corner of the domain [m].
    pub fn lo(&self) -> Vec3 {
        Vec3::new(self.faces[0][0], self.faces[1][0], self.faces[2][0])
    }
    /// Upper corner of the domain [m].
    pub fn hi(&self) -> Vec3 {
        Vec3::new(self.faces[0][self.n[0]], self.faces[1][self.n[1]], self.faces[2][self.n[2]])
    }
    /// Cell containing `p`, or `None` outside the domain.
    pub fn locate(&self, p: Vec3) -> Option<[usize; 3]> {
        let mut ijk = [0usize; 3];
        for a in 0..3 {
            let f = &self.faces[a];
            if !(p[a] >= f[0] && p[a] <= f[self.n[a]]) {
                return None;
            }
            // partition_point: first face > p  => cell = that - 1
            let pp = f.partition_point(|&x| x <= p[a]);
            ijk[a] = pp.saturating_sub(1).min(self.n[a] - 1);
        }
        Some(ijk)
    }
    /// Smallest cell width over all axes (y ignored in 2D mode) [m].
    pub fn min_spacing(&self) -> Real {
        let mut h = Real::INFINITY;
        for a in 0..3 {
            if a == 1 && self.is_2d() {
                continue;
            }
            for &w in &self.widths[a] {
                h = h.min(w);
            }
        }
        h
    }
}

/// Padded layout of a crate-internal array: interior `m = [m0, m1, m2]`
/// points, `g[a]` ghost layers on both sides of axis `a`; x fastest.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    /// Interior points per axis.
    pub m: [usize; 3],
    /// Ghost layers per axis.
    pub g: [usize; 3],
    /// Padded points per axis `m + 2 g`.
    pub p: [usize; 3],
    /// Strides per axis (1, p0, p0 p1).
    pub s: [usize; 3],
}

impl Layout {
    /// `g` ghost layers on every axis.
    pub fn new(m: [usize; 3], g: usize) -> Layout {
        Layout::with_ghosts(m, [g; 3])
    }
    /// Per-axis ghost layers.
    pub fn with_ghosts(m: [usize; 3], g: [usize; 3]) -> Layout {
        let p = [m[0] + 2 * g[0], m[1] + 2 * g[1], m[2] + 2 * g[2]];
        Layout { m, g, p, s: [1, p[0], p[0] * p[1]] }
    }
    /// Total padded length.
    #[inline]
    pub fn len(&self) -> usize {
        self.p[0] * self.p[1] * self.p[2]
    }
    /// Padded index of interior coordinates (may be negative / beyond `m` by up to `g`).
    #[inline(always)]
    pub fn idx(&self, i: isize, j: isize, k: isize) -> usize {
        let g = [self.g[0] as isize, self.g[1] as isize, self.g[2] as isize];
        ((i + g[0]) + self.p[0] as isize * ((j + g[1]) + self.p[1] as isize * (k + g[2]))) as usize
    }
    /// Padded index of non-negative interior coordinates.
    #[inline(always)]
    pub fn at(&self, i: usize, j: usize, k: usize) -> usize {
        (i + self.g[0]) + self.p[0] * ((j + self.g[1]) + self.p[1] * (k + self.g[2]))
    }
    /// Offset to the neighbour along `a`: the stride, or 0 on an axis without
    /// ghosts (a flat axis: one periodic point, its own neighbour).
    #[inline(always)]
    pub fn nb(&self, a: usize) -> usize {
        if self.g[a] == 0 {
            0
        } else {
            self.s[a]
        }
    }
    /// Interior coordinates of a padded index.
    #[inline]
    pub fn unpack(&self, c: usize) -> [usize; 3] {
        let i = c % self.p[0];
        let r = c / self.p[0];
        [i - self.g[0], r % self.p[1] - self.g[1], r / self.p[1] - self.g[2]]
    }
}

/// Per-axis spacing tables with `G` ghost entries on each side, used by the
/// stencils (ghost values mirror or wrap the interior).
#[derive(Clone, Debug)]
pub(crate) struct Spacing {
    /// Cell widths, index `i + G` for i in -G..n+G.
    pub w: [Vec<Real>; 3],
    /// Centre-to-centre distance across face i (face i between cells i-1 and i),
    /// index `i + G` for i in -G..=n+G. Boundary faces: the periodic distance
    /// when periodic; otherwise half the adjacent width (centre to face,
    /// `half_at_boundary`, used by the pressure) or the full width (distance to
    /// the mirrored ghost node, used by the velocity stencils).
    pub dc: [Vec<Real>; 3],
    /// Reciprocals of `w` and `dc`.
    pub iw: [Vec<Real>; 3],
    pub idc: [Vec<Real>; 3],
    pub g: usize,
}

impl Spacing {
    pub fn new(grid: &Grid, periodic: [bool; 3], g: usize, half_at_boundary: bool) -> Spacing {
        let mut w: [Vec<Real>; 3] = Default::default();
        let mut dc: [Vec<Real>; 3] = Default::default();
        for a in 0..3 {
            let n = grid.n[a] as isize;
            let wid = &grid.widths[a];
            let gi = g as isize;
            let cw = |i: isize| -> Real {
                if (0..n).contains(&i) {
                    wid[i as usize]
                } else if periodic[a] {
                    wid[i.rem_euclid(n) as usize]
                } else if i < 0 {
                    wid[((-i - 1).min(n - 1)) as usize]
                } else {
                    wid[((2 * n - 1 - i).max(0)) as usize]
                }
            };
            w[a] = (-gi..n + gi).map(cw).collect();
            dc[a] = (-gi..=n + gi)
                .map(|i| {
                    if (i == 0 || i == n) && !periodic[a] && half_at_boundary {
                        // centre-to-face distance of the boundary face
                        if i == 0 {
                            0.5 * cw(0)
                        } else {
                            0.5 * cw(n - 1)
                        }
                    } else {
                        0.5 * (cw(i - 1) + cw(i))
                    }
                })
                .collect();
        }
        let iw = [0, 1, 2].map(|a| w[a].iter().map(|x| 1.0 / x).collect());
        let idc = [0, 1, 2].map(|a| dc[a].iter().map(|x| 1.0 / x).collect());
        Spacing { w, dc, iw, idc, g }
    }
    /// Width of cell i along axis a (i may be a ghost index).
    #[inline(always)]
    pub fn w(&self, a: usize, i: isize) -> Real {
        self.w[a][(i + self.g as isize) as usize]
    }
    /// Centre distance across face i along axis a.
    #[inline(always)]
    pub fn dc(&self, a: usize, i: isize) -> Real {
        self.dc[a][(i + self.g as isize) as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_round_trip_and_geometry() {
        let g = Grid::uniform([4, 3, 2], Vec3::zeros(), Vec3::new(4.0, 3.0, 2.0)).unwrap();
        assert_eq!(g.cells(), 24);
        for c in 0..g.cells() {
            let [i, j, k] = g.ijk(c);
            assert_eq!(g.index(i, j, k), c);
        }
        assert_eq!(g.cell_center(1, 2, 1), Vec3::new(1.5, 2.5, 1.5));
        assert!((g.cell_volume(0, 0, 0) - 1.0).abs() < 1e-15);
        assert_eq!(g.locate(Vec3::new(3.9, 0.1, 1.5)), Some([3, 0, 1]));
        assert_eq!(g.locate(Vec3::new(4.1, 0.1, 1.5)), None);
    }

    #[test]
    fn bad_spacing_is_reported_with_axis_and_cell() {
        let e = Grid::new(vec![0.0, 1.0, 1.0, 2.0], vec![0.0, 1.0], vec![0.0, 1.0]).unwrap_err();
        assert_eq!(e, FvmError::NonPositiveSpacing { axis: 0, index: 1, width: 0.0 });
        let e = Grid::new(vec![0.0, 1.0], vec![0.0, -1.0], vec![0.0, 1.0]).unwrap_err();
        assert!(matches!(e, FvmError::NonPositiveSpacing { axis: 1, index: 0, .. }));
        let e = Grid::new(vec![0.0, 1.0], vec![0.0, 1.0], vec![0.0, Real::NAN]).unwrap_err();
        assert!(matches!(e, FvmError::NonPositiveSpacing { axis: 2, .. }));
        let e = Grid::uniform([0, 1, 1], Vec3::zeros(), Vec3::new(1.0, 1.0, 1.0)).unwrap_err();
        assert!(matches!(e, FvmError::EmptyAxis { axis: 0, .. }));
        assert!(Grid::uniform([2, 2, 2], Vec3::zeros(), Vec3::new(1.0, -1.0, 1.0)).is_err());
    }

    #[test]
    fn layout_and_spacing_ghosts() {
        let l = Layout::new([3, 1, 2], 2);
        assert_eq!(l.p, [7, 5, 6]);
        assert_eq!(l.idx(-2, -2, -2), 0);
        assert_eq!(l.at(0, 0, 0), 2 + 7 * (2 + 5 * 2));
        let g = Grid::new(vec![0.0, 1.0, 3.0, 6.0], vec![0.0, 1.0], vec![0.0, 1.0]).unwrap();
        let s = Spacing::new(&g, [false, true, true], 2, true);
        assert_eq!(Spacing::new(&g, [false, true, true], 2, false).dc(0, 0), 1.0);
        assert_eq!(s.w(0, -1), 1.0);
        assert_eq!(s.w(0, 3), 3.0);
        assert_eq!(s.dc(0, 0), 0.5);
        assert_eq!(s.dc(0, 1), 1.5);
        assert_eq!(s.dc(0, 3), 1.5);
        let sp = Spacing::new(&g, [true, true, true], 2, true);
        assert_eq!(sp.dc(0, 0), 2.0);
        assert_eq!(sp.w(0, -1), 3.0);
    }
}
