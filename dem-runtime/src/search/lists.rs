//! Per-particle contact lists: on the device ([`ContactListBuffers`]) and read back
//! ([`ContactLists`]), and the totals of a search ([`SearchStats`]).

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::memory::MemoryPlan;
use crate::error::Result;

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

/// Per-particle contact lists on the device: `CONTACT_N` and `CONTACT_IDS` (capacity slots per
/// particle, partner ids sorted).
#[derive(Debug)]
pub struct ContactListBuffers {
    pub(crate) counts: DeviceBuffer<u32>,
    pub(crate) ids: DeviceBuffer<u32>,
}

impl ContactListBuffers {
    /// Allocates the planned lists `<prefix>_n` and `<prefix>_ids` of `plan`, empty (every
    /// count zero: a list is read as the previous one before anything has written it).
    pub(crate) fn planned(device: &Device, plan: &MemoryPlan, prefix: &str) -> Result<Self> {
        let mut counts = device.alloc_planned(plan, &format!("{prefix}_n"))?;
        let n = counts.len();
        device.write(&mut counts, &vec![0u32; n])?;
        Ok(ContactListBuffers {
            counts,
            ids: device.alloc_planned(plan, &format!("{prefix}_ids"))?,
        })
    }
}
