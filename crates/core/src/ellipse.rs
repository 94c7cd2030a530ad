//! The cross-section of an elliptic pipe: an ellipse `(x/a)^2 + (y/b)^2 = 1`
//! with its closest point to any point of its plane ([`Ellipse::closest`]),
//! the one routine the fluid's cut cells and the DEM's wall contacts share, so
//! both see the same wall.
//!
//! The closest point follows Eberly, *Distance from a point to an ellipse, an
//! ellipsoid, or a hyperellipsoid* (Geometric Tools, 2013): in the first
//! quadrant with `e0 >= e1`, the closest point is
//! `x_i = r_i y_i / (s + r_i)` with `r_0 = (e0/e1)^2`, `r_1 = 1`, where `s` is
//! the one root of `F(s) = (r_0 z_0 / (s + r_0))^2 + (z_1 / (s + 1))^2 - 1`
//! (`z_i = y_i / e_i`) in `[z_1 - 1, |(r_0 z_0, z_1)| - 1]`. `F` is convex and
//! decreasing there, so Newton's method from a point left of the root rises
//! monotonically to it: outside (`F(0) > 0`) from `max(0, |(r_0 z_0, z_1)| - r_0)`,
//! a lower bound of the root within `r_0 - 1` of it however far the point; from one Newton
//! step off `s = 0` inside (that step lands left of the root), so a point near
//! the wall needs a few steps; each step is kept inside the bracket (a
//! bisection where rounding would leave it), and a point on an axis has the
//! closed forms of the paper.

use crate::math::Real;

/// An ellipse centred at the origin with semi-axis `a` along x and `b` along y [m].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipse {
    /// Semi-axis along x [m], > 0.
    pub a: Real,
    /// Semi-axis along y [m], > 0.
    pub b: Real,
}

impl Ellipse {
    /// The ellipse with semi-axes `a` (x) and `b` (y).
    pub fn new(a: Real, b: Real) -> Ellipse {
        Ellipse { a, b }
    }

    /// Area `pi a b` [m^2].
    pub fn area(&self) -> Real {
        std::f64::consts::PI * self.a * self.b
    }

    /// True when `(x, y)` is inside or on the ellipse.
    pub fn contains(&self, x: Real, y: Real) -> bool {
        let (u, v) = (x / self.a, y / self.b);
        u * u + v * v <= 1.0
    }

    /// The point of the ellipse closest to `(x, y)` (inside or outside).
    pub fn closest(&self, x: Real, y: Real) -> (Real, Real) {
        if self.a >= self.b {
            let (q0, q1) = first_quadrant(self.a, self.b, x.abs(), y.abs());
            (q0.copysign(x), q1.copysign(y))
        } else {
            let (q0, q1) = first_quadrant(self.b, self.a, y.abs(), x.abs());
            (q1.copysign(x), q0.copysign(y))
        }
    }

    /// Signed distance of `(x, y)` from the ellipse [m]: negative inside.
    pub fn signed_distance(&self, x: Real, y: Real) -> Real {
        let (qx, qy) = self.closest(x, y);
        let d = ((x - qx) * (x - qx) + (y - qy) * (y - qy)).sqrt();
        if self.contains(x, y) {
            -d
        } else {
            d
        }
    }

    /// Unit outward normal of the ellipse at its point `(qx, qy)`.
    pub fn normal_at(&self, qx: Real, qy: Real) -> (Real, Real) {
        let (nx, ny) = (qx / (self.a * self.a), qy / (self.b * self.b));
        let l = nx.hypot(ny);
        (nx / l, ny / l)
    }
}

/// Closest point for `y0, y1 >= 0` and `e0 >= e1 > 0`.
fn first_quadrant(e0: Real, e1: Real, y0: Real, y1: Real) -> (Real, Real) {
    if y1 > 0.0 {
        if y0 > 0.0 {
            let (z0, z1) = (y0 / e0, y1 / e1);
            let g = z0 * z0 + z1 * z1 - 1.0;
            if g == 0.0 {
                return (y0, y1);
            }
            let r0 = (e0 / e1) * (e0 / e1);
            let s = root(r0, z0, z1, g);
            let x0 = r0 * y0 / (s + r0);
            // Near the major axis inside the cusp s -> -1 and y1 / (s + 1) loses every
            // digit to cancellation: there the point of the ellipse above x0 is exact.
            let x1 = if s + 1.0 < 1e-3 {
                e1 * (1.0 - (x0 / e0) * (x0 / e0)).max(0.0).sqrt()
            } else {
                y1 / (s + 1.0)
            };
            (x0, x1)
        } else {
            (0.0, e1)
        }
    } else {
        // on the major axis: the evolute's cusp at (e0^2 - e1^2) / e0
        let (numer, denom) = (e0 * y0, e0 * e0 - e1 * e1);
        if numer < denom {
            let t = numer / denom;
            (e0 * t, e1 * (1.0 - t * t).max(0.0).sqrt())
        } else {
            (e0, 0.0)
        }
    }
}

/// The root of `F(s)` (module docs) for `z0, z1 > 0`, `g = F`'s sign at 0.
fn root(r0: Real, z0: Real, z1: Real, g: Real) -> Real {
    let n0 = r0 * z0;
    let f = |s: Real| {
        let (i0, i1) = (1.0 / (s + r0), 1.0 / (s + 1.0));
        let (a, b) = (n0 * i0, z1 * i1);
        let (a2, b2) = (a * a, b * b);
        (a2 + b2 - 1.0, -2.0 * (a2 * i0 + b2 * i1))
    };
    // F(z1 - 1) >= 0 >= F(|(n0, z1)| - 1); F(0) = g, so the root is below 0
    // inside (g < 0) and above it outside. Start left of the root and near
    // it: at 0 outside; inside, one Newton step from 0 (the tangent of a convex
    // decreasing function meets zero left of the root).
    // Outside, also F(s) >= (n0^2 + z1^2) / (s + r0)^2 - 1 (r0 >= 1), so the root
    // is at least |(n0, z1)| - r0: a bracket of width r0 - 1 however far the point.
    let mut lo = z1 - 1.0;
    let mut hi = if g < 0.0 {
        0.0
    } else {
        (n0 * n0 + z1 * z1).sqrt() - 1.0
    };
    let mut s = if g > 0.0 {
        lo = ((n0 * n0 + z1 * z1).sqrt() - r0).max(0.0);
        lo
    } else {
        let (f0, d0) = f(0.0);
        (-f0 / d0).max(lo)
    };
    for _ in 0..200 {
        let (fs, ds) = f(s);
        if fs == 0.0 {
            return s;
        }
        if fs > 0.0 {
            lo = s;
        } else {
            hi = s;
        }
        let newton = s - fs / ds;
        if newton == s {
            return s; // converged: the step is below the last bit
        }
        let next = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if next == s || hi - lo <= Real::EPSILON * (1.0 + lo.abs()) {
            return next;
        }
        s = next;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: the closest of 50k points spread over the ellipse.
    fn brute(e: &Ellipse, x: Real, y: Real) -> Real {
        (0..50_000)
            .map(|k| {
                let t = k as Real / 50_000.0 * std::f64::consts::TAU;
                (x - e.a * t.cos()).hypot(y - e.b * t.sin())
            })
            .fold(Real::INFINITY, Real::min)
    }

    #[test]
    fn the_closest_point_lies_on_the_ellipse_along_its_normal_and_beats_every_other_point() {
        let mut rng = crate::rng::Rng::new(4);
        for e in [
            Ellipse::new(0.08, 0.045),
            Ellipse::new(0.03, 0.07),
            Ellipse::new(1.0, 1.0),
        ] {
            for _ in 0..100 {
                let (x, y) = (
                    rng.uniform_in(-2.0, 2.0) * e.a,
                    rng.uniform_in(-2.0, 2.0) * e.b,
                );
                let (qx, qy) = e.closest(x, y);
                // on the ellipse
                let on = (qx / e.a).powi(2) + (qy / e.b).powi(2) - 1.0;
                assert!(on.abs() < 1e-12, "{on}");
                // p - q along the normal at q
                let (nx, ny) = e.normal_at(qx, qy);
                let (dx, dy) = (x - qx, y - qy);
                assert!((dx * ny - dy * nx).abs() < 1e-12 * (1.0 + dx.hypot(dy)) / e.a.min(e.b));
                // no sampled point of the ellipse is closer: the root is the global minimum, not
                // another foot of a normal (those are farther by a finite amount)
                let d = dx.hypot(dy);
                assert!(d <= brute(&e, x, y) + 1e-12, "{x} {y}");
            }
        }
    }

    #[test]
    fn points_a_rounding_error_off_the_major_axis_get_the_closed_form_of_the_axis() {
        // inside the cusp (x < (a^2 - b^2) / a): the foot is off the axis, where y1 / (s + 1)
        // would cancel; the distance must not jump between y = 0 and y = 1e-30
        let e = Ellipse::new(0.08, 0.045);
        let on_axis = e.signed_distance(0.04, 0.0);
        for y in [1e-12, 1e-16, 1e-17, 1e-18, 1e-30, -1e-17] {
            let d = e.signed_distance(0.04, y);
            assert!(
                (d - on_axis).abs() < 1e-9,
                "y = {y:e}: {d} against {on_axis}"
            );
            let (qx, qy) = e.closest(0.04, y);
            assert!(((qx / e.a).powi(2) + (qy / e.b).powi(2) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn a_circle_gives_the_radial_projection_and_axis_points_the_closed_forms() {
        let c = Ellipse::new(0.06, 0.06);
        let (qx, qy) = c.closest(0.01, -0.02);
        let r = 0.01f64.hypot(0.02);
        assert!((qx - 0.06 * 0.01 / r).abs() < 1e-15 && (qy + 0.06 * 0.02 / r).abs() < 1e-15);
        assert!((c.signed_distance(0.01, -0.02) + (0.06 - r)).abs() < 1e-15);
        let e = Ellipse::new(2.0, 1.0);
        // on the major axis inside the cusp (x < (a^2 - b^2)/a = 1.5): off the axis
        let (qx, qy) = e.closest(1.0, 0.0);
        assert!((qx - 4.0 / 3.0).abs() < 1e-15 && (qy - (1.0 - 4.0 / 9.0f64).sqrt()).abs() < 1e-15);
        assert_eq!(e.closest(1.8, 0.0), (2.0, 0.0));
        assert_eq!(e.closest(0.0, -0.3), (0.0, -1.0));
        assert_eq!(e.closest(0.0, 0.0), (0.0, 1.0));
        assert!((e.signed_distance(0.0, 0.0) + 1.0).abs() < 1e-15);
        assert!((e.signed_distance(3.0, 0.0) - 1.0).abs() < 1e-15);
    }
}
