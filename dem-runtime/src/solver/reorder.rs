//! Spatial order: every [`SimulationOptions::reorder_interval`] steps the particles are
//! renumbered into cell order on the device (templates/reorder.cl), with a rebuild of the lists,
//! so that the partners a particle's list names sit near it in memory and the forces' gathers of
//! their state coalesce.
//!
//! The order is the Morton curve of the cells (of the contact search's edge) relative to the
//! particles' lowest cell, ties by slot: a bitonic sort of the (code, slot) pairs, the same in
//! every run and as fast for particles spread over a huge box as for a compact bed (a counting
//! sort into ranges of the curve, tried first, put a whole cluster into one bucket there). Every per-particle array is gathered
//! through it into a spare buffer of its kind, and the host exchanges the two: the last forces
//! and torques (three packed reals) into `force_next` and `torque_next` (which the forces
//! rewrite before anything reads them), the materials and the particle ids into a spare `uint`
//! buffer. The positions, which are wider than the reals in mixed mode, and the velocities and
//! angular velocities (four reals, wider than a force) are gathered in two passes through
//! buffers the renumbering's rebuild and the forces rewrite (the centres or xyz into the
//! reference positions or `force_next`, the radii or w lanes into the other) and joined back in
//! place, so they need no spare of their own in any precision. The saved lists (the
//! springs' and the wall contacts', kept in the old numbering) are read through the order by the
//! remaps. `particle_id` holds each slot's particle: everything the host reads back
//! ([`crate::solver::Simulation::state`], forces, pairs, guards, checkpoints) comes in id order, so users never
//! see the slots.
//!
//! The steps that renumber are those whose number is a multiple of the interval, plus the one
//! [`crate::solver::Simulation::renumber`] asks for, so reruns and runs continued from a checkpoint renumber at
//! the same steps and stay bit for bit the same.

use dem_codegen::kernels::{
    DEM_GATHER_POSITIONS, DEM_GATHER_REAL3, DEM_GATHER_UINT, DEM_JOIN_POSITIONS, DEM_JOIN_REAL4,
    DEM_REORDER_BEGIN, DEM_REORDER_BITONIC, DEM_REORDER_BOUNDS, DEM_REORDER_KEYS, DEM_SPLIT_REAL4,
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

/// Pairs the bitonic sort orders for `n` particles: `n` rounded up to a power of two (at least
/// two).
pub(crate) fn sorted_len(n: u64) -> u64 {
    n.max(2).next_power_of_two()
}

/// Adds the renumbering's buffers to `memory` for `n` particles renumbered every `interval`
/// steps (none for 0): the sort's keys and values (the order), a spare `uint` per particle for
/// the gathers and the bounds. (Each slot's
/// particle id, `particle_id`, is planned with the particle state: a restored run may hold
/// renumbered slots.)
pub(crate) fn plan_reorder(memory: &mut MemoryPlan, n: u64, interval: u64) {
    if interval == 0 {
        return;
    }
    let c = Category::Other;
    memory.add("reorder_keys", c, sorted_len(n), 8);
    memory.add("reorder", c, sorted_len(n), 4);
    memory.add("reorder_spare", c, n, 4);
    memory.add("reorder_bounds", c, 8, 4);
}

/// The renumbering's buffers (with a reorder interval above 0).
pub(crate) struct ReorderBuffers {
    pub(crate) keys: DeviceBuffer<u64>,
    /// The order of the last renumbering (the remaps read the saved lists through it).
    pub(crate) order: DeviceBuffer<u32>,
    /// The spare buffer the materials and the ids are gathered into.
    pub(crate) spare: DeviceBuffer<u32>,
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
            keys: device.alloc_planned(memory, "reorder_keys")?,
            order: device.alloc_planned(memory, "reorder")?,
            spare: device.alloc_planned(memory, "reorder_spare")?,
            bounds: device.alloc_planned(memory, "reorder_bounds")?,
            interval,
            requested: None,
        }))
    }
}

/// The renumbering's kernels.
pub(crate) struct ReorderKernels {
    pub(crate) begin: DeclaredKernel,
    pub(crate) bounds: DeclaredKernel,
    pub(crate) keys: DeclaredKernel,
    pub(crate) bitonic: DeclaredKernel,
    pub(crate) gather_real3: DeclaredKernel,
    pub(crate) split_real4: DeclaredKernel,
    pub(crate) join_real4: DeclaredKernel,
    pub(crate) gather_positions: DeclaredKernel,
    pub(crate) join_positions: DeclaredKernel,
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
            keys: k(&DEM_REORDER_KEYS)?,
            bitonic: k(&DEM_REORDER_BITONIC)?,
            gather_real3: k(&DEM_GATHER_REAL3)?,
            split_real4: k(&DEM_SPLIT_REAL4)?,
            join_real4: k(&DEM_JOIN_REAL4)?,
            gather_positions: k(&DEM_GATHER_POSITIONS)?,
            join_positions: k(&DEM_JOIN_POSITIONS)?,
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
