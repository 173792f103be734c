//! The guard words, declared once: the prelude's `GUARD_*` defines, the reset kernel's cleared
//! values and the host's decoding all come from [`Guard`].
//!
//! Kernels raise guards with atomics (`atomic_min` of a particle index, `atomic_max` of a count,
//! `atomic_or` of kind bits); the host reads the words only when it asks for diagnostics and
//! turns a raised guard into its typed error.

/// One guard word: its index in the `guards` buffer is its discriminant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(usize)]
pub enum Guard {
    /// Lowest particle whose contact list overflowed.
    ContactOverflowParticle = 0,
    /// Largest contact count among them.
    ContactOverflowCount = 1,
    /// Lowest particle that found its UGM cell full.
    BucketOverflowParticle = 2,
    /// Largest occupancy seen.
    BucketOverflowCount = 3,
    /// Lowest particle outside the UGM grid.
    OutOfGridParticle = 4,
    /// Lowest particle whose wall-contact list overflowed.
    WallOverflowParticle = 5,
    /// Largest wall-contact count among them.
    WallOverflowCount = 6,
    /// Lowest unstable particle.
    UnstableParticle = 7,
    /// First step at which any instability was seen.
    UnstableStep = 8,
    /// The [`UnstableKind`] bits seen.
    UnstableKind = 9,
    /// Largest overlap, in thousandths of the radius.
    UnstableOverlapPermille = 10,
    /// Largest speed beyond the bound, as the bits of a non-negative `float`.
    UnstableSpeedBits = 11,
    /// First step with a non-finite state.
    UnstableNonFiniteStep = 12,
    /// First step with an overlap beyond the bound.
    UnstableOverlapStep = 13,
    /// First step with a speed beyond the bound.
    UnstableSpeedStep = 14,
    /// The most partners one particle listed at a rebuild (not an error: an adaptive skin's
    /// measure of how close the lists come to the contact capacity).
    ContactMostListed = 15,
}

/// Words of the `guards` buffer.
pub const GUARD_WORDS: usize = 16;

impl Guard {
    /// Every guard, in index order.
    pub const ALL: [Guard; 16] = [
        Guard::ContactOverflowParticle,
        Guard::ContactOverflowCount,
        Guard::BucketOverflowParticle,
        Guard::BucketOverflowCount,
        Guard::OutOfGridParticle,
        Guard::WallOverflowParticle,
        Guard::WallOverflowCount,
        Guard::UnstableParticle,
        Guard::UnstableStep,
        Guard::UnstableKind,
        Guard::UnstableOverlapPermille,
        Guard::UnstableSpeedBits,
        Guard::UnstableNonFiniteStep,
        Guard::UnstableOverlapStep,
        Guard::UnstableSpeedStep,
        Guard::ContactMostListed,
    ];

    /// The word's index in the `guards` buffer.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Its `#define` in OpenCL C.
    pub fn define(self) -> &'static str {
        match self {
            Guard::ContactOverflowParticle => "GUARD_CONTACT_OVERFLOW_PARTICLE",
            Guard::ContactOverflowCount => "GUARD_CONTACT_OVERFLOW_COUNT",
            Guard::BucketOverflowParticle => "GUARD_BUCKET_OVERFLOW_PARTICLE",
            Guard::BucketOverflowCount => "GUARD_BUCKET_OVERFLOW_COUNT",
            Guard::OutOfGridParticle => "GUARD_OUT_OF_GRID_PARTICLE",
            Guard::WallOverflowParticle => "GUARD_WALL_OVERFLOW_PARTICLE",
            Guard::WallOverflowCount => "GUARD_WALL_OVERFLOW_COUNT",
            Guard::UnstableParticle => "GUARD_UNSTABLE_PARTICLE",
            Guard::UnstableStep => "GUARD_UNSTABLE_STEP",
            Guard::UnstableKind => "GUARD_UNSTABLE_KIND",
            Guard::UnstableOverlapPermille => "GUARD_UNSTABLE_OVERLAP_PERMILLE",
            Guard::UnstableSpeedBits => "GUARD_UNSTABLE_SPEED_BITS",
            Guard::UnstableNonFiniteStep => "GUARD_UNSTABLE_NON_FINITE_STEP",
            Guard::UnstableOverlapStep => "GUARD_UNSTABLE_OVERLAP_STEP",
            Guard::UnstableSpeedStep => "GUARD_UNSTABLE_SPEED_STEP",
            Guard::ContactMostListed => "GUARD_CONTACT_MOST_LISTED",
        }
    }

    /// Whether the word keeps a minimum (a particle or a step, raised with `atomic_min`, cleared
    /// to `INT_MAX`) rather than a maximum or bits (cleared to 0).
    pub fn keeps_minimum(self) -> bool {
        matches!(
            self,
            Guard::ContactOverflowParticle
                | Guard::BucketOverflowParticle
                | Guard::OutOfGridParticle
                | Guard::WallOverflowParticle
                | Guard::UnstableParticle
                | Guard::UnstableStep
                | Guard::UnstableNonFiniteStep
                | Guard::UnstableOverlapStep
                | Guard::UnstableSpeedStep
        )
    }

    /// Whether the word belongs to the solver's stability guard (`GUARD_UNSTABLE_*`).
    pub fn is_stability(self) -> bool {
        matches!(
            self,
            Guard::UnstableParticle
                | Guard::UnstableStep
                | Guard::UnstableKind
                | Guard::UnstableOverlapPermille
                | Guard::UnstableSpeedBits
                | Guard::UnstableNonFiniteStep
                | Guard::UnstableOverlapStep
                | Guard::UnstableSpeedStep
        )
    }

    /// The word's value when nothing is raised.
    pub fn cleared(self) -> i32 {
        if self.keeps_minimum() { i32::MAX } else { 0 }
    }

    /// A comment the prelude writes above the word's define, if any.
    pub fn comment(self) -> Option<&'static str> {
        match self {
            Guard::UnstableSpeedBits => Some(
                "// Largest speed beyond the bound, as the bits of a non-negative float: for those, the int order\n\
                 // is the float order, so atomic_max on the bits keeps the largest speed.",
            ),
            Guard::UnstableNonFiniteStep => Some(
                "// First step at which each kind of instability was seen: non-finite, overlap, speed.",
            ),
            _ => None,
        }
    }
}

/// The guard words as the reset kernel leaves them.
pub fn cleared_guards() -> [i32; GUARD_WORDS] {
    let mut words = [0; GUARD_WORDS];
    for g in Guard::ALL {
        words[g.index()] = g.cleared();
    }
    words
}

/// The kind bits of [`Guard::UnstableKind`]: what the solver's stability guard saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(i32)]
pub enum UnstableKind {
    /// A non-finite position, velocity, angular velocity, force or torque.
    NonFinite = 1,
    /// An overlap with another particle beyond `max_overlap`.
    ParticleOverlap = 2,
    /// An overlap with a wall beyond `max_overlap`.
    WallOverlap = 4,
    /// A speed beyond `max_speed`.
    Speed = 8,
}

impl UnstableKind {
    /// Every kind, in bit order.
    pub const ALL: [UnstableKind; 4] = [
        UnstableKind::NonFinite,
        UnstableKind::ParticleOverlap,
        UnstableKind::WallOverlap,
        UnstableKind::Speed,
    ];

    /// The kind's bit.
    pub const fn bit(self) -> i32 {
        self as i32
    }

    /// Whether `bits` has this kind.
    pub const fn is_in(self, bits: i32) -> bool {
        bits & self.bit() != 0
    }

    /// Its `#define` in OpenCL C.
    pub fn define(self) -> &'static str {
        match self {
            UnstableKind::NonFinite => "UNSTABLE_NON_FINITE",
            UnstableKind::ParticleOverlap => "UNSTABLE_PARTICLE_OVERLAP",
            UnstableKind::WallOverlap => "UNSTABLE_WALL_OVERLAP",
            UnstableKind::Speed => "UNSTABLE_SPEED",
        }
    }
}

/// The prelude's guard block: one `#define` per word (with its comment), `GUARD_WORDS`, and the
/// condition of the reset kernel for the words that keep a minimum.
pub(crate) fn render_guard_defines() -> String {
    let mut out = String::new();
    for g in Guard::ALL {
        if let Some(c) = g.comment() {
            out.push_str(c);
            out.push('\n');
        }
        out.push_str(&format!("#define {} {}\n", g.define(), g.index()));
    }
    out.push_str(&format!("#define GUARD_WORDS {GUARD_WORDS}"));
    out
}

/// `g == GUARD_A || g == GUARD_B ..` over the words that keep a minimum.
pub(crate) fn render_minimum_words_test() -> String {
    Guard::ALL
        .iter()
        .filter(|g| g.keeps_minimum())
        .map(|g| format!("g == {}", g.define()))
        .collect::<Vec<_>>()
        .join("\n        || ")
}

/// The solver's kind-bit defines.
pub(crate) fn render_unstable_kind_defines() -> String {
    UnstableKind::ALL
        .iter()
        .map(|k| format!("#define {} {}", k.define(), k.bit()))
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_are_dense_and_fit() {
        for (k, g) in Guard::ALL.iter().enumerate() {
            assert_eq!(g.index(), k);
        }
        assert!(Guard::ALL.len() <= GUARD_WORDS);
        let cleared = cleared_guards();
        assert_eq!(cleared[Guard::UnstableKind.index()], 0);
        assert_eq!(cleared[Guard::UnstableStep.index()], i32::MAX);
        assert!(render_guard_defines().contains("#define GUARD_UNSTABLE_SPEED_STEP 14\n"));
    }
}
