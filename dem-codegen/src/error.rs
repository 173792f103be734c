//! Errors of spec validation and rendering.

/// A spec parameter outside its limits, or a template that failed to render.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpecError {
    /// A numeric field outside `min ..= max`.
    #[error("{field} = {value} is outside the allowed range {min} ..= {max}")]
    OutOfRange {
        /// The offending field.
        field: &'static str,
        /// Its value.
        value: u64,
        /// Smallest allowed value.
        min: u64,
        /// Largest allowed value.
        max: u64,
    },
    /// A hash table of 0 buckets, or more than the device's bucket index can address.
    #[error("table_size = {requested} buckets: it must be at least 1 and at most {max}")]
    TableSize {
        /// Buckets asked for.
        requested: u64,
        /// Largest table.
        max: u64,
    },
    /// A work-group size that is not a power of two in the supported range.
    #[error("work_group_size = {value}: it must be a power of two between {min} and {max}")]
    WorkGroupSize {
        /// The size asked for.
        value: u32,
        /// The smallest size accepted.
        min: u32,
        /// The largest size accepted.
        max: u32,
    },
    /// A program that only exists for the IGM (the hash probe) was asked for with a UGM spec.
    #[error("the hash probe renders an IGM hash function: the spec's method must be Igm")]
    NotIgm,
    /// A kernel-DSL function that does not fit where it is used.
    #[error("DSL function {function}: {problem}")]
    Dsl {
        /// The Rust name of the function.
        function: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// askama failed (a template bug, never a user error).
    #[error("rendering template {template} failed: {message}")]
    Render {
        /// Template file.
        template: &'static str,
        /// askama's message.
        message: String,
    },
}

/// A DSL function that does not fit where it is used, as a spec error.
impl From<dem_dsl::DslError> for SpecError {
    fn from(e: dem_dsl::DslError) -> Self {
        SpecError::Dsl {
            function: e.function,
            problem: e.problem,
        }
    }
}
