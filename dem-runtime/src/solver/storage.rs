//! The compact lists' storage, grown when the lists need more than it holds.
//!
//! A rebuild whose lists do not fit writes nothing and freezes the run on the device: no kernel
//! runs until the host has grown the storage (templates/prelude.cl, `dem_storage_full`). An
//! evaluation of its own (time 0, a restart) is finished at once; a step's, by
//! [`Simulation::check`], which grows the storage, finishes the frozen step from where it
//! stopped (its drift and wall motion had run) and runs the steps enqueued after it again. So no
//! step runs on truncated lists, and the run continues as if the storage had been large enough.

use crate::cl::memory::Category;
use crate::cl::real::Real3Buffer;
use crate::error::{DemError, Result};
use crate::solver::Simulation;

impl Simulation {
    /// Entries the compact contact lists' storage holds now.
    pub fn list_storage(&self) -> usize {
        self.search.lists().storage()
    }

    /// The entries a frozen rebuild needed, when the run is frozen (reads the rebuild word).
    pub(crate) fn frozen_entries(&self) -> Result<Option<u32>> {
        let word = self.device.read(&self.state.skin_state)?;
        Ok((word[2] != 0).then_some(word[3]))
    }

    /// [`DemError::ListsOutgrown`] while the run waits for its storage to grow (read from the
    /// device): the state is then that of a step in the middle.
    pub(crate) fn require_settled(&self) -> Result<()> {
        if self.frozen_entries()?.is_some() {
            return Err(DemError::ListsOutgrown {
                step: self.device_steps()? + 1,
            });
        }
        Ok(())
    }

    /// Steps whose lists were complete, read from the device.
    fn device_steps(&self) -> Result<u64> {
        let word = self.device.read(&self.state.skin_state)?;
        Ok(self.step_base + u64::from(word[4]))
    }

    /// Grows the lists' storage to hold `needed` entries and a quarter more, keeping the saved
    /// (previous) lists the remap reads, and unfreezes the run with the rebuild still due.
    pub(crate) fn grow_lists(&mut self, needed: u32) -> Result<()> {
        // Never more than the lists can hold at their per-particle guard (which the plan keeps
        // within 32-bit indices).
        let most = self.n as usize * self.spec.contact_capacity as usize;
        let entries = (needed as usize + needed as usize / 4 + 64)
            .max(self.list_storage())
            .min(most);
        let d = self.device.clone();
        let category = Category::Contacts;
        let precision = self.spec.precision;
        // Nothing queued may still use the buffers replaced below.
        d.finish()?;
        // The new lists are written by the rebuild; the saved ones are copied over (and the
        // queue finished before the old buffers go).
        let ids = d.alloc("contact_ids", category, entries)?;
        let history = match &self.state.history {
            Some(_) => Some(Real3Buffer::alloc(
                &d, precision, "history", category, entries,
            )?),
            None => None,
        };
        let previous_ids = match &self.state.previous_lists {
            Some(previous) => {
                let mut grown = d.alloc("contact_prev_ids", category, entries)?;
                d.copy(&previous.ids, &mut grown, previous.ids.len())?;
                Some(grown)
            }
            None => None,
        };
        let history_prev = match &self.state.history_prev {
            Some(h) => {
                let mut grown =
                    Real3Buffer::alloc(&d, precision, "history_prev", category, entries)?;
                h.copy_to(&d, &mut grown, h.len())?;
                Some(grown)
            }
            None => None,
        };
        d.finish()?;
        self.search.lists_mut().ids = ids;
        self.state.history = history;
        if let (Some(previous), Some(grown)) = (&mut self.state.previous_lists, previous_ids) {
            previous.ids = grown;
        }
        self.state.history_prev = history_prev;
        let mut word = d.read(&self.state.skin_state)?;
        word[0] = 1;
        word[2] = 0;
        word[3] = 0;
        d.write(&mut self.state.skin_state, &word)?;
        Ok(())
    }

    /// After steps were enqueued: when a rebuild froze the run, grows the storage, finishes the
    /// frozen step and runs the steps after it again (until no rebuild freezes).
    pub(crate) fn settle_frozen_steps(&mut self) -> Result<()> {
        while let Some(needed) = self.frozen_entries()? {
            let target = self.steps;
            // The frozen step is the one after the last complete one.
            self.steps = self.device_steps()?;
            self.set_time_from_steps();
            self.grow_lists(needed)?;
            self.incomplete = Some(self.steps + 1);
            self.contacts_and_forces_saving(true, false)?;
            self.finish_step()?;
            self.incomplete = None;
            while self.steps < target {
                self.step()?;
            }
        }
        Ok(())
    }
}
