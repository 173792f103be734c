//! The record of a run's contact search that a checkpoint keeps (format version 2 on).

use dem_codegen::SearchMethod;

/// The contact search of the run that wrote a checkpoint (recorded from format version 2 on):
/// what a continued run compares its own options with. The search holds no state between steps,
/// so a run may continue with another one; the record says which it was.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SearchRecord {
    /// The infinite grid method.
    Igm {
        /// The hash function's name ([`dem_codegen::HashFunction::name`]; a uniform hash's wrap
        /// follows from the domain and is not recorded).
        hash: String,
        /// Buckets of the hash table.
        table_size: u32,
    },
    /// The uniform grid method.
    Ugm {
        /// Cells per axis.
        dims: [u32; 3],
        /// Particles per cell.
        bucket_capacity: u32,
    },
}

impl SearchRecord {
    /// The record of a spec's search method.
    pub fn of(method: &SearchMethod) -> SearchRecord {
        match *method {
            SearchMethod::Igm { hash, table_size } => SearchRecord::Igm {
                hash: hash.name().to_string(),
                table_size,
            },
            SearchMethod::Ugm {
                dims,
                bucket_capacity,
            } => SearchRecord::Ugm {
                dims,
                bucket_capacity,
            },
        }
    }
}

impl std::fmt::Display for SearchRecord {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SearchRecord::Igm { hash, table_size } => {
                write!(f, "IGM with the {hash} hash and {table_size} buckets")
            }
            SearchRecord::Ugm {
                dims,
                bucket_capacity,
            } => write!(
                f,
                "UGM of {} × {} × {} cells of {bucket_capacity} particles",
                dims[0], dims[1], dims[2]
            ),
        }
    }
}
