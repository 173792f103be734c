//! The tangential springs of the particle contacts, each pair's stored once.
//!
//! A pair's spring belongs to its lower id, the owner: the owner's list entries with higher
//! partner ids (the tail of its sorted list) own consecutive slots from `spring_start[i]`, and
//! `partner_slot` gives each of the other entries (whose partner owns the pair) its owner's
//! slot, from `contact_start[i] - spring_start[i]` on. The
//! partner's side is the exact negation of the owner's (templates/solver.cl, `dem_contact`), so
//! the forces read it negated. Two buffers, `springs_a` and `springs_b`: the forces read the
//! current springs and the owners write the next ones into the other; the rebuild word's
//! `SPRINGS` says which holds the current ones. Checkpoints keep a spring per list entry
//! (format 2): [`entry_springs`] and [`owned_springs`] convert.

use dem_codegen::Precision;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::memory::{Category, MemoryPlan};
use crate::cl::real::Real3Buffer;
use crate::error::Result;

/// Spring slots a list storage of `entries` needs: each pair has two entries (the lists are
/// symmetric: the narrow phase's test is), one of them its owner's.
pub(crate) fn spring_storage(entries: u64) -> u64 {
    entries.div_ceil(2).max(1)
}

/// Adds the springs' buffers to `memory`, for `n` particles and a list storage of `entries`
/// (`real3`: bytes of three reals): each pair's spring once, in two buffers; the owned springs'
/// partners and first slots before a rebuild serve its remap.
pub(crate) fn plan_springs(memory: &mut MemoryPlan, n: u64, entries: u64, real3: u64) {
    let c = Category::Contacts;
    memory.add("spring_start", c, n + 1, 4);
    memory.add("spring_prev_start", c, n + 1, 4);
    memory.add("spring_prev_partner", c, spring_storage(entries), 4);
    memory.add("partner_slot", c, spring_storage(entries), 4);
    memory.add("springs_a", c, spring_storage(entries), real3);
    memory.add("springs_b", c, spring_storage(entries), real3);
}

/// The springs on the device (with friction).
pub(crate) struct SpringBuffers {
    /// Each particle's first owned slot, `n + 1` entries (the last the total).
    pub(crate) start: DeviceBuffer<u32>,
    /// [`SpringBuffers::start`] of the lists before the last rebuild, and the partner of each
    /// of their owned springs, by slot (the remap reads them).
    pub(crate) prev_start: DeviceBuffer<u32>,
    pub(crate) prev_partner: DeviceBuffer<u32>,
    /// The slot of the owner's spring for each entry whose partner owns the pair (each
    /// particle's from `contact_start[i] - spring_start[i]`: its entries before its owned ones).
    pub(crate) partner_slot: DeviceBuffer<u32>,
    /// The two buffers of springs (three packed reals each).
    pub(crate) a: Real3Buffer,
    pub(crate) b: Real3Buffer,
}

impl SpringBuffers {
    /// The planned springs of `memory` ([`plan_springs`]): no lists yet (every first slot
    /// zero), the springs zero.
    pub(crate) fn planned(
        device: &Device,
        memory: &MemoryPlan,
        precision: Precision,
    ) -> Result<SpringBuffers> {
        let mut start: DeviceBuffer<u32> = device.alloc_planned(memory, "spring_start")?;
        let zeros = vec![0u32; start.len()];
        device.write(&mut start, &zeros)?;
        let mut prev_start: DeviceBuffer<u32> =
            device.alloc_planned(memory, "spring_prev_start")?;
        device.write(&mut prev_start, &zeros)?;
        let springs = |name: &str| -> Result<Real3Buffer> {
            let (len, category) = memory.planned(name, 3 * precision.bytes())?;
            Real3Buffer::zeros(device, precision, name, category, len)
        };
        Ok(SpringBuffers {
            start,
            prev_start,
            prev_partner: device.alloc_planned(memory, "spring_prev_partner")?,
            partner_slot: device.alloc_planned(memory, "partner_slot")?,
            a: springs("springs_a")?,
            b: springs("springs_b")?,
        })
    }

    /// The buffer with the current springs (`springs` the rebuild word's `SPRINGS`).
    pub(crate) fn current(&self, springs: u32) -> &Real3Buffer {
        if springs == 0 { &self.a } else { &self.b }
    }

    /// The buffer with the current springs, to write (`springs` as above).
    pub(crate) fn current_mut(&mut self, springs: u32) -> &mut Real3Buffer {
        if springs == 0 {
            &mut self.a
        } else {
            &mut self.b
        }
    }

    /// Grows the slots, the saved partners and both spring buffers to a list storage of
    /// `entries`, keeping the springs and the saved partners (the remap reads them; the slots
    /// are written by the next rebuild). The old buffers go when the queue has finished.
    pub(crate) fn grow(
        &mut self,
        device: &Device,
        precision: Precision,
        entries: usize,
    ) -> Result<()> {
        let c = Category::Contacts;
        let len = spring_storage(entries as u64) as usize;
        let partner_slot = device.alloc("partner_slot", c, len)?;
        let mut prev_partner = device.alloc("spring_prev_partner", c, len)?;
        device.copy(
            &self.prev_partner,
            &mut prev_partner,
            self.prev_partner.len().min(len),
        )?;
        let copy = |old: &Real3Buffer, name: &str| -> Result<Real3Buffer> {
            let mut grown = Real3Buffer::alloc(device, precision, name, c, len)?;
            old.copy_to(device, &mut grown, old.len().min(len))?;
            Ok(grown)
        };
        let (a, b) = (copy(&self.a, "springs_a")?, copy(&self.b, "springs_b")?);
        device.finish()?;
        (self.partner_slot, self.prev_partner, self.a, self.b) = (partner_slot, prev_partner, a, b);
        Ok(())
    }
}

/// The list entries `first..end` of particle `i` whose partners are above `i` (its owned ones)
/// start here.
fn owned_from(ids: &[u32], first: usize, end: usize, i: usize) -> usize {
    first + ids[first..end].partition_point(|&j| (j as usize) < i)
}

/// One spring per list entry (packed reals of `real` bytes, little-endian as the device's) from
/// the owned springs: an owned entry's own, a partner's entry its owner's negated. `starts` and
/// `ids` are the compact lists (symmetric, each particle's sorted), `spring_start` the first
/// owned slots.
pub(crate) fn entry_springs(
    starts: &[u32],
    ids: &[u32],
    spring_start: &[u32],
    springs: &[u8],
    real: usize,
) -> Vec<u8> {
    let n = starts.len().saturating_sub(1);
    let size = 3 * real;
    let total = starts.last().map_or(0, |&t| t as usize);
    let mut out = vec![0u8; total * size];
    let slot_of = |owner: usize, partner: u32| -> Option<usize> {
        let (first, end) = (starts[owner] as usize, starts[owner + 1] as usize);
        let owned = &ids[owned_from(ids, first, end, owner + 1)..end];
        let at = owned.binary_search(&partner).ok()?;
        Some(spring_start[owner] as usize + at)
    };
    for i in 0..n {
        for k in starts[i] as usize..starts[i + 1] as usize {
            let j = ids[k];
            let (owner, partner) = if (j as usize) > i {
                (i, j)
            } else {
                (j as usize, i as u32)
            };
            let Some(slot) = slot_of(owner, partner) else {
                continue;
            };
            let Some(spring) = springs.get(slot * size..(slot + 1) * size) else {
                continue;
            };
            let entry = &mut out[k * size..(k + 1) * size];
            entry.copy_from_slice(spring);
            if owner != i {
                // The exact negation: the sign bit of each real (the last byte's top bit).
                for value in entry.chunks_exact_mut(real) {
                    value[real - 1] ^= 0x80;
                }
            }
        }
    }
    out
}

/// The owned springs from one spring per list entry (as [`entry_springs`] writes them): each
/// particle's first owned slot (`n + 1`, the last the total) and the springs of its entries
/// with higher partner ids, in list order. The partners' entries are dropped (the negations).
pub(crate) fn owned_springs(
    starts: &[u32],
    ids: &[u32],
    entry_springs: &[u8],
    real: usize,
) -> (Vec<u32>, Vec<u8>) {
    let n = starts.len().saturating_sub(1);
    let size = 3 * real;
    let mut spring_start = Vec::with_capacity(n + 1);
    let mut springs = Vec::new();
    for i in 0..n {
        spring_start.push((springs.len() / size) as u32);
        let (first, end) = (starts[i] as usize, starts[i + 1] as usize);
        for k in owned_from(ids, first, end, i + 1)..end {
            match entry_springs.get(k * size..(k + 1) * size) {
                Some(spring) => springs.extend_from_slice(spring),
                None => springs.extend(std::iter::repeat_n(0u8, size)),
            }
        }
    }
    spring_start.push((springs.len() / size) as u32);
    (spring_start, springs)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn f64s(bytes: &[u8]) -> Vec<f64> {
        bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect()
    }

    fn bytes(values: &[f64]) -> Vec<u8> {
        values.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    #[test]
    fn owned_springs_and_entry_springs_invert_each_other() {
        // Three particles: pairs (0,1), (0,2), (1,2); particle 1 also lists nothing else.
        let starts = [0u32, 2, 4, 6];
        let ids = [1u32, 2, 0, 2, 0, 1];
        // Per entry: the owner's spring and its negation on the partner's side.
        let per_entry = bytes(&[
            1.0, 2.0, 3.0, // 0 -> 1 (owned by 0)
            4.0, 5.0, 6.0, // 0 -> 2 (owned by 0)
            -1.0, -2.0, -3.0, // 1 -> 0
            7.0, -8.0, 9.0, // 1 -> 2 (owned by 1)
            -4.0, -5.0, -6.0, // 2 -> 0
            -7.0, 8.0, -9.0, // 2 -> 1
        ]);
        let (start, owned) = owned_springs(&starts, &ids, &per_entry, 8);
        assert_eq!(start, vec![0, 2, 3, 3]);
        assert_eq!(
            f64s(&owned),
            vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, -8.0, 9.0]
        );
        let back = entry_springs(&starts, &ids, &start, &owned, 8);
        assert_eq!(f64s(&back), f64s(&per_entry));
    }

    #[test]
    fn the_partner_side_is_the_exact_negation_in_f32() {
        let starts = [0u32, 1, 2];
        let ids = [1u32, 0];
        let owned: Vec<u8> = [0.5f32, -0.0, 3.25]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let back = entry_springs(&starts, &ids, &[0, 1, 1], &owned, 4);
        let values: Vec<f32> = back
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect();
        assert_eq!(&values[..3], &[0.5, -0.0, 3.25]);
        assert_eq!(values[3].to_bits(), (-0.5f32).to_bits());
        assert_eq!(values[4].to_bits(), 0.0f32.to_bits());
        assert_eq!(values[5].to_bits(), (-3.25f32).to_bits());
        assert_eq!(spring_storage(5), 3);
        assert_eq!(spring_storage(0), 1);
    }
}
