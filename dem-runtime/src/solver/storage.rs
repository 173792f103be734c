//! The compact lists' storage, grown when the lists need more than it holds.
//!
//! A rebuild whose lists do not fit writes nothing and freezes the run on the device: no kernel
//! runs until the host has grown the storage (templates/prelude.cl, `dem_storage_full`). An
//! evaluation of its own (time 0, a restart) is finished at once; a step's, by
//! [`Simulation::check`], which grows the storage, finishes the frozen step from where it
//! stopped (its drift and wall motion had run) and runs the steps enqueued after it again. So no
//! step runs on truncated lists, and the run continues as if the storage had been large enough.

use dem_codegen::Precision;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::memory::Category;
use crate::cl::real::Real3Buffer;
use crate::error::{DemError, Result};
use crate::search::plan::MAX_LIST_ENTRIES;
use crate::search::plan::rebuild_word::{CONTACTS_NEEDED, DUE, FROZEN, STEPS, WALLS_NEEDED};
use crate::solver::Simulation;

/// The entries a frozen rebuild needed: of the contact lists and of the wall lists (0 where
/// that list fitted).
pub(crate) type Needed = [u32; 2];

/// The wall lists' buffers that grow with their storage: the ids and, with friction, the
/// springs, the saved ids and the saved springs (the saved ones copied over). (The contact
/// lists' springs and saved partners grow with `SpringBuffers::grow`.)
struct GrowingWalls<'a> {
    ids: &'a mut DeviceBuffer<u32>,
    history: Option<&'a mut Real3Buffer>,
    previous_ids: Option<&'a mut DeviceBuffer<u32>>,
    history_prev: Option<&'a mut Real3Buffer>,
}

impl GrowingWalls<'_> {
    /// Buffer names, for the memory report: ids, springs, saved ids, saved springs.
    const NAMES: [&'static str; 4] = [
        "wall_contact_ids",
        "wall_history",
        "wall_contact_prev_ids",
        "wall_history_prev",
    ];

    /// Reallocates every buffer at `entries` (the queue finished: nothing uses the old ones).
    fn grow(self, device: &Device, precision: Precision, entries: usize) -> Result<()> {
        let category = Category::Contacts;
        let names = Self::NAMES;
        let ids = device.alloc(names[0], category, entries)?;
        let history = match &self.history {
            Some(_) => Some(Real3Buffer::alloc(
                device, precision, names[1], category, entries,
            )?),
            None => None,
        };
        let previous_ids = match &self.previous_ids {
            Some(old) => {
                let mut grown = device.alloc(names[2], category, entries)?;
                device.copy(old, &mut grown, old.len())?;
                Some(grown)
            }
            None => None,
        };
        let history_prev = match &self.history_prev {
            Some(old) => {
                let mut grown = Real3Buffer::alloc(device, precision, names[3], category, entries)?;
                old.copy_to(device, &mut grown, old.len())?;
                Some(grown)
            }
            None => None,
        };
        device.finish()?;
        *self.ids = ids;
        if let (Some(h), Some(grown)) = (self.history, history) {
            *h = grown;
        }
        if let (Some(p), Some(grown)) = (self.previous_ids, previous_ids) {
            *p = grown;
        }
        if let (Some(h), Some(grown)) = (self.history_prev, history_prev) {
            *h = grown;
        }
        Ok(())
    }
}

/// The new storage for `needed` entries: a quarter more, never less than `now`, never more
/// than `most` (the per-particle guard's bound) nor [`MAX_LIST_ENTRIES`] (32-bit indices).
fn grown_size(needed: u32, now: usize, most: usize) -> usize {
    (needed as usize + needed as usize / 4 + 64)
        .max(now)
        .min(most)
        .min(MAX_LIST_ENTRIES as usize)
}

/// [`DemError::InvalidInput`] when lists need more entries than 32-bit indices reach (`needed`
/// saturates there: the prefix sums do): `what` names the lists.
fn check_indexable(what: &str, needed: u32) -> Result<()> {
    if u64::from(needed) > MAX_LIST_ENTRIES {
        return Err(DemError::InvalidInput {
            field: format!("{what} entries"),
            value: format!("at least {needed}"),
            limit: format!(
                "at most {MAX_LIST_ENTRIES} (32-bit indices): fewer particles on this device, or \
                 a smaller skin"
            )
            .into(),
        });
    }
    Ok(())
}

impl Simulation {
    /// Entries the compact contact lists' storage holds now.
    pub fn list_storage(&self) -> usize {
        self.search.lists().storage()
    }

    /// Entries the compact wall lists' storage holds now (0 without walls).
    pub fn wall_list_storage(&self) -> usize {
        self.state.walls.as_ref().map_or(0, |w| w.lists.storage())
    }

    /// Entries of the contact lists' (`walls` false) or the wall lists' storage.
    pub(crate) fn storage_of(&self, walls: bool) -> usize {
        match (&self.state.walls, walls) {
            (Some(w), true) => w.lists.storage(),
            _ => self.list_storage(),
        }
    }

    /// The entries a frozen rebuild needed, when the run is frozen (reads the rebuild word).
    pub(crate) fn frozen_entries(&self) -> Result<Option<Needed>> {
        let word = self.device.read(&self.state.skin_state)?;
        Ok((word[FROZEN] != 0).then_some([word[CONTACTS_NEEDED], word[WALLS_NEEDED]]))
    }

    /// [`DemError::ListsOutgrown`] while the run waits for its storage to grow (read from the
    /// device): the state is then that of a step in the middle.
    pub(crate) fn require_settled(&self) -> Result<()> {
        // A split step settled its lists when it began.
        if self.split.is_some() {
            return Ok(());
        }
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
        Ok(self.step_base + u64::from(word[STEPS]))
    }

    /// Grows the storage of the lists that needed more (`needed`: contact and wall entries) to
    /// hold them and a quarter more, keeping the saved (previous) lists the remap reads, and
    /// unfreezes the run with the rebuild still due.
    pub(crate) fn grow_lists(&mut self, needed: Needed) -> Result<()> {
        let d = self.device.clone();
        let precision = self.spec.precision;
        let n = self.n as usize;
        // Nothing queued may still use the buffers replaced below.
        d.finish()?;
        check_indexable("contact list", needed[0])?;
        check_indexable("wall contact list", needed[1])?;
        if needed[0] as usize > self.list_storage() {
            let most = n * self.spec.contact_capacity as usize;
            let entries = grown_size(needed[0], self.list_storage(), most);
            if entries < needed[0] as usize {
                // More than every particle's capacity: only lists truncated by a contact
                // overflow (not symmetric, so their owned springs are more than half) ask for
                // that; the guards name the particle.
                self.check_guards()?;
                return Err(DemError::InvalidInput {
                    field: "contact_capacity".into(),
                    value: self.spec.contact_capacity.to_string(),
                    limit: format!(
                        "the contact lists need {} entries, more than particles × capacity",
                        needed[0]
                    )
                    .into(),
                });
            }
            // The springs keep theirs and the saved partners (the remap reads them); the ids are
            // written by the rebuild.
            if let Some(springs) = &mut self.state.springs {
                springs.grow(&d, precision, entries)?;
            }
            self.search.lists_mut().ids = d.alloc("contact_ids", Category::Contacts, entries)?;
        }
        if let Some(w) = &mut self.state.walls
            && needed[1] as usize > w.lists.storage()
        {
            let entries = grown_size(
                needed[1],
                w.lists.storage(),
                n * self.spec.wall_contact_capacity as usize,
            );
            GrowingWalls {
                ids: &mut w.lists.ids,
                history: w.history.as_mut(),
                previous_ids: w.previous_lists.as_mut().map(|p| &mut p.ids),
                history_prev: w.history_prev.as_mut(),
            }
            .grow(&d, precision, entries)?;
        }
        let mut word = d.read(&self.state.skin_state)?;
        word[DUE] = 1;
        word[FROZEN] = 0;
        word[CONTACTS_NEEDED] = 0;
        word[WALLS_NEEDED] = 0;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Growth stays within 32-bit indices, and a need the prefix sums saturated (lists past
    /// them) is an error naming the lists and the bound.
    #[test]
    fn lists_grow_within_32_bit_indices() {
        let most = MAX_LIST_ENTRIES as usize;
        assert_eq!(grown_size(1000, 10, usize::MAX), 1314);
        assert_eq!(grown_size(4_000_000_000, 10, usize::MAX), most);
        assert_eq!(grown_size(4_000_000_000, 10, 4_100_000_000), 4_100_000_000);
        check_indexable("contact list", MAX_LIST_ENTRIES as u32).unwrap();
        let err = check_indexable("contact list", u32::MAX).unwrap_err();
        assert!(
            matches!(&err, DemError::InvalidInput { field, .. } if field == "contact list entries"),
            "{err}"
        );
        assert!(err.to_string().contains("4294967294"), "{err}");
    }
}
