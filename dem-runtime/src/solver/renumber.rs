//! The renumbering into cell order on the host's side ([`crate::solver::reorder`]): when a step
//! renumbers, the kernels it enqueues and the buffers it exchanges; each slot's particle id; the
//! guards' particles named by id.

use std::mem::swap;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::launch::{Arg, DeclaredKernel};
use crate::cl::real::{Real3Buffer, Real4Buffer};
use crate::error::{DemError, Result};
use crate::solver::Simulation;
#[cfg(doc)]
use crate::solver::options::SimulationOptions;
use crate::solver::reorder::{ReorderBuffers, sorted_len};

impl Simulation {
    /// Renumbers the particles into cell order at the next step, besides every
    /// [`SimulationOptions::reorder_interval`] steps (for a state that has just been made, or a
    /// benchmark). The ids users see do not change; the run's arithmetic does (sums over a
    /// particle's contacts run in the new order), so a rerun must ask at the same step.
    ///
    /// The request is for the next step only: a checkpoint written before it does not keep it.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for a simulation built with a reorder interval of 0 (it has
    /// no buffers for the renumbering).
    pub fn renumber(&mut self) -> Result<()> {
        let next = self.steps + 1;
        match &mut self.state.reorder {
            Some(r) => {
                r.requested = Some(next);
                Ok(())
            }
            None => Err(DemError::InvalidInput {
                field: "reorder_interval".into(),
                value: "0".into(),
                limit: "renumbering needs a simulation built with an interval above 0".into(),
            }),
        }
    }

    /// Each slot's particle id, read back.
    pub(crate) fn particle_ids(&self) -> Result<Vec<u32>> {
        self.device.read(&self.state.particle_id)
    }

    /// The guards' typed error with the particle it names (a slot on the device) as its id.
    /// The renumbering stops while a guard names a particle, so the slot is still that
    /// particle's when the host reads it.
    pub(crate) fn named_by_id(&self, error: DemError) -> DemError {
        let Ok(ids) = self.particle_ids() else {
            return error;
        };
        error.with_particle_renamed(|slot| ids.get(slot as usize).copied().unwrap_or(slot))
    }

    /// The search's guards ([`crate::search::ContactSearch::check`]), their particles named by
    /// id.
    pub(crate) fn check_guards(&self) -> Result<()> {
        self.search.check().map_err(|e| self.named_by_id(e))
    }

    /// Whether the step being enqueued (`self.steps + 1`) renumbers the particles.
    fn renumbers_now(&self) -> bool {
        let step = self.steps + 1;
        self.state.reorder.as_ref().is_some_and(|r| {
            (r.interval > 0 && step.is_multiple_of(r.interval)) || r.requested == Some(step)
        })
    }

    /// At a step that renumbers: the order computed and every per-particle array gathered
    /// through it (each kernel does nothing, and each gather copies, when the device refuses the
    /// renumbering: a frozen run, or a guard naming a particle), before the step's lists are
    /// saved and rebuilt.
    pub(crate) fn renumber_if_due(&mut self) -> Result<()> {
        if !self.renumbers_now() {
            return Ok(());
        }
        let (Some(r), Some(k)) = (&self.state.reorder, &self.kernels.reorder) else {
            return Ok(());
        };
        let n = self.n as usize;
        let sorted = sorted_len(n as u64);
        let arg = |name: &str| -> Option<Arg<'_>> {
            Some(match name {
                "reorder_keys" => Arg::buf(&r.keys),
                "reorder" => Arg::buf(&r.order),
                "reorder_bounds" => Arg::buf(&r.bounds),
                "n_sorted" => Arg::U32(sorted as u32),
                "order_cell" => Arg::real(self.precision().position(), self.order_cell),
                _ => return self.solver_arg(name, true),
            })
        };
        let l = &self.launcher;
        l.launch(&k.begin, &k.begin.args(arg)?, 8)?;
        l.launch(&k.bounds, &k.bounds.args(arg)?, n as u64)?;
        l.launch(&k.keys, &k.keys.args(arg)?, sorted)?;
        // The bitonic sort: blocks of 2, 4, .. `sorted`, each merged in passes of halving stride.
        let mut block = 2;
        while block <= sorted {
            let mut stride = block / 2;
            while stride > 0 {
                let args = k.bitonic.args(|name| match name {
                    "block" => Some(Arg::U32(block as u32)),
                    "stride" => Some(Arg::U32(stride as u32)),
                    _ => arg(name),
                })?;
                l.launch(&k.bitonic, &args, sorted / 2)?;
                stride /= 2;
            }
            block *= 2;
        }
        // The positions, velocities and angular velocities in two passes (through the reference
        // positions and `force_next`, which the renumbering's rebuild and the forces rewrite),
        // back in place; then the other gathers, each into the spare buffer of its kind,
        // exchanged on the host.
        let s = &mut self.state;
        let Some(ReorderBuffers { order, spare, .. }) = &mut s.reorder else {
            return Ok(());
        };
        let (order, rebuild) = (&*order, &s.skin_state);
        // A gather kernel with its own buffers (`named`) besides the order, the count and the
        // rebuild word.
        let gather = |kernel: &DeclaredKernel, named: &[(&str, Arg<'_>)]| -> Result<()> {
            let args = kernel.args(|name| match name {
                "reorder" => Some(Arg::buf(order)),
                "n" => Some(Arg::U32(n as u32)),
                "rebuild" => Some(Arg::buf(rebuild)),
                _ => named.iter().find(|(k, _)| *k == name).map(|&(_, a)| a),
            })?;
            l.launch(kernel, &args, n as u64)
        };
        let positions = [
            ("pos_radius", s.positions.arg()),
            ("reference", s.reference.arg()),
            ("radius_spare", s.forces_next.arg()),
        ];
        gather(&k.gather_positions, &positions)?;
        gather(&k.join_positions, &positions)?;
        let (xyz_spare, w_spare) = (&s.forces_next, &s.reference);
        let real4 = |values: &Real4Buffer| {
            let named = [
                ("src", values.arg()),
                ("dst", values.arg()),
                ("xyz_spare", xyz_spare.arg()),
                ("w_spare", w_spare.arg()),
            ];
            gather(&k.split_real4, &named)?;
            gather(&k.join_real4, &named)
        };
        real4(&s.velocities)?;
        if let Some(o) = &s.omegas {
            real4(o)?;
        }
        let real3 = |src: &Real3Buffer, dst: &Real3Buffer| {
            gather(&k.gather_real3, &[("src", src.arg()), ("dst", dst.arg())])
        };
        real3(&s.forces, &s.forces_next)?;
        swap(&mut s.forces, &mut s.forces_next);
        if let (Some(t), Some(next)) = (&mut s.torques, &mut s.torques_next) {
            real3(t, next)?;
            swap(t, next);
        }
        let uint = |src: &DeviceBuffer<u32>, dst: &DeviceBuffer<u32>| {
            gather(
                &k.gather_uint,
                &[("src", Arg::buf(src)), ("dst", Arg::buf(dst))],
            )
        };
        uint(&s.material, spare)?;
        swap(&mut s.material, spare);
        uint(&s.particle_id, spare)?;
        swap(&mut s.particle_id, spare);
        Ok(())
    }
}
