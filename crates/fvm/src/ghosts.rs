//! Ghost layers of the padded cell and face arrays: what the domain's
//! boundary conditions put beyond each face (walls mirror about the wall,
//! free slip mirrors, open faces copy the edge value or hold a set value,
//! periodic axes wrap). The momentum stencils, the pressure ghosts and the
//! spread coupling fields read them.
//!
//! It must not know about the discretisation that reads the ghosts.

use crate::grid::Layout;
use crate::params::BoundaryCondition;
use ifprs_core::Real;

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
    let set = |v: &mut [Real], dst: std::ops::Range<usize>, src: usize, g: CellGhost| match g {
        CellGhost::ZeroGradient => v.copy_within(src..src + dst.len(), dst.start),
        CellGhost::Value(x) => v[dst].fill(x),
    };
    let (p0, p1) = (lay.p[0], lay.p[1]);
    // x: single values per interior row
    let (r0, r1) = if per[0] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(0, 0), rule(0, 1)) };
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
    let (r0, r1) = if per[1] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(1, 0), rule(1, 1)) };
    for k in 0..n[2] {
        let row = |j: isize| lay.idx(-1, j, k as isize);
        let (g0, g1) = (row(-1), row(n[1] as isize));
        let (src0, src1) = if per[1] { (row(n[1] as isize - 1), row(0)) } else { (row(0), row(n[1] as isize - 1)) };
        set(v, g0..g0 + p0, src0, r0);
        set(v, g1..g1 + p0, src1, r1);
    }
    // z: whole padded planes
    let (r0, r1) = if per[2] { (CellGhost::ZeroGradient, CellGhost::ZeroGradient) } else { (rule(2, 0), rule(2, 1)) };
    let plane = |k: isize| lay.idx(-1, -1, k);
    let (g0, g1) = (plane(-1), plane(n[2] as isize));
    let (src0, src1) = if per[2] { (plane(n[2] as isize - 1), plane(0)) } else { (plane(0), plane(n[2] as isize - 1)) };
    set(v, g0..g0 + p0 * p1, src0, r0);
    set(v, g1..g1 + p0 * p1, src1, r1);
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
    /// What one side of one axis writes into its ghosts.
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
    let m = lay.m;
    for b in 0..3 {
        if flux && !per[b] {
            continue;
        }
        let g = lay.g[b] as isize;
        let (c1, c2) = ((b + 1) % 3, (b + 2) % 3);
        let (g1, g2) = (lay.g[c1] as isize, lay.g[c2] as isize);
        let r1 = if c1 < b { -g1..m[c1] as isize + g1 } else { 0..m[c1] as isize };
        let r2 = if c2 < b { -g2..m[c2] as isize + g2 } else { 0..m[c2] as isize };
        let nb = n[b] as isize;
        let sb = lay.s[b] as isize;
        let rules = [0, 1].map(|side| {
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
        });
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
