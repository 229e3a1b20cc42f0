//! `mgnav._core.Scheduler`: the dual-frequency scheduler of `smg_core::schedule`, wrapped by
//! `mgnav.smg.DualFrequencyScheduler`.

use pyo3::prelude::*;

use smg_core::schedule::{ScheduleConfig, Scheduler};

use crate::errors::ToPyResult;
use crate::ints::{u32_arg, u32_list};

#[pyclass(name = "Scheduler", module = "mgnav._core")]
pub struct PyScheduler {
    inner: Scheduler,
}

#[pymethods]
impl PyScheduler {
    #[new]
    #[pyo3(signature = (t_global, t_local, confidence_threshold, hysteresis))]
    fn new(t_global: &Bound<'_, PyAny>, t_local: &Bound<'_, PyAny>, confidence_threshold: f32, hysteresis: f32) -> PyResult<Self> {
        let (t_global, t_local) = (u32_arg(t_global, "t_global", 0)?, u32_arg(t_local, "t_local", 0)?);
        let config = ScheduleConfig { t_global, t_local, confidence_threshold, hysteresis };
        Ok(Self { inner: Scheduler::new(config).py()? })
    }

    /// One simulator step: `(local step due, reason of the due global update or None)`.
    fn tick(&mut self) -> (bool, Option<&'static str>) {
        let t = self.inner.tick();
        (t.local, t.global.map(|r| r.as_str()))
    }

    fn report_confidence(&mut self, score: f32) -> PyResult<()> {
        self.inner.report_confidence(score).py()
    }

    fn report_blocked(&mut self) {
        self.inner.report_blocked()
    }

    fn select(&mut self, candidates: &Bound<'_, PyAny>, scores: Vec<f32>) -> PyResult<u32> {
        let candidates = u32_list(candidates, "candidates")?;
        self.inner.select(&candidates, &scores).py()
    }

    fn reset(&mut self) {
        self.inner.reset()
    }

    #[getter]
    fn current(&self) -> Option<u32> {
        self.inner.current()
    }
    #[getter]
    fn confidence(&self) -> Option<f32> {
        self.inner.confidence()
    }
    #[getter]
    fn steps(&self) -> u64 {
        self.inner.steps()
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScheduler>()
}
