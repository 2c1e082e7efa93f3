"""Physics: MuJoCo-Warp substeps of every world, double-buffered Newton states, solver bookkeeping.

:class:`Physics` is the stage: it owns the solver, the two Newton states it alternates between,
the control, the contact buffers MuJoCo-Warp's ``CONTACT_F`` observable fills on the last substep
of a control step, and the overflow counts. MuJoCo-Warp's overflow bitmask is read after every
substep on the device: capacity bits are counted as overflows (and still printed by MuJoCo-Warp),
the iteration-limit bits (solver / line search stopped at their limit) are counted separately and
not printed. The solver iterations each world took are histogrammed on the device too, per world and
substep and as the largest over the worlds of each substep: MuJoCo-Warp's captured solver loop runs
until its last world converges, so that maximum is what a substep costs on a GPU
(:meth:`Physics.iteration_stats`).
"""

from __future__ import annotations

import warp as wp

__all__ = ["SOLVER_LIMIT_BITS", "Physics", "accumulate_overflow", "estimate_capacities", "expand_world_mask",
           "fold_substep_max", "iteration_summary"]

# MuJoCo-Warp OverflowType bits: ITERATIONS (1 << 9) and LS_ITERATIONS (1 << 10) say the solver
# stopped at its iteration limit, a convergence note; every other bit is a capacity overflow
# (contacts or constraint rows dropped).
SOLVER_LIMIT_BITS = (1 << 9) | (1 << 10)
_SOLVER_LIMIT = wp.constant(SOLVER_LIMIT_BITS)


@wp.kernel(enable_backward=False)
def accumulate_overflow(
    overflow: wp.array[wp.int32],  # [world_count] MuJoCo-Warp's per-world overflow bitmask of the substep
    niter: wp.array[wp.int32],  # [world_count] solver iterations each world took in the substep
    substep: int,
    # output
    overflow_count: wp.array[wp.int32],  # [2] (world, substep) pairs: [0] capacity overflow, [1] iteration limit
    iter_hist: wp.array[wp.int32],  # [iterations + 1] (world, substep) pairs by iterations taken
    substep_max: wp.array[wp.int32],  # [substeps] largest iterations of any world, this control step
):
    world = wp.tid()
    bits = overflow[world]
    if (bits & ~_SOLVER_LIMIT) != 0:
        wp.atomic_add(overflow_count, 0, 1)
    if (bits & _SOLVER_LIMIT) != 0:
        wp.atomic_add(overflow_count, 1, 1)
    n = wp.clamp(niter[world], 0, iter_hist.shape[0] - 1)
    wp.atomic_add(iter_hist, n, 1)
    wp.atomic_max(substep_max, substep, n)


@wp.kernel(enable_backward=False)
def fold_substep_max(
    substep_max: wp.array[wp.int32],  # [substeps] from accumulate_overflow; zeroed here after reading
    # output
    max_hist: wp.array[wp.int32],  # [iterations + 1] substeps by the largest iterations of any world
):
    s = wp.tid()
    wp.atomic_add(max_hist, substep_max[s], 1)
    substep_max[s] = 0


def iteration_summary(iter_hist, max_hist) -> dict:
    """Mean solver iterations per (world, substep) and per substep's slowest world, from the histograms."""
    import numpy as np

    out = {}
    for key, h in (("world", np.asarray(iter_hist, dtype=np.int64)), ("substep_max", np.asarray(max_hist, dtype=np.int64))):
        n = int(h.sum())
        out[f"{key}_mean"] = float((h * np.arange(h.size)).sum() / n) if n else float("nan")
        out[f"{key}_hist"] = h.tolist()
    out["substeps"] = int(np.asarray(max_hist).sum())
    return out


@wp.kernel(enable_backward=False)
def expand_world_mask(
    world_mask: wp.array[wp.bool],  # [world_count]
    owner_world: wp.array[wp.int32],  # [n] world of each entry; None: entry i is world i (extra entries False)
    # output
    out: wp.array[wp.bool],  # [n]
):
    """Per-articulation (or world_count + 1) mask from a per-world mask."""
    i = wp.tid()
    if owner_world:
        w = owner_world[i]
        out[i] = w >= 0 and world_mask[w]
    else:
        out[i] = i < world_mask.shape[0] and world_mask[wp.min(i, world_mask.shape[0] - 1)]


def estimate_capacities(model, world_count: int) -> tuple[int, int]:
    """(nconmax, njmax) per world from the scene's shapes: an upper bound for normal operation.

    Each colliding shape can touch the ground (box, cylinder, convex: 4 points; capsule 2;
    sphere 1); the gripper's boxes can each hold a full box-box manifold (8) on the object;
    plus 8 for robot-object collisions. Rows: 4 per contact (pyramidal, condim 3), one per
    joint limit, 6 for the kinematic-base weld, and slack.
    """
    import newton

    types = model.shape_type.numpy()
    world = model.shape_world.numpy()
    flags = model.shape_flags.numpy()
    per_type = {int(newton.GeoType.BOX): 4, int(newton.GeoType.CYLINDER): 4, int(newton.GeoType.CAPSULE): 2,
                int(newton.GeoType.SPHERE): 1, int(newton.GeoType.CONVEX_MESH): 4, int(newton.GeoType.MESH): 4}
    mine = (world == 0) & (flags & int(newton.ShapeFlags.COLLIDE_SHAPES) != 0) & \
        (types != int(newton.GeoType.PLANE))
    ground = int(sum(per_type.get(int(t), 4) for t in types[mine]))
    ncon = ground + 3 * 8 + 8
    dofs = model.joint_dof_count // world_count
    njmax = 4 * ncon + dofs + 6 + 16
    return ncon, njmax


class Physics:
    """The physics stage: ``substeps`` MuJoCo-Warp steps of ``sim_dt`` per control step.

    Args:
        model: the Newton model of every world; ``solver`` config (``robotmover.config.SolverConfig``).
        world_count: worlds; ``control_dt`` the control period [s].
    """

    def __init__(self, model, solver, world_count: int, control_dt: float, device):
        import newton

        nconmax, njmax = estimate_capacities(model, world_count)
        self.nconmax, self.njmax = solver.nconmax or nconmax, solver.njmax or njmax
        self.solver = S = newton.solvers.SolverMuJoCo(
            model, njmax=self.njmax, nconmax=self.nconmax, iterations=solver.iterations,
            ls_iterations=solver.ls_iterations, cone=solver.cone, integrator=solver.integrator,
            impratio=solver.impratio, enable_multiccd=solver.multiccd, solver=solver.solver,
            tolerance=solver.tolerance, ls_tolerance=solver.ls_tolerance)
        # Iteration limits are counted (overflow_count[1]), not printed; capacity overflows are
        # counted and still printed by MuJoCo-Warp.
        S.mjw_model.opt.warn_overflow = int(S.mjw_model.opt.warn_overflow) & ~SOLVER_LIMIT_BITS
        self.contacts = newton.Contacts(S.get_max_contact_count(), 0, device=device)
        self.obs_last = S.observables({S.ObservableKind.CONTACT_F, S.ObservableKind.QFRC_ACTUATOR,
                                       S.ObservableKind.OVERFLOW}, contacts=self.contacts)
        self.obs_sub = S.observables({S.ObservableKind.OVERFLOW})
        self.model = model
        self.state0, self.state1 = model.state(), model.state()
        self.control = model.control()
        self.substeps = solver.substeps
        self.sim_dt = control_dt / solver.substeps
        self.overflow_count = wp.zeros(2, dtype=wp.int32, device=device)
        self.iter_hist = wp.zeros(solver.iterations + 1, dtype=wp.int32, device=device)
        self.iter_max_hist = wp.zeros(solver.iterations + 1, dtype=wp.int32, device=device)
        self._substep_max = wp.zeros(solver.substeps, dtype=wp.int32, device=device)
        self.reset_mask_ext = wp.zeros(world_count + 1, dtype=wp.bool, device=device)  # solver.reset's size
        self.art_mask = wp.zeros(model.articulation_count, dtype=wp.bool, device=device)
        self.world_count, self.device = world_count, device

    @property
    def contact_force(self):
        """[contact capacity] spatial force on shape 0 of each contact row, from the last substep."""
        return self.obs_last.contact_f

    @property
    def joint_torque(self):
        """[world_count * dof_count] actuator torques of the last substep [N m]."""
        return self.obs_last.qfrc_actuator

    def launch(self, move_base=None):
        """Step every world ``substeps`` times; ``move_base(joint_q, joint_qd, dt)`` runs before each
        substep (SD's kinematic base). ``state0`` is the same object before and after."""
        for s in range(self.substeps):
            if move_base is not None:
                move_base(self.state0.joint_q, self.state0.joint_qd, self.sim_dt)
            obs = self.obs_last if s == self.substeps - 1 else self.obs_sub
            self.solver.step(self.state0, self.state1, self.control, self.contacts, self.sim_dt, observables=obs)
            wp.launch(accumulate_overflow, dim=self.world_count, device=self.device,
                      inputs=[obs.overflow, self.solver.mjw_data.solver_niter, s],
                      outputs=[self.overflow_count, self.iter_hist, self._substep_max])
            self.state0, self.state1 = self.state1, self.state0
        wp.launch(fold_substep_max, dim=self.substeps, device=self.device, inputs=[self._substep_max],
                  outputs=[self.iter_max_hist])
        if self.substeps % 2 == 1:  # keep the graph's buffers where they started
            self.state1.assign(self.state0)
            self.state0, self.state1 = self.state1, self.state0

    def iteration_stats(self) -> dict:
        """Solver iterations since the counters were last zeroed (a host read): the mean per (world,
        substep), the mean of each substep's slowest world (what a captured GPU substep runs), and both
        histograms (index = iterations)."""
        return iteration_summary(self.iter_hist.numpy(), self.iter_max_hist.numpy())

    def clear_counters(self) -> None:
        """Zero the overflow and iteration counters."""
        for a in (self.overflow_count, self.iter_hist, self.iter_max_hist):
            a.zero_()

    def reset(self, mask, *, exact_mass: bool):
        """Hand the worlds in ``mask`` (whose state and object masses a reset just wrote) to the solver.

        ``exact_mass``: also recompute MuJoCo's derived mass constants (``ResetConfig.mass_constants``).
        """
        import newton

        m = self.model
        if exact_mass:
            self.solver.notify_model_changed(newton.ModelFlags.BODY_INERTIAL_PROPERTIES
                                             | newton.ModelFlags.SHAPE_PROPERTIES)
        else:  # MuJoCo's mass, COM and inertia only (see ResetConfig.mass_constants)
            self.solver._update_model_inertial_properties()
            self.solver.notify_model_changed(newton.ModelFlags.SHAPE_PROPERTIES)
        wp.launch(expand_world_mask, dim=m.articulation_count, device=self.device,
                  inputs=[mask, m.articulation_world], outputs=[self.art_mask])
        wp.launch(expand_world_mask, dim=self.world_count + 1, device=self.device, inputs=[mask, None],
                  outputs=[self.reset_mask_ext])
        self.solver.reset(self.state0, self.reset_mask_ext, flags=0)
        newton.eval_fk(m, self.state0.joint_q, self.state0.joint_qd, self.state0, mask=self.art_mask)
