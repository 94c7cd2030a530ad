//! Solid geometry as signed-distance functions.
//!
//! Owns the [`Sdf`] trait, the shipped shapes ([`PipeInterior`], [`Cylinder`],
//! [`BoxShape`], [`HalfSpace`], [`Sphere`], [`AllFluid`], [`FnSdf`] for a user
//! closure) and the set operations ([`Union`], [`Intersection`],
//! [`Complement`], [`Difference`]).
//!
//! **Sign convention**: `distance(p) < 0` in fluid, `> 0` in solid, `0` on the
//! wall. Every shape describes the *fluid region* it encloses: a
//! `PipeInterior` is the water inside a pipe, a `BoxShape` the water in a
//! tank. A solid object is the [`Complement`] of its shape.
//!
//! The cut-cell conversion ([`crate::geometry`]) relies on `|distance|`
//! being a lower bound of the true distance to the wall (1-Lipschitz): exact
//! SDFs and their min/max combinations satisfy that; a user closure must too.
//! It must not know about grids or cells.

use ifprs_core::ellipse::Ellipse;
use ifprs_core::{Real, Vec3};
use std::sync::Arc;

/// A signed distance to the fluid boundary [m]: negative in fluid, positive in
/// solid. Must be 1-Lipschitz (`|d(p) - d(q)| <= |p - q|`).
pub trait Sdf: Send + Sync {
    /// Signed distance of `p` [m] to the wall; `< 0` in fluid.
    fn distance(&self, p: Vec3) -> Real;
}

impl<T: Sdf + ?Sized> Sdf for Arc<T> {
    fn distance(&self, p: Vec3) -> Real {
        (**self).distance(p)
    }
}
impl<T: Sdf + ?Sized> Sdf for Box<T> {
    fn distance(&self, p: Vec3) -> Real {
        (**self).distance(p)
    }
}
impl<T: Sdf + ?Sized> Sdf for &T {
    fn distance(&self, p: Vec3) -> Real {
        (**self).distance(p)
    }
}

/// Everything is fluid (distance = -infinity).
#[derive(Clone, Copy, Debug, Default)]
pub struct AllFluid;
impl Sdf for AllFluid {
    fn distance(&self, _p: Vec3) -> Real {
        Real::NEG_INFINITY
    }
}

/// The fluid inside a straight circular pipe of `radius` [m] along the segment
/// `start -> end` (any direction). A *closed* end caps the fluid region with a
/// flat disc; an *open* end lets the region continue along the axis beyond it
/// (use that where the pipe leaves the domain, so the domain face is the
/// opening). A pipe mouth inside a tank is modelled as a closed end unioned
/// with the tank: see [`crate::cases::ifp_scene`].
#[derive(Clone, Debug)]
pub struct PipeInterior {
    start: Vec3,
    axis: Vec3,
    length: Real,
    radius: Real,
    closed_start: bool,
    closed_end: bool,
}

impl PipeInterior {
    /// Pipe from `start` to `end` [m] with inner `radius` [m], both ends closed.
    pub fn new(start: Vec3, end: Vec3, radius: Real) -> PipeInterior {
        let d = end - start;
        let length = d.norm();
        let axis = if length > 0.0 { d / length } else { Vec3::new(0.0, 0.0, 1.0) };
        PipeInterior { start, axis, length, radius, closed_start: true, closed_end: true }
    }
    /// Chooses which ends are closed (capped).
    pub fn closed_ends(mut self, start: bool, end: bool) -> PipeInterior {
        self.closed_start = start;
        self.closed_end = end;
        self
    }
    /// Unit axis direction.
    pub fn axis(&self) -> Vec3 {
        self.axis
    }
}

impl Sdf for PipeInterior {
    fn distance(&self, p: Vec3) -> Real {
        let q = p - self.start;
        let t = q.dot(&self.axis);
        let r = (q - self.axis * t).norm();
        capped(r - self.radius, t, self.length, self.closed_start, self.closed_end)
    }
}

/// The signed distance of a prism (pipe) from its cross-section's signed
/// distance `dr` at axial position `t` in `[0, length]`, with closed ends as flat discs.
#[inline]
fn capped(dr: Real, t: Real, length: Real, closed_start: bool, closed_end: bool) -> Real {
    let mut da = Real::NEG_INFINITY;
    if closed_start {
        da = da.max(-t);
    }
    if closed_end {
        da = da.max(t - length);
    }
    if da == Real::NEG_INFINITY {
        return dr;
    }
    let outside = (dr.max(0.0).powi(2) + da.max(0.0).powi(2)).sqrt();
    outside + dr.max(da).min(0.0)
}

/// The fluid inside a straight pipe of elliptic cross-section: semi-axis
/// `a` along `major` (made perpendicular to the axis), `b` across it; ends as
/// in [`PipeInterior`]. The in-plane distance is exact (the closest point of
/// [`Ellipse`], shared with the DEM's elliptic pipe wall).
#[derive(Clone, Debug)]
pub struct EllipticPipeInterior {
    start: Vec3,
    axis: Vec3,
    u: Vec3,
    v: Vec3,
    length: Real,
    ellipse: Ellipse,
    closed_start: bool,
    closed_end: bool,
}

impl EllipticPipeInterior {
    /// Pipe from `start` to `end` [m] with semi-axes `a` along `major` and
    /// `b` across [m], both ends closed. `None` when `major` is (nearly)
    /// parallel to the axis or a length is not positive.
    pub fn new(start: Vec3, end: Vec3, a: Real, b: Real, major: Vec3) -> Option<EllipticPipeInterior> {
        let d = end - start;
        let length = d.norm();
        if !(length > 0.0 && a > 0.0 && b > 0.0) {
            return None;
        }
        let axis = d / length;
        let along = major - axis * major.dot(&axis);
        if !(along.norm() > 1e-9 * major.norm()) {
            return None;
        }
        let u = along.normalize();
        let v = axis.cross(&u);
        Some(EllipticPipeInterior {
            start,
            axis,
            u,
            v,
            length,
            ellipse: Ellipse::new(a, b),
            closed_start: true,
            closed_end: true,
        })
    }
    /// Chooses which ends are closed (capped).
    pub fn closed_ends(mut self, start: bool, end: bool) -> EllipticPipeInterior {
        self.closed_start = start;
        self.closed_end = end;
        self
    }
}

impl Sdf for EllipticPipeInterior {
    fn distance(&self, p: Vec3) -> Real {
        let q = p - self.start;
        let t = q.dot(&self.axis);
        let dr = self.ellipse.signed_distance(q.dot(&self.u), q.dot(&self.v));
        capped(dr, t, self.length, self.closed_start, self.closed_end)
    }
}

/// A capped solid-or-fluid cylinder shape: identical to a [`PipeInterior`] with
/// both ends closed (the fluid is inside). Use [`Complement`] for a solid rod.
pub type Cylinder = PipeInterior;

/// The fluid inside an axis-aligned box `[lo, hi]` [m].
#[derive(Clone, Copy, Debug)]
pub struct BoxShape {
    /// Lower corner [m].
    pub lo: Vec3,
    /// Upper corner [m].
    pub hi: Vec3,
}

impl BoxShape {
    /// Box from its corners [m].
    pub fn new(lo: Vec3, hi: Vec3) -> BoxShape {
        BoxShape { lo, hi }
    }
}

impl Sdf for BoxShape {
    fn distance(&self, p: Vec3) -> Real {
        let c = 0.5 * (self.lo + self.hi);
        let h = 0.5 * (self.hi - self.lo);
        let q = (p - c).abs() - h;
        let outside = Vec3::new(q.x.max(0.0), q.y.max(0.0), q.z.max(0.0)).norm();
        outside + q.x.max(q.y).max(q.z).min(0.0)
    }
}

/// The fluid on one side of a plane: fluid where `(p - point) . normal < 0`
/// (`normal` points into the solid).
#[derive(Clone, Copy, Debug)]
pub struct HalfSpace {
    point: Vec3,
    normal: Vec3,
}

impl HalfSpace {
    /// Half-space through `point` [m] whose unit `normal` (normalised here)
    /// points into the solid.
    pub fn new(point: Vec3, normal: Vec3) -> HalfSpace {
        HalfSpace { point, normal: normal.normalize() }
    }
}

impl Sdf for HalfSpace {
    fn distance(&self, p: Vec3) -> Real {
        (p - self.point).dot(&self.normal)
    }
}

/// The fluid inside a sphere (use [`Complement`] for a solid ball).
#[derive(Clone, Copy, Debug)]
pub struct Sphere {
    /// Centre [m].
    pub center: Vec3,
    /// Radius [m].
    pub radius: Real,
}

impl Sdf for Sphere {
    fn distance(&self, p: Vec3) -> Real {
        (p - self.center).norm() - self.radius
    }
}

/// Fluid where either operand is fluid: `min(a, b)`.
pub struct Union<A, B>(pub A, pub B);
impl<A: Sdf, B: Sdf> Sdf for Union<A, B> {
    fn distance(&self, p: Vec3) -> Real {
        self.0.distance(p).min(self.1.distance(p))
    }
}

/// Fluid where both operands are fluid: `max(a, b)`.
pub struct Intersection<A, B>(pub A, pub B);
impl<A: Sdf, B: Sdf> Sdf for Intersection<A, B> {
    fn distance(&self, p: Vec3) -> Real {
        self.0.distance(p).max(self.1.distance(p))
    }
}

/// Swaps fluid and solid: `-a`.
pub struct Complement<A>(pub A);
impl<A: Sdf> Sdf for Complement<A> {
    fn distance(&self, p: Vec3) -> Real {
        -self.0.distance(p)
    }
}

/// Fluid of `a` with the fluid region of `b` turned solid: `max(a, -b)`
/// (e.g. a tank minus the space taken by a pipe wall).
pub struct Difference<A, B>(pub A, pub B);
impl<A: Sdf, B: Sdf> Sdf for Difference<A, B> {
    fn distance(&self, p: Vec3) -> Real {
        self.0.distance(p).max(-self.1.distance(p))
    }
}

/// A user closure as an [`Sdf`] (it must be 1-Lipschitz and negative in fluid).
pub struct FnSdf<F>(pub F);
impl<F: Fn(Vec3) -> Real + Send + Sync> Sdf for FnSdf<F> {
    fn distance(&self, p: Vec3) -> Real {
        (self.0)(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ifprs_core::rng::Rng;

    fn v(x: Real, y: Real, z: Real) -> Vec3 {
        Vec3::new(x, y, z)
    }

    #[test]
    fn pipe_distance_inside_outside_and_caps() {
        let p = PipeInterior::new(v(0.0, 0.0, 0.0), v(0.0, 0.0, 2.0), 0.5);
        assert!((p.distance(v(0.0, 0.0, 1.0)) + 0.5).abs() < 1e-15);
        assert!((p.distance(v(1.0, 0.0, 1.0)) - 0.5).abs() < 1e-15);
        assert!((p.distance(v(0.0, 0.0, 2.5)) - 0.5).abs() < 1e-15);
        assert!((p.distance(v(0.0, 0.0, 1.9)) + 0.1).abs() < 1e-12);
        // corner: distance to the rim circle
        assert!((p.distance(v(1.5, 0.0, 3.0)) - (2.0 as Real).sqrt()).abs() < 1e-12);
        // open end: no cap
        let q = p.clone().closed_ends(true, false);
        assert!((q.distance(v(0.0, 0.0, 10.0)) + 0.5).abs() < 1e-12);
    }

    #[test]
    fn shapes_are_lipschitz_and_sign_convention_holds() {
        let tank = BoxShape::new(v(-1.0, -1.0, -1.0), v(1.0, 1.0, 1.0));
        let pipe = PipeInterior::new(v(0.0, 0.0, 0.0), v(1.0, 0.3, 2.0), 0.2);
        let s = Union(pipe, Difference(tank, Sphere { center: v(0.5, 0.5, 0.5), radius: 0.2 }));
        let mut rng = Rng::new(5);
        for _ in 0..2000 {
            let p = v(rng.uniform_in(-2.0, 2.0), rng.uniform_in(-2.0, 2.0), rng.uniform_in(-2.0, 3.0));
            let q = p + v(rng.uniform_in(-0.1, 0.1), rng.uniform_in(-0.1, 0.1), rng.uniform_in(-0.1, 0.1));
            assert!((s.distance(p) - s.distance(q)).abs() <= (p - q).norm() * (1.0 + 1e-12));
        }
        assert!(s.distance(v(0.0, 0.0, 0.0)) < 0.0);
        assert!(s.distance(v(0.5, 0.5, 0.5)) > 0.0);
        let hs = HalfSpace::new(v(0.0, 0.0, 1.0), v(0.0, 0.0, 2.0));
        assert!((hs.distance(v(3.0, 4.0, 0.0)) + 1.0).abs() < 1e-15);
        assert!(Complement(hs).distance(v(0.0, 0.0, 0.0)) > 0.0);
        let f = FnSdf(|p: Vec3| p.norm() - 1.0);
        assert!(Intersection(f, AllFluid).distance(v(0.0, 0.0, 0.0)) < 0.0);
    }
}
