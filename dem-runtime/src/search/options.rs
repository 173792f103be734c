//! What a contact search is built from: the method (IGM with its hash and table size, or UGM
//! with its domain), the precision, the capacities and the work-group size.

use dem_codegen::{HashFunction, Precision, TableSize};

/// Default contacts stored per particle (a dense monodisperse packing has at most 12).
pub const DEFAULT_CONTACT_CAPACITY: u32 = 32;
/// Default wall contacts stored per particle (a particle in a corner of a box touches 3).
pub const DEFAULT_WALL_CONTACT_CAPACITY: u32 = 8;
/// Default work-group size.
pub const DEFAULT_WORK_GROUP_SIZE: u32 = 128;
/// Default particles per UGM cell.
pub const DEFAULT_BUCKET_CAPACITY: u32 = 8;

/// The user's choice of contact-search method.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Infinite grid method with a hash function and a table size.
    Igm {
        /// Cell hash function.
        hash: HashFunction,
        /// Buckets of the hash table.
        table: TableSize,
    },
    /// Uniform grid over an axis-aligned domain.
    Ugm {
        /// Lowest corner of the domain.
        domain_min: [f64; 3],
        /// Highest corner of the domain.
        domain_max: [f64; 3],
        /// Particles per cell.
        bucket_capacity: u32,
    },
}

/// Everything a contact search is built from, besides the particles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchOptions {
    /// IGM or UGM.
    pub method: Method,
    /// Precision of positions and arithmetic.
    pub precision: Precision,
    /// Contacts stored per particle.
    pub contact_capacity: u32,
    /// Wall contacts stored per particle (used by the solver).
    pub wall_contact_capacity: u32,
    /// Work-group size of every kernel.
    pub work_group_size: u32,
    /// Cell edge; `None` takes the largest particle diameter (plus the skin). A larger edge than
    /// that is allowed.
    pub cell_size: Option<f64>,
    /// Skin in m: the search lists the pairs closer than `r_i + r_j + skin`. `None`, the
    /// default: a contact search of its own takes 0 (the pairs in contact); a simulation takes
    /// its scene's [`Scene::default_skin`](crate::Scene::default_skin) and keeps skin (Verlet)
    /// lists, rebuilt when a particle or a wall has moved about half the skin (`Some(0.0)`
    /// rebuilds every step). In a simulation a skin is 0 or at least
    /// [`MIN_SKIN_OVER_RADIUS`](crate::MIN_SKIN_OVER_RADIUS) times the smallest radius.
    pub skin: Option<f64>,
}

impl SearchOptions {
    /// IGM with `hash` and `table`, f64, default capacities.
    pub fn igm(hash: HashFunction, table: TableSize) -> Self {
        SearchOptions {
            method: Method::Igm { hash, table },
            precision: Precision::F64,
            contact_capacity: DEFAULT_CONTACT_CAPACITY,
            wall_contact_capacity: DEFAULT_WALL_CONTACT_CAPACITY,
            work_group_size: DEFAULT_WORK_GROUP_SIZE,
            cell_size: None,
            skin: None,
        }
    }

    /// UGM over the box `domain_min ..= domain_max`, f64, default capacities.
    pub fn ugm(domain_min: [f64; 3], domain_max: [f64; 3]) -> Self {
        SearchOptions {
            method: Method::Ugm {
                domain_min,
                domain_max,
                bucket_capacity: DEFAULT_BUCKET_CAPACITY,
            },
            ..SearchOptions::igm(HashFunction::Morton, TableSize::S1)
        }
    }

    /// The same options in another precision.
    pub fn with_precision(mut self, precision: Precision) -> Self {
        self.precision = precision;
        self
    }
}

/// Wrap dimensions for [`HashFunction::Uniform`] that cover the box `min ..= max` in cells of
/// edge `cell_size` (each axis clamped to 1 ..= 2^21): inside that box the uniform hash is the
/// dense grid's cell index, reduced modulo the table size.
pub fn uniform_wrap_for_box(min: [f64; 3], max: [f64; 3], cell_size: f64) -> [u32; 3] {
    std::array::from_fn(|a| {
        let cells = ((max[a] / cell_size).floor() - (min[a] / cell_size).floor() + 1.0).max(1.0);
        cells.min(f64::from(dem_codegen::MAX_UNIFORM_WRAP)) as u32
    })
}
