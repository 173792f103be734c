//! The runtime's typed errors.

use dem_codegen::SpecError;

/// Everything that can go wrong in the runtime, with the context a user needs to act on it.
/// Non-exhaustive: later versions may add variants, so a `match` on it needs a wildcard arm.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DemError {
    /// The OpenCL loader library itself could not be opened.
    #[error(
        "no OpenCL loader (libOpenCL.so) could be opened; on Debian/Ubuntu install it with a CPU \
         driver: `apt-get install ocl-icd-libopencl1 pocl-opencl-icd` (or run `cargo xtask setup`)"
    )]
    NoOpenClLoader,
    /// A loader but no driver (`CL_PLATFORM_NOT_FOUND_KHR`), or no platform at all.
    #[error(
        "no OpenCL platform found (CL_PLATFORM_NOT_FOUND_KHR): install a driver, e.g. \
         `apt-get install pocl-opencl-icd` for the CPU (or run `cargo xtask setup`)"
    )]
    NoPlatform,
    /// No device matched the selection.
    #[error("no OpenCL device matches {selector:?}; available devices:\n{available}")]
    NoDevice {
        /// The selector (from `DEM_DEVICE` or the API).
        selector: String,
        /// One line per device: `platform:device  platform name / device name (type)`.
        available: String,
    },
    /// A double-precision spec on a device without `cl_khr_fp64`.
    #[error(
        "f64 and mixed precision need cl_khr_fp64, which device {device:?} does not support; use f32"
    )]
    Fp64Unsupported {
        /// The device's name.
        device: String,
    },
    /// The driver refused to build a generated program.
    #[error("building the OpenCL program for {spec} failed; build log:\n{log}")]
    Build {
        /// The spec (its `Debug` form).
        spec: String,
        /// The driver's build log.
        log: String,
    },
    /// An OpenCL call failed.
    #[error("OpenCL call {call} failed with {code} ({name})")]
    OpenCl {
        /// What was being done.
        call: &'static str,
        /// The OpenCL status code.
        code: i32,
        /// Its symbolic name.
        name: String,
    },
    /// A buffer larger than the device allows, refused before allocation.
    #[error(
        "buffer {name:?} needs {bytes} bytes, more than the device allows ({limit} bytes: {limit_kind}); \
         the whole {what} needs {total_bytes} bytes"
    )]
    DeviceMemory {
        /// The buffer that does not fit.
        name: String,
        /// Its size.
        bytes: u64,
        /// The total of the structure it belongs to.
        total_bytes: u64,
        /// What the structure is.
        what: &'static str,
        /// The device limit that was exceeded.
        limit: u64,
        /// Which limit (`CL_DEVICE_MAX_MEM_ALLOC_SIZE` or `CL_DEVICE_GLOBAL_MEM_SIZE`).
        limit_kind: &'static str,
    },
    /// The buffers of a structure together exceed the device's free global memory.
    #[error(
        "the {what} needs {total_bytes} bytes in all, more than the {available} bytes left of the \
         device's {global_mem_bytes} (CL_DEVICE_GLOBAL_MEM_SIZE less the buffers alive)"
    )]
    DeviceMemoryTotal {
        /// Bytes the structure needs.
        total_bytes: u64,
        /// What the structure is.
        what: &'static str,
        /// Bytes left on the device.
        available: u64,
        /// The device's global memory.
        global_mem_bytes: u64,
    },
    /// The UGM grid has more cells than can be addressed at all.
    #[error(
        "the UGM grid of {dims:?} cells has {cells} cells, needing {bytes} bytes: more than any device can hold"
    )]
    GridTooLarge {
        /// Cells per axis.
        dims: [u64; 3],
        /// Total cells (saturated).
        cells: u128,
        /// Bytes needed (saturated).
        bytes: u128,
    },
    /// A particle has more contacts than the per-particle capacity.
    #[error(
        "particle {particle} has {count} contacts, more than contact_capacity = {capacity}; \
         raise the capacity (the lists were truncated: a simulation's steps since its last \
         check ran on them, so continue from a checkpoint)"
    )]
    ContactOverflow {
        /// An overflowing particle's id (the lowest in slot order on the device).
        particle: u32,
        /// The largest contact count among overflowing particles.
        count: u32,
        /// The capacity.
        capacity: u32,
    },
    /// A particle touches more wall elements than the per-particle wall capacity.
    #[error(
        "particle {particle} touches {count} wall elements, more than wall_contact_capacity = {capacity}"
    )]
    WallContactOverflow {
        /// An overflowing particle's id (the lowest in slot order on the device).
        particle: u32,
        /// The largest count among overflowing particles.
        count: u32,
        /// The capacity.
        capacity: u32,
    },
    /// The run became unstable: a non-finite state, an overlap beyond `max_overlap` or a speed
    /// beyond `max_speed` (energy growth). The state on
    /// the device is left as it was for inspection; nothing is written over the last good output.
    #[error(
        "unstable at step {step}: particle {particle} has {quantity} (reduce the time step, see the README)"
    )]
    Unstable {
        /// A particle concerned, by id (the lowest in slot order on the device).
        particle: u32,
        /// The first step at which it was seen (within the steps since the last check).
        step: u64,
        /// What was seen, with its value.
        quantity: String,
    },
    /// A new scene whose particles start overlapping each other or a wall beyond the tolerance.
    #[error(
        "particles start overlapping {with} by up to {overlap:.3} of the radius, more than \
         max_initial_overlap = {limit}; the first beyond it is particles[{particle}] (move the \
         particles apart or inside the walls)"
    )]
    InitialOverlap {
        /// The lowest-numbered particle beyond the tolerance.
        particle: u32,
        /// The largest initial overlap in the scene, as a fraction of the (smaller) radius.
        overlap: f64,
        /// What the particles beyond the tolerance overlap: "other particles", "walls" or
        /// "other particles and walls".
        with: &'static str,
        /// The tolerance ([`crate::SimulationOptions::max_initial_overlap`]).
        limit: f64,
    },
    /// The driver could not allocate a buffer.
    #[error(
        "the device could not allocate buffer {name:?} of {bytes} bytes ({code_name}): {live_bytes} \
         bytes were in use of CL_DEVICE_GLOBAL_MEM_SIZE = {global_mem_bytes}, \
         CL_DEVICE_MAX_MEM_ALLOC_SIZE = {max_alloc_bytes}"
    )]
    OutOfDeviceMemory {
        /// The buffer.
        name: String,
        /// Bytes requested.
        bytes: u64,
        /// Bytes of the buffers alive before it.
        live_bytes: u64,
        /// The device's global memory.
        global_mem_bytes: u64,
        /// The device's largest allocation.
        max_alloc_bytes: u64,
        /// The OpenCL status (`CL_MEM_OBJECT_ALLOCATION_FAILURE`, `CL_OUT_OF_RESOURCES`, ...).
        code_name: String,
    },
    /// The time step is too large for the scene (with the numbers).
    #[error("time step refused: {problem}")]
    TimeStep {
        /// The rule that is broken, with the numbers.
        problem: String,
        /// The time step against the scene's characteristic times.
        report: crate::model::time_step::TimeStepReport,
    },
    /// A UGM cell received more particles than its bucket capacity.
    #[error(
        "UGM cell of particle {particle} holds {occupancy} particles, more than bucket_capacity = {capacity}"
    )]
    BucketOverflow {
        /// A particle that found its cell full, by id (the lowest in slot order).
        particle: u32,
        /// The largest occupancy seen.
        occupancy: u32,
        /// The capacity.
        capacity: u32,
    },
    /// A particle left the UGM grid's domain.
    #[error("particle {particle} is outside the UGM grid's domain {min:?} .. {max:?}")]
    OutsideGrid {
        /// A particle outside, by id (the lowest in slot order).
        particle: u32,
        /// Domain minimum corner.
        min: [f64; 3],
        /// Domain maximum corner.
        max: [f64; 3],
    },
    /// An input value outside its limits.
    #[error("{field} = {value}: {limit}")]
    InvalidInput {
        /// The offending field (with the particle index where it applies).
        field: String,
        /// Its value, as text.
        value: String,
        /// The limit it breaks, as data where it is a bound ([`Limit`]).
        limit: Limit,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A kernel's arguments do not match its declaration (a bug of the runtime or of the
    /// templates, never of the input).
    #[error("kernel {kernel}: {problem}")]
    KernelContract {
        /// The kernel.
        kernel: &'static str,
        /// What does not match.
        problem: String,
    },
    /// An STL file is malformed.
    #[error("STL {file}: {problem}{}", colon_then(.source))]
    Stl {
        /// The file (or other source).
        file: String,
        /// What is wrong.
        problem: String,
        /// The STL reader's error, where it found the problem.
        #[source]
        source: Option<std::io::Error>,
    },
    /// A checkpoint file is not valid (bad magic, version, truncation, checksum).
    #[error("checkpoint {path}: {problem}")]
    Checkpoint {
        /// The file.
        path: String,
        /// What is wrong.
        problem: String,
    },
    /// A checkpoint that does not fit the options it is restored with.
    #[error(
        "cannot restore the checkpoint: {field} is {found} in the checkpoint but {expected} in the options or scene"
    )]
    CheckpointMismatch {
        /// The differing setting.
        field: &'static str,
        /// In the checkpoint.
        found: String,
        /// In the options or scene.
        expected: String,
    },
    /// A step failed (one of its kernels could not be enqueued, possibly after others ran): the
    /// state on the device may lie between two steps, so the simulation neither steps on nor
    /// checkpoints.
    #[error(
        "step {step} failed part-way; the state on the device lies between two steps and can \
         neither continue nor be saved: restart from the last checkpoint"
    )]
    IncompleteStep {
        /// The step that failed (the steps before it completed).
        step: u64,
    },
    /// The state was read while the contact lists' storage was too small for a rebuild and the
    /// run waited on the device for it to grow (steps enqueued by [`crate::Simulation::step`]
    /// without a [`crate::Simulation::check`] since); nothing is lost: `check` grows the storage
    /// and finishes the steps.
    #[error(
        "the contact lists outgrew their storage in step {step} and the run waits for it to \
         grow: call Simulation::check (or run) before reading the state"
    )]
    ListsOutgrown {
        /// The step whose rebuild did not fit (the steps before it completed).
        step: u64,
    },
    /// An invalid spec.
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// A large host allocation that the host's memory cannot hold, refused before anything was
    /// allocated (see [`crate::HostMemory`]).
    #[error(
        "{what} needs {bytes} bytes ({}) of host memory, {}",
        gib(*bytes),
        host_available(*available, available_from)
    )]
    HostMemory {
        /// What needs the memory, with the option or field that sized it.
        what: String,
        /// Bytes needed (the estimated peak).
        bytes: u64,
        /// Bytes available, when known.
        available: Option<u64>,
        /// Where `available` was read (`MemAvailable in /proc/meminfo`), or why it is unknown.
        available_from: &'static str,
    },
    /// A command-line option outside its limits, or in conflict with another option or with the
    /// checkpoint a run continues.
    #[error(
        "{option}{}: {problem}",
        if value.is_empty() { String::new() } else { format!(" {value}") }
    )]
    InvalidOption {
        /// The option as the user types it (`--dt-fraction`).
        option: String,
        /// The value given (empty for a flag).
        value: String,
        /// What is wrong and what is accepted.
        problem: String,
    },
    /// What a command-line option asked for, refused by the runtime: the option (with its value)
    /// and the runtime's own error, which names the runtime's field.
    #[error("{option}: {error}")]
    OptionRefused {
        /// The option or options that led to the error, as typed (`--count 5000000`).
        option: String,
        /// The runtime's error.
        error: Box<DemError>,
    },
    /// A run's output folder is, or lies inside, an existing file.
    #[error(
        "{}: name a folder with --out (it is created when missing), or move the file away",
        if folder == path {
            format!("the output folder {folder} is an existing file, not a folder")
        } else {
            format!("the output folder {folder} lies inside {path}, an existing file")
        }
    )]
    OutputIsFile {
        /// The output folder given.
        folder: String,
        /// The file: the folder itself or a folder above it.
        path: String,
    },
    /// A run's output folder holds the files of an earlier run of the same series, which a new
    /// run would replace or mix with its own.
    #[error("{}", run_exists(folder, name, files))]
    RunExists {
        /// The output folder.
        folder: String,
        /// The series (`fill`, `discharge`, `avalanche`).
        name: String,
        /// The earlier run's files found there (names within the folder).
        files: Vec<String>,
    },
}

/// `bytes` in GiB, for messages.
fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
}

/// The end of [`DemError::HostMemory`]'s message.
fn host_available(available: Option<u64>, from: &str) -> String {
    match available {
        Some(a) => format!("more than the {a} bytes ({}) available ({from})", gib(a)),
        None => format!("which could not be allocated (the memory available is unknown: {from})"),
    }
}

/// [`DemError::RunExists`]'s message: the files (the first few), and what to do.
fn run_exists(folder: &str, name: &str, files: &[String]) -> String {
    let shown: Vec<&str> = files.iter().take(4).map(String::as_str).collect();
    let more = files.len().saturating_sub(shown.len());
    let list = if more > 0 {
        format!("{} and {more} more", shown.join(", "))
    } else {
        shown.join(", ")
    };
    let checkpoint = format!("{name}.ckpt");
    let resume = if files.contains(&checkpoint) {
        let path = std::path::Path::new(folder).join(&checkpoint);
        format!(", --resume {} to continue it", path.display())
    } else {
        String::new()
    };
    format!(
        "the output folder {folder} holds an earlier {name} run ({list}): pass --overwrite to \
         remove that run's files and start afresh{resume}, or choose another --out"
    )
}

/// The limit an input breaks ([`DemError::InvalidInput`]): a bound as numbers where it is one,
/// else the rule in words. `Display` says it as a sentence ("must be finite and > 0").
#[derive(Debug, Clone, PartialEq)]
pub enum Limit {
    /// Must be finite.
    Finite,
    /// Must be finite and greater than 0.
    Positive,
    /// Must be finite and at least 0.
    NonNegative,
    /// Must lie between `min` and `max`, each end included unless it is open.
    Interval {
        /// Lower end.
        min: f64,
        /// Whether `min` itself is refused.
        min_open: bool,
        /// Upper end.
        max: f64,
        /// Whether `max` itself is refused.
        max_open: bool,
    },
    /// Must be at most this.
    AtMost(f64),
    /// Must be at least this.
    AtLeast(f64),
    /// Must index one of `count` items of a list.
    Index {
        /// Items in the list.
        count: usize,
        /// What the list holds, e.g. `materials`.
        of: &'static str,
    },
    /// Any other rule, in words.
    Rule(String),
}

impl Limit {
    /// `min ..= max`.
    pub fn closed(min: f64, max: f64) -> Limit {
        Limit::Interval {
            min,
            min_open: false,
            max,
            max_open: false,
        }
    }

    /// Whether the limit says nothing (an empty rule).
    pub fn is_empty(&self) -> bool {
        matches!(self, Limit::Rule(r) if r.is_empty())
    }

    /// Whether the limit's sentence contains `text`.
    pub fn contains(&self, text: &str) -> bool {
        self.to_string().contains(text)
    }
}

impl std::fmt::Display for Limit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Limit::Finite => write!(f, "must be finite"),
            Limit::Positive => write!(f, "must be finite and > 0"),
            Limit::NonNegative => write!(f, "must be finite and >= 0"),
            Limit::Interval {
                min,
                min_open,
                max,
                max_open,
            } => write!(
                f,
                "must be in {}{min}, {max}{}",
                if *min_open { '(' } else { '[' },
                if *max_open { ')' } else { ']' }
            ),
            Limit::AtMost(max) => write!(f, "must be at most {max}"),
            Limit::AtLeast(min) => write!(f, "must be at least {min}"),
            Limit::Index { count, of } => write!(f, "must index the {count} {of}"),
            Limit::Rule(rule) => write!(f, "{rule}"),
        }
    }
}

impl From<String> for Limit {
    fn from(rule: String) -> Limit {
        Limit::Rule(rule)
    }
}

impl From<&str> for Limit {
    fn from(rule: &str) -> Limit {
        Limit::Rule(rule.to_string())
    }
}

/// `": {error}"` for an error, nothing without one.
fn colon_then(error: &Option<std::io::Error>) -> String {
    error.as_ref().map(|e| format!(": {e}")).unwrap_or_default()
}

impl DemError {
    /// This error with the particle it names (a contact, wall contact or bucket overflow, an
    /// instability, a particle outside the grid) renamed by `rename`; other errors as they are.
    /// For callers whose numbering of the particles is not the device's slots.
    pub fn with_particle_renamed(mut self, rename: impl FnOnce(u32) -> u32) -> DemError {
        match &mut self {
            DemError::ContactOverflow { particle, .. }
            | DemError::WallContactOverflow { particle, .. }
            | DemError::Unstable { particle, .. }
            | DemError::BucketOverflow { particle, .. }
            | DemError::OutsideGrid { particle, .. } => *particle = rename(*particle),
            _ => {}
        }
        self
    }

    /// Wraps an OpenCL status code.
    pub(crate) fn cl(call: &'static str, code: i32) -> Self {
        match code {
            -2000 => DemError::NoOpenClLoader,
            -1001 => DemError::NoPlatform,
            _ => DemError::OpenCl {
                call,
                code,
                name: opencl3::error_codes::error_text(code).to_string(),
            },
        }
    }
}

/// Result with [`DemError`].
pub type Result<T, E = DemError> = std::result::Result<T, E>;

/// Attaches the call's name to an OpenCL error.
pub(crate) trait ClContext<T> {
    fn call(self, call: &'static str) -> Result<T>;
}

impl<T> ClContext<T> for std::result::Result<T, opencl3::error_codes::ClError> {
    fn call(self, call: &'static str) -> Result<T> {
        self.map_err(|e| DemError::cl(call, e.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_say_themselves() {
        let open = Limit::Interval {
            min: -1.0,
            min_open: true,
            max: 0.5,
            max_open: true,
        };
        assert_eq!(open.to_string(), "must be in (-1, 0.5)");
        assert_eq!(Limit::closed(1.0, 8.0).to_string(), "must be in [1, 8]");
        assert_eq!(
            Limit::Index {
                count: 3,
                of: "materials"
            }
            .to_string(),
            "must index the 3 materials"
        );
        assert!(Limit::Positive.contains("> 0"));
        assert!(Limit::from("").is_empty() && !Limit::Finite.is_empty());
    }

    #[test]
    fn io_errors_keep_their_source() {
        let e = DemError::Io {
            path: "x".into(),
            source: std::io::Error::other("disk full"),
        };
        let source = std::error::Error::source(&e).map(ToString::to_string);
        assert_eq!(source.as_deref(), Some("disk full"));
    }
}
