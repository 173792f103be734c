//! One time step: half kick and drift, wall motion, the skin lists rebuilt when needed (contact
//! search, wall candidates, histories carried over), forces, half kick. Kernels only: nothing is
//! read back, and whether the lists are rebuilt is decided on the device.

use std::mem::swap;

use crate::cl::launch::{Arg, DeclaredKernel};
use crate::error::{DemError, Result};
use crate::solver::Simulation;

/// The displacement since the lists were built, as a fraction of the skin, past which they are
/// rebuilt: half the skin less a margin of 2 % for the rounding of positions
/// ([`crate::MIN_SKIN_OVER_RADIUS`]).
pub(crate) const REBUILD_FRACTION: f64 = 0.49;

impl Simulation {
    pub(crate) fn launch(
        &self,
        kernel: &DeclaredKernel,
        args: &[Arg<'_>],
        global: usize,
    ) -> Result<()> {
        self.launcher.launch(kernel, args, global as u64)
    }

    /// The arguments of the wall lists' save and remap kernels (walls with friction): the
    /// compact wall lists (`cur_*`) and the saved ones (`prev_*`).
    fn wall_list_arg(&self, name: &str) -> Option<Arg<'_>> {
        let w = self.state.walls.as_ref()?;
        let previous = w.previous_lists.as_ref()?;
        Some(match name {
            "prev_start" => Arg::buf(&previous.starts),
            "prev_ids" => Arg::buf(&previous.ids),
            "prev_hist" => w.history_prev.as_ref()?.arg(),
            "cur_start" => Arg::buf(&w.lists.starts),
            "cur_ids" => Arg::buf(&w.lists.ids),
            "cur_hist" | "history" => w.history.as_ref()?.arg(),
            _ => return self.solver_arg(name, false),
        })
    }

    /// The buffers and values every solver kernel may take, by parameter name (those of the
    /// wall motion's and the body force's time, and the wall lists' history remap, aside).
    pub(crate) fn solver_arg(&self, name: &str, spring: bool) -> Option<Arg<'_>> {
        let s = &self.state;
        let p = self.precision();
        let real = |v: f64| Some(Arg::real(p, v));
        // Lengths compared with positions (`pos` on the device: f64 in mixed mode).
        let length = |v: f64| Some(Arg::real(p.position(), v));
        let w = s.walls.as_ref();
        let mesh = w.and_then(|w| w.meshes.as_ref());
        match name {
            "pos_radius" => Some(s.positions.arg()),
            "vel_inv_mass" => Some(s.velocities.arg()),
            "omega_inv_inertia" => s.omegas.as_ref().map(|b| b.arg()),
            // The forces kernels read the last forces and write the next ones (the wall kernel
            // adds its contacts to what the pair kernel wrote there).
            "force_prev" => Some(s.forces.arg()),
            "force" => Some(s.forces_next.arg()),
            "torque_prev" => s.torques.as_ref().map(|b| b.arg()),
            "torque" => s.torques_next.as_ref().map(|b| b.arg()),
            "material" => Some(Arg::buf(&s.material)),
            "n" => Some(Arg::U32(self.n)),
            "n_materials" => Some(Arg::U32(self.frame.materials.len() as u32)),
            "pair_table" => Some(s.pair_table.arg()),
            "gx" => real(self.frame.gravity[0]),
            "gy" => real(self.frame.gravity[1]),
            "gz" => real(self.frame.gravity[2]),
            "dt" => real(self.dt),
            "spring_dt" => real(if spring { self.dt } else { 0.0 }),
            "step" => Some(Arg::U32(
                u32::try_from(self.steps + u64::from(spring)).unwrap_or(u32::MAX),
            )),
            "max_overlap" => real(self.max_overlap),
            "max_speed" => real(self.max_speed),
            "guards" => Some(Arg::buf(self.search.guards())),
            "contact_start" => Some(Arg::buf(&self.search.lists().starts)),
            "contact_ids" => Some(Arg::buf(&self.search.lists().ids)),
            "spring_start" => s.springs.as_ref().map(|p| Arg::buf(&p.start)),
            "spring_prev_start" => s.springs.as_ref().map(|p| Arg::buf(&p.prev_start)),
            "spring_prev_partner" => s.springs.as_ref().map(|p| Arg::buf(&p.prev_partner)),
            "partner_slot" => s.springs.as_ref().map(|p| Arg::buf(&p.partner_slot)),
            "springs_a" => s.springs.as_ref().map(|p| p.a.arg()),
            "springs_b" => s.springs.as_ref().map(|p| p.b.arg()),
            "spring_storage" => s.springs.as_ref().map(|p| Arg::U32(p.a.len() as u32)),
            "touched" => s.touched.as_ref().map(Arg::buf),
            // Without renumbering the remaps never read the order (REORDERED stays 0): any
            // buffer stands in.
            "reorder" => Some(Arg::buf(
                s.reorder.as_ref().map_or(&s.skin_state, |r| &r.order),
            )),
            "wall_geom" => w.map(|w| w.geometry.arg()),
            "wall_info" => w.map(|w| Arg::buf(&w.info)),
            "n_loose" => w.map(|w| Arg::U32(w.loose as u32)),
            "body_offset" => w.map(|w| w.offsets.arg()),
            "body_velocity" => w.map(|w| w.velocities.arg()),
            "n_bodies" => w.map(|w| Arg::U32(w.bodies as u32)),
            "n_wall_materials" => w.map(|w| Arg::U32(w.materials as u32)),
            "wall_pair_table" => w.map(|w| w.pair_table.arg()),
            "wall_start" => w.map(|w| Arg::buf(&w.lists.starts)),
            "wall_ids" => w.map(|w| Arg::buf(&w.lists.ids)),
            "wall_history" => w.and_then(|w| w.history.as_ref()).map(|h| h.arg()),
            "mesh_origin_cell" => mesh.map(|m| m.origin_cell.arg()),
            "mesh_dims" => mesh.map(|m| Arg::buf(&m.dims)),
            "mesh_body" => mesh.map(|m| Arg::buf(&m.body)),
            "n_meshes" => mesh.map(|m| Arg::U32(m.count as u32)),
            "mesh_cell_start" => mesh.map(|m| Arg::buf(&m.cell_start)),
            "mesh_cell_items" => mesh.map(|m| Arg::buf(&m.cell_items)),
            "reference" => Some(s.reference.arg()),
            "body_reference" => w.map(|w| w.reference.arg()),
            "rebuild" => Some(Arg::buf(&s.skin_state)),
            "skin" => length(self.skin()),
            // A little under half the skin, for the rounding of positions; with no skin the
            // lists are rebuilt every step instead.
            "trigger" => length(if self.skin() > 0.0 {
                REBUILD_FRACTION * self.skin()
            } else {
                f64::INFINITY
            }),
            "always" => Some(Arg::U32(u32::from(self.skin() == 0.0))),
            "stepping" => Some(Arg::U32(u32::from(spring))),
            _ => None,
        }
    }

    /// The integration kernels' arguments: they read the forces at the current positions.
    fn integration_arg(&self, name: &str) -> Option<Arg<'_>> {
        match name {
            "force" => Some(self.state.forces.arg()),
            "torque" => self.state.torques.as_ref().map(|b| b.arg()),
            _ => self.solver_arg(name, false),
        }
    }

    /// The skin lists, rebuilt on the device when a particle or a wall has moved far enough
    /// (every kernel of a rebuild returns at once otherwise): the lists saved as the previous
    /// ones, the contact search, the wall candidates, the springs carried over, the reference
    /// positions; then the forces at the current positions over the lists, and the rebuild
    /// word's end of the evaluation (the spring buffers exchanged).
    /// `spring`: whether this evaluation belongs to a step (the tangential springs move by
    /// dt × the half-step sliding velocity) or stands alone (time 0, restart: they do not move).
    pub(crate) fn contacts_and_forces(&mut self, spring: bool) -> Result<()> {
        self.contacts_and_forces_saving(spring, true)?;
        if !spring {
            // An evaluation of its own (time 0, a restart): lists that outgrew their storage
            // are grown and the evaluation finished here (a step's, by `check`).
            while let Some(needed) = self.frozen_entries()? {
                self.grow_lists(needed)?;
                self.contacts_and_forces_saving(false, false)?;
            }
        }
        Ok(())
    }

    /// [`Simulation::contacts_and_forces`]; `save`: whether a rebuild first saves the lists as
    /// the previous ones (not when a frozen evaluation is finished: they were saved before it).
    pub(crate) fn contacts_and_forces_saving(&mut self, spring: bool, save: bool) -> Result<()> {
        if save && spring {
            self.renumber_if_due()?;
        }
        self.build_lists(spring, save)?;
        let forces = &self.kernels.forces;
        let args = forces.args(|name| self.forces_arg(name, spring))?;
        self.launch(forces, &args, self.n as usize)?;
        if let Some(walls) = &self.kernels.wall_forces {
            let args = walls.args(|name| self.forces_arg(name, spring))?;
            self.launch(walls, &args, self.n as usize)?;
        }
        self.end_evaluation(spring)?;
        let s = &mut self.state;
        swap(&mut s.forces, &mut s.forces_next);
        swap(&mut s.torques, &mut s.torques_next);
        Ok(())
    }

    /// The forces kernels' arguments: those of every solver kernel and the time of the
    /// positions the forces belong to (for a DSL body force).
    pub(crate) fn forces_arg(&self, name: &str, spring: bool) -> Option<Arg<'_>> {
        match name {
            "time" => {
                let time = if spring {
                    self.time + self.dt
                } else {
                    self.time
                };
                Some(Arg::real(self.precision(), time))
            }
            _ => self.solver_arg(name, spring),
        }
    }

    /// The rebuild word's end of an evaluation, after its forces (the spring buffers exchanged).
    pub(crate) fn end_evaluation(&self, spring: bool) -> Result<()> {
        let end = &self.kernels.end_rebuild;
        self.launch(end, &end.args(|name| self.solver_arg(name, spring))?, 1)
    }

    /// The skin lists of an evaluation, rebuilt on the device when due (see
    /// [`Simulation::contacts_and_forces`]), before its forces.
    pub(crate) fn build_lists(&mut self, spring: bool, save: bool) -> Result<()> {
        let n = self.n as usize;
        let k = &self.kernels;
        if save {
            if let Some(save) = &k.save_contacts {
                // One work item per particle and one for the total.
                self.launch(
                    save,
                    &save.args(|name| self.solver_arg(name, spring))?,
                    n + 1,
                )?;
            }
            if let Some(save) = &k.save_walls {
                let items = self.storage_of(true).max(n + 1);
                self.launch(save, &save.args(|name| self.wall_list_arg(name))?, items)?;
            }
        }
        // The search reads the rebuild word too; it writes the lists the forces read.
        let state = &self.state;
        self.search
            .run_gated(&state.positions, Some(&state.skin_state))?;
        if let (Some(count), Some(fill), Some(w)) = (&k.count_walls, &k.fill_walls, &state.walls) {
            self.launch(count, &count.args(|name| self.solver_arg(name, spring))?, n)?;
            // Each particle's first entry, by the contact search's prefix sum.
            self.search
                .scan_gated(&w.lists.starts, n as u64 + 1, &state.skin_state)?;
            let args = fill.args(|name| match name {
                "storage" => Some(Arg::U32(w.lists.storage() as u32)),
                _ => self.solver_arg(name, spring),
            })?;
            self.launch(fill, &args, n)?;
        }
        if let (Some(count), Some(remap), Some(springs)) =
            (&k.count_springs, &k.remap_springs, &state.springs)
        {
            self.launch(count, &count.args(|name| self.solver_arg(name, spring))?, n)?;
            // Each particle's first owned spring, by the contact search's prefix sum.
            self.search
                .scan_gated(&springs.start, n as u64 + 1, &state.skin_state)?;
            self.launch(remap, &remap.args(|name| self.solver_arg(name, spring))?, n)?;
        }
        if let Some(remap) = &k.remap_walls {
            self.launch(remap, &remap.args(|name| self.wall_list_arg(name))?, n)?;
        }
        let mark = &k.mark_built;
        self.launch(mark, &mark.args(|name| self.solver_arg(name, spring))?, n)
    }

    /// With a wall motion: the bodies' velocities at the current time, without moving them (the
    /// move kernel with dt = 0), for the force evaluation at the start or at a restart.
    pub(crate) fn prescribe_wall_velocities(&mut self) -> Result<()> {
        if self.spec.features.wall_motion.is_none() {
            return Ok(());
        }
        self.move_walls(0.0, self.time)
    }

    /// Moves the wall bodies by `dt` (with a wall motion, at its velocity at `time`).
    fn move_walls(&self, dt: f64, time: f64) -> Result<()> {
        if let (Some(w), Some(k)) = (&self.state.walls, &self.kernels.move_walls) {
            let p = self.precision();
            let args = k.args(|name| match name {
                "dt" => Some(Arg::real(p, dt)),
                "time" => Some(Arg::real(p, time)),
                _ => self.solver_arg(name, false),
            })?;
            self.launch(k, &args, w.bodies)?;
        }
        Ok(())
    }

    /// Advances one time step (kernels only; no transfer).
    ///
    /// # Errors
    /// An enqueue failure; after one, the step is incomplete and every later step and
    /// checkpoint is [`DemError::IncompleteStep`]. Overflows are found by [`Simulation::check`].
    pub fn step(&mut self) -> Result<()> {
        self.require_whole_step()?;
        // Marked until every kernel of the step is enqueued.
        self.incomplete = Some(self.steps + 1);
        self.enqueue_step()?;
        self.incomplete = None;
        Ok(())
    }

    /// [`DemError::IncompleteStep`] when a step failed part-way; [`DemError::InvalidInput`]
    /// while a split step is in progress.
    pub(crate) fn require_whole_step(&self) -> Result<()> {
        self.refuse_during_split("step")?;
        match self.incomplete {
            Some(step) => Err(DemError::IncompleteStep { step }),
            None => Ok(()),
        }
    }

    fn enqueue_step(&mut self) -> Result<()> {
        self.launch_integration(&self.kernels.kick_drift)?;
        self.enqueue_step_after_drift()?;
        self.finish_step()
    }

    /// A step's wall motion and forces, after its half kick and drift.
    fn enqueue_step_after_drift(&mut self) -> Result<()> {
        self.move_walls_in_step()?;
        self.contacts_and_forces(true)
    }

    /// A step's wall motion: by dt, at the velocity of the middle of the step (the offset
    /// advances by the midpoint rule).
    pub(crate) fn move_walls_in_step(&self) -> Result<()> {
        self.move_walls(self.dt, self.time + 0.5 * self.dt)
    }

    /// Launches an integration kernel over the particles.
    pub(crate) fn launch_integration(&self, kernel: &DeclaredKernel) -> Result<()> {
        let args = kernel.args(|name| self.integration_arg(name))?;
        self.launch(kernel, &args, self.n as usize)
    }

    /// The step's last half kick, and the step counted.
    pub(crate) fn finish_step(&mut self) -> Result<()> {
        self.launch_integration(&self.kernels.kick)?;
        self.count_step();
        Ok(())
    }

    fn count_step(&mut self) {
        self.steps += 1;
        self.set_time_from_steps();
    }

    /// The simulated time of the step count.
    pub(crate) fn set_time_from_steps(&mut self) {
        let (t0, s0) = self.time_origin;
        self.time = t0 + (self.steps as f64 - s0 as f64) * self.dt;
    }

    /// Advances `count` steps, then checks the guards. Between two of its steps the last half
    /// kick of the first and the half kick and drift of the second are one kernel, with the
    /// arithmetic of the two: the states are those of `count` calls of [`Simulation::step`],
    /// bit for bit.
    ///
    /// # Errors
    /// As [`Simulation::step`] and [`Simulation::check`].
    pub fn run(&mut self, count: u64) -> Result<()> {
        self.require_whole_step()?;
        if count > 0 {
            // Marked until every kernel is enqueued: between the steps the state is in the
            // middle of the next one.
            self.incomplete = Some(self.steps + 1);
            self.launch_integration(&self.kernels.kick_drift)?;
            for step in 1..=count {
                self.incomplete = Some(self.steps + 1);
                self.enqueue_step_after_drift()?;
                let k = if step == count {
                    &self.kernels.kick
                } else {
                    &self.kernels.kick_kick_drift
                };
                self.launch_integration(k)?;
                self.count_step();
            }
            self.incomplete = None;
        }
        self.check()
    }
}
