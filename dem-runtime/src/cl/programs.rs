//! The program cache: each program is built once per device for what it reads of its spec.
//!
//! The key is a [`ProgramKey`]: the contact-search program reads the method, the precision, the
//! work-group size and the contact capacity, not the physics; the solver program reads the
//! physics and the capacities, not the method (one solver program serves S1, S2 and S5).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use dem_codegen::{SolverSpec, Spec};
use opencl3::program::Program;

use crate::error::{DemError, Result};
use opencl3::context::Context;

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

impl ProgramCache {
    /// The built program of `key`, from the cache or rendered by `render` and built now in
    /// `context`.
    ///
    /// # Errors
    /// A render failure, or [`DemError::Build`] with the driver's log and `spec` (a failed
    /// build is not cached).
    pub(crate) fn get_or_build(
        &self,
        context: &Context,
        key: ProgramKey,
        spec: &Spec,
        render: impl FnOnce() -> Result<String>,
    ) -> Result<Arc<Program>> {
        if let Some(p) = self.lock().get(&key) {
            return Ok(p.clone());
        }
        let program = Arc::new(build(context, spec, &render()?)?);
        self.lock().insert(key, program.clone());
        Ok(program)
    }
}

/// A profiling aid, not for production runs: extra options for every program build (for
/// example NVIDIA's `-cl-nv-verbose`, which reports each kernel's registers and spills).
pub(crate) const BUILD_OPTIONS_VARIABLE: &str = "DEM_BUILD_OPTIONS";

/// Set (to anything) to print every built program's log to standard error, with the spec.
pub(crate) const BUILD_LOG_VARIABLE: &str = "DEM_BUILD_LOG";

/// Builds `source`, naming `spec` in a failure. The options are empty unless
/// [`BUILD_OPTIONS_VARIABLE`] is set.
///
/// # Errors
/// [`DemError::Build`] with the driver's log.
pub(crate) fn build(context: &Context, spec: &Spec, source: &str) -> Result<Program> {
    let options = std::env::var(BUILD_OPTIONS_VARIABLE).unwrap_or_default();
    let program =
        Program::create_and_build_from_source(context, source, &options).map_err(|log| {
            DemError::Build {
                spec: format!("{spec:?}"),
                log,
            }
        })?;
    if std::env::var_os(BUILD_LOG_VARIABLE).is_some() {
        for &device in context.devices() {
            let log = program.get_build_log(device).unwrap_or_default();
            eprintln!("build log of {spec:?} (options {options:?}):\n{log}");
        }
    }
    Ok(program)
}
