//! Contact lists: compact (CSR) per-particle lists on the device ([`ContactListBuffers`]: the
//! contact search's, and the solver's wall candidates) and read back ([`ContactLists`]), and the
//! totals of a search ([`SearchStats`]).

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::memory::MemoryPlan;
use crate::error::Result;

/// Contact lists read back from the device (compact: each particle's partners follow the
/// previous particle's).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ContactLists {
    /// First entry of each particle's partners in `ids`, and the total as the last of its
    /// `n + 1` entries (`CONTACT_START`).
    pub starts: Vec<u32>,
    /// Partner ids, each particle's sorted (`CONTACT_IDS`; entries past the total are unused).
    pub ids: Vec<u32>,
}

impl ContactLists {
    /// Partners of particle `i`, in increasing id order.
    pub fn of(&self, i: usize) -> &[u32] {
        &self.ids[self.starts[i] as usize..self.starts[i + 1] as usize]
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.starts.len().saturating_sub(1)
    }

    /// Whether there are no particles.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Entries of the lists (each contact counted from both sides).
    pub fn entries(&self) -> u64 {
        self.starts.last().map_or(0, |&t| u64::from(t))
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
    /// Entries of the lists (each contact counted from both sides).
    pub contact_entries: u64,
    /// Candidates tested by distance (hash collisions and neighbours that do not touch included).
    pub potential_contacts: u64,
    /// Most entries of one particle.
    pub max_contacts_per_particle: u32,
}

/// Compact contact lists on the device: `CONTACT_START` (each particle's first entry, `n + 1`
/// entries, the last the total) and `CONTACT_IDS` (the partners, each particle's sorted).
#[derive(Debug)]
pub struct ContactListBuffers {
    pub(crate) starts: DeviceBuffer<u32>,
    pub(crate) ids: DeviceBuffer<u32>,
}

impl ContactListBuffers {
    /// Allocates the planned lists `<prefix>_start` and `<prefix>_ids` of `plan`, empty (every
    /// start zero: a list is read as the previous one before anything has written it).
    pub(crate) fn planned(device: &Device, plan: &MemoryPlan, prefix: &str) -> Result<Self> {
        let mut starts = device.alloc_planned(plan, &format!("{prefix}_start"))?;
        let len = starts.len();
        device.write(&mut starts, &vec![0u32; len])?;
        Ok(ContactListBuffers {
            starts,
            ids: device.alloc_planned(plan, &format!("{prefix}_ids"))?,
        })
    }

    /// Entries the storage holds.
    pub(crate) fn storage(&self) -> usize {
        self.ids.len()
    }
}
