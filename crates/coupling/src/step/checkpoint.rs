//! Checkpoint of the dynamic state of a [`CoupledSystem`] (a child module of
//! [`crate::step`], so it reads the private state directly).
//!
//! Saved: the DEM and the fluid (their own [`Checkpoint`] implementations),
//! the time and step count, the momentum the particles gave in the last step
//! (reported by the next one), the particle ids the per-particle arrays are
//! aligned with, and the per-particle arrays themselves: the interaction
//! force of the last DEM advance and the drag coefficient (spread onto the
//! grid at the start of the next step), and the sampled fluid state (exported
//! in particle snapshots), and the state of the stochastic lateral models
//! (their generators, by particle id). The cell-field scratch is zeroed and
//! rewritten by every spread, the lateral-model scratch every step;
//! geometry, parameters and fluid properties are rebuilt from the scene.
//!
//! State added to the coupled step (e.g. the generator of a stochastic force
//! model) belongs here too: save it in `save` and read it back in `restore`
//! in the same order. The destructuring below names every field of
//! [`CoupledSystem`] and of its per-particle arrays on purpose: a new field
//! does not compile until it is either saved or marked as rebuilt/scratch.

use super::{CoupledReport, CoupledSystem, PerParticle};
use crate::CouplingError;
use ifprs_core::{ByteReader, ByteWriter, Checkpoint, Real, Vec3};

const TAG: &[u8; 4] = b"CPL1";
const TAG_END: &[u8; 4] = b"CPL.";

fn fail(msg: impl Into<String>) -> CouplingError {
    CouplingError::Checkpoint(msg.into())
}

/// Number of per-particle arrays.
const PP_ARRAYS: usize = 21;

/// The per-particle arrays in checkpoint order.
fn per_particle(pp: &PerParticle) -> [&Vec<Real>; PP_ARRAYS] {
    let PerParticle {
        u,
        alpha,
        grad_p,
        visc,
        dudt,
        f_int,
        neg_f,
        beta,
        volume,
    } = pp;
    [
        &u[0], &u[1], &u[2], alpha, &grad_p[0], &grad_p[1], &grad_p[2], &visc[0], &visc[1],
        &visc[2], &dudt[0], &dudt[1], &dudt[2], &f_int[0], &f_int[1], &f_int[2], &neg_f[0],
        &neg_f[1], &neg_f[2], beta, volume,
    ]
}

fn per_particle_mut(pp: &mut PerParticle) -> [&mut Vec<Real>; PP_ARRAYS] {
    let PerParticle {
        u,
        alpha,
        grad_p,
        visc,
        dudt,
        f_int,
        neg_f,
        beta,
        volume,
    } = pp;
    let [u0, u1, u2] = u;
    let [g0, g1, g2] = grad_p;
    let [v0, v1, v2] = visc;
    let [d0, d1, d2] = dudt;
    let [f0, f1, f2] = f_int;
    let [n0, n1, n2] = neg_f;
    [
        u0, u1, u2, alpha, g0, g1, g2, v0, v1, v2, d0, d1, d2, f0, f1, f2, n0, n1, n2, beta, volume,
    ]
}

impl Checkpoint for CoupledSystem {
    type Error = CouplingError;

    fn save(&self, w: &mut ByteWriter) {
        let CoupledSystem {
            dem,
            fluid,
            // Rebuilt from the scene.
            geom: _,
            params: _,
            props: _,
            pp,
            ids,
            // Zeroed and rewritten by every spread (where it wrote: `touched`).
            cell: _,
            touched: _,
            touched_now: _,
            // Filled by a step's spread and emptied by its sampling (and by a failed step or a restore).
            samples: _,
            scratch: _,
            time,
            steps,
            last_momentum_from_particles,
            lateral_state,
            // Rebuilt every step.
            lat: _,
            // Diagnostics of this process only.
            phase_s: _,
        } = self;
        w.tag(TAG);
        dem.save(w);
        fluid.save(w);
        w.f64(*time);
        w.u64(*steps);
        w.vec3(last_momentum_from_particles);
        w.u64s(ids);
        for v in per_particle(pp) {
            w.f64s(v);
        }
        lateral_state.save(w);
        w.tag(TAG_END);
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), CouplingError> {
        // the weights kept by a spread belong to the particles before the restore
        self.samples.invalidate();
        r.expect_tag(TAG, "coupled state")?;
        self.dem
            .restore(r)
            .map_err(|e| fail(format!("particles: {e}")))?;
        self.fluid
            .restore(r)
            .map_err(|e| fail(format!("fluid: {e}")))?;
        let time = r.f64("coupling time")?;
        let steps = r.u64("coupling steps")?;
        let last: Vec3 = r.vec3("momentum from particles")?;
        let ids = r.u64s("coupling particle ids")?;
        let mut arrays = Vec::with_capacity(PP_ARRAYS);
        for _ in 0..PP_ARRAYS {
            arrays.push(r.f64s("coupling per-particle array")?);
        }
        let mut lateral = crate::lateral::LateralState::default();
        lateral.restore(r)?;
        r.expect_tag(TAG_END, "end of coupled state")?;
        // The interaction force is indexed like `ids` (the previous step's
        // particles); the other arrays like the particles after that step.
        let m = ids.len();
        if arrays[13..16].iter().any(|a| a.len() != m) {
            return Err(fail(format!(
                "interaction force arrays do not match the {m} particle ids"
            )));
        }
        self.time = time;
        self.steps = steps;
        self.last_momentum_from_particles = last;
        self.ids = ids;
        self.lateral_state = lateral;
        for (d, v) in per_particle_mut(&mut self.pp).into_iter().zip(arrays) {
            *d = v;
        }
        // the restored fluid inputs may differ from the no-particle values anywhere
        self.touch_everything();
        Ok(())
    }
}

/// The report of a coupled step (the engine keeps the last one).
impl Checkpoint for CoupledReport {
    type Error = CouplingError;

    fn save(&self, w: &mut ByteWriter) {
        let CoupledReport {
            dt,
            time,
            dem,
            fluid,
            momentum_to_fluid,
            momentum_from_particles,
            momentum_imbalance,
            volume_on_grid,
            volume_of_particles,
            max_alpha_p,
            clamped_cells,
            semi_implicit,
            drag_number,
            time_coupling_s,
        } = self;
        w.f64(*dt);
        w.f64(*time);
        dem.save(w);
        fluid.save(w);
        w.vec3(momentum_to_fluid);
        w.vec3(momentum_from_particles);
        w.f64(*momentum_imbalance);
        w.f64(*volume_on_grid);
        w.f64(*volume_of_particles);
        w.f64(*max_alpha_p);
        w.usize(*clamped_cells);
        w.bool(*semi_implicit);
        w.f64(*drag_number);
        w.f64(*time_coupling_s);
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), CouplingError> {
        let dt = r.f64("coupled report dt")?;
        let time = r.f64("coupled report time")?;
        let mut dem = ifprs_dem::StepReport::default();
        dem.restore(r).map_err(|e| fail(e.to_string()))?;
        let mut fluid = ifprs_fvm::FluidStepReport::default();
        fluid.restore(r).map_err(|e| fail(e.to_string()))?;
        *self = CoupledReport {
            dt,
            time,
            dem,
            fluid,
            momentum_to_fluid: r.vec3("coupled report momentum to fluid")?,
            momentum_from_particles: r.vec3("coupled report momentum from particles")?,
            momentum_imbalance: r.f64("coupled report momentum imbalance")?,
            volume_on_grid: r.f64("coupled report volume on grid")?,
            volume_of_particles: r.f64("coupled report particle volume")?,
            max_alpha_p: r.f64("coupled report max alpha_p")?,
            clamped_cells: r.usize("coupled report clamped cells")?,
            semi_implicit: r.bool("coupled report semi-implicit")?,
            drag_number: r.f64("coupled report drag number")?,
            time_coupling_s: r.f64("coupled report coupling time")?,
        };
        Ok(())
    }
}

/// The lateral-model settings (part of the scene the engine saves).
impl Checkpoint for crate::lateral::LateralModels {
    type Error = CouplingError;

    fn save(&self, w: &mut ByteWriter) {
        use crate::lateral::{
            Dispersion, LateralModels, PipeAxis, Shape, Shedding, SheddingMode, WallDrag,
        };
        let LateralModels {
            seed,
            magnus,
            rotational_drag,
            saffman,
            dispersion,
            shedding,
            shape,
            wall_drag,
        } = self;
        w.tag(b"LATM");
        w.u64(*seed);
        w.bool(magnus.is_some());
        if let Some(m) = magnus {
            w.str(m.name());
        }
        w.bool(*rotational_drag);
        w.u8(match saffman {
            None => 0,
            Some(false) => 1,
            Some(true) => 2,
        });
        w.bool(dispersion.is_some());
        if let Some(Dispersion {
            background_k,
            background_length,
        }) = dispersion
        {
            w.f64(*background_k);
            w.f64(*background_length);
        }
        w.bool(shedding.is_some());
        if let Some(Shedding {
            mode,
            lift_coefficient,
        }) = shedding
        {
            w.u8(match mode {
                SheddingMode::Lower => 0,
                SheddingMode::Higher => 1,
            });
            w.f64(*lift_coefficient);
        }
        w.bool(shape.is_some());
        if let Some(Shape {
            corey_mean,
            corey_std,
            lift_max,
            orientation_time,
        }) = shape
        {
            for v in [corey_mean, corey_std, lift_max, orientation_time] {
                w.f64(*v);
            }
        }
        w.bool(wall_drag.is_some());
        if let Some(WallDrag {
            contact_factor,
            decay_exponent,
            pipe,
        }) = wall_drag
        {
            w.f64(*contact_factor);
            w.f64(*decay_exponent);
            w.bool(pipe.is_some());
            if let Some(PipeAxis { start, end, radius }) = pipe {
                w.vec3(start);
                w.vec3(end);
                w.f64(*radius);
            }
        }
    }

    fn restore(&mut self, r: &mut ByteReader<'_>) -> Result<(), CouplingError> {
        use crate::lateral::{
            Dispersion, LateralModels, MagnusCoefficient, PipeAxis, Shape, Shedding, SheddingMode,
            WallDrag,
        };
        r.expect_tag(b"LATM", "lateral models")?;
        let seed = r.u64("lateral seed")?;
        let magnus = if r.bool("magnus present")? {
            let name = r.str("magnus coefficient")?;
            Some(
                MagnusCoefficient::from_name(&name)
                    .ok_or_else(|| fail(format!("unknown Magnus coefficient model {name:?}")))?,
            )
        } else {
            None
        };
        let rotational_drag = r.bool("rotational drag")?;
        let saffman = match r.u8("saffman")? {
            0 => None,
            1 => Some(false),
            2 => Some(true),
            k => return Err(fail(format!("unknown Saffman setting {k}"))),
        };
        let dispersion = if r.bool("dispersion present")? {
            Some(Dispersion {
                background_k: r.f64("dispersion background k")?,
                background_length: r.f64("dispersion background length")?,
            })
        } else {
            None
        };
        let shedding = if r.bool("shedding present")? {
            let mode = match r.u8("shedding mode")? {
                0 => SheddingMode::Lower,
                1 => SheddingMode::Higher,
                k => return Err(fail(format!("unknown shedding mode {k}"))),
            };
            Some(Shedding {
                mode,
                lift_coefficient: r.f64("shedding lift coefficient")?,
            })
        } else {
            None
        };
        let shape = if r.bool("shape present")? {
            Some(Shape {
                corey_mean: r.f64("shape corey mean")?,
                corey_std: r.f64("shape corey std")?,
                lift_max: r.f64("shape lift max")?,
                orientation_time: r.f64("shape orientation time")?,
            })
        } else {
            None
        };
        let wall_drag = if r.bool("wall drag present")? {
            let contact_factor = r.f64("wall drag contact factor")?;
            let decay_exponent = r.f64("wall drag decay exponent")?;
            let pipe = if r.bool("wall drag pipe present")? {
                Some(PipeAxis {
                    start: r.vec3("wall drag pipe start")?,
                    end: r.vec3("wall drag pipe end")?,
                    radius: r.f64("wall drag pipe radius")?,
                })
            } else {
                None
            };
            Some(WallDrag {
                contact_factor,
                decay_exponent,
                pipe,
            })
        } else {
            None
        };
        *self = LateralModels {
            seed,
            magnus,
            rotational_drag,
            saffman,
            dispersion,
            shedding,
            shape,
            wall_drag,
        };
        Ok(())
    }
}
