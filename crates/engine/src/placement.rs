//! Initial particle placement: random without overlap (seeded) and even
//! lattices, inside a box or a cylinder. Points and diameters are drawn by the
//! DEM's own samplers ([`Region::sample`], [`SizeDistribution::sample`]), the
//! same ones its inserters use. Particles are placed entirely inside the region (their
//! centre at least a radius plus the clearance from its boundary).

use std::collections::HashMap;

use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};

use crate::spec::{Region, SizeDistribution};
use crate::EngineError;

/// Spatial hash of placed spheres for overlap checks.
struct Hash {
    h: Real,
    cells: HashMap<(i64, i64, i64), Vec<usize>>,
}

impl Hash {
    fn key(&self, p: Vec3) -> (i64, i64, i64) {
        (
            (p.x / self.h).floor() as i64,
            (p.y / self.h).floor() as i64,
            (p.z / self.h).floor() as i64,
        )
    }
    fn overlaps(&self, p: Vec3, r: Real, pos: &[Vec3], rad: &[Real]) -> bool {
        let (i, j, k) = self.key(p);
        for dk in -1..=1 {
            for dj in -1..=1 {
                for di in -1..=1 {
                    if let Some(list) = self.cells.get(&(i + di, j + dj, k + dk)) {
                        for &q in list {
                            let d = r + rad[q];
                            if (pos[q] - p).norm_squared() < d * d {
                                return true;
                            }
                        }
                    }
                }
            }
        }
        false
    }
    fn insert(&mut self, p: Vec3, idx: usize) {
        let k = self.key(p);
        self.cells.entry(k).or_default().push(idx);
    }
}

/// Places `n` spheres with diameters from `size` at random without overlap
/// (also not with `existing`), each entirely inside `region` shrunk by
/// `clearance`. Returns (positions, diameters).
pub fn random_placement(
    region: &Region,
    n: usize,
    size: &SizeDistribution,
    clearance: Real,
    existing: (&[Vec3], &[Real]),
    rng: &mut Rng,
    what: &str,
) -> Result<(Vec<Vec3>, Vec<Real>), EngineError> {
    let d_max = size
        .max_diameter()
        .max(existing.1.iter().cloned().fold(0.0, Real::max));
    let mut hash = Hash {
        h: d_max.max(1e-12),
        cells: HashMap::new(),
    };
    let mut pos: Vec<Vec3> = existing.0.to_vec();
    let mut rad: Vec<Real> = existing.1.iter().map(|d| 0.5 * d).collect();
    for (i, &p) in pos.iter().enumerate() {
        hash.insert(p, i);
    }
    let first_new = pos.len();
    let attempts_per = 2000usize;
    for k in 0..n {
        let d = size.sample(rng);
        let r = 0.5 * d;
        let mut placed = false;
        for _ in 0..attempts_per {
            let Some(p) = region.sample(rng, r + clearance) else {
                break;
            };
            if !hash.overlaps(p, r, &pos, &rad) {
                hash.insert(p, pos.len());
                pos.push(p);
                rad.push(r);
                placed = true;
                break;
            }
        }
        if !placed {
            let frac = (k as Real) * ifprs_core::math::sphere_volume(d) / region.volume();
            return Err(EngineError::Placement(format!(
                "{what}: could only place {k} of {n} particles without overlap in the region (about {:.1}% by volume after {attempts_per} attempts for the next one); random packing stops near 30-40%: lower the count or enlarge the region",
                100.0 * frac
            )));
        }
    }
    let diam = rad[first_new..].iter().map(|r| 2.0 * r).collect();
    Ok((pos[first_new..].to_vec(), diam))
}

/// Places `n` spheres of diameter `d` on an even lattice filling `region`
/// (box: a rectangular lattice with the same spacing on all axes; cylinder:
/// layers along the axis with a square lattice in each cross-section).
pub fn lattice_placement(
    region: &Region,
    n: usize,
    d: Real,
    clearance: Real,
    what: &str,
) -> Result<Vec<Vec3>, EngineError> {
    if n == 0 {
        return Ok(Vec::new());
    }
    let margin = 0.5 * d + clearance;
    // Find the largest spacing s >= d giving at least n sites; bisection on s.
    let sites = |s: Real| -> Vec<Vec3> {
        let mut out = Vec::new();
        match region {
            Region::Box { min, max } => {
                let lo = min.add_scalar(margin);
                let hi = max.add_scalar(-margin);
                let m: Vec<usize> = (0..3)
                    .map(|a| (((hi[a] - lo[a]) / s).floor().max(-1.0) + 1.0) as usize)
                    .collect();
                for k in 0..m[2] {
                    for j in 0..m[1] {
                        for i in 0..m[0] {
                            let p = Vec3::new(
                                lo.x + i as Real * s,
                                lo.y + j as Real * s,
                                lo.z + k as Real * s,
                            );
                            // centre the lattice in the box
                            let off = Vec3::new(
                                0.5 * ((hi.x - lo.x) - (m[0].max(1) - 1) as Real * s),
                                0.5 * ((hi.y - lo.y) - (m[1].max(1) - 1) as Real * s),
                                0.5 * ((hi.z - lo.z) - (m[2].max(1) - 1) as Real * s),
                            );
                            out.push(p + off);
                        }
                    }
                }
            }
            Region::Cylinder {
                a: start,
                b: end,
                radius,
            } => {
                let axis = end - start;
                let len = axis.norm();
                let e = axis / len;
                let t = ifprs_core::math::any_perpendicular(e);
                let b = e.cross(&t);
                let r = radius - margin;
                if r < 0.0 {
                    return out;
                }
                let layers = (((len - 2.0 * margin) / s).floor().max(-1.0) + 1.0) as usize;
                let mut disc = Vec::new();
                let m = (r / s).floor() as i64;
                for j in -m..=m {
                    for i in -m..=m {
                        let (x, y) = (i as Real * s, j as Real * s);
                        if x * x + y * y <= r * r + 1e-12 {
                            disc.push((x, y));
                        }
                    }
                }
                let span = (layers.max(1) - 1) as Real * s;
                let z0 = 0.5 * (len - span);
                for l in 0..layers {
                    for &(x, y) in &disc {
                        out.push(start + (z0 + l as Real * s) * e + x * t + y * b);
                    }
                }
            }
            Region::HalfSpace { .. } => {}
        }
        out
    };
    let mut lo = d * 1.000_001;
    let max_s = sites(lo);
    if max_s.len() < n {
        return Err(EngineError::Placement(format!(
            "{what}: a lattice of {n} particles of {d} m does not fit in the region (at most {} sites at touching distance)",
            max_s.len()
        )));
    }
    let mut hi = lo * 2.0;
    while sites(hi).len() >= n {
        hi *= 2.0;
        if hi > 1e6 {
            break;
        }
    }
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if sites(mid).len() >= n {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let all = sites(lo);
    // take n sites spread evenly over the lattice order
    let m = all.len();
    Ok((0..n).map(|k| all[(k * m) / n]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn random_placement_in_a_cylinder_has_no_overlap_and_stays_inside() {
        let region = Region::Cylinder {
            a: Vec3::zeros(),
            b: Vec3::new(0.0, 0.0, 1.0),
            radius: 0.06,
        };
        let mut rng = Rng::new(1);
        let (p, d) = random_placement(
            &region,
            300,
            &SizeDistribution::Uniform {
                min: 0.012,
                max: 0.016,
            },
            0.0,
            (&[], &[]),
            &mut rng,
            "test",
        )
        .unwrap();
        assert_eq!(p.len(), 300);
        for i in 0..p.len() {
            let r = (p[i].x * p[i].x + p[i].y * p[i].y).sqrt();
            assert!(r + 0.5 * d[i] <= 0.06 + 1e-12);
            assert!(p[i].z - 0.5 * d[i] >= 0.0 && p[i].z + 0.5 * d[i] <= 1.0);
            for j in 0..i {
                assert!((p[i] - p[j]).norm() >= 0.5 * (d[i] + d[j]));
            }
        }
    }

    #[test]
    fn same_seed_gives_same_placement() {
        let region = Region::Box {
            min: Vec3::zeros(),
            max: Vec3::new(0.2, 0.2, 0.2),
        };
        let a = random_placement(
            &region,
            50,
            &SizeDistribution::Constant(0.01),
            0.0,
            (&[], &[]),
            &mut Rng::new(7),
            "t",
        )
        .unwrap();
        let b = random_placement(
            &region,
            50,
            &SizeDistribution::Constant(0.01),
            0.0,
            (&[], &[]),
            &mut Rng::new(7),
            "t",
        )
        .unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn overfull_random_placement_is_an_error_not_a_hang() {
        let region = Region::Box {
            min: Vec3::zeros(),
            max: Vec3::new(0.05, 0.05, 0.05),
        };
        let e = random_placement(
            &region,
            1000,
            &SizeDistribution::Constant(0.01),
            0.0,
            (&[], &[]),
            &mut Rng::new(1),
            "particles[0]",
        );
        assert!(matches!(e, Err(EngineError::Placement(_))));
    }

    #[test]
    fn lattice_fills_a_pipe_evenly_without_overlap() {
        let region = Region::Cylinder {
            a: Vec3::zeros(),
            b: Vec3::new(0.0, 0.0, 2.88),
            radius: 0.06,
        };
        let p = lattice_placement(&region, 550, 0.014, 0.0, "t").unwrap();
        assert_eq!(p.len(), 550);
        for i in 0..p.len() {
            for j in 0..i {
                assert!((p[i] - p[j]).norm() >= 0.014 * (1.0 - 1e-9));
            }
        }
    }
}
