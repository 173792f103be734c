//! The exclusive prefix sum of a `uint` buffer on the device, in place (templates/prefix_sum.cl):
//! the IGM's bucket counts into bucket starts, and both methods' contact counts into each
//! particle's first entry of the compact lists.

use dem_codegen::kernels::{SCAN_BLOCK_SUMS, SCAN_BLOCKS, SCAN_SINGLE_GROUP};
use dem_codegen::{Features, Precision};
use opencl3::program::Program;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::launch::{Arg, DeclaredKernel, Launcher};
use crate::cl::memory::MemoryPlan;
use crate::error::Result;
use crate::search::plan::scan_blocks;

/// Scans of at most this many blocks run as one launch of the single-group kernel over the
/// values themselves, instead of three (block sums, their scan, the blocks). Between rebuilds
/// every scan kernel returns at once, so the two launches saved are all such a scan costs then
/// (a few per cent of a step of the 22 k-particle PoCL demo); at a rebuild one work group sums
/// at most this many × `SCAN_ITEMS` entries per work item in sequence, which only small systems
/// take.
pub(crate) const SINGLE_LAUNCH_BLOCKS: u64 = 32;

/// The prefix sum's kernels and its block sums (sized for the longest buffer it scans).
pub(crate) struct Scan {
    work_group_size: u32,
    block_sums: DeclaredKernel,
    single_group: DeclaredKernel,
    blocks: DeclaredKernel,
    sums: DeviceBuffer<u32>,
}

impl Scan {
    /// The kernels of `program` and the planned block sums `scan_block_sums`.
    pub(crate) fn new(
        device: &Device,
        program: &Program,
        plan: &MemoryPlan,
        precision: Precision,
        work_group_size: u32,
    ) -> Result<Scan> {
        let kernel = |decl| DeclaredKernel::new(program, decl, Features::default(), precision);
        Ok(Scan {
            work_group_size,
            block_sums: kernel(&SCAN_BLOCK_SUMS)?,
            single_group: kernel(&SCAN_SINGLE_GROUP)?,
            blocks: kernel(&SCAN_BLOCKS)?,
            sums: device.alloc_planned(plan, "scan_block_sums")?,
        })
    }

    /// Enqueues the exclusive prefix sum of `values[0 .. total)` in place (every kernel returns
    /// at once unless `rebuild` says the lists are being rebuilt): one launch for up to
    /// [`SINGLE_LAUNCH_BLOCKS`] blocks, three beyond.
    pub(crate) fn run(
        &self,
        l: &Launcher,
        values: &DeviceBuffer<u32>,
        total: u64,
        rebuild: Arg<'_>,
    ) -> Result<()> {
        let wg = u64::from(self.work_group_size);
        let blocks = scan_blocks(total, self.work_group_size);
        if blocks <= SINGLE_LAUNCH_BLOCKS {
            let all = self.single_group.args(|name| match name {
                "values" => Some(Arg::buf(values)),
                "total" => Some(Arg::U32(total as u32)),
                "rebuild" => Some(rebuild),
                _ => None,
            })?;
            return l.launch(&self.single_group, &all, wg);
        }
        let args = |name: &str| -> Option<Arg<'_>> {
            Some(match name {
                "values" => Arg::buf(values),
                "total" => Arg::U32(total as u32),
                "block_sums" | "block_offsets" => Arg::buf(&self.sums),
                "rebuild" => rebuild,
                _ => return None,
            })
        };
        l.launch(&self.block_sums, &self.block_sums.args(args)?, blocks * wg)?;
        let sums = self.single_group.args(|name| match name {
            "values" => Some(Arg::buf(&self.sums)),
            "total" => Some(Arg::U32(blocks as u32)),
            "rebuild" => Some(rebuild),
            _ => None,
        })?;
        l.launch(&self.single_group, &sums, wg)?;
        l.launch(&self.blocks, &self.blocks.args(args)?, blocks * wg)
    }
}
