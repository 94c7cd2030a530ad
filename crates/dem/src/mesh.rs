//! Triangle-mesh walls ([`TriMeshWall`]): construction from vertices and
//! triangles through parry (`parry3d_f64::shape::TriMesh`, whose BVH gives the
//! candidate triangles and whose point projection gives the closest points),
//! a small hand-written STL reader and writer (binary and ASCII), and mesh
//! generators used by tests and benchmarks (pipe, flat patch).
//!
//! # One contact per touched surface (de-duplication)
//! A sphere touching an edge or a vertex shared by several triangles is
//! within reach of all of them, and every one of them reports the same
//! closest point (the shared edge or vertex) and therefore the same normal.
//! A sphere resting in a shallow concave fold (two facets of a faceted
//! cylinder) is within reach of both faces with nearly equal normals. Both
//! cases must give one contact. The rule, per particle and mesh:
//! 1. collect every candidate triangle whose closest point is within reach;
//! 2. sort the hits by distance (ties by triangle index, so the result is
//!    deterministic);
//! 3. accept a hit only if its normal differs by more than
//!    [`TriMeshWall::merge_angle_deg`] (default 20 degrees) from every hit
//!    accepted before; otherwise it is the same contact seen through another
//!    triangle and is dropped.
//!
//! Genuinely distinct surfaces (a 90 degree inner corner) keep one contact
//! each. A contact's history follows it from triangle to triangle: each new
//! mesh contact inherits the history of the previous step's contact of the
//! same particle and mesh whose normal is closest, if that is within the
//! merge angle.
//!
//! Meshes are two-sided: the normal comes from the closest point, not from the
//! triangle winding, so particles may be on either side.

use crate::error::DemError;
use ifprs_core::{Real, Vec3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Point;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{TriMesh, Triangle};
use std::collections::HashMap;
use std::path::Path;

/// A triangle mesh wall.
#[derive(Clone)]
pub struct TriMeshWall {
    mesh: TriMesh,
    tris: Vec<Triangle>,
    face_normals: Vec<Vec3>,
    /// Packed per-triangle data of the contact test ([`TriGeom`]).
    geo: Vec<TriGeom>,
    /// Axis-aligned bounding box of each triangle: `(min, max)` [m].
    boxes: Vec<(Vec3, Vec3)>,
    merge_angle_deg: Real,
    cos_merge: Real,
}

impl std::fmt::Debug for TriMeshWall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TriMeshWall")
            .field("triangles", &self.tris.len())
            .field("vertices", &self.mesh.vertices().len())
            .field("merge_angle_deg", &self.merge_angle_deg)
            .finish()
    }
}

fn mesh_err(msg: impl Into<String>) -> DemError {
    DemError::Mesh(msg.into())
}

impl TriMeshWall {
    /// Mesh from vertices [m] and triangles (vertex indices). Degenerate
    /// (zero-area) triangles are dropped; an empty result, an index out of range
    /// or a non-finite vertex is an error.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<Self, DemError> {
        if let Some((i, v)) = vertices
            .iter()
            .enumerate()
            .find(|(_, v)| !v.iter().all(|c| c.is_finite()))
        {
            return Err(mesh_err(format!("vertex {i} = {v:?} is not finite")));
        }
        let nv = vertices.len() as u64;
        let mut kept = Vec::with_capacity(triangles.len());
        for (t, tri) in triangles.iter().enumerate() {
            if let Some(&bad) = tri.iter().find(|&&k| k as u64 >= nv) {
                return Err(mesh_err(format!(
                    "triangle {t} uses vertex {bad}, but there are {nv} vertices"
                )));
            }
            let [a, b, c] = tri.map(|k| vertices[k as usize]);
            let area2 = (b - a).cross(&(c - a)).norm();
            let scale = (b - a).norm().max((c - a).norm());
            if area2 > 1e-12 * scale * scale {
                kept.push(*tri);
            }
        }
        if kept.is_empty() {
            return Err(mesh_err("no non-degenerate triangle"));
        }
        let points: Vec<Point<Real>> = vertices.iter().map(|v| Point::from(*v)).collect();
        let mesh = TriMesh::new(points, kept).map_err(|e| mesh_err(format!("parry: {e}")))?;
        let tris: Vec<Triangle> = mesh.triangles().collect();
        let face_normals: Vec<Vec3> = tris
            .iter()
            .map(|t| {
                let n = (t.b - t.a).cross(&(t.c - t.a));
                n / n.norm()
            })
            .collect();
        // `n . a` of each triangle's plane (unit normal `n`, first vertex `a`).
        let plane_offsets: Vec<Real> = tris
            .iter()
            .zip(&face_normals)
            .map(|(t, n)| n.dot(&t.a.coords))
            .collect();
        let geo = tris
            .iter()
            .zip(&face_normals)
            .zip(&plane_offsets)
            .map(|((t, n), &off)| TriGeom::new(t.a.coords, t.b.coords, t.c.coords, *n, off))
            .collect();
        let boxes = tris
            .iter()
            .map(|t| {
                let (a, b, c) = (t.a.coords, t.b.coords, t.c.coords);
                (a.inf(&b).inf(&c), a.sup(&b).sup(&c))
            })
            .collect();
        let deg = 20.0;
        Ok(TriMeshWall {
            mesh,
            tris,
            face_normals,
            geo,
            boxes,
            merge_angle_deg: deg,
            cos_merge: (deg as Real).to_radians().cos(),
        })
    }

    /// Same mesh with another merge angle [degrees, in (0, 90)] for the contact
    /// de-duplication (see the module docs).
    pub fn with_merge_angle_deg(mut self, deg: Real) -> Result<Self, DemError> {
        if !(deg.is_finite() && deg > 0.0 && deg < 90.0) {
            return Err(mesh_err(format!(
                "merge_angle_deg = {deg} is invalid (allowed: 0 < angle < 90 degrees)"
            )));
        }
        self.merge_angle_deg = deg;
        self.cos_merge = deg.to_radians().cos();
        Ok(self)
    }

    /// The merge angle [degrees].
    pub fn merge_angle_deg(&self) -> Real {
        self.merge_angle_deg
    }

    pub(crate) fn cos_merge(&self) -> Real {
        self.cos_merge
    }

    /// Number of triangles.
    pub fn num_triangles(&self) -> usize {
        self.tris.len()
    }

    /// Vertex positions [m].
    pub fn vertices(&self) -> Vec<Vec3> {
        self.mesh.vertices().iter().map(|p| p.coords).collect()
    }

    /// Triangles as vertex indices.
    pub fn indices(&self) -> &[[u32; 3]] {
        self.mesh.indices()
    }

    /// The parry mesh.
    pub fn trimesh(&self) -> &TriMesh {
        &self.mesh
    }

    /// Reads a binary or ASCII STL file (units: metres). Identical vertices are merged.
    pub fn from_stl(path: impl AsRef<Path>) -> Result<Self, DemError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| DemError::Stl {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Self::from_stl_bytes(&bytes, &path.display().to_string())
    }

    /// Parses STL bytes; `name` appears in error messages.
    pub fn from_stl_bytes(bytes: &[u8], name: &str) -> Result<Self, DemError> {
        let soup = read_stl(bytes).map_err(|message| DemError::Stl {
            path: name.to_string(),
            message,
        })?;
        let (v, t) = merge_vertices(&soup);
        Self::new(v, t).map_err(|e| DemError::Stl {
            path: name.to_string(),
            message: e.to_string(),
        })
    }

    /// Binary STL of this mesh (normals from the winding).
    pub fn to_stl_binary(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(84 + 50 * self.tris.len());
        let mut header = [0u8; 80];
        let tag = b"ifprs-dem binary STL";
        header[..tag.len()].copy_from_slice(tag);
        out.extend_from_slice(&header);
        out.extend_from_slice(&(self.tris.len() as u32).to_le_bytes());
        for (t, n) in self.tris.iter().zip(&self.face_normals) {
            for v in [*n, t.a.coords, t.b.coords, t.c.coords] {
                for c in v.iter() {
                    out.extend_from_slice(&(*c as f32).to_le_bytes());
                }
            }
            out.extend_from_slice(&[0, 0]);
        }
        out
    }

    /// ASCII STL of this mesh.
    pub fn to_stl_ascii(&self) -> String {
        use std::fmt::Write;
        let mut s = String::from("solid ifprs\n");
        for (t, n) in self.tris.iter().zip(&self.face_normals) {
            let _ = writeln!(
                s,
                "  facet normal {:e} {:e} {:e}\n    outer loop",
                n.x, n.y, n.z
            );
            for p in [t.a, t.b, t.c] {
                let _ = writeln!(s, "      vertex {:e} {:e} {:e}", p.x, p.y, p.z);
            }
            s.push_str("    endloop\n  endfacet\n");
        }
        s.push_str("endsolid ifprs\n");
        s
    }

    /// Writes a binary STL file.
    pub fn write_stl(&self, path: impl AsRef<Path>) -> Result<(), DemError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_stl_binary()).map_err(|e| DemError::Stl {
            path: path.display().to_string(),
            message: e.to_string(),
        })
    }

    /// A faceted pipe: the cylinder of `radius` [m] around the axis `a -> b`
    /// with `n_around` vertices per ring (on the circle) and `n_along` segments,
    /// plus flat caps (a fan of `n_around` triangles around the axis point) when
    /// asked. `n_around = 72, n_along = 144` with both caps gives 20,880 triangles.
    pub fn pipe(
        a: Vec3,
        b: Vec3,
        radius: Real,
        n_around: usize,
        n_along: usize,
        cap_a: bool,
        cap_b: bool,
    ) -> Result<Self, DemError> {
        if n_around < 3 || n_along < 1 || !(radius.is_finite() && radius > 0.0) {
            return Err(mesh_err(format!(
                "pipe: n_around = {n_around} (>= 3), n_along = {n_along} (>= 1), radius = {radius} (> 0)"
            )));
        }
        let axis = b - a;
        let len = axis.norm();
        if !(len.is_finite() && len > 0.0) {
            return Err(mesh_err("pipe: a and b coincide"));
        }
        let e = axis / len;
        let p = ifprs_core::math::any_perpendicular(e);
        let q = e.cross(&p);
        let mut v = Vec::with_capacity((n_along + 1) * n_around + 2);
        for k in 0..=n_along {
            let c = a + axis * (k as Real / n_along as Real);
            for j in 0..n_around {
                let th = 2.0 * std::f64::consts::PI * j as Real / n_around as Real;
                v.push(c + radius * (th.cos() * p + th.sin() * q));
            }
        }
        let idx = |k: usize, j: usize| (k * n_around + j % n_around) as u32;
        let mut t = Vec::new();
        for k in 0..n_along {
            for j in 0..n_around {
                // Winding with normals towards the axis.
                t.push([idx(k, j), idx(k + 1, j), idx(k, j + 1)]);
                t.push([idx(k, j + 1), idx(k + 1, j), idx(k + 1, j + 1)]);
            }
        }
        if cap_a {
            let c = v.len() as u32;
            v.push(a);
            for j in 0..n_around {
                t.push([c, idx(0, j), idx(0, j + 1)]);
            }
        }
        if cap_b {
            let c = v.len() as u32;
            v.push(b);
            for j in 0..n_around {
                t.push([c, idx(n_along, j + 1), idx(n_along, j)]);
            }
        }
        Self::new(v, t)
    }

    /// A flat rectangle `center + s u + t v`, `|s|, |t| <= 1`, split into
    /// `nu x nv` quads of two triangles each (for tests of shared edges and vertices).
    pub fn rectangle(
        center: Vec3,
        u: Vec3,
        v: Vec3,
        nu: usize,
        nv: usize,
    ) -> Result<Self, DemError> {
        if nu == 0 || nv == 0 {
            return Err(mesh_err("rectangle: nu and nv must be >= 1"));
        }
        let mut verts = Vec::new();
        for j in 0..=nv {
            for i in 0..=nu {
                let s = -1.0 + 2.0 * i as Real / nu as Real;
                let t = -1.0 + 2.0 * j as Real / nv as Real;
                verts.push(center + s * u + t * v);
            }
        }
        let id = |i: usize, j: usize| (j * (nu + 1) + i) as u32;
        let mut tris = Vec::new();
        for j in 0..nv {
            for i in 0..nu {
                tris.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                tris.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        Self::new(verts, tris)
    }

    /// Appends to `out` the triangles whose distance from `p` is below `reach`
    /// (BVH box query, then exact distance), sorted by index.
    pub(crate) fn candidates(&self, p: Vec3, reach: Real, out: &mut Vec<u32>) {
        let h = Vec3::repeat(reach);
        let aabb = Aabb::new(Point::from(p - h), Point::from(p + h));
        let start = out.len();
        for t in self.mesh.bvh().intersect_aabb(&aabb) {
            if self.hit(t, p, reach).is_some() {
                out.push(t);
            }
        }
        out[start..].sort_unstable();
    }

    /// Like [`Self::candidates`], through the cell lists of `grid` (built by
    /// [`Self::grid`] for this mesh); falls back to the BVH when `reach`
    /// exceeds the grid's margin. Same result, sorted by index.
    pub(crate) fn candidates_in(&self, grid: &TriGrid, p: Vec3, reach: Real, out: &mut Vec<u32>) {
        if !(reach <= grid.margin) || !grid.fits(self) {
            self.candidates(p, reach, out);
            return;
        }
        let Some(cell) = grid.cell_of(p) else {
            return; // farther than the margin from every triangle
        };
        let start = out.len();
        let list = &grid.tris[grid.start[cell] as usize..grid.start[cell + 1] as usize];
        for &t in list {
            if self.hit(t, p, reach).is_some() {
                out.push(t);
            }
        }
        // The cell lists are sorted by triangle index.
        debug_assert!(out[start..].windows(2).all(|w| w[0] < w[1]));
    }

    /// Cell lists of this mesh for queries of reach up to `margin` [m]: a
    /// uniform grid over the bounding box grown by `margin`, each cell listing
    /// (in index order) the triangles whose bounding box comes within
    /// `margin` of the cell. A query looks at one cell only.
    pub(crate) fn grid(&self, margin: Real) -> TriGrid {
        TriGrid::new(&self.boxes, &self.geo, margin)
    }

    /// Closest point of triangle `t` to `p`, when it is nearer than `reach`:
    /// `(q - p, |q - p|)` [m]. Rejects on the bounding box and the plane distance first, then
    /// finds the Voronoi region of the projection (Ericson, *Real-Time
    /// Collision Detection*, 2005, section 5.1.5) from two dot products.
    /// The triangle's bounding box is tested first (a cheap lower bound of
    /// the distance, 48 bytes per triangle).
    #[inline(always)]
    pub(crate) fn hit(&self, t: u32, p: Vec3, reach: Real) -> Option<(Vec3, Real)> {
        let (lo, hi) = &self.boxes[t as usize];
        // max without NaN handling (a NaN position fails the tests below anyway).
        let fmax = |a: Real, b: Real| if a > b { a } else { b };
        let gap = |k: usize| fmax(fmax(lo[k] - p[k], p[k] - hi[k]), 0.0);
        let (gx, gy, gz) = (gap(0), gap(1), gap(2));
        if gx * gx + gy * gy + gz * gz >= reach * reach {
            return None;
        }
        self.geo[t as usize].hit(p, reach)
    }

    /// [`TriMeshWall::hit`] without the bounding-box pre-test, for the
    /// candidates of a neighbour build (already within reach plus half the
    /// skin of `p` then): the plane test comes first and reads one cache line
    /// of the triangle instead of the box and the triangle.
    #[inline(always)]
    pub(crate) fn hit_candidate(&self, t: u32, p: Vec3, reach: Real) -> Option<(Vec3, Real)> {
        self.geo[t as usize].hit(p, reach)
    }

    /// Closest point of triangle `t` to `p` [m].
    #[cfg(test)]
    pub(crate) fn closest_point(&self, t: u32, p: Vec3) -> Vec3 {
        let (dv, _) = self.geo[t as usize].closest(p);
        p + dv
    }

    /// Unit face normal of triangle `t` (from its winding).
    #[inline]
    pub(crate) fn face_normal(&self, t: u32) -> Vec3 {
        self.face_normals[t as usize]
    }

    /// Distance from `p` to the mesh surface [m].
    pub fn distance(&self, p: Vec3) -> Real {
        let pt = Point::from(p);
        let q = self.mesh.project_local_point(&pt, false).point;
        (q - pt).norm()
    }
}

/// Packed data of one triangle for the contact test (two cache lines):
/// vertex `a`, edges `ab = b - a`, `ac = c - a`, unit normal `n`, plane
/// offset `n . a`, and the products `ab . ab`, `ac . ac`, `ab . ac`.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct TriGeom {
    a: Vec3,
    off: Real,
    n: Vec3,
    aa: Real,
    ab: Vec3,
    cc: Real,
    ac: Vec3,
    bc: Real,
}

impl TriGeom {
    fn new(a: Vec3, b: Vec3, c: Vec3, n: Vec3, off: Real) -> Self {
        let (ab, ac) = (b - a, c - a);
        TriGeom {
            a,
            off,
            n,
            aa: ab.dot(&ab),
            ab,
            cc: ac.dot(&ac),
            ac,
            bc: ab.dot(&ac),
        }
    }

    /// `(q - p, |q - p|)` for the closest point `q`, if `|q - p| < reach`.
    #[inline(always)]
    fn hit(&self, p: Vec3, reach: Real) -> Option<(Vec3, Real)> {
        let s = self.n.dot(&p) - self.off;
        if s.abs() >= reach {
            return None;
        }
        let (dv, face) = self.closest_with_plane(p, s);
        let d = if face { s.abs() } else { dv.norm() };
        (d < reach).then_some((dv, d))
    }

    /// `(q - p, |q - p|^2)` for the closest point `q`.
    #[cfg(test)]
    fn closest(&self, p: Vec3) -> (Vec3, Real) {
        let s = self.n.dot(&p) - self.off;
        let (dv, face) = self.closest_with_plane(p, s);
        (dv, if face { s * s } else { dv.norm_squared() })
    }

    /// `q - p` and whether `q` is inside the face (then `q - p = -s n`), given
    /// the signed plane distance `s` of `p`.
    #[inline(always)]
    fn closest_with_plane(&self, p: Vec3, s: Real) -> (Vec3, bool) {
        let ap = p - self.a;
        let d1 = self.ab.dot(&ap);
        let d2 = self.ac.dot(&ap);
        // d3 = ab.(p - b), d4 = ac.(p - b), d5 = ab.(p - c), d6 = ac.(p - c).
        let d3 = d1 - self.aa;
        let d4 = d2 - self.bc;
        let d5 = d1 - self.bc;
        let d6 = d2 - self.cc;
        let vc = d1 * d4 - d3 * d2;
        let vb = d5 * d2 - d1 * d6;
        let va = d3 * d6 - d5 * d4;
        if va > 0.0 && vb > 0.0 && vc > 0.0 {
            // Inside the face (the common case of a resting contact).
            return (-s * self.n, true);
        }
        let q = if d1 <= 0.0 && d2 <= 0.0 {
            self.a
        } else if d3 >= 0.0 && d4 <= d3 {
            self.a + self.ab
        } else if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
            self.a + (d1 / (d1 - d3)) * self.ab
        } else if d6 >= 0.0 && d5 <= d6 {
            self.a + self.ac
        } else if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
            self.a + (d2 / (d2 - d6)) * self.ac
        } else if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
            let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
            self.a + self.ab + w * (self.ac - self.ab)
        } else {
            return (-s * self.n, true);
        };
        (q - p, false)
    }
}

/// Cell lists of a triangle mesh for candidate queries of reach up to
/// `margin` (see [`TriMeshWall::grid`]).
#[derive(Clone, Debug, Default)]
pub(crate) struct TriGrid {
    /// Largest reach this grid answers [m].
    pub margin: Real,
    n_tris: usize,
    origin: Vec3,
    inv_h: Real,
    dims: [usize; 3],
    start: Vec<u32>,
    tris: Vec<u32>,
}

impl TriGrid {
    /// At most this many cells per triangle (the cell edge grows beyond
    /// `margin` for meshes that are large compared with their triangles).
    const CELLS_PER_TRI: usize = 16;

    fn new(boxes: &[(Vec3, Vec3)], geo: &[TriGeom], margin: Real) -> TriGrid {
        let margin = margin.max(0.0);
        let (mut lo, mut hi) = (Vec3::repeat(Real::INFINITY), Vec3::repeat(-Real::INFINITY));
        for (a, b) in boxes {
            lo = lo.inf(a);
            hi = hi.sup(b);
        }
        lo -= Vec3::repeat(margin);
        hi += Vec3::repeat(margin);
        let ext = hi - lo;
        let max_cells = (Self::CELLS_PER_TRI * boxes.len()).max(4096) as Real;
        // Cell edge: half the margin, or larger so that the grid stays bounded.
        let mut h = (0.5 * margin).max(1e-300);
        let count = |h: Real| {
            (0..3)
                .map(|k| (ext[k] / h).ceil().max(1.0))
                .product::<Real>()
        };
        if count(h) > max_cells {
            let vol = ext.iter().map(|e| e.max(1e-300)).product::<Real>();
            h = h.max((vol / max_cells).cbrt());
            while count(h) > max_cells {
                h *= 1.25;
            }
        }
        let dims = [0, 1, 2].map(|k| ((ext[k] / h).ceil().max(1.0)) as usize);
        let inv_h = 1.0 / h;
        let cell_range = |a: Real, b: Real, k: usize| {
            let i0 = (((a - margin - lo[k]) * inv_h).floor().max(0.0) as usize).min(dims[k] - 1);
            let i1 = (((b + margin - lo[k]) * inv_h).floor().max(0.0) as usize).min(dims[k] - 1);
            (i0, i1)
        };
        let ncell = dims[0] * dims[1] * dims[2];
        let mut count_per = vec![0u32; ncell + 1];
        let ranges: Vec<[(usize, usize); 3]> = boxes
            .iter()
            .map(|(a, b)| [0, 1, 2].map(|k| cell_range(a[k], b[k], k)))
            .collect();
        // A triangle is listed in a cell when its box comes within `margin`
        // of the cell and the triangle within `margin` of the cell's bounding
        // sphere (exact distance from the cell centre).
        let half_diag = 0.5 * h * (3.0 as Real).sqrt();
        let lim = (margin + half_diag) * (1.0 + 1e-9);
        let for_cells = |t: usize, r: &[(usize, usize); 3], f: &mut dyn FnMut(usize)| {
            for iz in r[2].0..=r[2].1 {
                for iy in r[1].0..=r[1].1 {
                    for ix in r[0].0..=r[0].1 {
                        let centre = lo
                            + Vec3::new(ix as Real + 0.5, iy as Real + 0.5, iz as Real + 0.5) * h;
                        if geo[t].hit(centre, lim).is_some() {
                            f((iz * dims[1] + iy) * dims[0] + ix);
                        }
                    }
                }
            }
        };
        for (t, r) in ranges.iter().enumerate() {
            for_cells(t, r, &mut |c| count_per[c + 1] += 1);
        }
        for c in 0..ncell {
            count_per[c + 1] += count_per[c];
        }
        let mut fill: Vec<u32> = count_per[..ncell].to_vec();
        let mut tris = vec![0u32; count_per[ncell] as usize];
        for (t, r) in ranges.iter().enumerate() {
            for_cells(t, r, &mut |c| {
                tris[fill[c] as usize] = t as u32;
                fill[c] += 1;
            });
        }
        TriGrid {
            margin,
            n_tris: boxes.len(),
            origin: lo,
            inv_h,
            dims,
            start: count_per,
            tris,
        }
    }

    /// True when this grid was built for a mesh of `m`'s size.
    pub(crate) fn fits(&self, m: &TriMeshWall) -> bool {
        self.n_tris == m.num_triangles() && !self.start.is_empty()
    }

    /// The cell holding `p`, `None` outside the grid.
    #[inline]
    fn cell_of(&self, p: Vec3) -> Option<usize> {
        let mut idx = [0usize; 3];
        for k in 0..3 {
            let f = (p[k] - self.origin[k]) * self.inv_h;
            if !(f >= 0.0 && f < self.dims[k] as Real) {
                return None;
            }
            idx[k] = f as usize;
        }
        Some((idx[2] * self.dims[1] + idx[1]) * self.dims[0] + idx[0])
    }
}

/// Parses STL bytes into a triangle soup.
fn read_stl(bytes: &[u8]) -> Result<Vec<[Vec3; 3]>, String> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
        if 84usize.checked_add(n.saturating_mul(50)) == Some(bytes.len()) {
            let mut out = Vec::with_capacity(n);
            for t in 0..n {
                let base = 84 + 50 * t + 12;
                let f = |k: usize| {
                    let o = base + 4 * k;
                    f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as Real
                };
                let v = |j: usize| Vec3::new(f(3 * j), f(3 * j + 1), f(3 * j + 2));
                let tri = [v(0), v(1), v(2)];
                if !tri.iter().all(|p| p.iter().all(|c| c.is_finite())) {
                    return Err(format!("binary triangle {t} has a non-finite vertex"));
                }
                out.push(tri);
            }
            return Ok(out);
        }
    }
    let text = std::str::from_utf8(bytes).map_err(|_| {
        format!(
            "neither a binary STL (size {} does not match 84 + 50 n) nor UTF-8 ASCII STL",
            bytes.len()
        )
    })?;
    if !text.trim_start().starts_with("solid") {
        return Err(
            "ASCII STL must start with 'solid' (and the size does not match a binary STL)".into(),
        );
    }
    let mut out = Vec::new();
    let mut cur: Vec<Vec3> = Vec::with_capacity(3);
    for (ln, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("vertex") => {
                let mut c = [0.0; 3];
                for slot in &mut c {
                    let tok = it
                        .next()
                        .ok_or_else(|| format!("line {}: vertex needs 3 coordinates", ln + 1))?;
                    *slot = tok
                        .parse::<Real>()
                        .map_err(|_| format!("line {}: cannot parse coordinate '{tok}'", ln + 1))?;
                    if !slot.is_finite() {
                        return Err(format!("line {}: non-finite coordinate", ln + 1));
                    }
                }
                cur.push(Vec3::new(c[0], c[1], c[2]));
                if cur.len() > 3 {
                    return Err(format!("line {}: more than 3 vertices in a facet", ln + 1));
                }
            }
            Some("endloop") => {
                if cur.len() != 3 {
                    return Err(format!(
                        "line {}: facet with {} vertices (need 3)",
                        ln + 1,
                        cur.len()
                    ));
                }
                out.push([cur[0], cur[1], cur[2]]);
                cur.clear();
            }
            _ => {}
        }
    }
    if !cur.is_empty() {
        return Err("unterminated facet at end of file".into());
    }
    if out.is_empty() {
        return Err("no facets".into());
    }
    Ok(out)
}

/// Merges bitwise-identical vertices of a triangle soup.
fn merge_vertices(soup: &[[Vec3; 3]]) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut map: HashMap<[u64; 3], u32> = HashMap::with_capacity(soup.len());
    let mut verts = Vec::new();
    let mut tris = Vec::with_capacity(soup.len());
    for tri in soup {
        let mut t = [0u32; 3];
        for (k, p) in tri.iter().enumerate() {
            let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
            t[k] = *map.entry(key).or_insert_with(|| {
                verts.push(*p);
                (verts.len() - 1) as u32
            });
        }
        tris.push(t);
    }
    (verts, tris)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pipe_generator_gives_the_peer_triangle_count_and_inscribed_facets() {
        let m = TriMeshWall::pipe(
            Vec3::zeros(),
            Vec3::new(2.88, 0.0, 0.0),
            0.06,
            72,
            144,
            true,
            true,
        )
        .unwrap();
        assert_eq!(m.num_triangles(), 20_880);
        // A point on the axis is at the facet-centre distance r cos(pi/72).
        let d = m.distance(Vec3::new(1.0, 0.0, 0.0));
        assert!(
            (d - 0.06 * (std::f64::consts::PI / 72.0).cos()).abs() < 1e-9,
            "{d}"
        );
    }

    #[test]
    fn binary_and_ascii_stl_round_trip() {
        let m = TriMeshWall::rectangle(
            Vec3::zeros(),
            Vec3::new(0.5, 0.0, 0.0),
            Vec3::new(0.0, 0.25, 0.0),
            3,
            2,
        )
        .unwrap();
        let b = TriMeshWall::from_stl_bytes(&m.to_stl_binary(), "mem").unwrap();
        assert_eq!(b.num_triangles(), 12);
        assert_eq!(b.vertices().len(), 12, "shared vertices merged");
        let a = TriMeshWall::from_stl_bytes(m.to_stl_ascii().as_bytes(), "mem").unwrap();
        assert_eq!(a.num_triangles(), 12);
        let p = Vec3::new(0.1, 0.05, 0.3);
        assert!((a.distance(p) - 0.3).abs() < 1e-12);
        assert!((b.distance(p) - 0.3).abs() < 1e-7);
    }

    #[test]
    fn broken_stl_is_an_error_not_a_panic() {
        assert!(matches!(
            TriMeshWall::from_stl_bytes(b"hello", "x"),
            Err(DemError::Stl { .. })
        ));
        let bad = "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0\nendloop\nendfacet\nendsolid";
        match TriMeshWall::from_stl_bytes(bad.as_bytes(), "x") {
            Err(DemError::Stl { message, .. }) => assert!(message.contains("line 5"), "{message}"),
            other => panic!("{other:?}"),
        }
        assert!(TriMeshWall::from_stl("/nonexistent/file.stl").is_err());
        assert!(TriMeshWall::new(vec![Vec3::zeros()], vec![[0, 0, 1]]).is_err());
    }

    #[test]
    fn candidates_are_exactly_the_triangles_within_reach() {
        let m = TriMeshWall::rectangle(
            Vec3::zeros(),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            8,
            8,
        )
        .unwrap();
        let p = Vec3::new(0.13, -0.21, 0.05);
        let mut c = Vec::new();
        m.candidates(p, 0.1, &mut c);
        let brute: Vec<u32> = (0..m.num_triangles() as u32)
            .filter(|&t| parry_distance(&m, t, p) < 0.1)
            .collect();
        assert_eq!(c, brute);
        assert!(!c.is_empty());
    }

    /// Distance from `p` to triangle `t` by parry's own projection.
    fn parry_distance(m: &TriMeshWall, t: u32, p: Vec3) -> Real {
        let q = m.tris[t as usize]
            .project_local_point(&Point::from(p), false)
            .point;
        (q.coords - p).norm()
    }

    #[test]
    fn closest_point_matches_parry_in_every_voronoi_region() {
        let mut rng = ifprs_core::rng::Rng::new(7);
        let mut v = || {
            Vec3::new(
                rng.uniform_in(-1.0, 1.0),
                rng.uniform_in(-1.0, 1.0),
                rng.uniform_in(-1.0, 1.0),
            )
        };
        let mut regions = [0usize; 2];
        for _ in 0..200 {
            let (a, b, c) = (v(), v(), v());
            let Ok(m) = TriMeshWall::new(vec![a, b, c], vec![[0, 1, 2]]) else {
                continue;
            };
            for _ in 0..50 {
                let p = 2.0 * v();
                let q = m.closest_point(0, p);
                let want = m.tris[0]
                    .project_local_point(&Point::from(p), false)
                    .point
                    .coords;
                assert!((q - want).norm() < 1e-12, "{q:?} vs {want:?} for {p:?}");
                let d = (want - p).norm();
                let (dv, dd) = m.hit(0, p, d + 1e-9).expect("within reach");
                assert!((dd - d).abs() < 1e-12 && (dv - (want - p)).norm() < 1e-12);
                assert!(m.hit(0, p, d - 1e-9).is_none());
                let face = (q - p).cross(&m.face_normal(0)).norm() < 1e-9 * (1.0 + d);
                regions[face as usize] += 1;
            }
        }
        assert!(regions[0] > 1000 && regions[1] > 300, "{regions:?}");
    }

    #[test]
    fn grid_candidates_equal_bvh_candidates_on_the_peer_pipe() {
        let m = TriMeshWall::pipe(
            Vec3::new(0.01, -0.02, 0.0),
            Vec3::new(0.3, 0.1, 1.2),
            0.06,
            72,
            40,
            true,
            true,
        )
        .unwrap();
        let g = m.grid(0.02);
        let mut rng = ifprs_core::rng::Rng::new(3);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut nonempty = 0;
        let (a0, e) = (Vec3::new(0.01, -0.02, 0.0), Vec3::new(0.29, 0.12, 1.2));
        let (pp, qq) = {
            let u = e.normalize();
            let p = ifprs_core::math::any_perpendicular(u);
            (p, u.cross(&p))
        };
        for k in 0..4000 {
            // Mostly near the wall, some near the caps or outside the pipe.
            let s = rng.uniform_in(-0.05, 1.05);
            let r = rng.uniform_in(0.03, 0.08);
            let th = rng.uniform_in(0.0, 6.3);
            let p = a0 + s * e + r * (th.cos() * pp + th.sin() * qq);
            // Reach up to the margin (grid), and beyond it (BVH fallback).
            let reach = if k % 4 == 0 {
                0.03
            } else {
                rng.uniform_in(0.001, 0.02)
            };
            a.clear();
            b.clear();
            m.candidates_in(&g, p, reach, &mut a);
            m.candidates(p, reach, &mut b);
            assert_eq!(a, b, "p {p:?} reach {reach}");
            let brute: Vec<u32> = (0..m.num_triangles() as u32)
                .filter(|&t| parry_distance(&m, t, p) < reach)
                .collect();
            assert_eq!(a, brute, "p {p:?} reach {reach}");
            nonempty += !a.is_empty() as usize;
        }
        assert!(nonempty > 500, "{nonempty}");
    }
}
