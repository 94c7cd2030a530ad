//! Checkpoint of the dynamic state of a [`FluidSolver`].
//!
//! The solver is rebuilt from the scene (grid, cut-cell geometry,
//! parameters: everything `FluidSolver::new` derives from them is static),
//! then [`Checkpoint::restore`] overwrites every array a step writes, raw and
//! with its ghost layers: face velocities and the predictor buffer they are
//! swapped with, the explicit terms of the current and previous level (AB2
//! history) with their parts (advection, viscous term, fluxes, face alpha,
//! correction coefficients, the embedded-wall coefficients of the cut
//! nodes), the padded input copies and the accumulated dynamic pressure, the
//! coupling inputs (`alpha_c`, `alpha_c_prev`, force density, drag
//! coefficient), every cell output, the LES fields, the time, the step
//! count, the previous step (`dt_prev`, variable-step AB2 weights) and
//! whether the explicit terms are current. So the next step performs
//! exactly the operations of the uninterrupted run.
//!
//! The pressure solver keeps no state between steps that a step reads: each
//! solve starts from a zero increment, and coefficients, coarse operators and
//! the coarsest factorisation are rebuilt every step (its closed-region
//! labelling depends only on which faces carry flux, which is static).
//!
//! The destructuring below names every field of [`FluidSolver`] and `Comp`
//! on purpose: a new field does not compile until it is either saved here or
//! marked as static/scratch.

use crate::error::FvmError;
use crate::momentum::CutNode;
use crate::multigrid::MgReport;
use crate::solver::{Comp, FluidSolver, FluidStepReport};
use ifprs_core::{ByteReader, ByteWriter, Checkpoint, Column, Real};

const TAG: &[u8; 4] = b"FVM1";
const TAG_END: &[u8; 4] = b"FVM.";

fn fail(msg: impl Into<String>) -> FvmError {
    FvmError::Checkpoint(msg.into())
}

const COMP_NAMES: [&str; 9] = [
    "face velocity",
    "predicted velocity",
    "advection term",
    "viscous term",
    "explicit terms",
    "explicit terms (previous level)",
    "face flux",
    "face alpha",
    "correction coefficient",
];

/// The dynamic arrays of a velocity component, in checkpoint order.
fn comp_arrays_mut(c: &mut Comp) -> ([&mut Vec<Real>; 9], &mut Vec<CutNode>) {
    let Comp {
        // Static (layout, apertures, control volumes, node ranges).
        lay: _,
        u,
        us,
        adv,
        vis,
        e,
        eprev,
        ive: _,
        flux,
        ap: _,
        af,
        cf,
        cut,
        solved: _,
        range: _,
        spans: _,
    } = c;
    ([u, us, adv, vis, e, eprev, flux, af, cf], cut)
}

fn comp_arrays(c: &Comp) -> [&Vec<Real>; 9] {
    [&c.u, &c.us, &c.adv, &c.vis, &c.e, &c.eprev, &c.flux, &c.af, &c.cf]
}

const PAD_NAMES: [&str; 7] = [
    "padded alpha",
    "padded drag",
    "padded force x",
    "padded force y",
    "padded force z",
    "kc",
    "padded dynamic pressure",
];

const COLUMN_NAMES: [&str; 22] = [
    "alpha_c",
    "alpha_c_prev",
    "force density x",
    "force density y",
    "force density z",
    "drag coefficient",
    "cell velocity u",
    "cell velocity v",
    "cell velocity w",
    "pressure",
    "dynamic pressure",
    "pressure gradient x",
    "pressure gradient y",
    "pressure gradient z",
    "viscous stress divergence x",
    "viscous stress divergence y",
    "viscous stress divergence z",
    "material acceleration x",
    "material acceleration y",
    "material acceleration z",
    "sub-grid viscosity",
    "sub-grid kinetic energy",
];

/// Every dynamic array of the solver outside the components, in checkpoint
/// order: padded cell arrays, then flat columns; with the scalars.
#[allow(clippy::type_complexity)]
fn solver_state_mut(
    s: &mut FluidSolver,
) -> ([&mut Vec<Real>; 7], [&mut Column<Real>; 22], &mut [Comp; 3], (&mut Real, &mut u64, &mut Real, &mut bool)) {
    let FluidSolver {
        // Static: rebuilt from the scene by `FluidSolver::new`.
        grid: _,
        geometry: _,
        params: _,
        n: _,
        is2d: _,
        flat: _,
        per: _,
        lay_c: _,
        cell_spans: _,
        all_spans: _,
        sv: _,
        sp: _,
        comps,
        th: _,
        alpha_pad,
        drag_pad,
        fpad,
        kc,
        pd,
        inv_area: _,
        alpha_c,
        alpha_prev,
        force,
        drag,
        vel,
        p,
        p_dyn,
        grad_p,
        visc,
        dudt,
        nu_sgs,
        k_sgs,
        // No state between steps (see the module docs).
        mg: _,
        time,
        steps,
        dt_prev,
        explicit_valid,
        // Set by the coupling when it builds the system, not state.
        alpha_lagged: _,
        // Scratch of the reductions; timings.
        part_arg: _,
        part_sm: _,
        phases: _,
        // Diagnostics (a captured pressure system), not state.
        capture_next: _,
        captured: _,
        // A cache of the state's rates (cleared on restore).
        rates: _,
    } = s;
    let [f0, f1, f2] = fpad;
    let [fo0, fo1, fo2] = force;
    let [v0, v1, v2] = vel;
    let [g0, g1, g2] = grad_p;
    let [s0, s1, s2] = visc;
    let [d0, d1, d2] = dudt;
    (
        [alpha_pad, drag_pad, f0, f1, f2, kc, pd],
        [
            alpha_c, alpha_prev, fo0, fo1, fo2, drag, v0, v1, v2, p, p_dyn, g0, g1, g2, s0, s1, s2, d0, d1, d2, nu_sgs,
            k_sgs,
        ],
        comps,
        (time, steps, dt_prev, explicit_valid),
    )
}

fn solver_pads(s: &FluidSolver) -> [&Vec<Real>; 7] {
    [&s.alpha_pad, &s.drag_pad, &s.fpad[0], &s.fpad[1], &s.fpad[2], &s.kc, &s.pd]
}

fn solver_columns(s: &FluidSolver) -> [&Column<Real>; 22] {
    [
        &s.alpha_c,
        &s.alpha_prev,
        &s.force[0],
        &s.force[1],
        &s.force[2],
        &s.drag,
        &s.vel[0],
        &s.vel[1],
        &s.vel[2],
        &s.p,
        &s.p_dyn,
        &s.grad_p[0],
        &s.grad_p[1],
        &s.grad_p[2],
        &s.visc[0],
        &s.visc[1],
        &s.visc[2],
        &s.dudt[0],
        &s.dudt[1],
        &s.dudt[2],
        &s.nu_sgs,
        &s.k_sgs,
    ]
}

impl Checkpoint for FluidSolver {
    type Error = FvmError;

    fn save(&self, w: &mut ByteWriter) {
        w.tag(TAG);
        let [nx, ny, nz] = self.grid.n();
        w.usize(nx);
        w.usize(ny);
        w.usize(nz);
        w.f64(self.time);
        w.u64(self.steps);
        w.f64(self.dt_prev);
        w.bool(self.explicit_valid);
        for c in &self.comps {
            for v in comp_arrays(c) {
                w.f64s(v);
            }
            w.usize(c.cut.len());
            for cn in &c.cut {
                // p and xi are static.
                let CutNode { p: _, xi: _, aw, vis } = *cn;
                w.f64(aw);
                w.f64(vis);
            }
        }
        for v in solver_pads(self) {
            w.f64s(v);
        }
        for c in solver_columns(self) {
            w.f64s(c.as_slice());
        }
        w.tag(TAG_END);
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), FvmError> {
        r.expect_tag(TAG, "fluid state")?;
        let n = [r.usize("grid nx")?, r.usize("grid ny")?, r.usize("grid nz")?];
        if n != self.grid.n() {
            return Err(fail(format!("saved on a {n:?} grid, the scene's grid is {:?}", self.grid.n())));
        }
        // Everything is read (and its length checked) before anything is
        // committed, so a failure leaves the solver unchanged.
        let time = r.f64("fluid time")?;
        let steps = r.u64("fluid steps")?;
        let dt_prev = r.f64("fluid dt_prev")?;
        let explicit_valid = r.bool("fluid explicit_valid")?;
        let mut comps = Vec::with_capacity(3);
        for (a, c) in self.comps.iter().enumerate() {
            let mut arrays = Vec::with_capacity(9);
            for (v, what) in comp_arrays(c).into_iter().zip(COMP_NAMES) {
                arrays.push(r.f64s_exact(v.len(), what)?);
            }
            let ncut = r.len(16, "cut nodes")?;
            if ncut != c.cut.len() {
                return Err(fail(format!(
                    "velocity component {a}: {ncut} cut nodes saved, the geometry has {}",
                    c.cut.len()
                )));
            }
            let mut cut = Vec::with_capacity(ncut);
            for _ in 0..ncut {
                cut.push((r.f64("cut node wall coefficient")?, r.f64("cut node viscous term")?));
            }
            comps.push((arrays, cut));
        }
        let mut pads = Vec::with_capacity(PAD_NAMES.len());
        for (v, what) in solver_pads(self).into_iter().zip(PAD_NAMES) {
            pads.push(r.f64s_exact(v.len(), what)?);
        }
        let mut cols = Vec::with_capacity(COLUMN_NAMES.len());
        for (c, what) in solver_columns(self).into_iter().zip(COLUMN_NAMES) {
            cols.push(r.f64s_exact(c.len(), what)?);
        }
        r.expect_tag(TAG_END, "end of fluid state")?;

        // Commit.
        let (pad_dst, col_dst, comp_dst, scalars) = solver_state_mut(self);
        *scalars.0 = time;
        *scalars.1 = steps;
        *scalars.2 = dt_prev;
        *scalars.3 = explicit_valid;
        for (c, (arrays, cut)) in comp_dst.iter_mut().zip(comps) {
            let (dst, cut_dst) = comp_arrays_mut(c);
            for (d, v) in dst.into_iter().zip(arrays) {
                *d = v;
            }
            for (cn, (aw, vis)) in cut_dst.iter_mut().zip(cut) {
                cn.aw = aw;
                cn.vis = vis;
            }
        }
        for (d, v) in pad_dst.into_iter().zip(pads) {
            *d = v;
        }
        for (d, v) in col_dst.into_iter().zip(cols) {
            *d = Column::from_vec(v);
        }
        self.rates = None;
        Ok(())
    }
}

/// The report of a pressure solve (kept in the engine's last step summary).
impl Checkpoint for MgReport {
    type Error = FvmError;

    fn save(&self, w: &mut ByteWriter) {
        let MgReport { cycles, initial_residual, final_residual, mean_factor, max_factor } = *self;
        w.usize(cycles);
        w.f64(initial_residual);
        w.f64(final_residual);
        w.f64(mean_factor);
        w.f64(max_factor);
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), FvmError> {
        *self = MgReport {
            cycles: r.usize("pressure cycles")?,
            initial_residual: r.f64("pressure initial residual")?,
            final_residual: r.f64("pressure final residual")?,
            mean_factor: r.f64("pressure mean factor")?,
            max_factor: r.f64("pressure max factor")?,
        };
        Ok(())
    }
}

/// The report of a fluid step (kept in the engine's last step summary).
impl Checkpoint for FluidStepReport {
    type Error = FvmError;

    fn save(&self, w: &mut ByteWriter) {
        let FluidStepReport {
            dt,
            time,
            courant,
            courant_cell,
            viscous_number,
            pressure,
            velocity_scale,
            continuity_residual,
            closed_volume_defect,
            time_momentum_s,
            time_pressure_s,
        } = *self;
        w.f64(dt);
        w.f64(time);
        w.f64(courant);
        for c in courant_cell {
            w.usize(c);
        }
        w.f64(viscous_number);
        pressure.save(w);
        w.f64(velocity_scale);
        w.f64(continuity_residual);
        w.f64(closed_volume_defect);
        w.f64(time_momentum_s);
        w.f64(time_pressure_s);
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), FvmError> {
        let dt = r.f64("fluid report dt")?;
        let time = r.f64("fluid report time")?;
        let courant = r.f64("fluid report courant")?;
        let courant_cell = [r.usize("courant cell")?, r.usize("courant cell")?, r.usize("courant cell")?];
        let viscous_number = r.f64("fluid report viscous number")?;
        let mut pressure = MgReport::default();
        pressure.restore(r)?;
        *self = FluidStepReport {
            dt,
            time,
            courant,
            courant_cell,
            viscous_number,
            pressure,
            velocity_scale: r.f64("fluid report velocity scale")?,
            continuity_residual: r.f64("fluid report continuity residual")?,
            closed_volume_defect: r.f64("fluid report closed volume defect")?,
            time_momentum_s: r.f64("fluid report momentum time")?,
            time_pressure_s: r.f64("fluid report pressure time")?,
        };
        Ok(())
    }
}
