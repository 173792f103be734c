//! Device memory accounting: every buffer is allocated through one tracker.
//!
//! The tracker records each live buffer's name, size and [`Category`]; a [`MemoryReport`] sums
//! them per category. A [`MemoryPlan`] lists the buffers a structure *would* allocate, so sizes can
//! be checked against the device (and reported) before anything is allocated.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::{Arc, Mutex, PoisonError};

use crate::error::{DemError, Result};

/// What a buffer is for, as the paper's memory figures group it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Category {
    /// Buckets, slots and sorted ids of the particles, bucket starts, UGM cells.
    ContactSearch,
    /// Positions, radii, velocities and the rest of the particle state.
    ParticleState,
    /// Contact counts, contact lists and their tangential history.
    Contacts,
    /// Wall geometry and wall-contact state.
    Walls,
    /// Diagnostics and everything else.
    Other,
}

impl Category {
    /// All categories, in report order.
    pub const ALL: [Category; 5] = [
        Category::ContactSearch,
        Category::ParticleState,
        Category::Contacts,
        Category::Walls,
        Category::Other,
    ];

    /// Human-readable name.
    pub fn label(self) -> &'static str {
        match self {
            Category::ContactSearch => "contact search",
            Category::ParticleState => "particle state",
            Category::Contacts => "contacts",
            Category::Walls => "walls",
            Category::Other => "other",
        }
    }
}

/// One buffer: its name, size and category.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BufferRecord {
    /// Name, e.g. `bucket_start`.
    pub name: String,
    /// Size in bytes.
    pub bytes: u64,
    /// What it is for.
    pub category: Category,
}

/// Buffers that are about to be allocated, in order.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MemoryPlan {
    /// The planned buffers.
    pub buffers: Vec<BufferRecord>,
}

impl MemoryPlan {
    /// Adds a buffer of `count` elements of `element_bytes` each (saturating on overflow).
    pub fn add(&mut self, name: &str, category: Category, count: u64, element_bytes: u64) {
        self.buffers.push(BufferRecord {
            name: name.to_string(),
            bytes: count.saturating_mul(element_bytes),
            category,
        });
    }

    /// Sets the planned buffer `name` to `count` elements of `element_bytes` (no effect when it
    /// is not planned).
    pub fn resize(&mut self, name: &str, count: u64, element_bytes: u64) {
        if let Some(b) = self.buffers.iter_mut().find(|b| b.name == name) {
            b.bytes = count.saturating_mul(element_bytes);
        }
    }

    /// Elements and category of the planned buffer `name`, in elements of `element_bytes`.
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] when the buffer is not planned or its size is not a whole
    /// number of such elements (a bug of the caller: plans and allocations disagree).
    pub fn planned(&self, name: &str, element_bytes: u64) -> Result<(usize, Category)> {
        let record = self.buffers.iter().find(|b| b.name == name);
        match record {
            Some(b) if element_bytes > 0 && b.bytes % element_bytes == 0 => {
                Ok(((b.bytes / element_bytes) as usize, b.category))
            }
            _ => Err(DemError::InvalidInput {
                field: format!("buffer {name:?}"),
                value: record.map_or("absent".into(), |b| format!("{} bytes", b.bytes)),
                limit: format!("must be planned, in elements of {element_bytes} bytes").into(),
            }),
        }
    }

    /// Bytes of the whole plan (saturating).
    pub fn total_bytes(&self) -> u64 {
        self.buffers
            .iter()
            .fold(0u64, |sum, b| sum.saturating_add(b.bytes))
    }

    /// The plan as a report, as if it were allocated.
    pub fn report(&self) -> MemoryReport {
        MemoryReport {
            buffers: self.buffers.clone(),
        }
    }
}

/// Per-category totals of a set of buffers.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MemoryReport {
    /// Every buffer, in allocation order.
    pub buffers: Vec<BufferRecord>,
}

impl MemoryReport {
    /// Total bytes.
    pub fn total_bytes(&self) -> u64 {
        self.buffers.iter().map(|b| b.bytes).sum()
    }

    /// Bytes of one category.
    pub fn category_bytes(&self, category: Category) -> u64 {
        self.buffers
            .iter()
            .filter(|b| b.category == category)
            .map(|b| b.bytes)
            .sum()
    }

    /// Fraction (0 ..= 1) of the total taken by one category; 0 for an empty report.
    pub fn share(&self, category: Category) -> f64 {
        let total = self.total_bytes();
        if total == 0 {
            0.0
        } else {
            self.category_bytes(category) as f64 / total as f64
        }
    }

    /// Whether a buffer of this name is present.
    pub fn contains(&self, name: &str) -> bool {
        self.buffers.iter().any(|b| b.name == name)
    }
}

impl fmt::Display for MemoryReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{:<28} {:>16} {:>8}",
            "category / buffer", "bytes", "share"
        )?;
        let total = self.total_bytes();
        for category in Category::ALL {
            let bytes = self.category_bytes(category);
            if bytes == 0 {
                continue;
            }
            writeln!(
                f,
                "{:<28} {:>16} {:>7.2}%",
                category.label(),
                bytes,
                100.0 * self.share(category)
            )?;
            for b in self.buffers.iter().filter(|b| b.category == category) {
                writeln!(f, "  {:<26} {:>16}", b.name, b.bytes)?;
            }
        }
        write!(f, "{:<28} {:>16} {:>7.2}%", "total", total, 100.0)
    }
}

#[derive(Debug, Default)]
struct Ledger {
    next_id: u64,
    live: BTreeMap<u64, BufferRecord>,
}

/// The one ledger of live device buffers of a [`Device`](crate::Device). Cloning shares it.
#[derive(Debug, Clone, Default)]
pub struct MemoryTracker {
    ledger: Arc<Mutex<Ledger>>,
}

impl MemoryTracker {
    pub(crate) fn register(&self, record: BufferRecord) -> Registration {
        let mut ledger = self.ledger.lock().unwrap_or_else(PoisonError::into_inner);
        let id = ledger.next_id;
        ledger.next_id += 1;
        ledger.live.insert(id, record);
        Registration {
            tracker: self.clone(),
            id,
        }
    }

    /// Report of every buffer alive now.
    pub fn report(&self) -> MemoryReport {
        let ledger = self.ledger.lock().unwrap_or_else(PoisonError::into_inner);
        MemoryReport {
            buffers: ledger.live.values().cloned().collect(),
        }
    }

    /// Bytes alive now.
    pub fn live_bytes(&self) -> u64 {
        self.report().total_bytes()
    }
}

/// Removes its buffer from the ledger when dropped (together with the buffer).
#[derive(Debug)]
pub(crate) struct Registration {
    tracker: MemoryTracker,
    id: u64,
}

impl Drop for Registration {
    fn drop(&mut self) {
        let mut ledger = self
            .tracker
            .ledger
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        ledger.live.remove(&self.id);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registrations_come_and_go() {
        let tracker = MemoryTracker::default();
        let a = tracker.register(BufferRecord {
            name: "a".into(),
            bytes: 100,
            category: Category::ContactSearch,
        });
        let b = tracker.register(BufferRecord {
            name: "b".into(),
            bytes: 300,
            category: Category::ParticleState,
        });
        let report = tracker.report();
        assert_eq!(report.total_bytes(), 400);
        assert_eq!(report.category_bytes(Category::ContactSearch), 100);
        assert!((report.share(Category::ParticleState) - 0.75).abs() < 1e-12);
        drop(a);
        assert_eq!(tracker.live_bytes(), 300);
        drop(b);
        assert_eq!(tracker.live_bytes(), 0);
    }

    #[test]
    fn plans_saturate_instead_of_wrapping() {
        let mut plan = MemoryPlan::default();
        plan.add("huge", Category::ContactSearch, u64::MAX / 2, 4);
        plan.add("more", Category::ContactSearch, u64::MAX / 2, 4);
        assert_eq!(plan.total_bytes(), u64::MAX);
    }
}
