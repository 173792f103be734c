//! The program cache: each program is built once per device for what it reads of its spec.
//!
//! The key is a [`ProgramKey`]: the contact-search program reads the method, the precision, the
//! work-group size and the contact capacity, not the physics; the solver program reads the
//! physics and the capacities, not the method (one solver program serves S1, S2 and S5).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use dem_codegen::{SolverSpec, Spec};
use opencl3::program::Program;

use crate::cl::device::Device;
use crate::error::{DemError, Result};

/// What a built program depends on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum ProgramKey {
    /// The contact search of a spec whose physics and wall capacity are the defaults.
    ContactSearch(Spec),
    /// The hash-probe test program of an IGM spec.
    HashProbe(Spec),
    /// The solver program.
    Solver(SolverSpec),
}

/// Built programs by key.
#[derive(Default)]
pub(crate) struct ProgramCache {
    programs: Mutex<HashMap<ProgramKey, Arc<Program>>>,
}

impl ProgramCache {
    fn lock(&self) -> MutexGuard<'_, HashMap<ProgramKey, Arc<Program>>> {
        self.programs.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Number of programs built.
    pub(crate) fn len(&self) -> usize {
        self.lock().len()
    }
}

impl Device {
    /// The built program of `key`, from the cache or rendered by `render` and built now.
    /// `spec` is the spec the program belongs to, checked against the device first
    /// ([`Device::check_spec`]).
    ///
    /// # Errors
    /// The spec refused by the device, a render failure, or [`DemError::Build`] with the
    /// driver's log (a failed build is not cached).
    pub(crate) fn program(
        &self,
        key: ProgramKey,
        spec: &Spec,
        render: impl FnOnce() -> Result<String>,
    ) -> Result<Arc<Program>> {
        self.check_spec(spec)?;
        if let Some(p) = self.programs().lock().get(&key) {
            return Ok(p.clone());
        }
        let program = Arc::new(self.build(spec, &render()?)?);
        self.programs().lock().insert(key, program.clone());
        Ok(program)
    }

    /// Builds `source` outside the cache (test programs keyed by more than a spec), refusing
    /// f64 sources on a device without `cl_khr_fp64` as [`Device::check_spec`] does.
    pub(crate) fn build_uncached(&self, spec: &Spec, source: &str) -> Result<Program> {
        self.check_spec(spec)?;
        self.build(spec, source)
    }

    fn build(&self, spec: &Spec, source: &str) -> Result<Program> {
        Program::create_and_build_from_source(self.context(), source, "").map_err(|log| {
            DemError::Build {
                spec: format!("{spec:?}"),
                log,
            }
        })
    }
}
