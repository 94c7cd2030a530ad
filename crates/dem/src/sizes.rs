//! Particle-size distributions ([`SizeDistribution`]): the one sampler of
//! diameters for particles placed at the start and particles inserted during
//! a run.
//!
//! [`SizeDistribution::SieveCurve`] is a sieve curve: mass fraction passing
//! versus diameter, linear between the given points. Diameters are drawn so
//! that the *mass* of the inserted particles follows the curve: within a
//! segment the mass density is uniform in `d`, hence the number density is
//! proportional to `d^-3`, sampled exactly by inversion. The other
//! distributions are number distributions (each particle's diameter drawn
//! independently from them).

use crate::error::{ensure, inserter_error, positive, DemError};
use ifprs_core::math::sphere_volume;
use ifprs_core::rng::Rng;
use ifprs_core::Real;

/// Particle size distribution (diameters in metres).
#[derive(Clone, Debug, PartialEq)]
pub enum SizeDistribution {
    /// All particles of this diameter.
    Constant(Real),
    /// Uniform in `[min, max]`.
    Uniform {
        /// Smallest diameter.
        min: Real,
        /// Largest diameter.
        max: Real,
    },
    /// Normal, truncated to `[min, max]` (rejection sampling).
    Normal {
        /// Mean diameter.
        mean: Real,
        /// Standard deviation.
        std_dev: Real,
        /// Lower truncation.
        min: Real,
        /// Upper truncation.
        max: Real,
    },
    /// Log-normal: `ln d ~ N(ln median, sigma^2)`, truncated to `[min, max]`.
    LogNormal {
        /// Median diameter.
        median: Real,
        /// Standard deviation of `ln d`.
        sigma: Real,
        /// Lower truncation.
        min: Real,
        /// Upper truncation.
        max: Real,
    },
    /// Sieve curve: `(d, mass fraction passing)` points, increasing in both,
    /// the first fraction 0 and the last 1.
    SieveCurve(Vec<(Real, Real)>),
}

impl SizeDistribution {
    /// Largest diameter that can be drawn [m].
    pub fn max_diameter(&self) -> Real {
        match self {
            SizeDistribution::Constant(d) => *d,
            SizeDistribution::Uniform { max, .. }
            | SizeDistribution::Normal { max, .. }
            | SizeDistribution::LogNormal { max, .. } => *max,
            SizeDistribution::SieveCurve(t) => t.last().map_or(0.0, |p| p.0),
        }
    }

    /// Mean particle volume [m^3]: exact for a constant diameter, otherwise
    /// the mean of 20,000 draws with a fixed seed (the same number every call).
    pub fn mean_volume(&self) -> Real {
        if let SizeDistribution::Constant(d) = self {
            return sphere_volume(*d);
        }
        let mut rng = Rng::new(0x5EED);
        let n = 20_000;
        (0..n)
            .map(|_| sphere_volume(self.sample(&mut rng)))
            .sum::<Real>()
            / n as Real
    }

    /// Draws one diameter [m].
    pub fn sample(&self, rng: &mut Rng) -> Real {
        match self {
            SizeDistribution::Constant(d) => *d,
            SizeDistribution::Uniform { min, max } => rng.uniform_in(*min, *max),
            SizeDistribution::Normal {
                mean,
                std_dev,
                min,
                max,
            } => truncated(rng, *min, *max, *mean, |n| mean + std_dev * n),
            SizeDistribution::LogNormal {
                median,
                sigma,
                min,
                max,
            } => truncated(rng, *min, *max, *median, |n| median * (sigma * n).exp()),
            SizeDistribution::SieveCurve(t) => {
                // Number weight of segment k: dF/dd * integral d^-3 dd.
                let seg = |k: usize| -> Real {
                    let ((d0, f0), (d1, f1)) = (t[k], t[k + 1]);
                    if f1 <= f0 {
                        0.0
                    } else {
                        (f1 - f0) / (d1 - d0) * 0.5 * (1.0 / (d0 * d0) - 1.0 / (d1 * d1))
                    }
                };
                let total: Real = (0..t.len() - 1).map(seg).sum();
                let mut u = rng.uniform() * total;
                let mut k = 0;
                while k + 2 < t.len() && u >= seg(k) {
                    u -= seg(k);
                    k += 1;
                }
                let (d0, d1) = (t[k].0, t[k + 1].0);
                let v = rng.uniform();
                let inv2 = 1.0 / (d0 * d0) - v * (1.0 / (d0 * d0) - 1.0 / (d1 * d1));
                (1.0 / inv2.sqrt()).clamp(d0, d1)
            }
        }
    }

    /// Checks the distribution's numbers (errors name inserter `index`).
    pub(crate) fn validate(&self, index: usize) -> Result<(), DemError> {
        let bad = inserter_error(index);
        let range = |min: Real, max: Real| -> Result<(), DemError> {
            ensure!(positive(min), bad("sizes.min", min, "finite and > 0 m"));
            ensure!(
                max.is_finite() && max >= min,
                bad("sizes.max", max, "finite and >= min")
            );
            Ok(())
        };
        match self {
            SizeDistribution::Constant(d) => {
                ensure!(positive(*d), bad("sizes.diameter", *d, "finite and > 0 m"))
            }
            SizeDistribution::Uniform { min, max } => range(*min, *max)?,
            SizeDistribution::Normal {
                mean,
                std_dev,
                min,
                max,
            } => {
                range(*min, *max)?;
                ensure!(
                    positive(*mean),
                    bad("sizes.mean", *mean, "finite and > 0 m")
                );
                ensure!(
                    std_dev.is_finite() && *std_dev >= 0.0,
                    bad("sizes.std_dev", *std_dev, "finite and >= 0 m")
                );
            }
            SizeDistribution::LogNormal {
                median,
                sigma,
                min,
                max,
            } => {
                range(*min, *max)?;
                ensure!(
                    positive(*median),
                    bad("sizes.median", *median, "finite and > 0 m")
                );
                ensure!(
                    sigma.is_finite() && *sigma >= 0.0,
                    bad("sizes.sigma", *sigma, "finite and >= 0")
                );
            }
            SizeDistribution::SieveCurve(t) => {
                ensure!(
                    t.len() >= 2,
                    bad("sizes.sieve_curve.len()", t.len() as Real, ">= 2 points")
                );
                ensure!(
                    positive(t[0].0),
                    bad("sizes.sieve_curve d", t[0].0, "finite and > 0 m")
                );
                for w in t.windows(2) {
                    ensure!(
                        w[1].0.is_finite() && w[1].0 > w[0].0,
                        bad("sizes.sieve_curve d", w[1].0, "increasing")
                    );
                    ensure!(
                        w[1].1.is_finite() && w[1].1 >= w[0].1,
                        bad("sizes.sieve_curve fraction", w[1].1, "non-decreasing")
                    );
                }
                ensure!(
                    t[0].1 == 0.0,
                    bad("sizes.sieve_curve first fraction", t[0].1, "0")
                );
                let last = t[t.len() - 1].1;
                ensure!(
                    last == 1.0,
                    bad("sizes.sieve_curve last fraction", last, "1")
                );
            }
        }
        Ok(())
    }
}

/// A draw `of(n)` of a standard normal `n`, truncated to `[min, max]` by rejection
/// (after 10,000 rejections: `centre` clamped to the range).
fn truncated(rng: &mut Rng, min: Real, max: Real, centre: Real, of: impl Fn(Real) -> Real) -> Real {
    for _ in 0..10_000 {
        let d = of(rng.normal());
        if d >= min && d <= max {
            return d;
        }
    }
    centre.clamp(min, max)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sieve_curve_sampling_reproduces_the_mass_fractions() {
        let curve = vec![(0.008, 0.0), (0.012, 0.3), (0.016, 1.0)];
        let dist = SizeDistribution::SieveCurve(curve);
        dist.validate(0).unwrap();
        let mut rng = Rng::new(5);
        let (mut below, mut total) = (0.0, 0.0);
        for _ in 0..200_000 {
            let d: Real = dist.sample(&mut rng);
            assert!((0.008..=0.016).contains(&d));
            let m = d * d * d;
            total += m;
            if d < 0.012 {
                below += m;
            }
        }
        // Mass fraction passing 12 mm should be 0.3 (sampling error ~0.2 %).
        assert!((below / total - 0.3).abs() < 0.005, "{}", below / total);
    }

    #[test]
    fn truncated_distributions_stay_in_range_and_have_the_right_centre() {
        let mut rng = Rng::new(1);
        let n = SizeDistribution::Normal {
            mean: 0.014,
            std_dev: 0.002,
            min: 0.012,
            max: 0.016,
        };
        let l = SizeDistribution::LogNormal {
            median: 0.01,
            sigma: 0.3,
            min: 0.005,
            max: 0.02,
        };
        let mut sn = 0.0;
        let mut ln = Vec::new();
        for _ in 0..20_000 {
            let a = n.sample(&mut rng);
            assert!((0.012..=0.016).contains(&a));
            sn += a;
            let b = l.sample(&mut rng);
            assert!((0.005..=0.02).contains(&b));
            ln.push(b);
        }
        assert!((sn / 20_000.0 - 0.014).abs() < 5e-5);
        ln.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert!((ln[10_000] / 0.01 - 1.0).abs() < 0.02);
    }

    #[test]
    fn bad_distributions_are_rejected() {
        let bad = [
            SizeDistribution::Constant(0.0),
            SizeDistribution::Uniform {
                min: 0.02,
                max: 0.01,
            },
            SizeDistribution::SieveCurve(vec![(0.01, 0.0)]),
            SizeDistribution::SieveCurve(vec![(0.01, 0.0), (0.02, 0.9)]),
            SizeDistribution::SieveCurve(vec![(0.02, 0.0), (0.01, 1.0)]),
        ];
        for d in bad {
            assert!(
                matches!(d.validate(0), Err(DemError::InvalidInserter { .. })),
                "{d:?}"
            );
        }
    }
}
