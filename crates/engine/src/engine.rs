//! The [`Engine`]: a built scene that advances in time and produces snapshots.

use std::sync::Arc;
use std::time::Instant;

use ifprs_core::{Column, Real};
use ifprs_coupling::step::{CoupledReport, CoupledSystem};
use ifprs_dem::{DemSystem, StepReport};

use crate::arrow::{Batch, ColumnData, Field};
use crate::build;
use crate::spec::SceneSpec;
use crate::EngineError;

/// The physics being stepped.
pub enum Physics {
    /// Particles only (no fluid).
    Dem(DemSystem),
    /// Particles coupled to a fluid.
    Coupled(Box<CoupledSystem>),
}

/// Diagnostics of the last step, flattened for reporting.
#[derive(Clone, Debug, Default)]
pub struct StepSummary {
    /// Outer step [s].
    pub dt: Real,
    /// DEM report.
    pub dem: StepReport,
    /// Coupled report (fluid scenes).
    pub coupled: Option<CoupledReport>,
}

/// What one [`Engine::advance`] call did.
#[derive(Clone, Debug, Default)]
pub struct AdvanceReport {
    /// Steps taken in this call.
    pub steps: u64,
    /// Wall time of the call [s].
    pub wall_s: f64,
    /// The last step's diagnostics.
    pub last: StepSummary,
    /// Why the call stopped before `until` where the scene says so (a particle left the
    /// fluid grid with `fluid.particles_leaving = "stop"`); `None` otherwise.
    pub stopped: Option<String>,
}

/// A simulation built from a scene.
pub struct Engine {
    pub(crate) spec: SceneSpec,
    pub(crate) physics: Physics,
    pub(crate) time: Real,
    pub(crate) steps: u64,
    pub(crate) last: StepSummary,
    /// The scene file the engine was built from (verbatim, as the caller
    /// wrote it: checkpoints carry it), `None` when built from a spec in Rust.
    pub(crate) scene_text: Option<String>,
}

impl Engine {
    /// Builds the engine for a resolved scene.
    pub fn build(spec: SceneSpec) -> Result<Engine, EngineError> {
        let dem = build::dem_system(&spec)?;
        let physics = match &spec.fluid {
            None => Physics::Dem(dem),
            Some(f) => {
                let f = f.clone();
                Physics::Coupled(Box::new(build::coupled_system(&spec, dem, &f)?))
            }
        };
        Ok(Engine {
            spec,
            physics,
            time: 0.0,
            steps: 0,
            last: StepSummary::default(),
            scene_text: None,
        })
    }

    /// Builds the engine for a resolved scene file ([`SceneSpec::from_toml`]),
    /// which checkpoints then carry verbatim.
    pub fn from_toml(text: &str, scene_hash: &str) -> Result<Engine, EngineError> {
        let mut e = Engine::build(SceneSpec::from_toml(text, scene_hash)?)?;
        e.scene_text = Some(text.to_owned());
        Ok(e)
    }

    /// The scene.
    pub fn spec(&self) -> &SceneSpec {
        &self.spec
    }

    /// The scene file: the one the engine was built from, or (built from a
    /// spec) the spec written as one ([`SceneSpec::to_toml`]).
    pub fn scene_toml(&self) -> Result<String, EngineError> {
        match &self.scene_text {
            Some(t) => Ok(t.clone()),
            None => self.spec.to_toml(),
        }
    }

    /// Simulated time [s].
    pub fn time(&self) -> Real {
        self.time
    }

    /// Outer steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Diagnostics of the last step.
    pub fn last(&self) -> &StepSummary {
        &self.last
    }

    /// The physics.
    pub fn physics(&self) -> &Physics {
        &self.physics
    }

    /// The DEM system.
    pub fn dem(&self) -> &DemSystem {
        match &self.physics {
            Physics::Dem(d) => d,
            Physics::Coupled(c) => &c.dem,
        }
    }

    /// The coupled system, if the scene has a fluid.
    pub fn coupled(&self) -> Option<&CoupledSystem> {
        match &self.physics {
            Physics::Dem(_) => None,
            Physics::Coupled(c) => Some(c),
        }
    }

    /// The coupled system, mutable (diagnostics such as a pressure-system capture).
    pub fn coupled_mut(&mut self) -> Option<&mut CoupledSystem> {
        match &mut self.physics {
            Physics::Dem(_) => None,
            Physics::Coupled(c) => Some(c),
        }
    }

    /// The step the engine would take now [s].
    fn next_dt(&mut self) -> Result<Real, EngineError> {
        let t = &self.spec.time;
        let mut dt = t.dt;
        if let Physics::Coupled(c) = &mut self.physics {
            if t.adaptive {
                dt = dt.min(c.fluid.stable_dt());
                if dt < t.dt_min {
                    return Err(EngineError::Stability(format!(
                        "the adaptive time step fell to {dt:.3e} s, below time.dt_min_s = {:.3e} s (Courant limit fluid.courant_max = {}); the flow is too fast for this grid: check for a blow-up, or lower time.dt_min_s",
                        t.dt_min, self.spec.fluid.as_ref().map(|f| f.courant_max).unwrap_or(0.0)
                    )));
                }
            }
        }
        Ok(dt)
    }

    /// One outer step of at most `dt_max` [s].
    pub fn step_once(&mut self, dt_max: Real) -> Result<&StepSummary, EngineError> {
        let dt = self.next_dt()?.min(dt_max);
        if !(dt > 0.0) {
            return Err(EngineError::Scene(format!("time step {dt} s must be > 0")));
        }
        let summary = match &mut self.physics {
            Physics::Dem(d) => StepSummary {
                dt,
                dem: d.advance(dt)?,
                coupled: None,
            },
            Physics::Coupled(c) => {
                let rep = c.step(dt)?;
                StepSummary {
                    dt,
                    dem: rep.dem.clone(),
                    coupled: Some(rep),
                }
            }
        };
        self.time += dt;
        self.steps += 1;
        self.last = summary;
        Ok(&self.last)
    }

    /// Advances by up to `max_steps` steps until the time reaches `until` [s],
    /// returning early once `wall_budget_s` seconds of wall time have passed (at a
    /// step boundary).
    ///
    /// The steps are the engine's own (`time.dt_s`, or the adaptive step) and the
    /// run stops at the first step boundary at or after `until`, so where a caller
    /// stops (an output, a callback, the end of a slice) never changes the steps:
    /// the state at a given step does not depend on the output schedule. Only a
    /// finite `land_at` (>= `until`; what a caller asks for explicitly, e.g.
    /// `Simulation.run(..., exact=True)`) shortens the steps that would pass it, to
    /// end exactly on it.
    pub fn advance(
        &mut self,
        max_steps: u64,
        until: Real,
        wall_budget_s: f64,
        land_at: Real,
    ) -> Result<AdvanceReport, EngineError> {
        let land = land_at.is_finite();
        if land && !(land_at >= until) {
            return Err(EngineError::Scene(format!(
                "advance: land_at = {land_at} s must be >= until = {until} s (the time to end exactly on)"
            )));
        }
        let t0 = Instant::now();
        let mut steps = 0;
        let tol = |t: Real| {
            if t.is_finite() {
                1e-12 * t.abs().max(1.0)
            } else {
                0.0
            }
        };
        let (eps, eps_land) = (tol(until), tol(land_at));
        let mut stopped = None;
        while steps < max_steps && self.time < until - eps {
            stopped = self.stop_reason();
            if stopped.is_some() {
                break;
            }
            let dt_max = if land {
                let remaining = land_at - self.time;
                // Land on `until` without a sliver step: within 1e-6 of dt the step
                // is stretched; between one and two steps away the rest is split into
                // two equal steps (each at least dt/2). A sliver step (dt ~ 1e-9 s
                // after an output time fell just past a full step) makes the fluid's
                // pressure gradient and material acceleration of order rho du / dt,
                // and the next step's particle forces read those fields: a kick of
                // ~10 m/s to every rock in the pipe (docs/verification.md, "Sliver
                // steps").
                let dt_nominal = self.next_dt()?;
                if remaining < dt_nominal * (1.0 + 1e-6) {
                    remaining
                } else if remaining < 2.0 * dt_nominal {
                    0.5 * remaining
                } else {
                    dt_nominal
                }
            } else {
                Real::INFINITY
            };
            self.step_once(dt_max)?;
            if land && (land_at - self.time).abs() <= eps_land {
                self.time = land_at;
            }
            steps += 1;
            if t0.elapsed().as_secs_f64() >= wall_budget_s {
                break;
            }
        }
        Ok(AdvanceReport {
            steps,
            wall_s: t0.elapsed().as_secs_f64(),
            last: self.last.clone(),
            stopped,
        })
    }

    /// Why the run must not take another step, where the scene says so: a particle
    /// outside the fluid grid with `fluid.particles_leaving = "stop"`.
    pub fn stop_reason(&self) -> Option<String> {
        match (&self.physics, &self.spec.fluid) {
            (Physics::Coupled(c), Some(f))
                if f.particles_leaving == crate::spec::LeavingSpec::Stop =>
            {
                build::leaving_stop_reason(c, self.time, self.steps)
            }
            _ => None,
        }
    }

    fn metadata(&self) -> Vec<(String, String)> {
        vec![
            ("time_s".into(), format!("{:?}", self.time)),
            ("step".into(), self.steps.to_string()),
            ("scene_hash".into(), self.spec.scene_hash.clone()),
            ("scene_name".into(), self.spec.name.clone()),
            ("engine_version".into(), env!("CARGO_PKG_VERSION").into()),
        ]
    }

    /// Particle snapshot: columns shared with the engine (no copy).
    pub fn particles_batch(&self, forces: bool) -> Batch {
        let p = self.dem().particles();
        let f = |name: &str, unit: &str, c: &Column<Real>| Field::f64(name, unit, c.share());
        let mut fields = vec![
            Field {
                name: "id".into(),
                data: ColumnData::U64(p.id.share()),
                metadata: vec![("unit".into(), "".into())],
            },
            f("x", "m", &p.x),
            f("y", "m", &p.y),
            f("z", "m", &p.z),
            f("u", "m/s", &p.u),
            f("v", "m/s", &p.v),
            f("w", "m/s", &p.w),
            f("omega_x", "rad/s", &p.omega_x),
            f("omega_y", "rad/s", &p.omega_y),
            f("omega_z", "rad/s", &p.omega_z),
            f("diameter", "m", &p.diameter),
            f("density", "kg/m^3", &p.density),
            Field {
                name: "material".into(),
                data: ColumnData::U32(p.material.share()),
                metadata: vec![],
            },
        ];
        if let Some(c) = self.coupled() {
            let n = p.len();
            let v = |s: &[Real]| {
                Arc::new(
                    s.iter()
                        .take(n)
                        .cloned()
                        .chain(std::iter::repeat(0.0))
                        .take(n)
                        .collect::<Vec<_>>(),
                )
            };
            fields.push(Field::f64("u_f", "m/s", v(c.sampled_velocity(0))));
            fields.push(Field::f64("v_f", "m/s", v(c.sampled_velocity(1))));
            fields.push(Field::f64("w_f", "m/s", v(c.sampled_velocity(2))));
            fields.push(Field::f64("alpha_f", "", v(c.sampled_alpha())));
            if forces {
                fields.push(f("fluid_force_x", "N", &p.force_x));
                fields.push(f("fluid_force_y", "N", &p.force_y));
                fields.push(f("fluid_force_z", "N", &p.force_z));
                fields.push(f("drag_coeff", "kg/s", &p.drag_coeff));
                fields.push(Field::f64(
                    "interaction_force_x",
                    "N",
                    v(c.interaction_force(0)),
                ));
                fields.push(Field::f64(
                    "interaction_force_y",
                    "N",
                    v(c.interaction_force(1)),
                ));
                fields.push(Field::f64(
                    "interaction_force_z",
                    "N",
                    v(c.interaction_force(2)),
                ));
                // the force budget: magnitude of each fluid-force term
                for (name, col) in ifprs_coupling::step::FORCE_TERMS
                    .iter()
                    .zip(c.force_terms())
                {
                    fields.push(Field::f64(&format!("force_{name}"), "N", Arc::new(col)));
                }
            }
        }
        Batch {
            fields,
            metadata: self.metadata(),
        }
    }

    /// Fluid field snapshot (cell centres, velocity, pressure, alpha_c, solid mask), or `None` without a fluid.
    pub fn fields_batch(&self) -> Option<Batch> {
        let c = self.coupled()?;
        let fl = &c.fluid;
        let grid = fl.grid();
        let [nx, ny, nz] = grid.n();
        let cells = nx * ny * nz;
        let mut xc = Vec::with_capacity(cells);
        let mut yc = Vec::with_capacity(cells);
        let mut zc = Vec::with_capacity(cells);
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let p = grid.cell_center(i, j, k);
                    xc.push(p.x);
                    yc.push(p.y);
                    zc.push(p.z);
                }
            }
        }
        let solid: Vec<u8> = fl
            .geometry()
            .solid_mask()
            .iter()
            .map(|&s| s as u8)
            .collect();
        let f = |name: &str, unit: &str, col: &Column<Real>| Field::f64(name, unit, col.share());
        let fields = vec![
            Field::f64("x", "m", Arc::new(xc)),
            Field::f64("y", "m", Arc::new(yc)),
            Field::f64("z", "m", Arc::new(zc)),
            f("u", "m/s", fl.u()),
            f("v", "m/s", fl.v()),
            f("w", "m/s", fl.w()),
            f("p", "Pa", fl.p()),
            f("p_dyn", "Pa", fl.p_dyn()),
            f("alpha_c", "", fl.alpha_c()),
            f(
                "fluid_fraction",
                "",
                fl.geometry().cell_fluid_fraction_column(),
            ),
            Field {
                name: "solid".into(),
                data: ColumnData::U8(Arc::new(solid)),
                metadata: vec![],
            },
        ];
        Some(Batch {
            fields,
            metadata: self.metadata(),
        })
    }
}
