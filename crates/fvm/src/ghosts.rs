//! Ghost layers of the padded cell and face arrays: what the domain's
//! boundary conditions put beyond each face (walls mirror about the wall,
//! free slip mirrors, open faces copy the edge value or hold a set value,
//! periodic axes wrap). The momentum stencils, the pressure ghosts and the
//! spread coupling fields read them.
//!
//! It must not know about the discretisation that reads the ghosts.

use crate::grid::Layout;
use crate::par::SyncPtr;
use crate::params::BoundaryCondition;
use ifprs_core::Real;
use rayon::prelude::*;

/// Ghost rule of a cell array on one domain face.
#[derive(Clone, Copy, Debug)]
pub(crate) enum CellGhost {
    ZeroGradient,
    Value(Real),
}

/// Fills the one-layer ghosts of a cell array (periodic axes wrap). Axis by
/// axis (x, y, z) so edges and corners are filled too; y and z layers are
/// copied as contiguous rows / planes.
pub(crate) fn fill_cell_ghosts<F: Fn(usize, usize) -> CellGhost>(
    lay: &Layout,
    n: [usize; 3],
    per: [bool; 3],
    v: &mut [Real],
    rule: F,
) {
    debug_assert_eq!(lay.g, [1, 1, 1]);
    // the slabs below write through raw offsets into plane-sized chunks: the array and the
    // counts must be the layout's (checked once, so a mismatch panics instead of writing
    // out of bounds)
    assert!(v.len() == lay.len() && lay.m == n, "fill_cell_ghosts: array or counts do not match the layout");
    let set = |v: &mut [Real], dst: std::ops::Range<usize>, src: usize, g: CellGhost| match g {
        CellGhost::ZeroGradient => v.copy_within(src..src + dst.len(), dst.start),
        CellGhost::Value(x) => v[dst].fill(x),
    };
    let (p0, p1) = (lay.p[0], lay.p[1]);
    // x then y, per interior z-slab: the slab's x ghosts (single values per interior
    // row), then its y ghost rows (whole padded rows, which carry the x ghosts along).
    // A slab reads and writes only its own plane, so the slabs run in parallel.
    let (rx0, rx1) = if per[0] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(0, 0), rule(0, 1)) };
    let (ry0, ry1) = if per[1] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(1, 0), rule(1, 1)) };
    let plane_len = p0 * p1;
    let first = lay.idx(-1, -1, 0);
    let slab = |k: usize, w: &mut [Real]| {
        // `w` is plane k (padded x and y); `at` maps a padded index into it
        let base = first + k * plane_len;
        let at = |c: usize| c - base;
        for j in 0..n[1] {
            let row = at(lay.at(0, j, k));
            let (lo, hi) = (row - 1, row + n[0]);
            if per[0] {
                w[lo] = w[row + n[0] - 1];
                w[hi] = w[row];
            } else {
                w[lo] = match rx0 {
                    CellGhost::ZeroGradient => w[row],
                    CellGhost::Value(x) => x,
                };
                w[hi] = match rx1 {
                    CellGhost::ZeroGradient => w[hi - 1],
                    CellGhost::Value(x) => x,
                };
            }
        }
        let row = |j: isize| at(lay.idx(-1, j, k as isize));
        let (g0, g1) = (row(-1), row(n[1] as isize));
        let (src0, src1) = if per[1] { (row(n[1] as isize - 1), row(0)) } else { (row(0), row(n[1] as isize - 1)) };
        set(w, g0..g0 + p0, src0, ry0);
        set(w, g1..g1 + p0, src1, ry1);
    };
    let planes = &mut v[first..first + n[2] * plane_len];
    if n[2] * plane_len < 2 * crate::par::MIN_LEN {
        planes.chunks_mut(plane_len).enumerate().for_each(|(k, w)| slab(k, w));
    } else {
        let per_task = (crate::par::MIN_LEN / plane_len).max(1);
        planes.par_chunks_mut(plane_len).with_min_len(per_task).enumerate().for_each(|(k, w)| slab(k, w));
    }
    // z: whole padded planes
    let (r0, r1) = if per[2] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(2, 0), rule(2, 1)) };
    let plane = |k: isize| lay.idx(-1, -1, k);
    let (g0, g1) = (plane(-1), plane(n[2] as isize));
    let (src0, src1) = if per[2] { (plane(n[2] as isize - 1), plane(0)) } else { (plane(0), plane(n[2] as isize - 1)) };
    set(v, g0..g0 + p0 * p1, src0, r0);
    set(v, g1..g1 + p0 * p1, src1, r1);
}

/// What one side of one axis writes into the ghosts of a face array.
#[derive(Clone, Copy)]
enum Rule {
    Zero,
    /// Ghost = edge value (open).
    Copy,
    /// Ghost = 2 w - mirror (no-slip wall with velocity component `w`).
    Wall(Real),
    /// The boundary node of the normal component = `w` (inflow), ghosts
    /// mirrored about it: 2 w - mirror.
    Inflow(Real),
    /// Ghost = mirror (free slip).
    Mirror,
    /// A periodic condition on an axis not treated as periodic: the edge value
    /// across it, the wall rule along it (as the boundary conditions' match always did).
    PeriodicFace,
}

/// The lines along axis `b` of a face array of component `a` whose ghosts a fill sets:
/// the two transverse axes `c` (`c[0] = b + 1`, `c[1] = b + 2`, mod 3) with their ranges
/// (a transverse axis below `b` includes its ghost layers, so the corners are filled
/// once, by the later axis), the ghost width `g`, the node count `nb` and the stride
/// `sb` along `b`, and the rules of its two sides.
struct Lines {
    c: [usize; 2],
    r: [std::ops::Range<isize>; 2],
    g: isize,
    nb: isize,
    sb: isize,
    rules: [Rule; 2],
}

fn lines(lay: &Layout, a: usize, b: usize, n: [usize; 3], bcs: &crate::params::Boundaries, flux: bool) -> Lines {
    let m = lay.m;
    let c = [(b + 1) % 3, (b + 2) % 3];
    let r = c.map(|cc| {
        let gc = lay.g[cc] as isize;
        if cc < b {
            -gc..m[cc] as isize + gc
        } else {
            0..m[cc] as isize
        }
    });
    Lines { c, r, g: lay.g[b] as isize, nb: n[b] as isize, sb: lay.s[b] as isize, rules: face_rules(bcs, a, b, flux) }
}

/// The rules of the two sides (min, max) of axis `b` for a face array of component `a`
/// (a flux's ghosts are zero).
fn face_rules(bcs: &crate::params::Boundaries, a: usize, b: usize, flux: bool) -> [Rule; 2] {
    [0, 1].map(|side| {
        if flux {
            return Rule::Zero;
        }
        match bcs.get(b, side) {
            BoundaryCondition::NoSlipWall { velocity } => Rule::Wall(velocity[a]),
            BoundaryCondition::FreeSlipWall => Rule::Mirror,
            BoundaryCondition::Open { .. } => Rule::Copy,
            BoundaryCondition::Periodic => Rule::PeriodicFace,
            BoundaryCondition::Inflow { velocity } if a == b => Rule::Inflow(velocity[a]),
            BoundaryCondition::Inflow { velocity } => Rule::Wall(velocity[a]),
        }
    })
}

/// Fills the ghost layers of a face array of component `a` (velocity, or with
/// `flux` the volume flux, whose ghosts are zero except on periodic axes) from
/// the boundary conditions: walls mirror about the wall with the wall velocity
/// (and zero the boundary node), an inflow sets the boundary node to its
/// normal velocity where the face is open (aperture `ap` > 0) and mirrors about it, free slip mirrors, open copies the
/// edge value, periodic wraps. Axis by axis (x, y, z), each over the ghost layers of the
/// axes before it, so edges and corners are filled too.
///
/// The zero ghosts of a flux are never written by anything else (the arrays
/// start at zero, a step writes interior nodes only and a checkpoint restores
/// the zeros it saved), so on non-periodic axes they are left as they are.
pub(crate) fn fill_face_ghosts(
    lay: &Layout,
    a: usize,
    n: [usize; 3],
    per: [bool; 3],
    bcs: &crate::params::Boundaries,
    v: &mut [Real],
    ap: &[Real],
    flux: bool,
) {
    let m = lay.m;
    // the runs below use unchecked offsets: the array must be the layout's and hold every
    // node 0..=n (a face component) or 0..n (the others) of each axis (checked once, so a
    // mismatch panics instead of writing out of bounds)
    assert!(
        v.len() == lay.len() && ap.len() >= lay.len() && (0..3).all(|b| m[b] >= n[b] + usize::from(a == b)),
        "fill_face_ghosts: array or counts do not match the layout"
    );
    for b in 0..3 {
        if flux && !per[b] {
            continue;
        }
        let Lines { c: [c1, c2], r: [r1, r2], g, nb, sb, rules } = lines(lay, a, b, n, bcs, flux);
        // Each line along b reads and writes only its own nodes, so the lines are
        // independent: the outer transverse axis (the higher one) runs in parallel. Where
        // the inner one is x (b = y or z), the lines of one outer index sit side by side in
        // memory and are handled as one bundle of contiguous runs; along x (b = x) each
        // line is a bundle of one.
        let (inner, outer, ri, ro) = if c1 < c2 { (c1, c2, r1, r2) } else { (c2, c1, r2, r1) };
        let vp = SyncPtr(v.as_mut_ptr());
        let len = v.len();
        // the lines `w` wide from `base` (coordinate 0 along b); `at(t)` = base + t sb
        let bundle = |base: isize, w: usize| {
            let at = |t: isize| {
                let i = (base + t * sb) as usize;
                debug_assert!(i + w <= len);
                i
            };
            // SAFETY (every run below): the runs stay inside the padded array (ghost layers
            // of width g), and this bundle's nodes are touched by this task only.
            let map = |dst: isize, src: isize, op: RunOp| unsafe { map_run(vp, at(dst), at(src), w, op) };
            let fill = |dst: isize, x: Real| unsafe { fill_run(vp, at(dst), w, x) };
            if a == b {
                // nodes 0..=nb on the faces
                if per[b] {
                    map(nb, 0, RunOp::Copy);
                    for s in 1..=g {
                        map(-s, nb - s, RunOp::Copy);
                        map(nb + s, s, RunOp::Copy);
                    }
                    return;
                }
                for side in 0..2 {
                    let (node, dir) = if side == 0 { (0, -1) } else { (nb, 1) };
                    match rules[side] {
                        Rule::Zero => {
                            for s in 1..=g {
                                fill(node + dir * s, 0.0);
                            }
                        }
                        Rule::Copy => {
                            for s in 1..=g {
                                map(node + dir * s, node, RunOp::Copy);
                            }
                        }
                        Rule::Wall(_) | Rule::Mirror | Rule::PeriodicFace => {
                            fill(node, 0.0);
                            for s in 1..=g {
                                map(node + dir * s, node - dir * s, RunOp::Neg);
                            }
                        }
                        Rule::Inflow(w_in) => {
                            // water enters through open area only (a closed node is a wall's)
                            let n0 = at(node);
                            for e in 0..w {
                                let we = if ap[n0 + e] > 0.0 { w_in } else { 0.0 };
                                // SAFETY: as above.
                                unsafe {
                                    vp.write(n0 + e, we);
                                    for s in 1..=g {
                                        let m = vp.read(at(node - dir * s) + e);
                                        vp.write(at(node + dir * s) + e, 2.0 * we - m);
                                    }
                                }
                            }
                        }
                    }
                }
            } else {
                // nodes 0..nb at cell centres along b
                if per[b] {
                    for s in 1..=g {
                        map(-s, nb - s, RunOp::Copy);
                        map(nb - 1 + s, s - 1, RunOp::Copy);
                    }
                    return;
                }
                for side in 0..2 {
                    for s in 1..=g {
                        let (ghost, mirror, edge) =
                            if side == 0 { (-s, s - 1, 0) } else { (nb - 1 + s, nb - s, nb - 1) };
                        let mirror = mirror.clamp(0, nb - 1);
                        match rules[side] {
                            Rule::Zero => fill(ghost, 0.0),
                            Rule::Wall(w_b) | Rule::Inflow(w_b) => map(ghost, mirror, RunOp::Reflect(w_b)),
                            Rule::Mirror => map(ghost, mirror, RunOp::Copy),
                            Rule::Copy | Rule::PeriodicFace => map(ghost, edge, RunOp::Copy),
                        }
                    }
                }
            }
        };
        let base_of = |ti: isize, to: isize| {
            let mut q = [0isize; 3];
            q[inner] = ti;
            q[outer] = to;
            lay.idx(q[0], q[1], q[2]) as isize
        };
        let x_inner = inner == 0;
        let outer_line = |to: isize| {
            if x_inner {
                bundle(base_of(ri.start, to), ri.len());
            } else {
                ri.clone().for_each(|ti| bundle(base_of(ti, to), 1));
            }
        };
        let per_task = (4096 / ri.len().max(1)).max(1);
        if ri.len() * ro.len() < 2 * 4096 {
            ro.for_each(outer_line);
        } else {
            ro.into_par_iter().with_min_len(per_task).for_each(outer_line);
        }
    }
}

/// What a ghost run is made of: its source run copied, negated, or reflected about
/// a wall velocity (`2 w - x`).
#[derive(Clone, Copy)]
enum RunOp {
    Copy,
    Neg,
    Reflect(Real),
}

/// `v[dst + e] = op(v[src + e])` for `e` in `0..w`.
///
/// # Safety
/// Both runs are inside the array and belong to the calling task.
#[inline(always)]
unsafe fn map_run(v: SyncPtr, dst: usize, src: usize, w: usize, op: RunOp) {
    match op {
        RunOp::Copy => (0..w).for_each(|e| v.write(dst + e, v.read(src + e))),
        RunOp::Neg => (0..w).for_each(|e| v.write(dst + e, -v.read(src + e))),
        RunOp::Reflect(wall) => (0..w).for_each(|e| v.write(dst + e, 2.0 * wall - v.read(src + e))),
    }
}

/// `v[dst + e] = x` for `e` in `0..w`.
///
/// # Safety
/// The run is inside the array and belongs to the calling task.
#[inline(always)]
unsafe fn fill_run(v: SyncPtr, dst: usize, w: usize, x: Real) {
    for e in 0..w {
        v.write(dst + e, x);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{Boundaries, BoundaryCondition as Bc};
    use ifprs_core::rng::Rng;
    use ifprs_core::Vec3;

    /// The face-ghost fill as it was before its lines ran in parallel and in bundles
    /// (one line at a time, serial): the reference the new one must match bit for bit.
    #[allow(clippy::too_many_arguments)]
    fn reference_fill_face_ghosts(
        lay: &Layout,
        a: usize,
        n: [usize; 3],
        per: [bool; 3],
        bcs: &crate::params::Boundaries,
        v: &mut [Real],
        ap: &[Real],
        flux: bool,
    ) {
        let m = lay.m;
        for b in 0..3 {
            if flux && !per[b] {
                continue;
            }
            let Lines { c: [c1, c2], r: [r1, r2], g, nb, sb, rules } = lines(lay, a, b, n, bcs, flux);
            for t2 in r2.clone() {
                for t1 in r1.clone() {
                    let mut q = [0isize; 3];
                    q[c1] = t1;
                    q[c2] = t2;
                    // index of coordinate 0 along b in this line; `at(t)` = base + t sb
                    let base = lay.idx(q[0], q[1], q[2]) as isize;
                    let at = |t: isize| (base + t * sb) as usize;
                    if a == b {
                        // nodes 0..=nb on the faces
                        if per[b] {
                            v[at(nb)] = v[at(0)];
                            for s in 1..=g {
                                v[at(-s)] = v[at(nb - s)];
                                v[at(nb + s)] = v[at(s)];
                            }
                            continue;
                        }
                        for side in 0..2 {
                            let (node, dir) = if side == 0 { (0, -1) } else { (nb, 1) };
                            match rules[side] {
                                Rule::Zero => {
                                    for s in 1..=g {
                                        v[at(node + dir * s)] = 0.0;
                                    }
                                }
                                Rule::Copy => {
                                    let x = v[at(node)];
                                    for s in 1..=g {
                                        v[at(node + dir * s)] = x;
                                    }
                                }
                                Rule::Wall(_) | Rule::Mirror | Rule::PeriodicFace => {
                                    v[at(node)] = 0.0;
                                    for s in 1..=g {
                                        v[at(node + dir * s)] = -v[at(node - dir * s)];
                                    }
                                }
                                Rule::Inflow(w) => {
                                    // water enters through open area only (a closed node is a wall's)
                                    let w = if ap[at(node)] > 0.0 { w } else { 0.0 };
                                    v[at(node)] = w;
                                    for s in 1..=g {
                                        v[at(node + dir * s)] = 2.0 * w - v[at(node - dir * s)];
                                    }
                                }
                            }
                        }
                    } else {
                        // nodes 0..nb at cell centres along b
                        if per[b] {
                            for s in 1..=g {
                                v[at(-s)] = v[at(nb - s)];
                                v[at(nb - 1 + s)] = v[at(s - 1)];
                            }
                            continue;
                        }
                        for side in 0..2 {
                            for s in 1..=g {
                                let (ghost, mirror, edge) =
                                    if side == 0 { (-s, s - 1, 0) } else { (nb - 1 + s, nb - s, nb - 1) };
                                let val = match rules[side] {
                                    Rule::Zero => 0.0,
                                    Rule::Wall(w) | Rule::Inflow(w) => 2.0 * w - v[at(mirror.clamp(0, nb - 1))],
                                    Rule::Mirror => v[at(mirror.clamp(0, nb - 1))],
                                    Rule::Copy | Rule::PeriodicFace => v[at(edge)],
                                };
                                v[at(ghost)] = val;
                            }
                        }
                    }
                }
            }
        }
    }

    /// The cell-ghost fill as it was before its slabs ran in parallel (serial).
    fn reference_fill_cell_ghosts<F: Fn(usize, usize) -> CellGhost>(
        lay: &Layout,
        n: [usize; 3],
        per: [bool; 3],
        v: &mut [Real],
        rule: F,
    ) {
        debug_assert_eq!(lay.g, [1, 1, 1]);
        let set = |v: &mut [Real], dst: std::ops::Range<usize>, src: usize, g: CellGhost| match g {
            CellGhost::ZeroGradient => v.copy_within(src..src + dst.len(), dst.start),
            CellGhost::Value(x) => v[dst].fill(x),
        };
        let (p0, p1) = (lay.p[0], lay.p[1]);
        // x: single values per interior row
        let (r0, r1) =
            if per[0] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(0, 0), rule(0, 1)) };
        for k in 0..n[2] {
            for j in 0..n[1] {
                let row = lay.at(0, j, k);
                let (lo, hi) = (row - 1, row + n[0]);
                if per[0] {
                    v[lo] = v[row + n[0] - 1];
                    v[hi] = v[row];
                } else {
                    v[lo] = match r0 {
                        CellGhost::ZeroGradient => v[row],
                        CellGhost::Value(x) => x,
                    };
                    v[hi] = match r1 {
                        CellGhost::ZeroGradient => v[hi - 1],
                        CellGhost::Value(x) => x,
                    };
                }
            }
        }
        // y: whole padded rows per interior z
        let (r0, r1) =
            if per[1] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(1, 0), rule(1, 1)) };
        for k in 0..n[2] {
            let row = |j: isize| lay.idx(-1, j, k as isize);
            let (g0, g1) = (row(-1), row(n[1] as isize));
            let (src0, src1) = if per[1] { (row(n[1] as isize - 1), row(0)) } else { (row(0), row(n[1] as isize - 1)) };
            set(v, g0..g0 + p0, src0, r0);
            set(v, g1..g1 + p0, src1, r1);
        }
        // z: whole padded planes
        let (r0, r1) =
            if per[2] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(2, 0), rule(2, 1)) };
        let plane = |k: isize| lay.idx(-1, -1, k);
        let (g0, g1) = (plane(-1), plane(n[2] as isize));
        let (src0, src1) =
            if per[2] { (plane(n[2] as isize - 1), plane(0)) } else { (plane(0), plane(n[2] as isize - 1)) };
        set(v, g0..g0 + p0 * p1, src0, r0);
        set(v, g1..g1 + p0 * p1, src1, r1);
    }

    #[test]
    fn the_parallel_cell_ghost_fill_equals_the_serial_fill_bit_for_bit() {
        let n = [40usize, 30, 50]; // 42 x 32 padded cells a plane, 50 planes: the parallel path
        let lay = Layout::new(n, 1);
        let mut rng = Rng::new(11);
        let v0: Vec<Real> = (0..lay.len()).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
        for per in [[false; 3], [true, false, false], [false, true, true], [true; 3]] {
            let rule = |a: usize, s: usize| {
                if (a + s) % 2 == 0 {
                    CellGhost::ZeroGradient
                } else {
                    CellGhost::Value(0.25 * a as Real - s as Real)
                }
            };
            let (mut got, mut want) = (v0.clone(), v0.clone());
            fill_cell_ghosts(&lay, n, per, &mut got, rule);
            reference_fill_cell_ghosts(&lay, n, per, &mut want, rule);
            assert!(got.iter().zip(&want).all(|(x, y)| x.to_bits() == y.to_bits()), "periodic {per:?}");
        }
    }

    #[test]
    fn the_parallel_bundled_face_ghost_fill_equals_the_serial_line_by_line_fill_bit_for_bit() {
        // big enough that every axis takes the parallel path (>= 8192 lines per axis)
        let n = [96usize, 96, 96];
        let w = Vec3::new(0.3, -0.2, 0.1);
        let inflow = Bc::Inflow { velocity: Vec3::new(0.05, 0.07, -0.02) };
        let sets = [
            Boundaries::all(Bc::NoSlipWall { velocity: w }),
            Boundaries::all(Bc::FreeSlipWall).with(crate::params::Side::ZMax, Bc::Open { p_dyn: 0.0 }),
            Boundaries::all(Bc::WALL)
                .periodic(0)
                .with(crate::params::Side::ZMin, inflow)
                .with(crate::params::Side::ZMax, Bc::Open { p_dyn: 1.0 }),
            Boundaries::all(Bc::WALL).periodic(1).periodic(2).with(crate::params::Side::XMin, inflow),
            Boundaries::all(Bc::Periodic),
        ];
        let mut rng = Rng::new(7);
        // the big grid (parallel path), a small one (serial path) and a 2D one whose one
        // periodic cell in y is flat (no ghost layers along it, as the solver lays it out)
        let small = Boundaries::all(Bc::WALL).with(crate::params::Side::ZMax, Bc::Open { p_dyn: 0.0 });
        let flat_y = Boundaries::all(Bc::WALL).periodic(1).with(crate::params::Side::XMin, inflow);
        let grids = sets.iter().map(|&b| (n, b)).chain([([10, 7, 5], small), ([12, 1, 9], flat_y)]);
        for (n, bcs) in grids {
            let per = bcs.periodic_axes();
            let flat = [0, 1, 2].map(|b| n[b] == 1 && per[b]);
            for a in 0..3 {
                let mut m = n;
                m[a] += 1;
                let lay = Layout::with_ghosts(m, [0, 1, 2].map(|b| if flat[b] { 0 } else { 2 }));
                let ap: Vec<Real> =
                    (0..lay.len()).map(|_| if rng.uniform_in(0.0, 1.0) < 0.8 { 1.0 } else { 0.0 }).collect();
                let v0: Vec<Real> = (0..lay.len()).map(|_| rng.uniform_in(-1.0, 1.0)).collect();
                for flux in [false, true] {
                    let (mut got, mut want) = (v0.clone(), v0.clone());
                    fill_face_ghosts(&lay, a, n, per, &bcs, &mut got, &ap, flux);
                    reference_fill_face_ghosts(&lay, a, n, per, &bcs, &mut want, &ap, flux);
                    let same = got.iter().zip(&want).all(|(x, y)| x.to_bits() == y.to_bits());
                    assert!(same, "grid {n:?}, component {a}, flux {flux}, boundaries {bcs:?}");
                }
            }
        }
    }
}
