//! The coupling's read-only view of the fluid grid: cell centres, faces,
//! volumes, cut-cell fluid fractions and periodicity. The engine builds it
//! from the fluid solver's grid; kernels only ever see this view, so they do
//! not depend on how the fluid stores its fields.

use ifprs_core::Real;

use crate::CouplingError;

/// Cells whose fluid fraction is at or below this value count as solid for
/// spreading and sampling [-].
pub const MIN_FLUID_FRACTION: Real = 1e-6;

/// Rectilinear cell geometry as the kernels see it.
#[derive(Clone, Debug)]
pub struct CellGeometry {
    /// Face coordinates along x, y, z [m]; `faces[a].len() == n[a] + 1`, increasing.
    pub faces: [Vec<Real>; 3],
    /// Cell-centre coordinates along x, y, z [m].
    pub centres: [Vec<Real>; 3],
    /// Number of cells along each axis.
    pub n: [usize; 3],
    /// Fluid volume fraction of each cell from the cut-cell geometry
    /// (0 = solid, 1 = fully fluid), index `i + nx (j + ny k)`.
    pub fluid_fraction: Vec<Real>,
    /// Periodic axes (distances use the minimum image, supports wrap).
    pub periodic: [bool; 3],
    /// 2D mode: the grid is one cell thick in y and distances ignore y
    /// (the thesis's calibration set-up).
    pub two_d: bool,
}

impl CellGeometry {
    /// Builds the view, checking sizes and monotonic faces.
    pub fn new(
        faces: [Vec<Real>; 3],
        fluid_fraction: Vec<Real>,
        periodic: [bool; 3],
        two_d: bool,
    ) -> Result<Self, CouplingError> {
        let mut n = [0usize; 3];
        let mut centres: [Vec<Real>; 3] = Default::default();
        for a in 0..3 {
            let f = &faces[a];
            if f.len() < 2 {
                return Err(CouplingError::Grid(format!(
                    "axis {a}: need at least 2 face coordinates, got {}",
                    f.len()
                )));
            }
            for w in f.windows(2) {
                if !(w[1] > w[0]) {
                    return Err(CouplingError::Grid(format!(
                        "axis {a}: face coordinates must increase strictly, got {} then {}",
                        w[0], w[1]
                    )));
                }
            }
            n[a] = f.len() - 1;
            centres[a] = f.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
        }
        let cells = n[0] * n[1] * n[2];
        if fluid_fraction.len() != cells {
            return Err(CouplingError::Grid(format!(
                "fluid_fraction has {} entries, grid has {cells} cells",
                fluid_fraction.len()
            )));
        }
        if two_d && n[1] != 1 {
            return Err(CouplingError::Grid(format!(
                "2D mode needs exactly one cell in y, got {}",
                n[1]
            )));
        }
        Ok(CellGeometry {
            faces,
            centres,
            n,
            fluid_fraction,
            periodic,
            two_d,
        })
    }

    /// A uniform box grid `[lo, hi]` with `n` cells per axis, all fluid.
    pub fn uniform_box(
        lo: [Real; 3],
        hi: [Real; 3],
        n: [usize; 3],
        periodic: [bool; 3],
        two_d: bool,
    ) -> Result<Self, CouplingError> {
        let faces = [0, 1, 2].map(|a| {
            (0..=n[a])
                .map(|i| lo[a] + (hi[a] - lo[a]) * i as Real / n[a] as Real)
                .collect::<Vec<_>>()
        });
        let cells = n[0] * n[1] * n[2];
        CellGeometry::new(faces, vec![1.0; cells], periodic, two_d)
    }

    /// Total number of cells.
    #[inline]
    pub fn cells(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Flat index of cell (i, j, k).
    #[inline(always)]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.n[0] * (j + self.n[1] * k)
    }

    /// Width of cell `i` along axis `a` [m].
    #[inline(always)]
    pub fn width(&self, a: usize, i: usize) -> Real {
        self.faces[a][i + 1] - self.faces[a][i]
    }

    /// Volume of cell (i, j, k) [m^3] (the full cell, solid part included).
    #[inline(always)]
    pub fn volume(&self, i: usize, j: usize, k: usize) -> Real {
        self.width(0, i) * self.width(1, j) * self.width(2, k)
    }

    /// Domain length along axis `a` [m].
    #[inline]
    pub fn length(&self, a: usize) -> Real {
        self.faces[a][self.n[a]] - self.faces[a][0]
    }

    /// Smallest cell width over all axes that carry distance (y is skipped in 2D) [m].
    pub fn min_spacing(&self) -> Real {
        let mut m = Real::INFINITY;
        for a in 0..3 {
            if a == 1 && self.two_d {
                continue;
            }
            for i in 0..self.n[a] {
                m = m.min(self.width(a, i));
            }
        }
        m
    }

    /// Largest cell width over the axes that carry distance [m].
    pub fn max_spacing(&self) -> Real {
        let mut m: Real = 0.0;
        for a in 0..3 {
            if a == 1 && self.two_d {
                continue;
            }
            for i in 0..self.n[a] {
                m = m.max(self.width(a, i));
            }
        }
        m
    }

    /// Index of the cell containing coordinate `x` along axis `a`, clamped
    /// to the grid (periodic axes wrap first).
    pub fn locate(&self, a: usize, x: Real) -> usize {
        let f = &self.faces[a];
        let x = if self.periodic[a] { self.wrap(a, x) } else { x };
        if x <= f[0] {
            return 0;
        }
        let n = self.n[a];
        if x >= f[n] {
            return n - 1;
        }
        // f[idx] <= x < f[idx + 1]
        match f.binary_search_by(|v| v.partial_cmp(&x).unwrap_or(std::cmp::Ordering::Less)) {
            Ok(i) => i.min(n - 1),
            Err(i) => i - 1,
        }
    }

    /// Wraps `x` into the periodic domain along axis `a`.
    #[inline]
    pub fn wrap(&self, a: usize, x: Real) -> Real {
        let lo = self.faces[a][0];
        let l = self.length(a);
        lo + (x - lo).rem_euclid(l)
    }

    /// Signed separation `x_cell - x_particle` along axis `a`, using the
    /// minimum image on periodic axes [m].
    #[inline(always)]
    pub fn separation(&self, a: usize, cell_coord: Real, particle_coord: Real) -> Real {
        let mut d = cell_coord - particle_coord;
        if self.periodic[a] {
            let l = self.length(a);
            d -= l * (d / l).round();
        }
        d
    }

    /// Cells along axis `a` whose centres lie within `radius` of `x`, as a
    /// list of (cell index, signed separation). On periodic axes the range
    /// wraps; it never lists a cell twice.
    pub fn axis_range(&self, a: usize, x: Real, radius: Real, out: &mut Vec<(usize, Real)>) {
        out.clear();
        let c = &self.centres[a];
        if a == 1 && self.two_d {
            out.push((0, 0.0));
            return;
        }
        if self.periodic[a] {
            let l = self.length(a);
            if 2.0 * radius >= l {
                for (i, &ci) in c.iter().enumerate() {
                    let d = self.separation(a, ci, x);
                    if d.abs() <= radius {
                        out.push((i, d));
                    }
                }
                return;
            }
            // Support narrower than half the period: each cell appears at
            // most once among the three images x - L, x, x + L.
            let xw = self.wrap(a, x);
            for m in [-1.0, 0.0, 1.0] {
                let xi = xw + m * l;
                let start = c.partition_point(|&ci| ci < xi - radius);
                for (i, &ci) in c.iter().enumerate().skip(start) {
                    let d = ci - xi;
                    if d > radius {
                        break;
                    }
                    out.push((i, d));
                }
            }
            out.sort_by_key(|&(k, _)| k);
            return;
        }
        // Non-periodic: binary search the first centre >= x - radius.
        let lo = x - radius;
        let start = c.partition_point(|&ci| ci < lo);
        for (i, &ci) in c.iter().enumerate().skip(start) {
            let d = ci - x;
            if d > radius {
                break;
            }
            out.push((i, d));
        }
    }
}

// --------------------------------------------------------------------------
// Vorticity of the cell velocity
// --------------------------------------------------------------------------

/// Curl of the cell-centred velocity `(u, v, w)` into `out` [1/s], by
/// central differences between fluid neighbours (one-sided next to solid
/// cells and non-periodic domain ends; zero in solid cells and, in 2D, for
/// derivatives along y). Parallel over z-slabs, each cell independent.
pub fn curl(geom: &CellGeometry, vel: [&[Real]; 3], out: [&mut [Real]; 3]) {
    use rayon::prelude::*;
    let [nx, ny, _] = geom.n;
    let slab = nx * ny;
    let stride = [1usize, nx, slab];
    let fluid: Vec<bool> = geom
        .fluid_fraction
        .iter()
        .map(|&k| k > crate::geometry::MIN_FLUID_FRACTION)
        .collect();
    // per axis and index: (lower neighbour, its coordinate), (upper neighbour, its coordinate)
    type Nb = Option<(usize, Real)>;
    let nbs: Vec<Vec<(Nb, Nb)>> = (0..3)
        .map(|a| {
            let n = geom.n[a];
            let x = &geom.centres[a];
            let per = geom.periodic[a] && n > 1;
            (0..n)
                .map(|i| {
                    if a == 1 && geom.two_d {
                        return (None, None);
                    }
                    let lo = if i > 0 {
                        Some((i - 1, x[i - 1]))
                    } else if per {
                        Some((n - 1, x[n - 1] - geom.length(a)))
                    } else {
                        None
                    };
                    let hi = if i + 1 < n {
                        Some((i + 1, x[i + 1]))
                    } else if per {
                        Some((0, x[0] + geom.length(a)))
                    } else {
                        None
                    };
                    (lo, hi)
                })
                .collect()
        })
        .collect();
    let [u, v, w] = vel;
    let [o0, o1, o2] = out;
    o0.par_chunks_mut(slab)
        .zip(o1.par_chunks_mut(slab))
        .zip(o2.par_chunks_mut(slab))
        .enumerate()
        .for_each(|(k, ((a0, a1), a2))| {
            for j in 0..ny {
                for i in 0..nx {
                    let l = i + nx * j;
                    let c = l + slab * k;
                    if !fluid[c] {
                        a0[l] = 0.0;
                        a1[l] = 0.0;
                        a2[l] = 0.0;
                        continue;
                    }
                    let idx = [i, j, k];
                    // d(field)/dx_a for the three fields at once
                    let deriv = |a: usize| -> [Real; 3] {
                        let ia = idx[a];
                        let (lo, hi) = nbs[a][ia];
                        let x0 = geom.centres[a][ia];
                        let at = |q: usize| c - ia * stride[a] + q * stride[a];
                        let lo = lo.map(|(q, x)| (at(q), x)).filter(|&(cc, _)| fluid[cc]);
                        let hi = hi.map(|(q, x)| (at(q), x)).filter(|&(cc, _)| fluid[cc]);
                        let (cl, xl, cu, xu) = match (lo, hi) {
                            (Some((cl, xl)), Some((cu, xu))) => (cl, xl, cu, xu),
                            (None, Some((cu, xu))) => (c, x0, cu, xu),
                            (Some((cl, xl)), None) => (cl, xl, c, x0),
                            (None, None) => return [0.0; 3],
                        };
                        let inv = 1.0 / (xu - xl);
                        [
                            (u[cu] - u[cl]) * inv,
                            (v[cu] - v[cl]) * inv,
                            (w[cu] - w[cl]) * inv,
                        ]
                    };
                    let dx = deriv(0);
                    let dy = deriv(1);
                    let dz = deriv(2);
                    a0[l] = dy[2] - dz[1];
                    a1[l] = dz[0] - dx[2];
                    a2[l] = dx[1] - dy[0];
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locate_finds_the_containing_cell_and_clamps_outside() {
        let g =
            CellGeometry::uniform_box([0.0; 3], [1.0; 3], [10, 10, 10], [false; 3], false).unwrap();
        assert_eq!(g.locate(0, 0.05), 0);
        assert_eq!(g.locate(0, 0.15), 1);
        assert_eq!(g.locate(0, 0.999), 9);
        assert_eq!(g.locate(0, -3.0), 0);
        assert_eq!(g.locate(0, 7.0), 9);
    }

    #[test]
    fn periodic_axis_range_wraps_without_duplicates() {
        let g = CellGeometry::uniform_box(
            [0.0; 3],
            [1.0; 3],
            [10, 10, 10],
            [true, false, false],
            false,
        )
        .unwrap();
        let mut out = Vec::new();
        g.axis_range(0, 0.02, 0.16, &mut out);
        let idx: Vec<usize> = out.iter().map(|p| p.0).collect();
        // centres 0.05, 0.15, 0.95 lie within 0.16 of x = 0.02; 0.85 (0.17 away) does not
        assert_eq!(idx, vec![0, 1, 9]);
        for &(i, d) in &out {
            assert!((g.separation(0, g.centres[0][i], 0.02) - d).abs() < 1e-15);
            assert!(d.abs() <= 0.16);
        }
        // a support wider than the domain lists every cell once
        g.axis_range(0, 0.5, 0.7, &mut out);
        assert_eq!(out.len(), 10);
    }

    #[test]
    fn non_monotonic_faces_are_rejected() {
        let e = CellGeometry::new(
            [vec![0.0, 1.0, 0.5], vec![0.0, 1.0], vec![0.0, 1.0]],
            vec![1.0; 2],
            [false; 3],
            false,
        );
        assert!(e.is_err());
    }
}
