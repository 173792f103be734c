//! The contact-search pipeline on the device: IGM (paper Section 3, kernels 1–4) or the UGM
//! baseline, producing `CONTACT_N` and `CONTACT_IDS`.
//!
//! [`ContactSearch::run`] only enqueues kernels: nothing is read back until the caller asks for
//! diagnostics ([`ContactSearch::check`], [`ContactSearch::contacts`], [`ContactSearch::stats`]).

use std::collections::BTreeMap;

use dem_codegen::{
    Features, HashFunction, Precision, SCAN_ITEMS, SearchMethod, Spec, TableSize,
    render_contact_search,
};
use opencl3::kernel::Kernel;

use crate::device::{Device, ProgramKind};
use crate::error::{DemError, Result};
use crate::launch::{Arg, DeviceBuffer, Launcher};
use crate::memory::{Category, MemoryPlan, MemoryReport};
use crate::positions::Positions;
use crate::real::real_arg;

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
    /// Physics present (no effect on the contact search itself).
    pub features: Features,
    /// Cell edge; `None` takes the largest particle diameter. A larger edge than that is allowed.
    pub cell_size: Option<f64>,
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
            features: Features::default(),
            cell_size: None,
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

/// A UGM grid placed in the infinite cell lattice.
#[derive(Debug, Clone, Copy, PartialEq)]
struct UgmGrid {
    origin: [i64; 3],
    dims: [u32; 3],
    domain_min: [f64; 3],
    domain_max: [f64; 3],
}

/// Exact `floor(x / c)` of the values as the device stores them in `precision` (the host twins of
/// the device's `dem_cell_coord`), so the grid's origin is the device's cell of the domain corner.
fn cell_of(x: f64, c: f64, precision: Precision) -> f64 {
    match precision {
        Precision::F32 => dem_codegen::cell_coord_f32(x as f32, c as f32) as f64,
        Precision::F64 => dem_codegen::cell_coord(x, c) as f64,
    }
}

/// A spec and the buffers it would allocate, computed without a device.
#[derive(Debug, Clone, PartialEq)]
pub struct SearchPlan {
    /// The program's spec.
    pub spec: Spec,
    /// Cell edge.
    pub cell_size: f64,
    /// Buffers the search allocates (positions included).
    pub memory: MemoryPlan,
    ugm: Option<UgmGrid>,
}

impl SearchPlan {
    /// Plans a search of `particles` particles whose largest radius is `max_radius`.
    ///
    /// # Errors
    /// Invalid options (capacity, work-group size, table size, cell size, domain) or a UGM grid
    /// whose size cannot even be addressed ([`DemError::GridTooLarge`]).
    pub fn new(options: &SearchOptions, particles: usize, max_radius: f64) -> Result<SearchPlan> {
        let n = particles as u64;
        let cell_size = options.cell_size.unwrap_or(2.0 * max_radius);
        if !(cell_size.is_finite() && cell_size > 0.0 && cell_size >= 2.0 * max_radius) {
            return Err(DemError::InvalidInput {
                field: "cell_size".into(),
                value: cell_size.to_string(),
                limit: format!(
                    "must be finite and at least the largest particle diameter {}",
                    2.0 * max_radius
                ),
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
            features: options.features,
            work_group_size: options.work_group_size,
            contact_capacity: options.contact_capacity,
            wall_contact_capacity: options.wall_contact_capacity,
        };
        spec.validate()?;

        let mut memory = MemoryPlan::default();
        memory.add(
            "pos_radius",
            Category::ParticleState,
            n,
            4 * options.precision.bytes(),
        );
        match spec.method {
            SearchMethod::Igm { table_size, .. } => {
                let starts = u64::from(table_size) + 1;
                memory.add("particle_bucket", Category::ContactSearch, n, 4);
                memory.add("bucket_slot", Category::ContactSearch, n, 4);
                memory.add("sorted_id", Category::ContactSearch, n, 4);
                memory.add("bucket_start", Category::ContactSearch, starts, 4);
                memory.add(
                    "scan_block_sums",
                    Category::ContactSearch,
                    scan_blocks(starts, spec.work_group_size),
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
            }
        }
        memory.add("contact_n", Category::Contacts, n, 4);
        memory.add(
            "contact_ids",
            Category::Contacts,
            n * u64::from(spec.contact_capacity),
            4,
        );
        memory.add("potential_n", Category::Other, n, 4);
        memory.add("guards", Category::Other, guard::WORDS as u64, 4);
        Ok(SearchPlan {
            spec,
            cell_size,
            memory,
            ugm,
        })
    }
}

/// Blocks of the prefix sum over `entries` entries.
fn scan_blocks(entries: u64, work_group_size: u32) -> u64 {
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

/// Contact lists read back from the device.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ContactLists {
    /// Contacts of each particle (`CONTACT_N`).
    pub counts: Vec<u32>,
    /// `capacity` slots per particle (`CONTACT_IDS`); the first `counts[i]` are valid, sorted.
    pub ids: Vec<u32>,
    /// Slots per particle.
    pub capacity: u32,
}

impl ContactLists {
    /// Partners of particle `i`, in increasing id order.
    pub fn of(&self, i: usize) -> &[u32] {
        let start = i * self.capacity as usize;
        &self.ids[start..start + self.counts[i] as usize]
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.counts.len()
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }

    /// Every contact once, as `(i, j)` with `i < j`, sorted.
    pub fn pairs(&self) -> Vec<(u32, u32)> {
        let mut pairs: Vec<(u32, u32)> = (0..self.len())
            .flat_map(|i| {
                self.of(i)
                    .iter()
                    .filter(move |&&j| (i as u32) < j)
                    .map(move |&j| (i as u32, j))
            })
            .collect();
        pairs.sort_unstable();
        pairs
    }
}

/// Totals of one search, read back on request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SearchStats {
    /// Sum of `CONTACT_N` (each contact counted from both sides).
    pub contact_entries: u64,
    /// Candidates tested by distance (hash collisions and neighbours that do not touch included).
    pub potential_contacts: u64,
    /// Largest `CONTACT_N`.
    pub max_contacts_per_particle: u32,
}

/// Device time per kernel name, in nanoseconds, from OpenCL profiling events.
pub type KernelTimes = BTreeMap<&'static str, KernelTime>;

/// Accumulated device time of one kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct KernelTime {
    /// Launches.
    pub launches: u64,
    /// Sum of `END − START` in nanoseconds.
    pub nanoseconds: u64,
}

struct IgmParts {
    table_size: u32,
    clear_counts: Kernel,
    hash_particles: Kernel,
    block_sums: Kernel,
    scan_single_group: Kernel,
    scan_blocks: Kernel,
    scatter: Kernel,
    narrow: Kernel,
    /// Bucket of each particle (the paper's `CELL_HASH`, unsorted).
    particle_bucket: DeviceBuffer<u32>,
    /// Place of each particle within its bucket.
    bucket_slot: DeviceBuffer<u32>,
    /// Particle ids sorted by bucket (`PARTICLE_ID`).
    sorted_id: DeviceBuffer<u32>,
    /// Counts per bucket, then (after the prefix sum) the first sorted index of each bucket and,
    /// as the last of its table size + 1 entries, the particle count (`BUCKET_START`; bucket b
    /// ends where b + 1 starts).
    bucket_start: DeviceBuffer<u32>,
    block_sums_buf: DeviceBuffer<u32>,
}

/// The IGM tables of the last search, read back for inspection.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IgmTables {
    /// Bucket of each particle, in particle order (the paper's `CELL_HASH`).
    pub particle_bucket: Vec<u32>,
    /// Particle ids sorted by bucket (`PARTICLE_ID`); within a bucket in no particular order.
    pub sorted_id: Vec<u32>,
    /// First sorted index of each bucket (`BUCKET_START`), table size + 1 entries: bucket `b`
    /// holds `sorted_id[bucket_start[b] .. bucket_start[b + 1]]`, empty when the two are equal.
    pub bucket_start: Vec<u32>,
}

struct UgmParts {
    grid: UgmGrid,
    cells: u64,
    clear: Kernel,
    insert: Kernel,
    narrow: Kernel,
    cell_count: DeviceBuffer<u32>,
    cell_particles: DeviceBuffer<u32>,
}

enum Parts {
    Igm(Box<IgmParts>),
    Ugm(Box<UgmParts>),
}

/// What the solver's stability guard saw, from its kind bits (1 non-finite, 2 overlap with a
/// particle, 4 overlap with a wall, 8 speed), the largest overlap and the largest speed.
fn unstable_quantity(g: &[i32; guard::WORDS], speed_bound: f64) -> String {
    let kind = g[guard::UNSTABLE_KIND];
    let overlap = f64::from(g[guard::UNSTABLE_OVERLAP_PERMILLE]) / 1000.0;
    let from = |word: usize| format!(" (from step {})", g[word]);
    // (first step, description), in the order they were first seen.
    let mut seen: Vec<(i32, String)> = Vec::new();
    if kind & 1 != 0 {
        seen.push((
            g[guard::UNSTABLE_NON_FINITE_STEP],
            format!(
                "a non-finite position, velocity, angular velocity, force or torque{}",
                from(guard::UNSTABLE_NON_FINITE_STEP)
            ),
        ));
    }
    if kind & 6 != 0 {
        let with = match kind & 6 {
            2 => "another particle",
            4 => "a wall",
            _ => "a particle or a wall",
        };
        seen.push((
            g[guard::UNSTABLE_OVERLAP_STEP],
            format!(
                "an overlap of {overlap:.3} of the radius with {with}{} (limit: max_overlap)",
                from(guard::UNSTABLE_OVERLAP_STEP)
            ),
        ));
    }
    if kind & 8 != 0 {
        let speed = f32::from_bits(g[guard::UNSTABLE_SPEED_BITS] as u32);
        seen.push((
            g[guard::UNSTABLE_SPEED_STEP],
            format!(
                "a speed of {speed:.4e} m/s{}, above the bound {speed_bound:.4e} m/s (kinetic \
                 energy the scene cannot supply; limit: max_speed)",
                from(guard::UNSTABLE_SPEED_STEP)
            ),
        ));
    }
    if seen.is_empty() {
        seen.push((0, format!("guard kind {kind}")));
    }
    seen.sort_by_key(|(step, _)| *step);
    seen.into_iter()
        .map(|(_, s)| s)
        .collect::<Vec<_>>()
        .join("; then ")
}

/// Guard word indices (see `templates/prelude.cl`).
pub(crate) mod guard {
    pub const CONTACT_OVERFLOW_PARTICLE: usize = 0;
    pub const CONTACT_OVERFLOW_COUNT: usize = 1;
    pub const BUCKET_OVERFLOW_PARTICLE: usize = 2;
    pub const BUCKET_OVERFLOW_COUNT: usize = 3;
    pub const OUT_OF_GRID_PARTICLE: usize = 4;
    pub const WALL_OVERFLOW_PARTICLE: usize = 5;
    pub const WALL_OVERFLOW_COUNT: usize = 6;
    pub const UNSTABLE_PARTICLE: usize = 7;
    pub const UNSTABLE_STEP: usize = 8;
    pub const UNSTABLE_KIND: usize = 9;
    pub const UNSTABLE_OVERLAP_PERMILLE: usize = 10;
    pub const UNSTABLE_SPEED_BITS: usize = 11;
    pub const UNSTABLE_NON_FINITE_STEP: usize = 12;
    pub const UNSTABLE_OVERLAP_STEP: usize = 13;
    pub const UNSTABLE_SPEED_STEP: usize = 14;
    pub const WORDS: usize = 16;

    /// The guard words as the reset kernel leaves them: particle words at `i32::MAX`, the rest 0.
    pub fn cleared() -> [i32; WORDS] {
        let mut g = [0; WORDS];
        for k in [
            CONTACT_OVERFLOW_PARTICLE,
            BUCKET_OVERFLOW_PARTICLE,
            OUT_OF_GRID_PARTICLE,
            WALL_OVERFLOW_PARTICLE,
            UNSTABLE_PARTICLE,
            UNSTABLE_STEP,
            UNSTABLE_NON_FINITE_STEP,
            UNSTABLE_OVERLAP_STEP,
            UNSTABLE_SPEED_STEP,
        ] {
            g[k] = i32::MAX;
        }
        g
    }
}

/// Output buffers shared by both methods.
/// Per-particle contact lists on the device: `CONTACT_N` and `CONTACT_IDS` (capacity slots per
/// particle, partner ids sorted).
#[derive(Debug)]
pub struct ContactListBuffers {
    pub(crate) counts: DeviceBuffer<u32>,
    pub(crate) ids: DeviceBuffer<u32>,
}

impl ContactListBuffers {
    /// Allocates lists for `n` particles of `capacity` slots, named `<prefix>_n` and `<prefix>_ids`.
    pub(crate) fn new(device: &Device, prefix: &str, n: usize, capacity: usize) -> Result<Self> {
        Ok(ContactListBuffers {
            counts: device.alloc(&format!("{prefix}_n"), Category::Contacts, n)?,
            ids: device.alloc(&format!("{prefix}_ids"), Category::Contacts, n * capacity)?,
        })
    }
}

struct Outputs {
    lists: ContactListBuffers,
    potential_n: DeviceBuffer<u32>,
    guards: DeviceBuffer<i32>,
}

/// A built contact search for a fixed number of particles.
pub struct ContactSearch {
    plan: SearchPlan,
    n: u32,
    parts: Parts,
    reset_guards: Kernel,
    out: Outputs,
    /// The guards were read by `check`: the next run resets them first.
    reset_pending: std::cell::Cell<bool>,
    /// The solver's speed bound, for the message of a raised speed guard.
    speed_bound: f64,
    launcher: Launcher,
    times: KernelTimes,
}

impl std::fmt::Debug for ContactSearch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ContactSearch")
            .field("device", &self.launcher.device().info().name)
            .field("spec", &self.plan.spec)
            .field("particles", &self.n)
            .field("cell_size", &self.plan.cell_size)
            .finish()
    }
}

impl ContactSearch {
    /// Builds the search for the particles in `positions`: renders and builds (or takes from the
    /// cache) the program of the spec, checks the plan against the device, then allocates.
    ///
    /// # Errors
    /// Invalid options, f64 on a device without fp64, a build failure, a plan that does not fit
    /// the device (with the bytes needed), or an allocation failure.
    pub fn new(device: &Device, options: &SearchOptions, positions: &Positions) -> Result<Self> {
        if positions.precision() != options.precision {
            return Err(DemError::InvalidInput {
                field: "positions precision".into(),
                value: positions.precision().name().into(),
                limit: format!("must equal the search's {}", options.precision.name()),
            });
        }
        let plan = SearchPlan::new(options, positions.len(), positions.max_radius())?;
        device.check_spec(&plan.spec)?;
        // The positions are already allocated; check the rest of the plan.
        let mut rest = plan.memory.clone();
        rest.buffers.retain(|b| b.name != "pos_radius");
        device.check_plan(&rest, "contact search")?;

        // Physics features and the wall capacity do not change the contact-search source: one
        // program serves every scene with the same search.
        let search_spec = Spec {
            features: Features::default(),
            wall_contact_capacity: DEFAULT_WALL_CONTACT_CAPACITY,
            ..plan.spec
        };
        let program = device.program(ProgramKind::ContactSearch, &search_spec, |s| {
            Ok(render_contact_search(s)?)
        })?;
        let n = positions.len() as u32;
        let nz = n as usize;
        let capacity = plan.spec.contact_capacity as usize;
        let parts = match plan.spec.method {
            SearchMethod::Igm { table_size, .. } => {
                let starts = u64::from(table_size) + 1;
                let cs = Category::ContactSearch;
                Parts::Igm(Box::new(IgmParts {
                    table_size,
                    clear_counts: Device::kernel(&program, "igm_clear_counts")?,
                    hash_particles: Device::kernel(&program, "igm_hash_particles")?,
                    block_sums: Device::kernel(&program, "scan_block_sums")?,
                    scan_single_group: Device::kernel(&program, "scan_single_group")?,
                    scan_blocks: Device::kernel(&program, "scan_blocks")?,
                    scatter: Device::kernel(&program, "igm_scatter")?,
                    narrow: Device::kernel(&program, "igm_narrow_phase")?,
                    particle_bucket: device.alloc("particle_bucket", cs, nz)?,
                    bucket_slot: device.alloc("bucket_slot", cs, nz)?,
                    sorted_id: device.alloc("sorted_id", cs, nz)?,
                    bucket_start: device.alloc("bucket_start", cs, starts as usize)?,
                    block_sums_buf: device.alloc(
                        "scan_block_sums",
                        cs,
                        scan_blocks(starts, plan.spec.work_group_size) as usize,
                    )?,
                }))
            }
            SearchMethod::Ugm {
                dims,
                bucket_capacity,
            } => {
                let grid = plan.ugm.ok_or(DemError::InvalidInput {
                    field: "method".into(),
                    value: "ugm".into(),
                    limit: "a UGM plan carries its grid".into(),
                })?;
                let cells: u64 = dims.iter().map(|&d| u64::from(d)).product();
                let cs = Category::ContactSearch;
                Parts::Ugm(Box::new(UgmParts {
                    grid,
                    cells,
                    clear: Device::kernel(&program, "ugm_clear_cells")?,
                    insert: Device::kernel(&program, "ugm_insert")?,
                    narrow: Device::kernel(&program, "ugm_narrow_phase")?,
                    cell_count: device.alloc("ugm_cell_count", cs, cells as usize)?,
                    cell_particles: device.alloc(
                        "ugm_cell_particles",
                        cs,
                        (cells * u64::from(bucket_capacity)) as usize,
                    )?,
                }))
            }
        };
        let out = Outputs {
            lists: ContactListBuffers::new(device, "contact", nz, capacity)?,
            potential_n: device.alloc("potential_n", Category::Other, nz)?,
            guards: device.upload("guards", Category::Other, &guard::cleared())?,
        };
        Ok(ContactSearch {
            reset_guards: Device::kernel(&program, "dem_reset_guards")?,
            launcher: Launcher::new(device, plan.spec.work_group_size),
            plan,
            n,
            parts,
            out,
            reset_pending: std::cell::Cell::new(true),
            speed_bound: f64::INFINITY,
            times: KernelTimes::new(),
        })
    }

    /// The program's spec.
    pub fn spec(&self) -> &Spec {
        &self.plan.spec
    }

    /// Cell edge in use.
    pub fn cell_size(&self) -> f64 {
        self.plan.cell_size
    }

    /// The buffers of this search (the positions included), as a report.
    pub fn memory_report(&self) -> MemoryReport {
        self.plan.memory.report()
    }

    /// Records device time per kernel from now on (see [`ContactSearch::kernel_times`]).
    pub fn set_profiling(&mut self, on: bool) {
        self.launcher.set_profiling(on);
    }

    /// Enqueues one complete contact search over `positions` (kernels only, no host transfer).
    ///
    /// # Errors
    /// Positions of another count or precision, radii grown past the cell size, or an enqueue
    /// failure. Overflows are found later by [`ContactSearch::check`].
    pub fn run(&mut self, positions: &Positions) -> Result<()> {
        let spec = self.plan.spec;
        if positions.len() != self.n as usize || positions.precision() != spec.precision {
            return Err(DemError::InvalidInput {
                field: "positions".into(),
                value: format!(
                    "{} particles, {}",
                    positions.len(),
                    positions.precision().name()
                ),
                limit: format!(
                    "must be the {} particles in {} the search was built for",
                    self.n,
                    spec.precision.name()
                ),
            });
        }
        if 2.0 * positions.max_radius() > self.plan.cell_size {
            return Err(DemError::InvalidInput {
                field: "largest particle diameter".into(),
                value: (2.0 * positions.max_radius()).to_string(),
                limit: format!("must not exceed the cell size {}", self.plan.cell_size),
            });
        }
        let n = self.n;
        let cell = real_arg(spec.precision, self.plan.cell_size);
        let pos = positions.arg();
        let out = &self.out;
        let l = &self.launcher;
        // Guards are sticky: they collect every run until `check` has read them.
        if self.reset_pending.replace(false) {
            l.launch(
                "dem_reset_guards",
                &self.reset_guards,
                &[Arg::buf(&out.guards)],
                guard::WORDS as u64,
            )?;
        }
        match &self.parts {
            Parts::Igm(p) => {
                let starts = u64::from(p.table_size) + 1;
                // `igm_clear_counts` zeroes four counters per work item.
                l.launch(
                    "igm_clear_counts",
                    &p.clear_counts,
                    &[Arg::buf(&p.bucket_start)],
                    starts.div_ceil(4),
                )?;
                // Kernel 1, counting every particle into its bucket.
                l.launch(
                    "igm_hash_particles",
                    &p.hash_particles,
                    &[
                        pos,
                        Arg::U32(n),
                        cell,
                        Arg::buf(&p.particle_bucket),
                        Arg::buf(&p.bucket_slot),
                        Arg::buf(&p.bucket_start),
                    ],
                    n.into(),
                )?;
                // Kernel 3 by prefix sum: the counts become the bucket starts.
                let wg = u64::from(spec.work_group_size);
                let blocks = scan_blocks(starts, spec.work_group_size);
                // The first and the last kernel of the scan take the same arguments.
                let scan_args = [
                    Arg::buf(&p.bucket_start),
                    Arg::U32(starts as u32),
                    Arg::buf(&p.block_sums_buf),
                ];
                l.launch("scan_block_sums", &p.block_sums, &scan_args, blocks * wg)?;
                l.launch(
                    "scan_single_group",
                    &p.scan_single_group,
                    &[Arg::buf(&p.block_sums_buf), Arg::U32(blocks as u32)],
                    wg,
                )?;
                l.launch("scan_blocks", &p.scan_blocks, &scan_args, blocks * wg)?;
                // Kernel 2: the counting sort's scatter.
                l.launch(
                    "igm_scatter",
                    &p.scatter,
                    &[
                        Arg::buf(&p.particle_bucket),
                        Arg::buf(&p.bucket_slot),
                        Arg::U32(n),
                        Arg::buf(&p.bucket_start),
                        Arg::buf(&p.sorted_id),
                    ],
                    n.into(),
                )?;
                l.launch(
                    "igm_narrow_phase",
                    &p.narrow,
                    &[
                        pos,
                        Arg::U32(n),
                        cell,
                        Arg::buf(&p.sorted_id),
                        Arg::buf(&p.bucket_start),
                        Arg::buf(&out.lists.counts),
                        Arg::buf(&out.lists.ids),
                        Arg::buf(&out.potential_n),
                        Arg::buf(&out.guards),
                    ],
                    n.into(),
                )?;
            }
            Parts::Ugm(p) => {
                let [ox, oy, oz] = p.grid.origin.map(Arg::I64);
                l.launch(
                    "ugm_clear_cells",
                    &p.clear,
                    &[Arg::buf(&p.cell_count)],
                    p.cells,
                )?;
                l.launch(
                    "ugm_insert",
                    &p.insert,
                    &[
                        pos,
                        Arg::U32(n),
                        cell,
                        ox,
                        oy,
                        oz,
                        Arg::buf(&p.cell_count),
                        Arg::buf(&p.cell_particles),
                        Arg::buf(&out.guards),
                    ],
                    n.into(),
                )?;
                l.launch(
                    "ugm_narrow_phase",
                    &p.narrow,
                    &[
                        pos,
                        Arg::U32(n),
                        cell,
                        ox,
                        oy,
                        oz,
                        Arg::buf(&p.cell_count),
                        Arg::buf(&p.cell_particles),
                        Arg::buf(&out.lists.counts),
                        Arg::buf(&out.lists.ids),
                        Arg::buf(&out.potential_n),
                        Arg::buf(&out.guards),
                    ],
                    n.into(),
                )?;
            }
        }
        Ok(())
    }

    /// Reads the guard words (waiting for the queued searches) and turns a raised guard into its
    /// typed error. Guards collect every search since the last check, so an overflow in any of
    /// them is reported; the next search starts with cleared guards: a particle outside the UGM grid, a full UGM cell, or a contact-list overflow.
    /// The device state is untouched, so nothing computed is lost.
    ///
    /// # Errors
    /// [`DemError::OutsideGrid`], [`DemError::BucketOverflow`], [`DemError::ContactOverflow`].
    pub fn check(&self) -> Result<()> {
        self.raise(&self.guard_words()?)
    }

    /// The typed error of the first raised guard in `g`, if any.
    pub(crate) fn raise(&self, g: &[i32; guard::WORDS]) -> Result<()> {
        if g[guard::OUT_OF_GRID_PARTICLE] != i32::MAX {
            // Only the UGM kernels raise this guard.
            let (min, max) = match &self.parts {
                Parts::Ugm(p) => (p.grid.domain_min, p.grid.domain_max),
                Parts::Igm(_) => ([f64::NEG_INFINITY; 3], [f64::INFINITY; 3]),
            };
            return Err(DemError::OutsideGrid {
                particle: g[guard::OUT_OF_GRID_PARTICLE] as u32,
                min,
                max,
            });
        }
        if g[guard::BUCKET_OVERFLOW_PARTICLE] != i32::MAX {
            let capacity = match self.plan.spec.method {
                SearchMethod::Ugm {
                    bucket_capacity, ..
                } => bucket_capacity,
                SearchMethod::Igm { .. } => 0,
            };
            return Err(DemError::BucketOverflow {
                particle: g[guard::BUCKET_OVERFLOW_PARTICLE] as u32,
                occupancy: g[guard::BUCKET_OVERFLOW_COUNT] as u32,
                capacity,
            });
        }
        if g[guard::UNSTABLE_PARTICLE] != i32::MAX {
            return Err(DemError::Unstable {
                particle: g[guard::UNSTABLE_PARTICLE] as u32,
                step: g[guard::UNSTABLE_STEP] as u64,
                quantity: unstable_quantity(g, self.speed_bound),
            });
        }
        if g[guard::WALL_OVERFLOW_PARTICLE] != i32::MAX {
            return Err(DemError::WallContactOverflow {
                particle: g[guard::WALL_OVERFLOW_PARTICLE] as u32,
                count: g[guard::WALL_OVERFLOW_COUNT] as u32,
                capacity: self.plan.spec.wall_contact_capacity,
            });
        }
        if g[guard::CONTACT_OVERFLOW_PARTICLE] != i32::MAX {
            return Err(DemError::ContactOverflow {
                particle: g[guard::CONTACT_OVERFLOW_PARTICLE] as u32,
                count: g[guard::CONTACT_OVERFLOW_COUNT] as u32,
                capacity: self.plan.spec.contact_capacity,
            });
        }
        Ok(())
    }

    /// Reads the guard words (waiting for the queued work); the next run clears them.
    pub(crate) fn guard_words(&self) -> Result<[i32; guard::WORDS]> {
        let g = self.launcher.device().read(&self.out.guards)?;
        self.reset_pending.set(true);
        let mut words = guard::cleared();
        for (w, v) in words.iter_mut().zip(g) {
            *w = v;
        }
        Ok(words)
    }

    /// Clears the guard words on the device (after measurements that raised them on purpose).
    pub(crate) fn clear_guards(&mut self) -> Result<()> {
        let device = self.launcher.device().clone();
        device.write(&mut self.out.guards, &guard::cleared())?;
        self.reset_pending.set(false);
        Ok(())
    }

    /// Sets the speed bound the solver's guard uses, for its error message.
    pub(crate) fn set_speed_bound(&mut self, bound: f64) {
        self.speed_bound = bound;
    }

    /// The contact lists the last search wrote.
    pub(crate) fn lists(&self) -> &ContactListBuffers {
        &self.out.lists
    }

    /// The contact lists, for restoring them from a checkpoint.
    pub(crate) fn lists_mut(&mut self) -> &mut ContactListBuffers {
        &mut self.out.lists
    }

    /// Exchanges the search's lists with `other`: the next search writes into what was `other`,
    /// and `other` keeps the lists of the last search (no copy).
    pub(crate) fn swap_lists(&mut self, other: &mut ContactListBuffers) {
        std::mem::swap(&mut self.out.lists, other);
    }

    /// The guard words (see `templates/prelude.cl`), reset by every search.
    pub(crate) fn guards(&self) -> &DeviceBuffer<i32> {
        &self.out.guards
    }

    /// IGM only: the buckets, the sorted ids and the bucket starts of the last search.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn igm_tables(&self) -> Result<Option<IgmTables>> {
        let Parts::Igm(p) = &self.parts else {
            return Ok(None);
        };
        let device = &self.launcher.device();
        Ok(Some(IgmTables {
            particle_bucket: device.read(&p.particle_bucket)?,
            sorted_id: device.read(&p.sorted_id)?,
            bucket_start: device.read(&p.bucket_start)?,
        }))
    }

    /// Checks the guards, then reads `CONTACT_N` and `CONTACT_IDS` back.
    ///
    /// # Errors
    /// A raised guard ([`ContactSearch::check`]) or a transfer failure.
    pub fn contacts(&self) -> Result<ContactLists> {
        self.check()?;
        let device = &self.launcher.device();
        Ok(ContactLists {
            counts: device.read(&self.out.lists.counts)?,
            ids: device.read(&self.out.lists.ids)?,
            capacity: self.plan.spec.contact_capacity,
        })
    }

    /// Checks the guards, then sums the per-particle counters of the last search.
    ///
    /// # Errors
    /// A raised guard or a transfer failure.
    pub fn stats(&self) -> Result<SearchStats> {
        self.check()?;
        let device = &self.launcher.device();
        let counts = device.read(&self.out.lists.counts)?;
        let potential = device.read(&self.out.potential_n)?;
        Ok(SearchStats {
            contact_entries: counts.iter().map(|&c| u64::from(c)).sum(),
            potential_contacts: potential.iter().map(|&c| u64::from(c)).sum(),
            max_contacts_per_particle: counts.iter().copied().max().unwrap_or(0),
        })
    }

    /// Device time per kernel of every launch since profiling was switched on (waits for the
    /// queue). Accumulates across calls.
    ///
    /// # Errors
    /// A queue or profiling-query failure.
    pub fn kernel_times(&mut self) -> Result<&KernelTimes> {
        self.launcher.collect(&mut self.times)?;
        Ok(&self.times)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unstable_quantities_are_listed_in_the_order_first_seen() {
        let mut g = guard::cleared();
        g[guard::UNSTABLE_KIND] = 1 | 4 | 8;
        g[guard::UNSTABLE_OVERLAP_PERMILLE] = 1250;
        g[guard::UNSTABLE_SPEED_BITS] = 42.0f32.to_bits() as i32;
        g[guard::UNSTABLE_NON_FINITE_STEP] = 9;
        g[guard::UNSTABLE_OVERLAP_STEP] = 7;
        g[guard::UNSTABLE_SPEED_STEP] = 5;
        let q = unstable_quantity(&g, 10.0);
        let speed = q.find("a speed of 4.2000e1 m/s (from step 5)").unwrap();
        let overlap = q
            .find("an overlap of 1.250 of the radius with a wall (from step 7)")
            .unwrap();
        let non_finite = q.find("a non-finite").unwrap();
        assert!(speed < overlap && overlap < non_finite, "{q}");
        assert!(q.contains("above the bound 1.0000e1 m/s"), "{q}");
    }
}
