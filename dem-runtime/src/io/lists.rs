//! A checkpoint's contact lists, packed: each particle's count, then only the entries of all
//! particles in slot order (CSR-like; a particle's first entry is the sum of the counts before
//! it). Versions 1 to 3 of the file kept them in fixed slots of the run's capacity per particle
//! (zeros past each count); [`packed_from_slots`] converts those when they are read.

use crate::io::checkpoint::RawState;

impl RawState {
    /// Bytes of the state in a file: its buffers, lists and particle ids, and the particles'
    /// materials (one `u32` per particle id or slot).
    pub(crate) fn file_bytes(&self) -> usize {
        let bytes = [
            &self.pos_radius,
            &self.velocities,
            &self.omegas,
            &self.forces,
            &self.torques,
            &self.history,
            &self.wall_history,
        ];
        let words = [
            &self.contact_counts,
            &self.contact_ids,
            &self.wall_counts,
            &self.wall_ids,
            &self.particle_ids,
        ];
        let materials = self.contact_counts.len().max(self.particle_ids.len());
        bytes.iter().map(|b| 8 + b.len()).sum::<usize>()
            + words.iter().map(|w| 8 + 4 * w.len()).sum::<usize>()
            + 8
            + 4 * materials
    }

    /// Checks the packed lists against their counts ([`check_packed`]), with `slots` first
    /// packing lists read in the slots of versions 1 to 3 ([`packed_from_slots`]; `capacities`:
    /// the contact and wall contact capacities, `slot_bytes`: a spring's). The problem in words
    /// otherwise.
    pub(crate) fn check_or_pack(
        &mut self,
        slots: bool,
        capacities: [usize; 2],
        slot_bytes: usize,
    ) -> Result<(), String> {
        let lists = [
            (
                "contact",
                &self.contact_counts,
                &mut self.contact_ids,
                &mut self.history,
            ),
            (
                "wall contact",
                &self.wall_counts,
                &mut self.wall_ids,
                &mut self.wall_history,
            ),
        ];
        for ((what, counts, ids, history), capacity) in lists.into_iter().zip(capacities) {
            let problem = |p: String| format!("{what} lists: {p}");
            if slots {
                (*ids, *history) = packed_from_slots(counts, ids, history, capacity, slot_bytes)
                    .map_err(problem)?;
            }
            check_packed(counts, ids, history, slot_bytes).map_err(problem)?;
        }
        Ok(())
    }
}

/// Each particle's first entry in the packed lists: the prefix sums of `counts` (n + 1, the
/// last the total).
pub(crate) fn offsets(counts: &[u32]) -> Vec<usize> {
    let mut out = Vec::with_capacity(counts.len() + 1);
    let mut total = 0usize;
    out.push(0);
    for &c in counts {
        total = total.saturating_add(c as usize);
        out.push(total);
    }
    out
}

/// The total of `counts` (the packed lists' entries).
pub(crate) fn total(counts: &[u32]) -> usize {
    counts
        .iter()
        .fold(0usize, |sum, &c| sum.saturating_add(c as usize))
}

/// Checks that packed lists fit their counts: `ids` one per entry, `history` `slot_bytes` per
/// entry or none (a run without friction). The problem in words otherwise.
pub(crate) fn check_packed(
    counts: &[u32],
    ids: &[u32],
    history: &[u8],
    slot_bytes: usize,
) -> Result<(), String> {
    let entries = total(counts);
    if ids.len() != entries {
        return Err(format!(
            "{} ids for {entries} entries (the sum of the counts)",
            ids.len()
        ));
    }
    if !history.is_empty() && history.len() != entries.saturating_mul(slot_bytes) {
        return Err(format!(
            "{} history bytes for {entries} entries of {slot_bytes} bytes",
            history.len()
        ));
    }
    Ok(())
}

/// Lists in the slots of versions 1 to 3 (`capacity` ids per particle, `history` `slot_bytes`
/// per slot or none) as packed ids and history: each particle's first `count` entries.
///
/// # Errors
/// The problem in words for slots that do not match the counts (a count over the capacity, or
/// fewer slots than the particles' capacity).
pub(crate) fn packed_from_slots(
    counts: &[u32],
    slots: &[u32],
    history: &[u8],
    capacity: usize,
    slot_bytes: usize,
) -> Result<(Vec<u32>, Vec<u8>), String> {
    let n = counts.len();
    if slots.len() != n.saturating_mul(capacity) {
        return Err(format!(
            "{} slots for {n} particles of {capacity}",
            slots.len()
        ));
    }
    let with_history = !history.is_empty();
    if with_history && history.len() != slots.len().saturating_mul(slot_bytes) {
        return Err(format!(
            "{} history bytes for {} slots of {slot_bytes} bytes",
            history.len(),
            slots.len()
        ));
    }
    let entries = total(counts);
    let mut ids = Vec::with_capacity(entries.min(slots.len()));
    let mut hist = Vec::new();
    for (i, &count) in counts.iter().enumerate() {
        let count = count as usize;
        if count > capacity {
            return Err(format!(
                "particle {i} has {count} entries, more than {capacity}"
            ));
        }
        let first = i * capacity;
        ids.extend_from_slice(&slots[first..first + count]);
        if with_history {
            hist.extend_from_slice(&history[first * slot_bytes..(first + count) * slot_bytes]);
        }
    }
    Ok((ids, hist))
}

/// Packed lists in slots of `capacity` per particle, zeros past each count (the layout of
/// versions 1 to 3; every count at most `capacity`).
#[cfg(test)]
pub(crate) fn slots_from_packed(
    counts: &[u32],
    ids: &[u32],
    history: &[u8],
    capacity: usize,
    slot_bytes: usize,
) -> (Vec<u32>, Vec<u8>) {
    let n = counts.len();
    let mut slots = vec![0u32; n * capacity];
    let mut hist = match history.is_empty() {
        true => Vec::new(),
        false => vec![0u8; n * capacity * slot_bytes],
    };
    let at = offsets(counts);
    for i in 0..n {
        let (first, end) = (at[i], at[i + 1]);
        let count = end - first;
        slots[i * capacity..i * capacity + count].copy_from_slice(&ids[first..end]);
        if !hist.is_empty() {
            hist[i * capacity * slot_bytes..(i * capacity + count) * slot_bytes]
                .copy_from_slice(&history[first * slot_bytes..end * slot_bytes]);
        }
    }
    (slots, hist)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_and_packed_lists_convert_both_ways() {
        // Three particles, two slots each, one byte of history per slot.
        let counts = [1, 0, 2];
        let slots = [5, 0, 0, 0, 6, 7];
        let history = [1, 0, 0, 0, 2, 3];
        let (ids, hist) = packed_from_slots(&counts, &slots, &history, 2, 1).unwrap();
        assert_eq!(
            (ids.as_slice(), hist.as_slice()),
            (&[5, 6, 7][..], &[1, 2, 3][..])
        );
        assert_eq!(offsets(&counts), [0, 1, 1, 3]);
        assert!(check_packed(&counts, &ids, &hist, 1).is_ok());
        assert!(check_packed(&counts, &ids, &[], 1).is_ok(), "no history");
        assert!(check_packed(&counts, &ids[..2], &hist, 1).is_err());
        assert!(check_packed(&counts, &ids, &hist[..2], 1).is_err());
        let back = slots_from_packed(&counts, &ids, &hist, 2, 1);
        assert_eq!(back, (slots.to_vec(), history.to_vec()));
        let err = packed_from_slots(&[3, 0, 0], &slots, &[], 2, 1).unwrap_err();
        assert!(err.contains("more than 2"), "{err}");
        assert!(packed_from_slots(&counts, &slots[..4], &[], 2, 1).is_err());
        assert!(packed_from_slots(&counts, &slots, &history[..5], 2, 1).is_err());
    }
}
