//! The IGM on the device (paper Section 3): cells hashed into a fixed-size table, a counting
//! sort into it, and the narrow phase over the 27 neighbour cells' buckets.

use dem_codegen::kernels::{
    IGM_CLEAR_COUNTS, IGM_HASH_PARTICLES, IGM_NARROW_COUNT, IGM_NARROW_FILL, IGM_SCATTER,
};
use dem_codegen::{Features, Precision};
use opencl3::program::Program;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::launch::{Arg, DeclaredKernel, Launcher};
use crate::cl::memory::MemoryPlan;
use crate::error::Result;
use crate::search::outputs::{Outputs, SearchInputs};
use crate::search::scan::Scan;

/// The kernels and tables of an IGM search.
pub(crate) struct Igm {
    table_size: u32,
    clear_counts: DeclaredKernel,
    hash_particles: DeclaredKernel,
    scan: Scan,
    scatter: DeclaredKernel,
    narrow_count: DeclaredKernel,
    narrow_fill: DeclaredKernel,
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

impl Igm {
    /// The prefix sum's kernels and block sums.
    pub(crate) fn scan(&self) -> &Scan {
        &self.scan
    }

    /// Creates the kernels of `program` and allocates the tables for `n` particles.
    pub(crate) fn new(
        device: &Device,
        program: &Program,
        plan: &MemoryPlan,
        precision: Precision,
        table_size: u32,
        work_group_size: u32,
    ) -> Result<Igm> {
        let kernel = |decl| DeclaredKernel::new(program, decl, Features::default(), precision);
        Ok(Igm {
            table_size,
            clear_counts: kernel(&IGM_CLEAR_COUNTS)?,
            hash_particles: kernel(&IGM_HASH_PARTICLES)?,
            scan: Scan::new(device, program, plan, precision, work_group_size)?,
            scatter: kernel(&IGM_SCATTER)?,
            narrow_count: kernel(&IGM_NARROW_COUNT)?,
            narrow_fill: kernel(&IGM_NARROW_FILL)?,
            particle_bucket: device.alloc_planned(plan, "particle_bucket")?,
            bucket_slot: device.alloc_planned(plan, "bucket_slot")?,
            sorted_id: device.alloc_planned(plan, "sorted_id")?,
            bucket_start: device.alloc_planned(plan, "bucket_start")?,
        })
    }

    /// Enqueues one search: clear, hash and count, prefix sum, scatter, narrow phase (count,
    /// prefix sum, fill).
    pub(crate) fn run(&self, l: &Launcher, input: &SearchInputs<'_>, out: &Outputs) -> Result<()> {
        let starts = u64::from(self.table_size) + 1;
        let n = input.n;
        // The arguments every kernel of the search may take, by parameter name.
        let common = |name: &str| -> Option<Arg<'_>> {
            Some(match name {
                "pos_radius" => input.positions,
                "n" => Arg::U32(n),
                "cell_size" => input.cell_size,
                "skin" => input.skin,
                "rebuild" => input.rebuild,
                "particle_bucket" => Arg::buf(&self.particle_bucket),
                "bucket_slot" => Arg::buf(&self.bucket_slot),
                "bucket_count" | "bucket_start" => Arg::buf(&self.bucket_start),
                "sorted_id" => Arg::buf(&self.sorted_id),
                "contact_start" => Arg::buf(&out.lists.starts),
                "contact_ids" => Arg::buf(&out.lists.ids),
                "storage" => Arg::U32(out.lists.storage() as u32),
                "potential_n" => Arg::buf(&out.potential_n),
                "guards" => Arg::buf(&out.guards),
                _ => return None,
            })
        };
        // `igm_clear_counts` zeroes four counters per work item.
        l.launch(
            &self.clear_counts,
            &self.clear_counts.args(common)?,
            starts.div_ceil(4),
        )?;
        // Kernel 1, counting every particle into its bucket.
        l.launch(
            &self.hash_particles,
            &self.hash_particles.args(common)?,
            n.into(),
        )?;
        // Kernel 3 by prefix sum: the counts become the bucket starts.
        self.scan
            .run(l, &self.bucket_start, starts, input.rebuild)?;
        // Kernel 2: the counting sort's scatter.
        l.launch(&self.scatter, &self.scatter.args(common)?, n.into())?;
        // Kernel 4: count, each particle's first entry by prefix sum, fill.
        l.launch(
            &self.narrow_count,
            &self.narrow_count.args(common)?,
            n.into(),
        )?;
        self.scan
            .run(l, &out.lists.starts, u64::from(n) + 1, input.rebuild)?;
        l.launch(&self.narrow_fill, &self.narrow_fill.args(common)?, n.into())
    }

    /// The buckets, the sorted ids and the bucket starts of the last search.
    pub(crate) fn tables(&self, device: &Device) -> Result<IgmTables> {
        Ok(IgmTables {
            particle_bucket: device.read(&self.particle_bucket)?,
            sorted_id: device.read(&self.sorted_id)?,
            bucket_start: device.read(&self.bucket_start)?,
        })
    }
}
