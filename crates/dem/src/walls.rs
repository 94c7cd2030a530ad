//! Wall geometry: infinite planes, axis-aligned boxes (particles kept inside,
//! or a solid block), the inside of a finite circular or elliptic pipe with
//! optional flat end caps, and triangle meshes ([`crate::TriMeshWall`]). Each wall carries
//! its own material index ([`WallDef`]).
//!
//! Analytic walls are exact shapes. For a particle centre `p` they produce
//! *hits*: a feature key (which face of the wall), the unit normal `n` from
//! `p` towards the wall surface and the signed distance of `p` from the
//! surface (positive on the side where particles belong). A particle of
//! radius `R` overlaps a feature by `R - dist`. A particle in a concave corner
//! (inside a box corner, at the junction of a pipe and its cap) gets one
//! contact per face, as it should.
//!
//! Pipe features: 0 the cylinder, 1 the cap at `a`, 2 the cap at `b`, 3 and
//! 4 the rim edges of an open end at `a` and `b` (a thin-walled pipe mouth),
//! and `5 + 4 j + k` the four rim edges of the circular pipe's opening `j`
//! ([`PipeOpening`]: a window in the wall, `k` = 0 / 1 its arcs at the lower
//! and upper axial end, 2 / 3 its straight edges at the two azimuths).
//! An elliptic pipe has the same features; its wall point closest to a centre
//! is the exact closest point of the ellipse in the centre's cross-section
//! ([`ifprs_core::ellipse`]), and a rim's closest point is that point on the
//! end's plane (the axial offset is the same for every point of the rim).
//!
//! # The pipe is a thin wall seen from inside
//! The cylinder acts only on particles whose centre is inside it (radial
//! distance `r <= R` from the axis and axial position within `[0, L]`), and a
//! cap only on centres inside the radius on the pipe's side of it. A centre
//! outside the radius is in the space around the pipe (in the inclined fall
//! pipe, the tank around the pipe's immersed end that particles enter through
//! the mouth): the cylinder does not act on it, so it is never pulled into the
//! pipe, and it is not an error at construction. The rim edges of open ends
//! act from every side: beyond the end, and from outside next to the mouth
//! (closest point on the nearer rim), so a particle in the tank that touches
//! the lip bounces off it. A solid outer surface, where one is needed, is
//! another wall (a triangle mesh of the outer surface: meshes are two-sided).
//!
//! # Openings in a pipe wall
//! A [`PipeOpening`] removes the window `s0 <= s <= s1`, `|phi| <= beta` of the
//! cylinder (`s` along the axis from `a`, `phi` the azimuth from the window's
//! centre direction). A centre whose wall point (the closest point of the
//! cylinder) lies in the window feels no cylinder there but the window's rim:
//! the closest point of each of its four edges within reach, one contact per
//! edge (a rock wider than the hole rests on the edges it touches). A corner
//! is counted once: by the straight edge when the centre lies between the
//! arcs along the axis, else by the arc. A centre outside the radius feels
//! the rims too, from outside (a rock that left through the hole bounces off
//! its lip). Where the wall point leaves the window the rim contact that
//! takes over from the cylinder has the same point, normal and distance, so
//! that normal force is continuous across the edge; the other rim edges in
//! reach appear or vanish there, and the tangential spring restarts (a rim
//! has its own history key). Two windows of one pipe must not overlap.

use crate::error::{ensure, DemError};
use crate::mesh::TriMeshWall;
use ifprs_core::ellipse::Ellipse;
use ifprs_core::math::any_perpendicular;
use ifprs_core::{Real, Vec3};

/// Wall shapes. Vectors are in metres; normals need not be unit length.
#[derive(Clone, Debug)]
#[non_exhaustive]
#[allow(clippy::large_enum_variant)] // walls are few; the mesh stays inline for a simple API
pub enum Wall {
    /// Infinite plane through `point`; particles live on the side `normal` points to.
    Plane {
        /// A point of the plane [m].
        point: Vec3,
        /// Normal pointing into the particle side (any non-zero length).
        normal: Vec3,
    },
    /// Axis-aligned box `[min, max]`. `inside = true`: particles are kept inside
    /// (six inward faces); `inside = false`: a solid block particles bounce off.
    Box {
        /// Lower corner [m].
        min: Vec3,
        /// Upper corner [m].
        max: Vec3,
        /// Particles inside (container) or outside (solid block).
        inside: bool,
    },
    /// Inside of the finite circular cylinder with axis from `a` to `b` (any
    /// direction) and inner `radius`, with optional flat end caps. A thin
    /// wall seen from inside: particles whose centre is outside the radius
    /// feel only the rims of open ends (see the module docs).
    Pipe {
        /// Axis start [m].
        a: Vec3,
        /// Axis end [m].
        b: Vec3,
        /// Inner radius [m].
        radius: Real,
        /// Closed at `a`.
        cap_a: bool,
        /// Closed at `b`.
        cap_b: bool,
        /// Windows cut out of the wall (none: a closed wall).
        openings: Vec<PipeOpening>,
    },
    /// Inside of a finite pipe of elliptic cross-section: axis from `a` to
    /// `b`, semi-axis `semi_axes[0]` along `major` (its part perpendicular to
    /// the axis) and `semi_axes[1]` across it, optional flat end caps. The
    /// same thin wall seen from inside as [`Wall::Pipe`] (features, rims);
    /// distances to the ellipse are exact ([`ifprs_core::ellipse`]).
    EllipticPipe {
        /// Axis start [m].
        a: Vec3,
        /// Axis end [m].
        b: Vec3,
        /// Semi-axes [m]: along `major`, and across.
        semi_axes: [Real; 2],
        /// Direction of the first semi-axis (not parallel to the axis).
        major: Vec3,
        /// Closed at `a`.
        cap_a: bool,
        /// Closed at `b`.
        cap_b: bool,
    },
    /// Triangle mesh (e.g. from STL), contacts on either side of each triangle.
    Mesh(TriMeshWall),
}

/// A window cut out of a circular pipe's wall: the part of the cylinder
/// between `along[0]` and `along[1]` metres from the axis start `a`
/// (`0 <= along[0] < along[1] <= |b - a|`) within `half_angle` radians
/// (`0 < half_angle <= pi`) of the azimuth of `toward` (a direction across
/// the axis; its part along the axis is ignored). See the module docs for
/// the contacts at its rim.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PipeOpening {
    /// Axial range from the axis start [m].
    pub along: [Real; 2],
    /// Direction of the window's centre from the axis (not parallel to it).
    pub toward: Vec3,
    /// Half the window's angular width [rad].
    pub half_angle: Real,
}

/// A window of a pipe wall, precomputed: axial range, the centre direction `d`
/// and `w = e x d` (unit, across the axis), the half-angle and its cosine and sine.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Window {
    s0: Real,
    s1: Real,
    d: Vec3,
    w: Vec3,
    beta: Real,
    cos_b: Real,
    sin_b: Real,
}

impl Window {
    /// Whether the wall point at axial position `s` in the unit direction
    /// `rho` from the axis lies in the window.
    #[inline]
    fn contains(&self, s: Real, rho: Vec3) -> bool {
        (self.s0..=self.s1).contains(&s) && rho.dot(&self.d) >= self.cos_b
    }

    /// The contacts of the centre `p` (axial position `s`, unit direction
    /// `rho` from the axis) with the window's four edges on the cylinder of
    /// radius `radius` about the axis `a + s e`: the closest point of each
    /// edge within `reach`, keys `key0 + 0..4` (arcs at `s0`, `s1`; straight
    /// edges at `-beta`, `+beta`; a corner belongs to the arcs).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn rim_hits(
        &self,
        a: Vec3,
        e: Vec3,
        radius: Real,
        p: Vec3,
        s: Real,
        rho: Vec3,
        reach: Real,
        key0: u32,
        f: &mut impl FnMut(WallHit),
    ) {
        let mut hit = |q: Vec3, key: u32| {
            let dv = q - p;
            let dist = dv.norm();
            if dist < reach && dist > 0.0 {
                f(WallHit {
                    key,
                    n: dv / dist,
                    dist,
                });
            }
        };
        // the arcs: the azimuth of `rho` clamped to [-beta, beta]; clamped, the
        // arc's closest point is a corner, which is the straight edge's when
        // the centre lies between the arcs along the axis (the straight edge
        // has a closer point then, and the corner is counted once)
        let (cd, cw) = (rho.dot(&self.d), rho.dot(&self.w));
        let between = self.s0 < s && s < self.s1;
        let straight = self.beta < std::f64::consts::PI;
        let inside_azimuth = cd >= self.cos_b;
        if inside_azimuth || !(between && straight) {
            let arc_dir = if inside_azimuth {
                rho
            } else {
                self.cos_b * self.d + self.sin_b.copysign(cw) * self.w
            };
            hit(a + self.s0 * e + radius * arc_dir, key0);
            hit(a + self.s1 * e + radius * arc_dir, key0 + 1);
        }
        // the straight edges along the axis, strictly between the arcs (a full
        // ring, beta = pi, has none)
        if straight && between {
            let on_axis = a + s * e;
            hit(
                on_axis + radius * (self.cos_b * self.d - self.sin_b * self.w),
                key0 + 2,
            );
            hit(
                on_axis + radius * (self.cos_b * self.d + self.sin_b * self.w),
                key0 + 3,
            );
        }
    }
}

/// The cross-section of a pipe that is not circular: the ellipse in the
/// plane spanned by the unit vectors `u` (its first semi-axis) and `v`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Section {
    u: Vec3,
    v: Vec3,
    ellipse: Ellipse,
}

/// A wall with its material index.
#[derive(Clone, Debug)]
pub struct WallDef {
    /// Geometry.
    pub wall: Wall,
    /// Index into the material table.
    pub material: u32,
}

impl Wall {
    /// This wall made of material `material`.
    pub fn with_material(self, material: u32) -> WallDef {
        WallDef {
            wall: self,
            material,
        }
    }

    /// True for triangle meshes.
    pub fn is_mesh(&self) -> bool {
        matches!(self, Wall::Mesh(_))
    }
}

impl From<Wall> for WallDef {
    /// The wall made of material 0.
    fn from(wall: Wall) -> Self {
        WallDef { wall, material: 0 }
    }
}

/// One contact candidate of a particle centre with an analytic wall.
#[derive(Clone, Copy, Debug)]
pub(crate) struct WallHit {
    /// Feature key (face index).
    pub key: u32,
    /// Unit normal from the particle centre towards the wall surface.
    pub n: Vec3,
    /// Signed distance of the centre from the surface (positive on the particle side) [m].
    pub dist: Real,
}

/// Precomputed analytic wall.
#[derive(Clone, Debug)]
pub(crate) enum Geom {
    Plane {
        p: Vec3,
        n: Vec3,
    },
    Box {
        min: Vec3,
        max: Vec3,
        inside: bool,
    },
    Pipe {
        a: Vec3,
        e: Vec3,
        len: Real,
        /// Circle radius; for an elliptic section the larger semi-axis.
        radius: Real,
        cap_a: bool,
        cap_b: bool,
        perp: Vec3,
        /// `None`: the circle of `radius`.
        section: Option<Section>,
        /// Windows cut out of a circular wall.
        windows: Vec<Window>,
    },
    Mesh,
}

const AXES: [Vec3; 3] = [
    Vec3::new(1.0, 0.0, 0.0),
    Vec3::new(0.0, 1.0, 0.0),
    Vec3::new(0.0, 0.0, 1.0),
];

impl Geom {
    /// Validates `w` (index `index`) and precomputes it.
    pub(crate) fn new(w: &Wall, index: usize) -> Result<Geom, DemError> {
        let bad = |field: &'static str, value: Real, allowed: &'static str| DemError::InvalidWall {
            index,
            field,
            value,
            allowed,
        };
        let finite = |v: &Vec3| v.iter().all(|c| c.is_finite());
        Ok(match w {
            Wall::Plane { point, normal } => {
                ensure!(finite(point), bad("point", point.norm(), "finite"));
                let len = normal.norm();
                ensure!(
                    len.is_finite() && len > 0.0,
                    bad("normal", len, "finite, non-zero length")
                );
                Geom::Plane {
                    p: *point,
                    n: normal / len,
                }
            }
            Wall::Box { min, max, inside } => {
                ensure!(finite(min), bad("min", min.norm(), "finite"));
                ensure!(finite(max), bad("max", max.norm(), "finite"));
                for k in 0..3 {
                    ensure!(
                        max[k] > min[k],
                        bad("max - min", max[k] - min[k], "> 0 on every axis")
                    );
                }
                Geom::Box {
                    min: *min,
                    max: *max,
                    inside: *inside,
                }
            }
            Wall::Pipe {
                a,
                b,
                radius,
                cap_a,
                cap_b,
                openings,
            } => {
                ensure!(finite(a), bad("a", a.norm(), "finite"));
                ensure!(finite(b), bad("b", b.norm(), "finite"));
                ensure!(
                    radius.is_finite() && *radius > 0.0,
                    bad("radius", *radius, "finite and > 0 m")
                );
                let len = (b - a).norm();
                ensure!(len > 0.0, bad("|b - a|", len, "> 0 m"));
                let e = (b - a) / len;
                let mut windows: Vec<Window> = Vec::with_capacity(openings.len());
                for o in openings {
                    let [s0, s1] = o.along;
                    ensure!(
                        s0.is_finite() && s1.is_finite() && 0.0 <= s0 && s0 < s1 && s1 <= len,
                        bad(
                            "openings[].along",
                            s1 - s0,
                            "0 <= along[0] < along[1] <= the pipe's length |b - a|"
                        )
                    );
                    ensure!(
                        o.half_angle.is_finite()
                            && o.half_angle > 0.0
                            && o.half_angle <= std::f64::consts::PI,
                        bad("openings[].half_angle", o.half_angle, "(0, pi] rad")
                    );
                    let across = o.toward - e * o.toward.dot(&e);
                    let l = across.norm();
                    ensure!(
                        finite(&o.toward) && l > 1e-9 * o.toward.norm(),
                        bad(
                            "openings[].toward",
                            l,
                            "finite and not parallel to the axis b - a"
                        )
                    );
                    let d = across / l;
                    // two windows must not overlap: the rims of one would lie in the other's hole
                    for w in &windows {
                        let axial = s0 < w.s1 && w.s0 < s1;
                        let apart = d.dot(&w.d).clamp(-1.0, 1.0).acos();
                        ensure!(
                            !(axial && apart < o.half_angle + w.beta),
                            bad(
                                "openings[]",
                                apart,
                                "windows apart: no two overlap along the axis and in azimuth"
                            )
                        );
                    }
                    windows.push(Window {
                        s0,
                        s1,
                        d,
                        w: e.cross(&d),
                        beta: o.half_angle,
                        cos_b: o.half_angle.cos(),
                        sin_b: o.half_angle.sin(),
                    });
                }
                Geom::Pipe {
                    a: *a,
                    e,
                    len,
                    radius: *radius,
                    cap_a: *cap_a,
                    cap_b: *cap_b,
                    perp: any_perpendicular(e),
                    section: None,
                    windows,
                }
            }
            Wall::EllipticPipe {
                a,
                b,
                semi_axes,
                major,
                cap_a,
                cap_b,
            } => {
                ensure!(finite(a), bad("a", a.norm(), "finite"));
                ensure!(finite(b), bad("b", b.norm(), "finite"));
                for &r in semi_axes {
                    ensure!(
                        r.is_finite() && r > 0.0,
                        bad("semi_axes", r, "finite and > 0 m")
                    );
                }
                let len = (b - a).norm();
                ensure!(len > 0.0, bad("|b - a|", len, "> 0 m"));
                let e = (b - a) / len;
                let along = major - e * major.dot(&e);
                let l = along.norm();
                ensure!(
                    finite(major) && l > 1e-9 * major.norm(),
                    bad("major", l, "finite and not parallel to the axis b - a")
                );
                let u = along / l;
                Geom::Pipe {
                    a: *a,
                    e,
                    len,
                    radius: semi_axes[0].max(semi_axes[1]),
                    cap_a: *cap_a,
                    cap_b: *cap_b,
                    perp: u,
                    section: Some(Section {
                        u,
                        v: e.cross(&u),
                        ellipse: Ellipse::new(semi_axes[0], semi_axes[1]),
                    }),
                    windows: Vec::new(),
                }
            }
            Wall::Mesh(_) => Geom::Mesh,
        })
    }

    /// Calls `f` for every feature whose signed distance from `p` is below `reach`.
    #[inline]
    pub(crate) fn hits(&self, p: Vec3, reach: Real, mut f: impl FnMut(WallHit)) {
        match *self {
            Geom::Plane { p: q, n } => {
                let dist = (p - q).dot(&n);
                if dist < reach {
                    f(WallHit {
                        key: 0,
                        n: -n,
                        dist,
                    });
                }
            }
            Geom::Box {
                min,
                max,
                inside: true,
            } => {
                for k in 0..3 {
                    let lo = p[k] - min[k];
                    if lo < reach {
                        f(WallHit {
                            key: 2 * k as u32,
                            n: -AXES[k],
                            dist: lo,
                        });
                    }
                    let hi = max[k] - p[k];
                    if hi < reach {
                        f(WallHit {
                            key: 2 * k as u32 + 1,
                            n: AXES[k],
                            dist: hi,
                        });
                    }
                }
            }
            Geom::Box {
                min,
                max,
                inside: false,
            } => {
                let q = Vec3::new(
                    p.x.clamp(min.x, max.x),
                    p.y.clamp(min.y, max.y),
                    p.z.clamp(min.z, max.z),
                );
                let dv = q - p;
                let d2 = dv.norm_squared();
                if d2 > 0.0 {
                    let dist = d2.sqrt();
                    if dist < reach {
                        f(WallHit {
                            key: 0,
                            n: dv / dist,
                            dist,
                        });
                    }
                } else {
                    // Centre inside the solid: nearest face.
                    let mut best = (Real::INFINITY, Vec3::zeros());
                    for k in 0..3 {
                        let lo = p[k] - min[k];
                        if lo < best.0 {
                            best = (lo, -AXES[k]);
                        }
                        let hi = max[k] - p[k];
                        if hi < best.0 {
                            best = (hi, AXES[k]);
                        }
                    }
                    f(WallHit {
                        key: 0,
                        n: best.1,
                        dist: -best.0,
                    });
                }
            }
            Geom::Pipe {
                a,
                e,
                len,
                radius,
                cap_a,
                cap_b,
                perp,
                section,
                ref windows,
            } => {
                let ap = p - a;
                let s = ap.dot(&e);
                let radial = ap - s * e;
                // The section seen from the centre's projection: inside or
                // not, the distance to the wall and the unit normal towards
                // it, and (elliptic) the wall's point closest to it from the axis.
                let (inside, wall_dist, wall_n, rim) = match section {
                    None => {
                        let r = radial.norm();
                        let rho = if r > 0.0 { radial / r } else { perp };
                        // the rim point `radius * rho` is formed only where an open end needs it
                        (r <= radius, radius - r, rho, None)
                    }
                    Some(Section { u, v, ellipse }) => {
                        let (x, y) = (radial.dot(&u), radial.dot(&v));
                        let (qx, qy) = ellipse.closest(x, y);
                        let inside = ellipse.contains(x, y);
                        let (dx, dy) = (qx - x, qy - y);
                        let d = dx.hypot(dy);
                        let (nx, ny) = if d > 0.0 {
                            let sign = if inside { 1.0 } else { -1.0 };
                            (sign * dx / d, sign * dy / d)
                        } else {
                            ellipse.normal_at(qx, qy)
                        };
                        (
                            inside,
                            if inside { d } else { -d },
                            nx * u + ny * v,
                            Some(qx * u + qy * v),
                        )
                    }
                };
                let within = (0.0..=len).contains(&s);
                // A wall point in a window: no cylinder there, its rims instead.
                let in_window = within && inside && windows.iter().any(|w| w.contains(s, wall_n));
                // The cylinder and the caps are seen from inside only: the
                // pipe is a thin wall, and a centre outside the radius (or
                // beyond a cap) is in the space around the pipe.
                if within && inside && !in_window {
                    let dist = wall_dist;
                    if dist < reach {
                        f(WallHit {
                            key: 0,
                            n: wall_n,
                            dist,
                        });
                    }
                }
                // Rim edges of open ends: beyond the end from any side, and
                // from outside the radius next to the mouth (the lip seen
                // from the space around the pipe).
                if !within || !inside {
                    let near_a = if within { s <= 0.5 * len } else { s < 0.0 };
                    let (open, end, key) = if near_a {
                        (!cap_a, a, 3)
                    } else {
                        (!cap_b, a + len * e, 4)
                    };
                    if open {
                        let dv = end + rim.unwrap_or_else(|| radius * wall_n) - p;
                        let dist = dv.norm();
                        if dist < reach && dist > 0.0 {
                            f(WallHit {
                                key,
                                n: dv / dist,
                                dist,
                            });
                        }
                    }
                }
                if in_window || (!inside && !windows.is_empty()) {
                    for (j, w) in windows.iter().enumerate() {
                        w.rim_hits(a, e, radius, p, s, wall_n, reach, 5 + 4 * j as u32, &mut f);
                    }
                }
                if inside {
                    if cap_a && s >= 0.0 && s < reach {
                        f(WallHit {
                            key: 1,
                            n: -e,
                            dist: s,
                        });
                    }
                    if cap_b && s <= len && len - s < reach {
                        f(WallHit {
                            key: 2,
                            n: e,
                            dist: len - s,
                        });
                    }
                }
            }
            Geom::Mesh => {}
        }
    }

    /// Smallest signed distance of `p` from any feature (+inf when none applies).
    pub(crate) fn min_signed_distance(&self, p: Vec3) -> Real {
        let mut m = Real::INFINITY;
        self.hits(p, Real::INFINITY, |h| m = m.min(h.dist));
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(g: &Geom, p: Vec3, reach: Real) -> Vec<WallHit> {
        let mut v = Vec::new();
        g.hits(p, reach, |h| v.push(h));
        v
    }

    #[test]
    fn plane_distance_and_normal() {
        let g = Geom::new(
            &Wall::Plane {
                point: Vec3::new(0.0, 0.0, 1.0),
                normal: Vec3::new(0.0, 0.0, 2.0),
            },
            0,
        )
        .unwrap();
        let h = collect(&g, Vec3::new(3.0, 4.0, 1.25), 1.0);
        assert_eq!(h.len(), 1);
        assert!((h[0].dist - 0.25).abs() < 1e-15);
        assert_eq!(h[0].n, Vec3::new(0.0, 0.0, -1.0));
        assert!(collect(&g, Vec3::new(0.0, 0.0, 3.0), 1.0).is_empty());
    }

    #[test]
    fn box_corner_gives_three_faces_inside_and_one_contact_outside() {
        let w = Wall::Box {
            min: Vec3::zeros(),
            max: Vec3::new(1.0, 1.0, 1.0),
            inside: true,
        };
        let g = Geom::new(&w, 0).unwrap();
        assert_eq!(collect(&g, Vec3::new(0.1, 0.1, 0.1), 0.2).len(), 3);
        let w = Wall::Box {
            min: Vec3::zeros(),
            max: Vec3::new(1.0, 1.0, 1.0),
            inside: false,
        };
        let g = Geom::new(&w, 0).unwrap();
        let h = collect(&g, Vec3::new(1.1, 1.1, 0.5), 0.2);
        assert_eq!(h.len(), 1);
        assert!((h[0].dist - 0.02f64.sqrt()).abs() < 1e-12);
        // Inside the solid: negative distance to the nearest face.
        let h = collect(&g, Vec3::new(0.5, 0.5, 0.9), 0.2);
        assert!((h[0].dist + 0.1).abs() < 1e-12);
        assert_eq!(h[0].n, Vec3::new(0.0, 0.0, 1.0));
    }

    #[test]
    fn tilted_pipe_side_and_caps() {
        let a = Vec3::new(0.0, 0.0, 0.0);
        let b = Vec3::new(1.0, 1.0, 0.0);
        let w = Wall::Pipe {
            a,
            b,
            radius: 0.1,
            cap_a: true,
            cap_b: false,
            openings: Vec::new(),
        };
        let g = Geom::new(&w, 0).unwrap();
        let e = (b - a).normalize();
        let side = Vec3::new(0.0, 0.0, 1.0);
        // Near the wall in the middle.
        let p = a + 0.5 * (b - a) + 0.08 * side;
        let h = collect(&g, p, 0.05);
        assert_eq!(h.len(), 1);
        assert!((h[0].dist - 0.02).abs() < 1e-12);
        assert!((h[0].n - side).norm() < 1e-12);
        // Near cap a and the side: two contacts.
        let p = a + 0.01 * e + 0.08 * side;
        assert_eq!(collect(&g, p, 0.05).len(), 2);
        // Outside the pipe radially: no cylinder contact (thin wall seen
        // from inside); the only feature in reach of anything is the open rim.
        assert!(collect(&g, a + 0.5 * e + 0.2 * side, 0.5).is_empty());
        assert!(g.min_signed_distance(a + 0.5 * e + 0.2 * side) > 0.0);
        // Beyond the open end near the rim: rim contact (key 4).
        let p = b + 0.01 * e + 0.095 * side;
        let h = collect(&g, p, 0.05);
        assert_eq!(h.len(), 1);
        assert_eq!(h[0].key, 4);
    }

    /// The pipe hits as they were before the one-sided change, for centres
    /// inside the radius (reference for "inside it is unchanged").
    fn old_inside_hits(g: &Geom, p: Vec3, reach: Real) -> Vec<(u32, Vec3, Real)> {
        let Geom::Pipe {
            a,
            e,
            len,
            radius,
            cap_a,
            cap_b,
            perp,
            section: None,
            ..
        } = *g
        else {
            unreachable!()
        };
        let mut v = Vec::new();
        let ap = p - a;
        let s = ap.dot(&e);
        let radial = ap - s * e;
        let r = radial.norm();
        assert!(r <= radius);
        let rho = if r > 0.0 { radial / r } else { perp };
        if (0.0..=len).contains(&s) {
            if radius - r < reach {
                v.push((0, rho, radius - r));
            }
        } else {
            let (open, end, key) = if s < 0.0 {
                (!cap_a, a, 3)
            } else {
                (!cap_b, a + len * e, 4)
            };
            let dv = end + radius * rho - p;
            if open && dv.norm() < reach && dv.norm() > 0.0 {
                v.push((key, dv / dv.norm(), dv.norm()));
            }
        }
        if cap_a && s < reach {
            v.push((1, -e, s));
        }
        if cap_b && len - s < reach {
            v.push((2, e, len - s));
        }
        v
    }

    #[test]
    fn pipe_inside_is_unchanged_and_outside_feels_only_the_open_rim() {
        use ifprs_core::rng::Rng;
        let a = Vec3::new(0.1, -0.2, 0.3);
        let b = a + Vec3::new(0.6, 0.2, -0.9);
        let radius = 0.06;
        let mut rng = Rng::new(11);
        for (cap_a, cap_b) in [(false, false), (true, false), (false, true), (true, true)] {
            let g = Geom::new(
                &Wall::Pipe {
                    a,
                    b,
                    radius,
                    cap_a,
                    cap_b,
                    openings: Vec::new(),
                },
                0,
            )
            .unwrap();
            let Geom::Pipe { e, len, perp, .. } = g else {
                unreachable!()
            };
            let q = e.cross(&perp);
            for _ in 0..20_000 {
                let s = rng.uniform_in(-0.05, len + 0.05);
                let th = rng.uniform_in(0.0, 2.0 * std::f64::consts::PI);
                let r = rng.uniform_in(0.0, 2.0 * radius);
                let p = a + s * e + r * (th.cos() * perp + th.sin() * q);
                let reach = 0.01;
                let got: Vec<(u32, Vec3, Real)> = collect(&g, p, reach)
                    .iter()
                    .map(|h| (h.key, h.n, h.dist))
                    .collect();
                let within = (0.0..=len).contains(&s);
                if r <= radius && within {
                    // Inside: exactly the hits of the two-sided version.
                    assert_eq!(got, old_inside_hits(&g, p, reach), "inside at s {s}, r {r}");
                } else if r <= radius {
                    // Beyond an end inside the radius: the open rim only.
                    let open = if s < 0.0 { !cap_a } else { !cap_b };
                    assert!(got.len() <= open as usize, "beyond an end: {got:?}");
                } else {
                    // Outside the radius: no cylinder and no cap, never a
                    // negative distance; only the rim of an open end nearby.
                    assert!(
                        got.iter().all(|h| h.0 >= 3 && h.2 > 0.0),
                        "outside: {got:?}"
                    );
                    let end_dist = if s <= 0.5 * len {
                        s.abs()
                    } else {
                        (len - s).abs()
                    };
                    if end_dist > reach || r - radius > reach {
                        assert!(got.is_empty(), "outside, far from the mouth: {got:?}");
                    }
                }
                if r > radius || !within {
                    assert!(g.min_signed_distance(p) > 0.0);
                }
            }
            // The lip seen from outside next to an open mouth: rim contact,
            // the normal towards the rim point.
            let p = b - 0.004 * e + (radius + 0.003) * perp;
            let h = collect(&g, p, 0.01);
            if cap_b {
                assert!(h.is_empty());
            } else {
                assert_eq!(h.len(), 1);
                assert_eq!(h[0].key, 4);
                assert!((h[0].dist - 0.005).abs() < 1e-12);
                assert!((h[0].n - (0.8 * e - 0.6 * perp)).norm() < 1e-9);
            }
        }
    }

    /// The pipe of the opening tests: along +z from the origin, 1 m long,
    /// radius 0.06 m, open at the start, with `openings`.
    fn z_pipe(cap_b: bool, openings: Vec<PipeOpening>) -> Wall {
        Wall::Pipe {
            a: Vec3::zeros(),
            b: Vec3::new(0.0, 0.0, 1.0),
            radius: 0.06,
            cap_a: false,
            cap_b,
            openings,
        }
    }

    /// A pipe along +z (radius 0.06 m, 1 m long) with a window on the +x side:
    /// 0.4-0.6 m along the axis, 30 degrees either side of +x.
    fn windowed_pipe() -> Geom {
        Geom::new(
            &z_pipe(
                true,
                vec![PipeOpening {
                    along: [0.4, 0.6],
                    toward: Vec3::new(2.0, 0.0, 0.5), // its axial part is ignored
                    half_angle: 30f64.to_radians(),
                }],
            ),
            0,
        )
        .unwrap()
    }

    #[test]
    fn a_centre_facing_the_window_feels_its_rims_and_not_the_wall() {
        let g = windowed_pipe();
        // facing the middle of the window, 0.01 m from where the wall was: the
        // nearest rim points are 30 degrees aside (0.030 m) and 0.1 m along the axis
        let p = Vec3::new(0.05, 0.0, 0.5);
        assert!(collect(&g, p, 0.029).is_empty());
        // a rock of 0.24 m reach in the window touches all four edges, each once
        let h = collect(&g, p, 0.2);
        let mut keys: Vec<u32> = h.iter().map(|h| h.key).collect();
        keys.sort_unstable();
        assert_eq!(keys, vec![5, 6, 7, 8], "{h:?}");
        let r = 0.06;
        let arc = (0.1f64 * 0.1 + (r - 0.05f64).powi(2)).sqrt();
        let side = {
            let q = Vec3::new(
                r * 30f64.to_radians().cos(),
                r * 30f64.to_radians().sin(),
                0.5,
            );
            (q - p).norm()
        };
        for hit in &h {
            let want = if hit.key <= 6 { arc } else { side };
            assert!((hit.dist - want).abs() < 1e-12, "{hit:?} against {want}");
            assert!((hit.n.norm() - 1.0).abs() < 1e-12);
        }
        // the rims balance about the window's centre line: no net push along
        // the axis or sideways
        let sum: Vec3 = h.iter().map(|h| h.n).sum();
        assert!(sum.y.abs() < 1e-12 && sum.z.abs() < 1e-12, "{sum:?}");
        // the solid wall opposite the window is there as before
        let p = Vec3::new(-0.05, 0.0, 0.5);
        let h = collect(&g, p, 0.02);
        assert_eq!(h.len(), 1);
        assert_eq!(h[0].key, 0);
        assert!((h[0].dist - 0.01).abs() < 1e-12);
    }

    #[test]
    fn the_contact_is_continuous_across_the_window_edge() {
        let g = windowed_pipe();
        let r = 0.06;
        // across the arc at s = 0.4 facing +x, and across the straight edge at +30 degrees
        let paths: [(fn(Real) -> Vec3, u32); 2] = [
            (|t| Vec3::new(0.055, 0.0, 0.4 + t), 5),
            (
                |t| {
                    let phi = 30f64.to_radians() - t;
                    Vec3::new(0.055 * phi.cos(), 0.055 * phi.sin(), 0.5)
                },
                8,
            ),
        ];
        for (path, key) in paths {
            for t in [1e-6, 1e-9, 1e-12] {
                let outside = collect(&g, path(-t), 0.01);
                let inside = collect(&g, path(t), 0.01);
                assert_eq!(outside.len(), 1);
                assert_eq!(outside[0].key, 0, "on the wall side: the cylinder");
                let rim: Vec<_> = inside.iter().filter(|h| h.key == key).collect();
                assert_eq!(rim.len(), 1, "{inside:?}");
                assert!(
                    inside.iter().all(|h| h.key != 0),
                    "no cylinder in the window"
                );
                assert!(
                    (rim[0].dist - outside[0].dist).abs() < 1e-5 * t.max(1e-9) + 2.0 * t,
                    "{t}"
                );
                assert!(
                    (rim[0].n - outside[0].n).norm() < 100.0 * t.sqrt().max(1e-6),
                    "{t}"
                );
            }
        }
        // a centre straight over a corner region: the corner counts once (on an arc)
        let p = Vec3::new(
            0.055 * 31f64.to_radians().cos(),
            0.055 * 31f64.to_radians().sin(),
            0.399,
        );
        let h = collect(&g, p, 0.01);
        assert_eq!(h.len(), 1, "{h:?}");
        let _ = r;
    }

    #[test]
    fn a_corner_seen_from_outside_is_one_contact_on_either_side_of_the_arc() {
        let g = windowed_pipe();
        // outside the radius, 1 degree beyond the straight edge at +30 degrees, just
        // past the lower arc's axial position (between the arcs) and just before it
        let at = |z: Real| {
            let phi = 31f64.to_radians();
            Vec3::new(0.065 * phi.cos(), 0.065 * phi.sin(), z)
        };
        let between = collect(&g, at(0.4005), 0.01);
        assert_eq!(
            between.iter().map(|h| h.key).collect::<Vec<_>>(),
            vec![8],
            "{between:?}"
        );
        let below = collect(&g, at(0.3995), 0.01);
        assert_eq!(
            below.iter().map(|h| h.key).collect::<Vec<_>>(),
            vec![5],
            "{below:?}"
        );
        // on either side the closest rim point is (nearly) the corner: the distances agree
        assert!((between[0].dist - below[0].dist).abs() < 1e-3);
    }

    #[test]
    fn a_rock_that_left_through_the_window_feels_its_lip_from_outside() {
        let g = windowed_pipe();
        // just outside the radius, next to the window's arc at s = 0.6
        let p = Vec3::new(0.065, 0.0, 0.603);
        let h = collect(&g, p, 0.01);
        assert_eq!(h.len(), 1, "{h:?}");
        assert_eq!(h[0].key, 6);
        assert!((h[0].dist - (0.005f64.powi(2) + 0.003f64.powi(2)).sqrt()).abs() < 1e-12);
        assert!(g.min_signed_distance(p) > 0.0);
        // far from the window outside: nothing
        assert!(collect(&g, Vec3::new(0.065, 0.0, 0.2), 0.01).is_empty());
    }

    #[test]
    fn a_pipe_without_openings_gives_the_hits_it_gave_before() {
        use ifprs_core::rng::Rng;
        // the same pipe with a window far away (at the top, facing -x) gives the
        // same hits as without one everywhere below 0.7 m
        let plain = Geom::new(&z_pipe(true, Vec::new()), 0).unwrap();
        let holed = Geom::new(
            &z_pipe(
                true,
                vec![PipeOpening {
                    along: [0.8, 0.9],
                    toward: Vec3::new(-1.0, 0.0, 0.0),
                    half_angle: 0.5,
                }],
            ),
            0,
        )
        .unwrap();
        let mut rng = Rng::new(5);
        for _ in 0..5000 {
            let p = Vec3::new(
                rng.uniform_in(-0.1, 0.1),
                rng.uniform_in(-0.1, 0.1),
                rng.uniform_in(-0.1, 0.7),
            );
            let a: Vec<_> = collect(&plain, p, 0.02)
                .iter()
                .map(|h| (h.key, h.n, h.dist))
                .collect();
            let b: Vec<_> = collect(&holed, p, 0.02)
                .iter()
                .map(|h| (h.key, h.n, h.dist))
                .collect();
            assert_eq!(a, b, "at {p:?}");
        }
    }

    #[test]
    fn openings_outside_the_pipe_or_of_no_width_are_refused() {
        let pipe = |o: PipeOpening| z_pipe(false, vec![o]);
        let ok = PipeOpening {
            along: [0.2, 0.3],
            toward: Vec3::new(1.0, 0.0, 0.0),
            half_angle: 0.3,
        };
        assert!(Geom::new(&pipe(ok), 0).is_ok());
        for (o, field) in [
            (
                PipeOpening {
                    along: [0.3, 0.2],
                    ..ok
                },
                "openings[].along",
            ),
            (
                PipeOpening {
                    along: [0.2, 1.5],
                    ..ok
                },
                "openings[].along",
            ),
            (
                PipeOpening {
                    half_angle: 0.0,
                    ..ok
                },
                "openings[].half_angle",
            ),
            (
                PipeOpening {
                    half_angle: 4.0,
                    ..ok
                },
                "openings[].half_angle",
            ),
            (
                PipeOpening {
                    toward: Vec3::new(0.0, 0.0, 1.0),
                    ..ok
                },
                "openings[].toward",
            ),
        ] {
            match Geom::new(&pipe(o), 3) {
                Err(DemError::InvalidWall {
                    index: 3, field: f, ..
                }) => assert_eq!(f, field),
                other => panic!("{o:?}: {other:?}"),
            }
        }
        // two windows that overlap are refused; two side by side or one above the other are not
        let two = |b: PipeOpening| z_pipe(false, vec![ok, b]);
        let beside = PipeOpening {
            toward: Vec3::new(-1.0, 0.0, 0.0),
            ..ok
        };
        assert!(Geom::new(&two(beside), 0).is_ok());
        let above = PipeOpening {
            along: [0.3, 0.4],
            ..ok
        };
        assert!(Geom::new(&two(above), 0).is_ok());
        for o in [
            PipeOpening {
                along: [0.25, 0.35],
                ..ok
            },
            PipeOpening {
                toward: Vec3::new(1.0, 0.5, 0.0),
                ..ok
            },
        ] {
            match Geom::new(&two(o), 3) {
                Err(DemError::InvalidWall {
                    index: 3,
                    field: "openings[]",
                    ..
                }) => {}
                other => panic!("{o:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn invalid_walls_are_rejected_with_the_field_name() {
        let w = Wall::Plane {
            point: Vec3::zeros(),
            normal: Vec3::zeros(),
        };
        assert!(matches!(
            Geom::new(&w, 2),
            Err(DemError::InvalidWall {
                index: 2,
                field: "normal",
                ..
            })
        ));
        let w = Wall::Pipe {
            a: Vec3::zeros(),
            b: Vec3::zeros(),
            radius: 1.0,
            cap_a: false,
            cap_b: false,
            openings: Vec::new(),
        };
        assert!(matches!(
            Geom::new(&w, 0),
            Err(DemError::InvalidWall {
                field: "|b - a|",
                ..
            })
        ));
        let w = Wall::Box {
            min: Vec3::zeros(),
            max: Vec3::new(1.0, 0.0, 1.0),
            inside: true,
        };
        assert!(matches!(
            Geom::new(&w, 0),
            Err(DemError::InvalidWall {
                field: "max - min",
                ..
            })
        ));
    }
}
