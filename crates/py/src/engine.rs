//! The `Engine` Python class: builds an [`ifprs_engine::Engine`] from a
//! resolved scene and advances it with the GIL released.

use ifprs_engine::{Engine, StepSummary};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};

use crate::errors::{error, Kind, PyResultExt};
use crate::snapshot::PyArrowBatch;

/// A built simulation (use `ifprs.Simulation`, which wraps it).
#[pyclass(module = "ifprs._core", name = "Engine")]
pub struct PyEngine {
    engine: Engine,
    pool: rayon::ThreadPool,
}

/// Reads a resolved scene file as the engine would, without building it, and
/// returns the scene as the engine writes it back (`SceneSpec::to_toml`: what
/// a checkpoint of an engine built in Rust carries). `SceneError` names the
/// first unknown or missing key, or unknown enum value, with the allowed values.
#[pyfunction]
pub fn check_scene(scene_toml: &str) -> PyResult<String> {
    ifprs_engine::spec::SceneSpec::from_toml(scene_toml, "")
        .and_then(|s| s.to_toml())
        .py()
}

fn pool(threads: Option<usize>) -> PyResult<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        if t == 0 || t > 1024 {
            return Err(error(
                Kind::Scene,
                format!("threads = {t} is outside the allowed range [1, 1024]"),
            ));
        }
        b = b.num_threads(t);
    }
    b.build()
        .map_err(|e| error(Kind::Scene, format!("cannot start the thread pool: {e}")))
}

fn summary_dict<'py>(
    py: Python<'py>,
    s: &StepSummary,
    steps: u64,
    wall_s: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("steps", steps)?;
    d.set_item("wall_s", wall_s)?;
    d.set_item("dt_s", s.dt)?;
    d.set_item("dem_substeps", s.dem.substeps)?;
    d.set_item("dem_dt_s", s.dem.dt_sub)?;
    d.set_item("collision_time_s", s.dem.collision_time)?;
    d.set_item("contacts", s.dem.n_contacts)?;
    d.set_item("max_overlap_ratio", s.dem.max_overlap_ratio)?;
    d.set_item("kinetic_energy_j", s.dem.kinetic_energy)?;
    d.set_item("particles", s.dem.n_particles)?;
    d.set_item("inserted", s.dem.inserted)?;
    d.set_item("removed", s.dem.removed)?;
    if let Some(c) = &s.coupled {
        d.set_item("courant", c.fluid.courant)?;
        d.set_item("pressure_cycles", c.fluid.pressure.cycles)?;
        d.set_item("continuity_residual", c.fluid.continuity_residual)?;
        d.set_item(
            "momentum_to_fluid_n_s",
            [
                c.momentum_to_fluid.x,
                c.momentum_to_fluid.y,
                c.momentum_to_fluid.z,
            ],
        )?;
        d.set_item(
            "momentum_from_particles_n_s",
            [
                c.momentum_from_particles.x,
                c.momentum_from_particles.y,
                c.momentum_from_particles.z,
            ],
        )?;
        d.set_item("momentum_imbalance", c.momentum_imbalance)?;
        d.set_item("volume_on_grid_m3", c.volume_on_grid)?;
        d.set_item("volume_of_particles_m3", c.volume_of_particles)?;
        d.set_item("max_alpha_p", c.max_alpha_p)?;
        d.set_item("clamped_cells", c.clamped_cells)?;
        d.set_item("semi_implicit_drag", c.semi_implicit)?;
        d.set_item("drag_number", c.drag_number)?;
        d.set_item("time_momentum_s", c.fluid.time_momentum_s)?;
        d.set_item("time_pressure_s", c.fluid.time_pressure_s)?;
        d.set_item("time_coupling_s", c.time_coupling_s)?;
    }
    Ok(d)
}

#[pymethods]
impl PyEngine {
    /// Builds the engine from a resolved scene file (the TOML of
    /// `ifprs.Scene.to_toml`): the engine reads it itself, refusing unknown
    /// keys and enum values with `SceneError` naming the key.
    #[new]
    #[pyo3(signature = (scene_toml, scene_hash, threads=None))]
    fn new(
        py: Python<'_>,
        scene_toml: &str,
        scene_hash: &str,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        let pool = pool(threads)?;
        let engine = py
            .detach(|| pool.install(|| Engine::from_toml(scene_toml, scene_hash)))
            .py()?;
        Ok(PyEngine { engine, pool })
    }

    /// The complete engine state as bytes, from which `from_checkpoint`
    /// continues bit for bit (same thread count). Releases the GIL while
    /// serialising.
    fn checkpoint<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let engine = &self.engine;
        let pool = &self.pool;
        let data = py.detach(|| pool.install(|| engine.checkpoint())).py()?;
        Ok(PyBytes::new(py, &data))
    }

    /// Rebuilds an engine from `checkpoint()` bytes with `threads` worker
    /// threads (default: all cores; use the saved run's count for bit-for-bit
    /// continuation). Damaged or foreign data raise `OutputError`.
    #[staticmethod]
    #[pyo3(signature = (data, threads=None))]
    fn from_checkpoint(py: Python<'_>, data: &[u8], threads: Option<usize>) -> PyResult<Self> {
        let pool = pool(threads)?;
        let engine = py
            .detach(|| pool.install(|| Engine::from_checkpoint(data)))
            .py()?;
        Ok(PyEngine { engine, pool })
    }

    /// The scene as TOML (readable by `ifprs.Scene.from_toml`): the file
    /// this engine was built from, or the one a restored engine was saved with.
    fn scene_toml(&self) -> PyResult<String> {
        self.engine.scene_toml().py()
    }

    /// Simulated time [s].
    #[getter]
    fn time(&self) -> f64 {
        self.engine.time()
    }

    /// Outer steps taken.
    #[getter]
    fn step_count(&self) -> u64 {
        self.engine.steps()
    }

    /// Number of worker threads.
    #[getter]
    fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Advances up to `max_steps` steps until the time reaches `until` [s]
    /// (the first step boundary at or after it; a finite `land_at` >= `until`
    /// shortens the steps that would pass it, to end exactly on it), returning after about `wall_budget_s` seconds of
    /// wall time (at a step boundary) so that the caller can handle signals.
    /// Releases the GIL.
    #[pyo3(signature = (max_steps, until, wall_budget_s, land_at=f64::INFINITY))]
    fn advance<'py>(
        &mut self,
        py: Python<'py>,
        max_steps: u64,
        until: f64,
        wall_budget_s: f64,
        land_at: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let engine = &mut self.engine;
        let pool = &self.pool;
        let rep = py
            .detach(|| pool.install(|| engine.advance(max_steps, until, wall_budget_s, land_at)))
            .py()?;
        let d = summary_dict(py, &rep.last, rep.steps, rep.wall_s)?;
        d.set_item("stopped", rep.stopped)?;
        Ok(d)
    }

    /// Diagnostics of the last step.
    fn last_report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        summary_dict(py, self.engine.last(), 0, 0.0)
    }

    /// Per inserter of the scene (in its order): (particles inserted, mass inserted
    /// [kg], mass still owed [kg]) since the start of the run.
    fn insertion_totals(&self) -> Vec<(usize, f64, f64)> {
        let dem = self.engine.dem();
        (0..).map_while(|k| dem.insertion_totals(k)).collect()
    }

    /// Particle snapshot (Arrow, zero-copy).
    #[pyo3(signature = (forces=false))]
    fn particles_batch(&self, forces: bool) -> PyArrowBatch {
        PyArrowBatch {
            batch: self.engine.particles_batch(forces),
        }
    }

    /// Fluid field snapshot (Arrow, zero-copy for the engine's fields).
    fn fields_batch(&self) -> PyResult<PyArrowBatch> {
        self.engine
            .fields_batch()
            .map(|batch| PyArrowBatch { batch })
            .ok_or_else(|| {
                error(
                    Kind::Scene,
                    "this scene has no fluid: there are no fields to snapshot",
                )
            })
    }

    /// Face coordinates of the fluid grid along x, y, z [m].
    fn grid_faces(&self) -> PyResult<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        let c = self
            .engine
            .coupled()
            .ok_or_else(|| error(Kind::Scene, "this scene has no fluid grid"))?;
        let g = c.fluid.grid();
        Ok((
            g.faces(0).to_vec(),
            g.faces(1).to_vec(),
            g.faces(2).to_vec(),
        ))
    }

    /// Records the pressure system of the next fluid step (benchmarks: the same
    /// operator and right-hand side for every solver compared).
    fn capture_pressure_system(&mut self) -> PyResult<()> {
        let c = self
            .engine
            .coupled_mut()
            .ok_or_else(|| error(Kind::Scene, "this scene has no fluid grid"))?;
        c.fluid.capture_pressure_system();
        Ok(())
    }

    /// The pressure system recorded after `capture_pressure_system()` and a step, as
    /// bytes in the format of `ifprs_fvm::PressureSystem::to_bytes` (None before that).
    fn captured_pressure_system<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyBytes>> {
        let c = self.engine.coupled()?;
        let sys = c.fluid.captured_pressure_system()?;
        Some(PyBytes::new(py, &sys.to_bytes()))
    }

    /// Address of the engine's buffer of particle column `name` (for zero-copy tests).
    fn particle_column_address(&self, name: &str) -> PyResult<usize> {
        let p = self.engine.dem().particles();
        Ok(match name {
            "id" => p.id.address(),
            "x" => p.x.address(),
            "y" => p.y.address(),
            "z" => p.z.address(),
            "u" => p.u.address(),
            "v" => p.v.address(),
            "w" => p.w.address(),
            "diameter" => p.diameter.address(),
            "density" => p.density.address(),
            _ => {
                return Err(error(
                    Kind::Scene,
                    format!("no particle column named '{name}'"),
                ))
            }
        })
    }

    /// Wall time since construction in each timed phase of a step [s]: the
    /// fluid's (`fluid.<phase>`, without its total), the coupling transfers
    /// (`coupling.<phase>`) and the DEM's (`dem.<phase>`). Diagnostics for the
    /// benchmarks: differences over a stretch of steps give its breakdown.
    fn phase_times<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        if let Some(c) = self.engine.coupled() {
            for (name, t) in c.fluid.phase_times().filter(|(n, _)| *n != "total") {
                d.set_item(format!("fluid.{name}"), t)?;
            }
            for (name, t) in c.phase_times() {
                d.set_item(format!("coupling.{name}"), t)?;
            }
        }
        let pt = self.engine.dem().phase_times();
        d.set_item("dem.integrate", pt.integrate_s)?;
        d.set_item("dem.neighbour lists", pt.neighbor_s)?;
        d.set_item("dem.pair contacts", pt.pair_forces_s)?;
        d.set_item("dem.walls + gather", pt.wall_gather_s)?;
        Ok(d)
    }

    /// Resolved counts, predicted cost and warnings.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let dem = self.engine.dem();
        d.set_item("particles", dem.particles().len())?;
        d.set_item("materials", dem.materials().len())?;
        d.set_item("walls", dem.walls().len())?;
        d.set_item("collision_time_s", dem.collision_time())?;
        d.set_item("dem_dt_s", dem.contact_time_step())?;
        let dt = self.engine.spec().time.dt;
        d.set_item("dt_s", dt)?;
        d.set_item(
            "dem_substeps_per_step",
            (dt / dem.contact_time_step()).ceil(),
        )?;
        if let Some(c) = self.engine.coupled() {
            let g = c.fluid.grid();
            d.set_item("simd", ifprs_fvm::simd_path())?;
            d.set_item("cells", g.cells())?;
            d.set_item(
                "predicted_memory_mb",
                ifprs_engine::build::predicted_memory_bytes(
                    g.cells() as f64,
                    dem.particles().len() as f64,
                ) / 1e6,
            )?;
            d.set_item("grid_shape", g.n())?;
            d.set_item("fluid_cells", c.fluid.geometry().fluid_cells())?;
            d.set_item("cut_cells", c.fluid.geometry().cut_cells())?;
            d.set_item("min_spacing_m", g.min_spacing())?;
            d.set_item("gamma_dp_over_dx_min", c.gamma_ratio())?;
            d.set_item(
                "gamma_ratio_threshold",
                ifprs_coupling::step::GAMMA_RATIO_THRESHOLD,
            )?;
        }
        Ok(d)
    }
}
