//! Scalar and vector types. Nothing else in the tree spells `f64` for a
//! physical quantity: use [`Real`]. All quantities are SI.

/// The floating-point type of every physical quantity (SI units).
pub type Real = f64;

/// A 3-vector (m, m/s, N, ... depending on use). Used for geometry, walls and
/// per-particle scratch values; bulk state is stored as structure of arrays.
pub type Vec3 = nalgebra::Vector3<Real>;

/// A point in space [m].
pub type Point3 = nalgebra::Point3<Real>;

/// Builds a [`Vec3`] from its components.
#[inline(always)]
pub fn vec3(x: Real, y: Real, z: Real) -> Vec3 {
    Vec3::new(x, y, z)
}

/// Volume of a sphere of diameter `d` [m] -> [m^3].
#[inline(always)]
pub fn sphere_volume(d: Real) -> Real {
    std::f64::consts::PI / 6.0 * d * d * d
}

/// Moment of inertia of a solid sphere of mass `m` [kg] and diameter `d` [m]: I = m d^2 / 10 [kg m^2].
#[inline(always)]
pub fn sphere_inertia(m: Real, d: Real) -> Real {
    0.1 * m * d * d
}

/// Unit vector along `v`, or `None` when |v| is below `eps`.
#[inline]
pub fn normalize_or_none(v: Vec3, eps: Real) -> Option<Vec3> {
    let n = v.norm();
    if n > eps {
        Some(v / n)
    } else {
        None
    }
}

/// Any unit vector perpendicular to the unit vector `a`.
pub fn any_perpendicular(a: Vec3) -> Vec3 {
    let t = if a.x.abs() < 0.9 {
        vec3(1.0, 0.0, 0.0)
    } else {
        vec3(0.0, 1.0, 0.0)
    };
    let p = a.cross(&t);
    p / p.norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_volume_of_unit_diameter_is_pi_over_six() {
        assert!((sphere_volume(1.0) - std::f64::consts::PI / 6.0).abs() < 1e-15);
    }

    #[test]
    fn perpendicular_is_unit_and_orthogonal() {
        for a in [
            vec3(1.0, 0.0, 0.0),
            vec3(0.0, 0.0, 1.0),
            vec3(0.3, -0.4, 0.866).normalize(),
        ] {
            let p = any_perpendicular(a);
            assert!((p.norm() - 1.0).abs() < 1e-14);
            assert!(p.dot(&a).abs() < 1e-14);
        }
    }
}
