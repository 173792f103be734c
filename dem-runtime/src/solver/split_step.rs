//! A step whose forces are evaluated in two launches, a set of particles first and the others
//! after: what lets a run over ranks send its boundary particles' forces while its interior's
//! are computed (`dem::distributed`). The kernels of the two launches are one template body over
//! a set's slots (`dem_forces_of_set`), so a split step is [`Simulation::step`] bit for bit.
//!
//! The step's three calls, each consuming what the one before returned:
//! 1. [`Simulation::begin_split_step`]: the half kick and drift of every particle, the wall
//!    motion, the skin lists (rebuilt when due, and grown and rebuilt again when they outgrow
//!    their storage: this waits for the device), and the forces of the split's first set. The
//!    states [`Simulation::read_set`] reads now are those of the step's positions, with the
//!    velocities of its middle and the new forces of the first set's particles.
//! 2. [`Simulation::continue_split_step`]: the forces of the other particles.
//! 3. [`Simulation::finish_split_step`]: the last half kick of every particle, the step counted.
//!
//! Between 2 and 3 [`Simulation::write_set`] may replace states: the kick then advances the
//! velocities by the forces written (a run over ranks writes its ghosts' owners' forces there).

use std::mem::swap;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{DemError, Result};
use crate::solver::Simulation;
use crate::solver::particle_set::ParticleSlots;

/// Every particle of a simulation in two sets, each once: the particles whose forces a split
/// step evaluates first, and the others. Made by [`Simulation::force_split`].
#[derive(Debug)]
pub struct ForceSplit {
    first: ParticleSlots,
    rest: ParticleSlots,
    /// A number no other split of this process has (its steps' tokens carry it).
    identity: u64,
}

/// A number no earlier call in this process returned: the identities of simulations and splits.
pub(crate) fn new_identity() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl ForceSplit {
    /// The particles evaluated first, by id, in the order of their slots on the device.
    pub fn first(&self) -> &[usize] {
        self.first.ids()
    }

    /// The others, by id, in the order of their slots on the device.
    pub fn rest(&self) -> &[usize] {
        self.rest.ids()
    }
}

/// A split step begun: the first set's forces enqueued ([`Simulation::begin_split_step`]).
#[must_use = "a split step is continued with `continue_split_step`"]
#[derive(Debug)]
pub struct FirstForces {
    step: u64,
    /// The simulation and the split it was begun with.
    simulation: u64,
    split: u64,
}

/// A split step's forces all enqueued ([`Simulation::continue_split_step`]).
#[must_use = "a split step is finished with `finish_split_step`"]
#[derive(Debug)]
pub struct AllForces {
    step: u64,
    simulation: u64,
}

impl Simulation {
    /// The split of this simulation's particles into `first` (any order, each at most once)
    /// and the others.
    ///
    /// # Errors
    /// As [`Simulation::particle_slots`].
    pub fn force_split(&self, first: &[usize]) -> Result<ForceSplit> {
        let in_first = self.members(
            "first",
            first,
            "each particle at most once (its forces would be computed twice)",
        )?;
        // Each set in the order of the slots, so that a launch reads the arrays in order.
        let (mut firsts, mut rest) = ((Vec::new(), Vec::new()), (Vec::new(), Vec::new()));
        for (slot, id) in self.particle_ids()?.into_iter().enumerate() {
            let (ids, slots) = if in_first[id as usize] {
                &mut firsts
            } else {
                &mut rest
            };
            ids.push(id as usize);
            slots.push(slot as u32);
        }
        Ok(ForceSplit {
            first: self.upload_slots(firsts.0, firsts.1)?,
            rest: self.upload_slots(rest.0, rest.1)?,
            identity: new_identity(),
        })
    }

    /// Begins a split step (see the module's documentation): the half kick and drift, the wall
    /// motion, the skin lists, and the forces of `split`'s first particles. Waits for the
    /// device: lists that outgrew their storage are grown here.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for a split of another simulation or while a split step is in
    /// progress; [`DemError::IncompleteStep`] after a step that failed part-way; an enqueue or
    /// transfer failure, or a storage that cannot grow, after which the step is incomplete.
    pub fn begin_split_step(&mut self, split: &ForceSplit) -> Result<FirstForces> {
        self.require_own("split", &split.first)?;
        self.refuse_during_split("begin_split_step")?;
        self.require_whole_step()?;
        // A step enqueued before and not yet checked is finished first.
        self.settle_frozen_steps()?;
        let step = self.steps + 1;
        self.incomplete = Some(step);
        self.launch_integration(&self.kernels.kick_drift)?;
        self.move_walls_in_step()?;
        self.build_lists(true, true)?;
        self.forces_of(&split.first, false)?;
        // The later launches read the lists: they are grown now, and the evaluation run again.
        while let Some(needed) = self.frozen_entries()? {
            self.grow_lists(needed)?;
            self.build_lists(true, false)?;
            self.forces_of(&split.first, false)?;
        }
        // The new forces are the current ones from here: `read_set` reads them.
        let s = &mut self.state;
        swap(&mut s.forces, &mut s.forces_next);
        swap(&mut s.torques, &mut s.torques_next);
        self.split = Some(step);
        Ok(FirstForces {
            step,
            simulation: self.identity,
            split: split.identity,
        })
    }

    /// Continues a split step: the forces of `split`'s other particles, the evaluation ended,
    /// submitted to the device without waiting for them.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for a token of a step other than the one in progress or a
    /// split other than the step's; an enqueue failure, after which the step is incomplete.
    pub fn continue_split_step(
        &mut self,
        begun: FirstForces,
        split: &ForceSplit,
    ) -> Result<AllForces> {
        self.require_step("begun", begun.step, begun.simulation)?;
        if begun.split != split.identity {
            return Err(DemError::InvalidInput {
                field: "split".into(),
                value: "not the one the step began with".into(),
                limit: "the split of `begin_split_step` (its first set's forces are computed)"
                    .into(),
            });
        }
        self.require_own("split", &split.rest)?;
        self.forces_of(&split.rest, true)?;
        self.end_evaluation(true)?;
        // Submitted now: the device computes them while the host goes on.
        self.device.flush()?;
        Ok(AllForces {
            step: begun.step,
            simulation: begun.simulation,
        })
    }

    /// Finishes a split step: the last half kick of every particle, the step counted.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] for a token of a step other than the one in progress; an enqueue
    /// failure, after which the step is incomplete.
    pub fn finish_split_step(&mut self, forces: AllForces) -> Result<()> {
        self.require_step("forces", forces.step, forces.simulation)?;
        self.split = None;
        self.finish_step()?;
        self.incomplete = None;
        Ok(())
    }

    /// [`DemError::InvalidInput`] (naming `field`) unless `step` of `simulation` is the split
    /// step in progress.
    fn require_step(&self, field: &str, step: u64, simulation: u64) -> Result<()> {
        if simulation == self.identity && self.split == Some(step) {
            return Ok(());
        }
        Err(DemError::InvalidInput {
            field: field.into(),
            value: match simulation == self.identity {
                true => format!("step {step}"),
                false => format!("step {step} of another simulation"),
            },
            limit: format!(
                "the split step this simulation has in progress ({})",
                self.split
                    .map_or("none".to_string(), |s| format!("step {s}"))
            )
            .into(),
        })
    }

    /// [`DemError::InvalidInput`] naming `call` while a split step is in progress: it reads or
    /// changes what the step's later launches depend on.
    pub(crate) fn refuse_during_split(&self, call: &str) -> Result<()> {
        match self.split {
            None => Ok(()),
            Some(step) => Err(DemError::InvalidInput {
                field: call.into(),
                value: format!("during split step {step}"),
                limit: "after `finish_split_step`".into(),
            }),
        }
    }

    /// The forces of `slots`' particles at the current positions. `swapped`: whether the force
    /// buffers were exchanged since the evaluation's first launch (the new forces are then the
    /// current buffers, the last ones the next).
    fn forces_of(&self, slots: &ParticleSlots, swapped: bool) -> Result<()> {
        if slots.is_empty() {
            return Ok(());
        }
        let s = &self.state;
        let arg = |name: &str| match (name, swapped) {
            ("count" | "slots", _) => slots.arg(name),
            ("force", true) => Some(s.forces.arg()),
            ("force_prev", true) => Some(s.forces_next.arg()),
            ("torque", true) => s.torques.as_ref().map(|b| b.arg()),
            ("torque_prev", true) => s.torques_next.as_ref().map(|b| b.arg()),
            _ => self.forces_arg(name, true),
        };
        let kernel = &self.kernels.forces_of_set;
        self.launch(kernel, &kernel.args(arg)?, slots.len())?;
        // The set's wall contacts after its pairs, as a whole step adds them.
        match &self.kernels.wall_forces_of_set {
            Some(walls) => self.launch(walls, &walls.args(arg)?, slots.len()),
            None => Ok(()),
        }
    }
}
