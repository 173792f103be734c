//! An adaptive skin ([`AdaptiveSkin`]): the skin widened while the lists are rebuilt every few
//! steps and narrowed again when they stand much longer, reconsidered at every
//! [`Simulation::check`] from the rebuilds the device counted. The forces do not depend on the
//! skin, so this changes only the work of the rebuilds and of the listed pairs.

use crate::error::Result;
use crate::search::plan::rebuild_word::{DUE, REBUILDS};
use crate::solver::Simulation;
use crate::solver::options::{AdaptiveSkin, skin_room};

/// An adaptive skin's rule, range and current window.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SkinAdaptation {
    rule: AdaptiveSkin,
    /// The starting skin, the narrowest.
    min_skin: f64,
    /// The shortest sum of two radii (twice the smallest radius), for [`skin_room`].
    reach: f64,
    /// The step count and the device's rebuild count where the window began.
    window_steps: u64,
    window_rebuilds: u32,
}

impl SkinAdaptation {
    /// `rule` from `skin` for particles of at least `min_radius`, with a window beginning at
    /// step `steps` (rebuilds counted from 0).
    pub(crate) fn new(
        rule: AdaptiveSkin,
        skin: f64,
        min_radius: f64,
        steps: u64,
    ) -> SkinAdaptation {
        SkinAdaptation {
            rule,
            min_skin: skin,
            reach: 2.0 * min_radius,
            window_steps: steps,
            window_rebuilds: 0,
        }
    }

    /// A window beginning at step `steps`, the rebuilds counted from 0 (a restored run's).
    pub(crate) fn begin_window(&mut self, steps: u64) {
        self.window_steps = steps;
        self.window_rebuilds = 0;
    }
}

impl Simulation {
    /// The skin reconsidered once its window is long enough ([`AdaptiveSkin::next_skin`]),
    /// within the room the contact capacity leaves ([`skin_room`]: from the most partners one
    /// particle listed at the window's rebuilds); a changed skin rebuilds the lists at the next
    /// step. One read of the rebuild word and one of the guard words.
    pub(crate) fn adapt_skin(&mut self) -> Result<()> {
        let Some(a) = self.adaptive_skin else {
            return Ok(());
        };
        let steps = self.steps.saturating_sub(a.window_steps);
        // Too short a window reads nothing.
        if steps < a.rule.window() {
            return Ok(());
        }
        let mut word = self.device.read(&self.state.skin_state)?;
        let rebuilds = word[REBUILDS].wrapping_sub(a.window_rebuilds);
        let most = self.search.take_most_listed()?;
        let room = skin_room(self.spec.contact_capacity, most, self.skin(), a.reach);
        let Some(next) =
            a.rule
                .next_skin(self.skin(), a.min_skin, steps, u64::from(rebuilds), room)
        else {
            return Ok(());
        };
        if next != self.skin() {
            self.search.set_skin(next);
            // The lists stand for the skin they were built with: build them with this one now.
            word[DUE] = 1;
            self.device.write(&mut self.state.skin_state, &word)?;
        }
        self.adaptive_skin = Some(SkinAdaptation {
            window_steps: self.steps,
            window_rebuilds: word[REBUILDS],
            ..a
        });
        Ok(())
    }
}
