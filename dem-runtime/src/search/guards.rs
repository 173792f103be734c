//! The guard words on the host: read back, and decoded into typed errors.
//!
//! The words and the kind bits are declared once in dem-codegen ([`Guard`], [`UnstableKind`]),
//! which also renders the device's `GUARD_*` and `UNSTABLE_*` defines.

use dem_codegen::{GUARD_WORDS, Guard, UnstableKind, cleared_guards};

use crate::error::DemError;

/// The guard words as read from the device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct GuardWords(pub(crate) [i32; GUARD_WORDS]);

/// What the typed errors need besides the words.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GuardContext {
    /// The UGM domain (infinite for the IGM, which cannot raise this guard).
    pub(crate) domain: ([f64; 3], [f64; 3]),
    /// The UGM bucket capacity (0 for the IGM).
    pub(crate) bucket_capacity: u32,
    pub(crate) contact_capacity: u32,
    pub(crate) wall_contact_capacity: u32,
    /// The solver's speed bound, for the message of a raised speed guard.
    pub(crate) speed_bound: f64,
}

impl Default for GuardWords {
    fn default() -> Self {
        GuardWords(cleared_guards())
    }
}

impl GuardWords {
    /// The words from the buffer's contents.
    pub(crate) fn from_slice(words: &[i32]) -> GuardWords {
        let mut g = GuardWords::default();
        for (w, v) in g.0.iter_mut().zip(words) {
            *w = *v;
        }
        g
    }

    /// The value of one word.
    pub(crate) fn get(&self, guard: Guard) -> i32 {
        self.0[guard.index()]
    }

    /// Sets one word.
    pub(crate) fn set(&mut self, guard: Guard, value: i32) {
        self.0[guard.index()] = value;
    }

    /// Whether a word that keeps a minimum (a particle) was raised.
    pub(crate) fn raised(&self, guard: Guard) -> bool {
        self.get(guard) != guard.cleared()
    }

    /// The unstable kind bits seen.
    pub(crate) fn unstable_kind(&self) -> i32 {
        self.get(Guard::UnstableKind)
    }

    /// Clears the words of the stability guard (after overlaps measured on purpose).
    pub(crate) fn clear_unstable(&mut self) {
        for g in Guard::ALL {
            if g.is_stability() {
                self.set(g, g.cleared());
            }
        }
    }

    /// The typed error of the first raised guard, if any.
    pub(crate) fn raise(&self, c: &GuardContext) -> Result<(), DemError> {
        if self.raised(Guard::OutOfGridParticle) {
            return Err(DemError::OutsideGrid {
                particle: self.get(Guard::OutOfGridParticle) as u32,
                min: c.domain.0,
                max: c.domain.1,
            });
        }
        if self.raised(Guard::BucketOverflowParticle) {
            return Err(DemError::BucketOverflow {
                particle: self.get(Guard::BucketOverflowParticle) as u32,
                occupancy: self.get(Guard::BucketOverflowCount) as u32,
                capacity: c.bucket_capacity,
            });
        }
        if self.raised(Guard::UnstableParticle) {
            return Err(DemError::Unstable {
                particle: self.get(Guard::UnstableParticle) as u32,
                step: self.get(Guard::UnstableStep) as u64,
                quantity: self.unstable_quantity(c.speed_bound),
            });
        }
        if self.raised(Guard::WallOverflowParticle) {
            return Err(DemError::WallContactOverflow {
                particle: self.get(Guard::WallOverflowParticle) as u32,
                count: self.get(Guard::WallOverflowCount) as u32,
                capacity: c.wall_contact_capacity,
            });
        }
        if self.raised(Guard::ContactOverflowParticle) {
            return Err(DemError::ContactOverflow {
                particle: self.get(Guard::ContactOverflowParticle) as u32,
                count: self.get(Guard::ContactOverflowCount) as u32,
                capacity: c.contact_capacity,
            });
        }
        Ok(())
    }

    /// What the solver's stability guard saw, from its kind bits, the largest overlap and the
    /// largest speed, in the order first seen.
    pub(crate) fn unstable_quantity(&self, speed_bound: f64) -> String {
        let kind = self.unstable_kind();
        let overlap = f64::from(self.get(Guard::UnstableOverlapPermille)) / 1000.0;
        let from = |word: Guard| format!(" (from step {})", self.get(word));
        // (first step, description), in the order they were first seen.
        let mut seen: Vec<(i32, String)> = Vec::new();
        if UnstableKind::NonFinite.is_in(kind) {
            seen.push((
                self.get(Guard::UnstableNonFiniteStep),
                format!(
                    "a non-finite position, velocity, angular velocity, force or torque{}",
                    from(Guard::UnstableNonFiniteStep)
                ),
            ));
        }
        let with = match (
            UnstableKind::ParticleOverlap.is_in(kind),
            UnstableKind::WallOverlap.is_in(kind),
        ) {
            (true, false) => Some("another particle"),
            (false, true) => Some("a wall"),
            (true, true) => Some("a particle or a wall"),
            (false, false) => None,
        };
        if let Some(with) = with {
            seen.push((
                self.get(Guard::UnstableOverlapStep),
                format!(
                    "an overlap of {overlap:.3} of the radius with {with}{} (limit: max_overlap)",
                    from(Guard::UnstableOverlapStep)
                ),
            ));
        }
        if UnstableKind::Speed.is_in(kind) {
            let speed = f32::from_bits(self.get(Guard::UnstableSpeedBits) as u32);
            seen.push((
                self.get(Guard::UnstableSpeedStep),
                format!(
                    "a speed of {speed:.4e} m/s{}, above the bound {speed_bound:.4e} m/s (kinetic \
                     energy the scene cannot supply; limit: max_speed)",
                    from(Guard::UnstableSpeedStep)
                ),
            ));
        }
        if seen.is_empty() {
            seen.push((0, format!("guard kind {kind}")));
        }
        seen.sort_by_key(|(step, _)| *step);
        seen.into_iter()
            .map(|(_, s)| s)
            .collect::<Vec<_>>()
            .join("; then ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unstable_quantities_are_listed_in_the_order_first_seen() {
        let mut g = GuardWords::default();
        g.set(
            Guard::UnstableKind,
            UnstableKind::NonFinite.bit()
                | UnstableKind::WallOverlap.bit()
                | UnstableKind::Speed.bit(),
        );
        g.set(Guard::UnstableOverlapPermille, 1250);
        g.set(Guard::UnstableSpeedBits, 42.0f32.to_bits() as i32);
        g.set(Guard::UnstableNonFiniteStep, 9);
        g.set(Guard::UnstableOverlapStep, 7);
        g.set(Guard::UnstableSpeedStep, 5);
        let q = g.unstable_quantity(10.0);
        let speed = q.find("a speed of 4.2000e1 m/s (from step 5)").unwrap();
        let overlap = q
            .find("an overlap of 1.250 of the radius with a wall (from step 7)")
            .unwrap();
        let non_finite = q.find("a non-finite").unwrap();
        assert!(speed < overlap && overlap < non_finite, "{q}");
        assert!(q.contains("above the bound 1.0000e1 m/s"), "{q}");
    }

    #[test]
    fn clearing_the_stability_guard_keeps_the_others() {
        let mut g = GuardWords::default();
        g.set(Guard::ContactOverflowParticle, 3);
        g.set(Guard::UnstableParticle, 4);
        g.set(Guard::UnstableKind, 2);
        g.clear_unstable();
        assert!(g.raised(Guard::ContactOverflowParticle));
        assert!(!g.raised(Guard::UnstableParticle));
        assert_eq!(g.unstable_kind(), 0);
    }
}
