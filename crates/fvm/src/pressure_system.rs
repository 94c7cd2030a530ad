//! A pressure-Poisson system captured from a fluid step, for benchmarks and
//! solver comparisons.
//!
//! Owns [`PressureSystem`]: the grid faces, the mask of unknowns, the face and
//! Dirichlet conductances and the right-hand side of one step's pressure solve
//! (the operator of `crate::multigrid`'s module documentation), with the
//! absolute tolerance the step used. [`crate::FluidSolver::capture_pressure_system`]
//! records the next step's system; [`PressureSystem::to_bytes`] writes it in a
//! small documented binary format that the pressure benchmark
//! (`benches/pressure_solve.rs`) and the HYPRE driver (`benches/peers/hypre/`)
//! read, so every solver is measured on the same operator and right-hand side.
//! It must not know about velocities or particles.

use crate::error::FvmError;
use crate::grid::Grid;
use crate::multigrid::{MgReport, Multigrid};
use crate::params::MultigridParams;
use ifprs_core::Real;

/// Magic bytes and version of [`PressureSystem::to_bytes`].
pub const PRESSURE_SYSTEM_MAGIC: &[u8; 8] = b"IFPRSPS1";

/// One pressure solve's operator and right-hand side (SI units; cell arrays
/// flat `i + nx (j + ny k)`, face arrays along axis `a` flat over
/// `n + e_a` faces, x fastest).
///
/// The equation, per active cell `c`: `sum_f T_f (phi_c - phi_nb) + T_dir,c phi_c = b_c`,
/// solved until `max_c |r_c| / S_c <= tol_abs` (`S_c` the largest face area of the cell).
#[derive(Clone, Debug, PartialEq)]
pub struct PressureSystem {
    /// Face coordinates per axis [m].
    pub faces: [Vec<Real>; 3],
    /// Periodic axes.
    pub periodic: [bool; 3],
    /// Cells carrying an unknown.
    pub active: Vec<bool>,
    /// Face conductances `T_f` per axis [m^3 s/kg * m^2 / m, as the solver scales them].
    pub t: [Vec<Real>; 3],
    /// Dirichlet conductances per axis at open boundary faces, per cell.
    pub tdir: [Vec<Real>; 3],
    /// Right-hand side `b` per cell [m^3/s].
    pub rhs: Vec<Real>,
    /// Absolute stopping tolerance of `max_c |r_c| / S_c` [m/s].
    pub tol_abs: Real,
    /// Velocity scale the tolerance is relative to [m/s] (`tol_abs / scale` = the relative tolerance).
    pub scale: Real,
}

fn face_len(n: [usize; 3], a: usize) -> usize {
    let mut m = n;
    m[a] += 1;
    m[0] * m[1] * m[2]
}

impl PressureSystem {
    /// Cells per axis.
    pub fn n(&self) -> [usize; 3] {
        [self.faces[0].len() - 1, self.faces[1].len() - 1, self.faces[2].len() - 1]
    }

    /// The grid of the system.
    pub fn grid(&self) -> Result<Grid, FvmError> {
        Grid::new(self.faces[0].clone(), self.faces[1].clone(), self.faces[2].clone())
    }

    /// A multigrid solver for this operator with `params`.
    pub fn multigrid(&self, params: MultigridParams) -> Result<Multigrid, FvmError> {
        let grid = self.grid()?;
        let n = self.n();
        let mut mg = Multigrid::new(&grid, &self.active, self.periodic, params)?;
        let t = &self.t;
        let tdir = &self.tdir;
        mg.set_coefficients(
            |a, f| {
                let mut m = n;
                m[a] += 1;
                t[a][f[0] + m[0] * (f[1] + m[1] * f[2])]
            },
            |a, c| tdir[a][c[0] + n[0] * (c[1] + n[1] * c[2])],
        )?;
        Ok(mg)
    }

    /// Solves the system with `mg` (built by [`PressureSystem::multigrid`]) to its own
    /// tolerance; the solution per cell (flat) and the report.
    pub fn solve(&self, mg: &mut Multigrid) -> Result<(MgReport, Vec<Real>), FvmError> {
        let mut phi = vec![0.0; self.rhs.len()];
        let rep = mg.solve_to(&self.rhs, &mut phi, self.tol_abs, self.scale)?;
        Ok((rep, phi))
    }

    /// Little-endian binary form: the magic `IFPRSPS1`; `n` (3 x u64); periodic
    /// (3 x u8); the faces (f64, axis by axis); active (u8 per cell); `t` (f64, axis
    /// by axis, face arrays); `tdir` (f64, axis by axis, cell arrays); `rhs` (f64 per
    /// cell); `tol_abs`, `scale` (f64).
    pub fn to_bytes(&self) -> Vec<u8> {
        let n = self.n();
        let cells = n[0] * n[1] * n[2];
        let mut out = Vec::with_capacity(8 * (cells * 8 + 64));
        out.extend_from_slice(PRESSURE_SYSTEM_MAGIC);
        for a in 0..3 {
            out.extend_from_slice(&(n[a] as u64).to_le_bytes());
        }
        for a in 0..3 {
            out.push(self.periodic[a] as u8);
        }
        let put = |out: &mut Vec<u8>, v: &[Real]| v.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
        for a in 0..3 {
            put(&mut out, &self.faces[a]);
        }
        out.extend(self.active.iter().map(|&b| b as u8));
        for a in 0..3 {
            put(&mut out, &self.t[a]);
        }
        for a in 0..3 {
            put(&mut out, &self.tdir[a]);
        }
        put(&mut out, &self.rhs);
        put(&mut out, &[self.tol_abs, self.scale]);
        out
    }

    /// Reads [`PressureSystem::to_bytes`] output.
    pub fn from_bytes(data: &[u8]) -> Result<PressureSystem, FvmError> {
        let bad = |why: &str| FvmError::InvalidData { what: "pressure system", why: why.to_string() };
        if data.len() < 35 || &data[..8] != PRESSURE_SYSTEM_MAGIC {
            return Err(bad("not a pressure system (magic IFPRSPS1 missing)"));
        }
        let mut pos = 8;
        let mut n = [0usize; 3];
        for a in 0..3 {
            n[a] = u64::from_le_bytes(data[pos..pos + 8].try_into().unwrap()) as usize;
            pos += 8;
        }
        if n.iter().any(|&v| v == 0 || v > 1 << 20) {
            return Err(bad("cell counts out of range"));
        }
        let periodic = [data[pos] != 0, data[pos + 1] != 0, data[pos + 2] != 0];
        pos += 3;
        let cells = n[0] * n[1] * n[2];
        let floats = n[0] + n[1] + n[2] + 3 + (0..3).map(|a| face_len(n, a)).sum::<usize>() + 4 * cells + 2;
        if data.len() != pos + cells + 8 * floats {
            return Err(bad("length does not match the cell counts"));
        }
        let take = |len: usize, pos: &mut usize| -> Vec<Real> {
            let v = data[*pos..*pos + 8 * len]
                .chunks_exact(8)
                .map(|b| Real::from_le_bytes(b.try_into().unwrap()))
                .collect();
            *pos += 8 * len;
            v
        };
        let faces = [take(n[0] + 1, &mut pos), take(n[1] + 1, &mut pos), take(n[2] + 1, &mut pos)];
        let active = data[pos..pos + cells].iter().map(|&b| b != 0).collect();
        pos += cells;
        let t = [take(face_len(n, 0), &mut pos), take(face_len(n, 1), &mut pos), take(face_len(n, 2), &mut pos)];
        let tdir = [take(cells, &mut pos), take(cells, &mut pos), take(cells, &mut pos)];
        let rhs = take(cells, &mut pos);
        let tail = take(2, &mut pos);
        Ok(PressureSystem { faces, periodic, active, t, tdir, rhs, tol_abs: tail[0], scale: tail[1] })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Geometry;
    use crate::params::Boundaries;

    #[test]
    fn bytes_round_trip_and_solve_to_the_recorded_tolerance() {
        let grid = Grid::uniform([6, 5, 4], ifprs_core::Vec3::zeros(), ifprs_core::Vec3::new(0.6, 0.5, 0.4)).unwrap();
        let geo = Geometry::all_fluid(&grid);
        let mg = Multigrid::for_geometry(&grid, &geo, &Boundaries::default(), MultigridParams::default()).unwrap();
        let mut sys = mg.capture_system(1e-9, 1.0);
        sys.rhs = (0..grid.cells()).map(|c| ((c * 7919) % 13) as Real - 6.0).collect();
        let mean = sys.rhs.iter().sum::<Real>() / grid.cells() as Real;
        sys.rhs.iter_mut().for_each(|b| *b -= mean);
        let back = PressureSystem::from_bytes(&sys.to_bytes()).unwrap();
        assert_eq!(back, sys);
        let mut mg2 = back.multigrid(MultigridParams::default()).unwrap();
        let (rep, _) = back.solve(&mut mg2).unwrap();
        assert!(rep.final_residual <= 1e-9 && rep.cycles > 0, "{rep:?}");
        assert!(PressureSystem::from_bytes(b"IFPRSPS1 short").is_err());
    }
}
