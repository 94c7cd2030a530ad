//! Regions of space: where particles are placed at the start, where an
//! [`Inserter`](crate::Inserter) adds them and where a
//! [`Remover`](crate::Remover) takes them out. One type serves all three, so
//! a scene's region means the same thing wherever it appears; the engine's
//! scene spec uses it as is.
//!
//! A half-space is unbounded: it can remove particles but cannot be sampled
//! (placement and insertion refuse it).

use crate::error::{ensure, inserter_error, positive, DemError};
use ifprs_core::math::any_perpendicular;
use ifprs_core::rng::Rng;
use ifprs_core::{Real, Vec3};

/// A region of space (lengths in m).
#[derive(Clone, Debug, PartialEq)]
pub enum Region {
    /// Axis-aligned box.
    Box {
        /// Lower corner [m].
        min: Vec3,
        /// Upper corner [m].
        max: Vec3,
    },
    /// Finite cylinder with axis `a -> b` and `radius` [m].
    Cylinder {
        /// Centre of the first end face [m].
        a: Vec3,
        /// Centre of the second end face [m].
        b: Vec3,
        /// Radius [m].
        radius: Real,
    },
    /// The half-space `(x - point) . normal > 0`.
    HalfSpace {
        /// A point of the bounding plane [m].
        point: Vec3,
        /// Normal pointing into the region (any length > 0).
        normal: Vec3,
    },
}

impl Region {
    /// True when `p` lies in the region (boundary included, except the
    /// half-space's plane).
    pub fn contains(&self, p: Vec3) -> bool {
        match self {
            Region::Box { min, max } => (0..3).all(|k| p[k] >= min[k] && p[k] <= max[k]),
            Region::Cylinder { a, b, radius } => {
                let axis = b - a;
                let t = (p - a).dot(&axis) / axis.norm_squared();
                if !(0.0..=1.0).contains(&t) {
                    return false;
                }
                let radial = (p - a) - t * axis;
                radial.norm_squared() <= radius * radius
            }
            Region::HalfSpace { point, normal } => (p - point).dot(normal) > 0.0,
        }
    }

    /// Volume [m^3] (infinite for a half-space).
    pub fn volume(&self) -> Real {
        match self {
            Region::Box { min, max } => (max - min).iter().product(),
            Region::Cylinder { a, b, radius } => {
                std::f64::consts::PI * radius * radius * (b - a).norm()
            }
            Region::HalfSpace { .. } => Real::INFINITY,
        }
    }

    /// False for a half-space.
    pub fn is_bounded(&self) -> bool {
        !matches!(self, Region::HalfSpace { .. })
    }

    /// A uniform random point of the region shrunk by `margin` (for a sphere
    /// of radius `margin` entirely inside), or `None` when nothing is left of
    /// it or the region is a half-space. Draws three numbers from `rng`.
    pub fn sample(&self, rng: &mut Rng, margin: Real) -> Option<Vec3> {
        match self {
            Region::Box { min, max } => {
                let mut p = Vec3::zeros();
                for k in 0..3 {
                    let (lo, hi) = (min[k] + margin, max[k] - margin);
                    if lo > hi {
                        return None;
                    }
                    p[k] = rng.uniform_in(lo, hi);
                }
                Some(p)
            }
            Region::Cylinder { a, b, radius } => {
                let len = (b - a).norm();
                if len < 2.0 * margin || *radius < margin {
                    return None;
                }
                let e = (b - a) / len;
                let s = rng.uniform_in(margin, len - margin);
                // uniform in the disc
                let rr = (radius - margin) * rng.uniform().sqrt();
                let th = rng.uniform_in(0.0, 2.0 * std::f64::consts::PI);
                let p1 = any_perpendicular(e);
                let p2 = e.cross(&p1);
                Some(a + s * e + rr * (th.cos() * p1 + th.sin() * p2))
            }
            Region::HalfSpace { .. } => None,
        }
    }

    /// Bounding box [m] (the whole space for a half-space).
    pub fn aabb(&self) -> (Vec3, Vec3) {
        match self {
            Region::Box { min, max } => (*min, *max),
            Region::Cylinder { a, b, radius } => {
                let r = Vec3::repeat(*radius);
                (a.inf(b) - r, a.sup(b) + r)
            }
            Region::HalfSpace { .. } => (
                Vec3::repeat(Real::NEG_INFINITY),
                Vec3::repeat(Real::INFINITY),
            ),
        }
    }

    /// Checks the region's numbers (errors name inserter or remover `index`).
    pub(crate) fn validate(&self, index: usize) -> Result<(), DemError> {
        let bad = inserter_error(index);
        match self {
            Region::Box { min, max } => {
                for k in 0..3 {
                    ensure!(
                        min[k].is_finite() && max[k].is_finite(),
                        bad("region.min/max", min[k], "finite")
                    );
                    ensure!(
                        max[k] > min[k],
                        bad(
                            "region.max - region.min",
                            max[k] - min[k],
                            "> 0 on every axis"
                        )
                    );
                }
            }
            Region::Cylinder { a, b, radius } => {
                ensure!(
                    a.iter().chain(b.iter()).all(|c| c.is_finite()),
                    bad("region.a/b", a.norm() + b.norm(), "finite")
                );
                ensure!(
                    positive(*radius),
                    bad("region.radius", *radius, "finite and > 0 m")
                );
                let l = (b - a).norm();
                ensure!(positive(l), bad("region |b - a|", l, "finite and > 0 m"));
            }
            Region::HalfSpace { point, normal } => {
                ensure!(
                    point.iter().all(|c| c.is_finite()),
                    bad("region.point", point.norm(), "finite")
                );
                ensure!(
                    positive(normal.norm()),
                    bad("region.normal", normal.norm(), "finite, non-zero")
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cylinder_samples_keep_the_sphere_inside() {
        let reg = Region::Cylinder {
            a: Vec3::zeros(),
            b: Vec3::new(0.0, 0.0, 1.0),
            radius: 0.1,
        };
        let mut rng = Rng::new(3);
        for _ in 0..1000 {
            let p = reg.sample(&mut rng, 0.02).unwrap();
            assert!(p.xy().norm() <= 0.08 + 1e-12 && p.z >= 0.02 && p.z <= 0.98);
            assert!(reg.contains(p));
        }
        assert!(reg.sample(&mut rng, 0.2).is_none());
    }

    #[test]
    fn a_half_space_contains_one_side_and_cannot_be_sampled() {
        let h = Region::HalfSpace {
            point: Vec3::new(0.0, 0.0, 1.0),
            normal: Vec3::new(0.0, 0.0, -2.0),
        };
        assert!(h.contains(Vec3::new(5.0, -3.0, 0.5)));
        assert!(!h.contains(Vec3::new(0.0, 0.0, 1.0)));
        assert!(!h.contains(Vec3::new(0.0, 0.0, 1.5)));
        assert!(!h.is_bounded() && h.volume().is_infinite());
        assert!(h.sample(&mut Rng::new(1), 0.0).is_none());
    }

    #[test]
    fn box_and_cylinder_volumes_match_the_formulas() {
        let b = Region::Box {
            min: Vec3::zeros(),
            max: Vec3::new(0.1, 0.2, 0.3),
        };
        assert!((b.volume() - 0.006).abs() < 1e-15);
        let c = Region::Cylinder {
            a: Vec3::zeros(),
            b: Vec3::new(3.0, 4.0, 0.0),
            radius: 0.5,
        };
        assert!((c.volume() - std::f64::consts::PI * 0.25 * 5.0).abs() < 1e-12);
    }
}
