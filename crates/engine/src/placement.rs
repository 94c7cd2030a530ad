//! Initial particle placement: random without overlap (seeded) and even
//! lattices, inside a box or a cylinder, and size draws from a
//! distribution. Particles are placed entirely inside the region (their
//! centre at least a radius plus the clearance from its boundary).

use std::collections::HashMap;

use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};

use crate::spec::{RegionSpec, SizeSpec};
use crate::EngineError;

/// Draws one diameter [m] from a size distribution.
pub fn draw_diameter(size: &SizeSpec, rng: &mut Rng) -> Real {
    match size {
        SizeSpec::Constant(d) => *d,
        SizeSpec::Uniform { min, max } => rng.uniform_in(*min, *max),
        SizeSpec::Normal {
            mean,
            std,
            min,
            max,
        } => loop {
            let d = mean + std * rng.normal();
            if d >= *min && d <= *max {
                break d;
            }
        },
        SizeSpec::LogNormal {
            median,
            sigma_ln,
            min,
            max,
        } => loop {
            let d = (median.ln() + sigma_ln * rng.normal()).exp();
            if d >= *min && d <= *max {
                break d;
            }
        },
        SizeSpec::Sieve { diameters, passing } => {
            // inverse of the mass-passing curve, linear between sieves; the
            // draw is by mass, so convert to a number draw by rejection with
            // weight d^-3 relative to the smallest size.
            loop {
                let q = rng.uniform();
                let mut d = diameters[diameters.len() - 1];
                for k in 1..diameters.len() {
                    if q <= passing[k] {
                        let span = passing[k] - passing[k - 1];
                        let t = if span > 0.0 {
                            (q - passing[k - 1]) / span
                        } else {
                            0.0
                        };
                        d = diameters[k - 1] + t * (diameters[k] - diameters[k - 1]);
                        break;
                    }
                }
                let accept = (diameters[0] / d).powi(3);
                if rng.uniform() <= accept {
                    break d;
                }
            }
        }
    }
}

/// Largest diameter a distribution can produce [m].
pub fn max_diameter(size: &SizeSpec) -> Real {
    match size {
        SizeSpec::Constant(d) => *d,
        SizeSpec::Uniform { max, .. }
        | SizeSpec::Normal { max, .. }
        | SizeSpec::LogNormal { max, .. } => *max,
        SizeSpec::Sieve { diameters, .. } => *diameters.last().unwrap_or(&0.0),
    }
}

/// Mean particle volume of a distribution [m^3] (by sampling with a fixed seed).
pub fn mean_volume(size: &SizeSpec) -> Real {
    if let SizeSpec::Constant(d) = size {
        return ifprs_core::math::sphere_volume(*d);
    }
    let mut rng = Rng::new(0x5EED);
    let n = 20_000;
    (0..n)
        .map(|_| ifprs_core::math::sphere_volume(draw_diameter(size, &mut rng)))
        .sum::<Real>()
        / n as Real
}

/// A point-in-region sampler with the region shrunk by `margin`.
fn sample_point(region: &RegionSpec, margin: Real, rng: &mut Rng) -> Option<Vec3> {
    match region {
        RegionSpec::Box { lower, upper } => {
            let mut p = Vec3::zeros();
            for a in 0..3 {
                let (lo, hi) = (lower[a] + margin, upper[a] - margin);
                if lo > hi {
                    return None;
                }
                p[a] = rng.uniform_in(lo, hi);
            }
            Some(p)
        }
        RegionSpec::Cylinder { start, end, radius } => {
            let axis = end - start;
            let len = axis.norm();
            let r = radius - margin;
            if r < 0.0 || len < 2.0 * margin {
                return None;
            }
            let e = axis / len;
            let t = ifprs_core::math::any_perpendicular(e);
            let b = e.cross(&t);
            let s = rng.uniform_in(margin, len - margin);
            // uniform in the disc
            let rr = r * rng.uniform().sqrt();
            let th = 2.0 * std::f64::consts::PI * rng.uniform();
            Some(start + s * e + rr * (th.cos() * t + th.sin() * b))
        }
        RegionSpec::HalfSpace { .. } => None,
    }
}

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
    region: &RegionSpec,
    n: usize,
    size: &SizeSpec,
    clearance: Real,
    existing: (&[Vec3], &[Real]),
    rng: &mut Rng,
    what: &str,
) -> Result<(Vec<Vec3>, Vec<Real>), EngineError> {
    let d_max = max_diameter(size).max(existing.1.iter().cloned().fold(0.0, Real::max));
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
        let d = draw_diameter(size, rng);
        let r = 0.5 * d;
        let mut placed = false;
        for _ in 0..attempts_per {
            let Some(p) = sample_point(region, r + clearance, rng) else {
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
    region: &RegionSpec,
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
            RegionSpec::Box { lower, upper } => {
                let lo = lower.add_scalar(margin);
                let hi = upper.add_scalar(-margin);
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
            RegionSpec::Cylinder { start, end, radius } => {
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
            RegionSpec::HalfSpace { .. } => {}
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
        let region = RegionSpec::Cylinder {
            start: Vec3::zeros(),
            end: Vec3::new(0.0, 0.0, 1.0),
            radius: 0.06,
        };
        let mut rng = Rng::new(1);
        let (p, d) = random_placement(
            &region,
            300,
            &SizeSpec::Uniform {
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
        let region = RegionSpec::Box {
            lower: Vec3::zeros(),
            upper: Vec3::new(0.2, 0.2, 0.2),
        };
        let a = random_placement(
            &region,
            50,
            &SizeSpec::Constant(0.01),
            0.0,
            (&[], &[]),
            &mut Rng::new(7),
            "t",
        )
        .unwrap();
        let b = random_placement(
            &region,
            50,
            &SizeSpec::Constant(0.01),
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
        let region = RegionSpec::Box {
            lower: Vec3::zeros(),
            upper: Vec3::new(0.05, 0.05, 0.05),
        };
        let e = random_placement(
            &region,
            1000,
            &SizeSpec::Constant(0.01),
            0.0,
            (&[], &[]),
            &mut Rng::new(1),
            "particles[0]",
        );
        assert!(matches!(e, Err(EngineError::Placement(_))));
    }

    #[test]
    fn lattice_fills_a_pipe_evenly_without_overlap() {
        let region = RegionSpec::Cylinder {
            start: Vec3::zeros(),
            end: Vec3::new(0.0, 0.0, 2.88),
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

    #[test]
    fn sieve_draws_respect_the_mass_passing_curve() {
        // 50% of the mass below the middle sieve
        let size = SizeSpec::Sieve {
            diameters: vec![0.012, 0.014, 0.016],
            passing: vec![0.0, 0.5, 1.0],
        };
        let mut rng = Rng::new(3);
        let ds: Vec<Real> = (0..40_000)
            .map(|_| draw_diameter(&size, &mut rng))
            .collect();
        let m_total: Real = ds.iter().map(|d| d * d * d).sum();
        let m_below: Real = ds.iter().filter(|&&d| d <= 0.014).map(|d| d * d * d).sum();
        assert!(
            (m_below / m_total - 0.5).abs() < 0.01,
            "{}",
            m_below / m_total
        );
    }
}
