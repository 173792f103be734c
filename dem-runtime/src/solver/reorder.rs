//! Spatial order: every [`SimulationOptions::reorder_interval`] steps the particles are
//! renumbered into cell order on the device (templates/reorder.cl), with a rebuild of the lists,
//! so that the partners a particle's list names sit near it in memory and the forces' gathers of
//! their state coalesce.
//!
//! The order is the Morton curve of the cells (of the contact search's edge) relative to the
//! particles' lowest cell: a counting sort into one bucket per particle, each a range of
//! consecutive codes, then each bucket sorted by code and slot, so it is the same in every run. Every per-particle array is gathered
//! through it into a spare buffer of its kind, and the host exchanges the two: positions,
//! velocities, angular velocities and the last forces and torques into `force_next` and
//! `torque_next` (which the forces rewrite before anything reads them), the materials and the
//! particle ids into the order's bucket buffer (free after the scatter). The saved lists (the
//! springs' and the wall contacts', kept in the old numbering) are read through the order by the
//! remaps. `particle_id` holds each slot's particle: everything the host reads back
//! ([`crate::solver::Simulation::state`], forces, pairs, guards, checkpoints) comes in id order, so users never
//! see the slots.
//!
//! The steps that renumber are those whose number is a multiple of the interval, plus the one
//! [`crate::solver::Simulation::renumber`] asks for, so reruns and runs continued from a checkpoint renumber at
//! the same steps and stay bit for bit the same.

use dem_codegen::kernels::{
    DEM_GATHER_REAL4, DEM_GATHER_UINT, DEM_REORDER_BEGIN, DEM_REORDER_BOUNDS, DEM_REORDER_COUNT,
    DEM_REORDER_SCATTER, DEM_REORDER_SORT,
};
use dem_codegen::{Features, Precision};
use opencl3::program::Program;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::launch::DeclaredKernel;
use crate::cl::memory::{Category, MemoryPlan};
use crate::error::Result;
#[cfg(doc)]
use crate::solver::options::SimulationOptions;

/// Buckets of the order's counting sort for `n` particles: one per particle.
fn buckets(n: u64) -> u64 {
    n.max(1)
}

/// Adds the renumbering's buffers to `memory` for `n` particles renumbered every `interval`
/// steps (none for 0): the order, and the counting sort's buckets, bucket per particle and slot
/// within the bucket. (Each slot's particle id, `particle_id`, is planned with the particle
/// state: a restored run may hold renumbered slots.)
pub(crate) fn plan_reorder(memory: &mut MemoryPlan, n: u64, interval: u64) {
    if interval == 0 {
        return;
    }
    let c = Category::Other;
    memory.add("reorder", c, n, 4);
    memory.add("reorder_bucket", c, n, 4);
    memory.add("reorder_slot", c, n, 4);
    memory.add("reorder_start", c, buckets(n) + 1, 4);
    memory.add("reorder_bounds", c, 8, 4);
}

/// The renumbering's buffers (with a reorder interval above 0).
pub(crate) struct ReorderBuffers {
    pub(crate) order: DeviceBuffer<u32>,
    pub(crate) bucket: DeviceBuffer<u32>,
    pub(crate) slot: DeviceBuffer<u32>,
    pub(crate) start: DeviceBuffer<u32>,
    pub(crate) bounds: DeviceBuffer<i32>,
    /// Renumber every this many steps.
    pub(crate) interval: u64,
    /// The step [`crate::solver::Simulation::renumber`] asked for.
    pub(crate) requested: Option<u64>,
}

impl ReorderBuffers {
    /// The planned buffers of `memory` ([`plan_reorder`]; `None` for an interval of 0).
    pub(crate) fn planned(
        device: &Device,
        memory: &MemoryPlan,
        interval: u64,
    ) -> Result<Option<ReorderBuffers>> {
        if interval == 0 {
            return Ok(None);
        }
        Ok(Some(ReorderBuffers {
            order: device.alloc_planned(memory, "reorder")?,
            bucket: device.alloc_planned(memory, "reorder_bucket")?,
            slot: device.alloc_planned(memory, "reorder_slot")?,
            start: device.alloc_planned(memory, "reorder_start")?,
            bounds: device.alloc_planned(memory, "reorder_bounds")?,
            interval,
            requested: None,
        }))
    }

    /// The order of the last renumbering (the remaps read the saved lists through it).
    pub(crate) fn order(&self) -> &DeviceBuffer<u32> {
        &self.order
    }

    /// Buckets of the order's counting sort.
    pub(crate) fn buckets(&self) -> u32 {
        (self.start.len() - 1) as u32
    }
}

/// The renumbering's kernels.
pub(crate) struct ReorderKernels {
    pub(crate) begin: DeclaredKernel,
    pub(crate) bounds: DeclaredKernel,
    pub(crate) count: DeclaredKernel,
    pub(crate) scatter: DeclaredKernel,
    pub(crate) sort: DeclaredKernel,
    pub(crate) gather_real4: DeclaredKernel,
    pub(crate) gather_uint: DeclaredKernel,
}

impl ReorderKernels {
    /// The kernels of the solver program.
    pub(crate) fn new(
        program: &Program,
        features: Features,
        precision: Precision,
    ) -> Result<ReorderKernels> {
        let k = |decl| DeclaredKernel::new(program, decl, features, precision);
        Ok(ReorderKernels {
            begin: k(&DEM_REORDER_BEGIN)?,
            bounds: k(&DEM_REORDER_BOUNDS)?,
            count: k(&DEM_REORDER_COUNT)?,
            scatter: k(&DEM_REORDER_SCATTER)?,
            sort: k(&DEM_REORDER_SORT)?,
            gather_real4: k(&DEM_GATHER_REAL4)?,
            gather_uint: k(&DEM_GATHER_UINT)?,
        })
    }
}

/// `values` by particle id, from `values` by slot and each slot's id.
pub(crate) fn by_id<T: Copy>(values: Vec<T>, ids: &[u32]) -> Vec<T> {
    let mut out = values.clone();
    for (&id, &v) in ids.iter().zip(&values) {
        out[id as usize] = v;
    }
    out
}

/// `values` by slot, from `values` by particle id and each slot's id.
pub(crate) fn by_slot<T: Copy>(values: &[T], ids: &[u32]) -> Vec<T> {
    ids.iter().map(|&id| values[id as usize]).collect()
}
