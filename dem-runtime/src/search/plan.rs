//! The plan of a contact search: its spec and the buffers it allocates, without a device.

use dem_codegen::{Features, GUARD_WORDS, Precision, SCAN_ITEMS, SearchMethod, Spec};

use crate::cl::memory::{Category, MemoryPlan};
use crate::error::{DemError, Limit, Result};
use crate::search::options::{DEFAULT_WALL_CONTACT_CAPACITY, Method, SearchOptions};
use crate::search::positions::POSITIONS_BUFFER;

/// A UGM grid placed in the infinite cell lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct UgmGrid {
    pub(crate) origin: [i64; 3],
    pub(crate) dims: [u32; 3],
    pub(crate) domain_min: [f64; 3],
    pub(crate) domain_max: [f64; 3],
}

/// Exact `floor(x / c)` of the values as the device stores them in `precision` (the host twins of
/// the device's `dem_cell_coord`), so the grid's origin is the device's cell of the domain corner.
fn cell_of(x: f64, c: f64, precision: Precision) -> f64 {
    match precision.position() {
        Precision::F32 => dem_codegen::cell_coord_f32(x as f32, c as f32) as f64,
        _ => dem_codegen::cell_coord(x, c) as f64,
    }
}

/// A spec and the buffers it would allocate, computed without a device.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchPlan {
    /// The program's spec (default physics: the search does not read them).
    pub spec: Spec,
    /// Cell edge.
    pub cell_size: f64,
    /// Particles searched.
    pub particles: usize,
    /// The skin (m): pairs closer than `r_i + r_j + skin` are listed.
    pub skin: f64,
    /// Buffers the search allocates (positions included).
    pub memory: MemoryPlan,
    pub(crate) ugm: Option<UgmGrid>,
    /// The largest radius planned for.
    pub(crate) max_radius: f64,
    /// Whether the options set the cell edge.
    pub(crate) cell_set: bool,
}

/// The rebuild word of a contact search run on its own (held at [`REBUILD_START`]: every run
/// searches; see templates/prelude.cl).
pub(crate) const SEARCH_REBUILD_BUFFER: &str = "search_rebuild";

/// Words of a rebuild word buffer, by index (dem-codegen's table, which the templates get as
/// `REBUILD_*` defines).
pub(crate) use dem_codegen::rebuild_word;

/// Words of a rebuild word buffer.
pub(crate) const REBUILD_WORDS: u64 = rebuild_word::WORDS as u64;

/// A rebuild word at the start (and after a restore): a rebuild due, nothing counted.
pub(crate) const REBUILD_START: [u32; REBUILD_WORDS as usize] = {
    let mut word = [0; REBUILD_WORDS as usize];
    word[rebuild_word::DUE] = 1;
    word
};

/// The most entries a compact list's storage holds: its entries are indexed with 32-bit words,
/// and the prefix sum that places them saturates at 2³² − 1 (templates/prefix_sum.cl), which
/// therefore means "more than any storage".
pub const MAX_LIST_ENTRIES: u64 = u32::MAX as u64 - 1;

/// [`DemError::InvalidInput`] naming `field` unless `entries` fit [`MAX_LIST_ENTRIES`].
pub(crate) fn check_list_entries(field: &str, entries: u64) -> Result<()> {
    if entries > MAX_LIST_ENTRIES {
        return Err(DemError::InvalidInput {
            field: field.into(),
            value: entries.to_string(),
            limit: Limit::AtMost(MAX_LIST_ENTRIES as f64),
        });
    }
    Ok(())
}

impl SearchPlan {
    /// Plans a search of `particles` particles whose largest radius is `max_radius`. Its lists
    /// hold the most the guard allows, `contact_capacity` entries per particle.
    ///
    /// # Errors
    /// Invalid options (capacity, work-group size, table size, cell size, domain), more
    /// particles × `contact_capacity` than [`MAX_LIST_ENTRIES`], or a UGM grid whose size
    /// cannot even be addressed ([`DemError::GridTooLarge`]).
    pub fn new(options: &SearchOptions, particles: usize, max_radius: f64) -> Result<SearchPlan> {
        let plan = SearchPlan::for_simulation(options, particles, max_radius)?;
        // A search of its own holds every particle's capacity: a smaller capacity admits more
        // particles. (A simulation sizes its lists from the contacts and checks those.)
        check_list_entries(
            "particles × contact_capacity",
            (particles as u64).saturating_mul(u64::from(plan.spec.contact_capacity)),
        )?;
        Ok(plan)
    }

    /// The search of a simulation: [`SearchPlan::new`] without the check of particles ×
    /// `contact_capacity` against [`MAX_LIST_ENTRIES`] (a simulation sizes its lists from the
    /// contacts and checks that storage: [`crate::SimulationPlan`]).
    ///
    /// # Errors
    /// Those of [`SearchPlan::new`] but the lists' bound.
    pub fn for_simulation(
        options: &SearchOptions,
        particles: usize,
        max_radius: f64,
    ) -> Result<SearchPlan> {
        let n = particles as u64;
        let skin = options.skin.unwrap_or(0.0);
        if !(skin >= 0.0 && skin.is_finite()) {
            return Err(DemError::InvalidInput {
                field: "skin".into(),
                value: skin.to_string(),
                limit: Limit::NonNegative,
            });
        }
        let reach = 2.0 * max_radius + skin;
        let cell_size = options
            .cell_size
            .unwrap_or(default_cell_size(max_radius, skin));
        if !(cell_size.is_finite() && cell_size > 0.0 && cell_size >= reach) {
            return Err(DemError::InvalidInput {
                field: "cell_size".into(),
                value: cell_size.to_string(),
                // The largest particle diameter plus the skin.
                limit: Limit::AtLeast(reach),
            });
        }
        let (method, ugm) = match options.method {
            Method::Igm { hash, table } => {
                let table_size = table.resolve(u32::try_from(n).unwrap_or(u32::MAX))?;
                (SearchMethod::Igm { hash, table_size }, None)
            }
            Method::Ugm {
                domain_min,
                domain_max,
                bucket_capacity,
            } => {
                let grid = plan_ugm_grid(
                    domain_min,
                    domain_max,
                    cell_size,
                    options.precision,
                    bucket_capacity,
                )?;
                (
                    SearchMethod::Ugm {
                        dims: grid.dims,
                        bucket_capacity,
                    },
                    Some(grid),
                )
            }
        };
        let spec = Spec {
            method,
            precision: options.precision,
            features: Features::default(),
            work_group_size: options.work_group_size,
            contact_capacity: options.contact_capacity,
            wall_contact_capacity: options.wall_contact_capacity,
        };
        spec.validate()?;

        let mut memory = MemoryPlan::default();
        memory.add(
            POSITIONS_BUFFER,
            Category::ParticleState,
            n,
            4 * options.precision.position().bytes(),
        );
        match spec.method {
            SearchMethod::Igm { table_size, .. } => {
                let starts = u64::from(table_size) + 1;
                memory.add("particle_bucket", Category::ContactSearch, n, 4);
                memory.add("bucket_slot", Category::ContactSearch, n, 4);
                memory.add("sorted_id", Category::ContactSearch, n, 4);
                memory.add("bucket_start", Category::ContactSearch, starts, 4);
                // The prefix sum scans the bucket counts and the contact counts.
                memory.add(
                    "scan_block_sums",
                    Category::ContactSearch,
                    scan_blocks(starts.max(n + 1), spec.work_group_size),
                    4,
                );
            }
            SearchMethod::Ugm {
                dims,
                bucket_capacity,
            } => {
                let cells: u64 = dims.iter().map(|&d| u64::from(d)).product();
                memory.add("ugm_cell_count", Category::ContactSearch, cells, 4);
                memory.add(
                    "ugm_cell_particles",
                    Category::ContactSearch,
                    cells.saturating_mul(bucket_capacity.into()),
                    4,
                );
                // The prefix sum of the contact counts.
                memory.add(
                    "scan_block_sums",
                    Category::ContactSearch,
                    scan_blocks(n + 1, spec.work_group_size),
                    4,
                );
            }
        }
        // Compact lists: each particle's first entry (and the total), and the partners; a
        // search of its own holds the most its guard allows (a simulation sizes them from its
        // contacts, SimulationPlan).
        memory.add("contact_start", Category::Contacts, n + 1, 4);
        memory.add(
            "contact_ids",
            Category::Contacts,
            n.saturating_mul(u64::from(spec.contact_capacity)),
            4,
        );
        memory.add("potential_n", Category::Other, n, 4);
        memory.add("guards", Category::Other, GUARD_WORDS as u64, 4);
        // The rebuild word of a search run on its own: always 1 (a simulation passes its own).
        memory.add(SEARCH_REBUILD_BUFFER, Category::Other, REBUILD_WORDS, 4);
        let cell_set = options.cell_size.is_some();
        Ok(SearchPlan {
            spec,
            cell_size,
            particles,
            skin,
            memory,
            ugm,
            max_radius,
            cell_set,
        })
    }

    /// The cell edge for lists within `skin` (at most the plan's): the default edge for it
    /// where the cells may follow the skin (IGM without a set `cell_size`), else the plan's.
    pub(crate) fn cell_size_for(&self, skin: f64) -> f64 {
        // IGM's cells are a kernel argument alone; UGM's grid is sized by its edge.
        if !self.cell_set && self.ugm.is_none() {
            default_cell_size(self.max_radius, skin.min(self.skin))
        } else {
            self.cell_size
        }
    }

    /// The edge of the cells a renumbering orders the particles by: the search's with a skin
    /// of `skin` (the set edge, or the default for `skin`), whatever the plan's skin, so that
    /// an adaptive skin's run renumbers as the run with its starting skin does.
    pub(crate) fn order_cell_size(&self, skin: f64) -> f64 {
        if self.cell_set {
            self.cell_size
        } else {
            default_cell_size(self.max_radius, skin)
        }
    }
}

/// The default cell edge: the largest diameter plus the skin. With a skin, the device's reach
/// `r_i + r_j + skin` is rounded in its precision: the edge keeps a relative margin of 2^-20
/// above it, so that every pair within reach is still at most one cell apart.
pub(crate) fn default_cell_size(max_radius: f64, skin: f64) -> f64 {
    let reach = 2.0 * max_radius + skin;
    if skin > 0.0 {
        reach * (1.0 + f64::powi(2.0, -20))
    } else {
        reach
    }
}

impl SearchPlan {
    /// The spec the contact-search program is built from and cached by: the wall capacity at
    /// its default (the search does not read it either), so one program serves every scene with
    /// the same search.
    pub(crate) fn program_spec(&self) -> Spec {
        Spec {
            wall_contact_capacity: DEFAULT_WALL_CONTACT_CAPACITY,
            // The search computes on positions only: in mixed mode, f64's program.
            precision: self.spec.precision.position(),
            ..self.spec
        }
    }
}

/// Blocks of the prefix sum over `entries` entries.
pub(crate) fn scan_blocks(entries: u64, work_group_size: u32) -> u64 {
    entries
        .max(1)
        .div_ceil(u64::from(work_group_size * SCAN_ITEMS))
}

fn plan_ugm_grid(
    min: [f64; 3],
    max: [f64; 3],
    cell_size: f64,
    precision: Precision,
    bucket_capacity: u32,
) -> Result<UgmGrid> {
    for a in 0..3 {
        if !(min[a].is_finite() && max[a].is_finite() && min[a] <= max[a]) {
            return Err(DemError::InvalidInput {
                field: format!("ugm.domain[{a}]"),
                value: format!("{} ..= {}", min[a], max[a]),
                limit: "bounds must be finite with min <= max".into(),
            });
        }
    }
    let first: [f64; 3] = std::array::from_fn(|a| cell_of(min[a], cell_size, precision));
    let last: [f64; 3] = std::array::from_fn(|a| cell_of(max[a], cell_size, precision));
    let dims_f: [f64; 3] = std::array::from_fn(|a| last[a] - first[a] + 1.0);
    let dims_u: [u64; 3] = dims_f.map(|d| d.min(u64::MAX as f64) as u64);
    let cells: u128 = dims_u.iter().map(|&d| u128::from(d)).product();
    if dims_f.iter().any(|&d| d > f64::from(u32::MAX)) || cells > u128::from(u64::MAX / 64) {
        return Err(DemError::GridTooLarge {
            dims: dims_u,
            cells,
            bytes: cells.saturating_mul(4 * (1 + u128::from(bucket_capacity))),
        });
    }
    Ok(UgmGrid {
        origin: first.map(|f| f as i64),
        dims: dims_u.map(|d| d as u32),
        domain_min: min,
        domain_max: max,
    })
}
