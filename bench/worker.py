"""
Measured child process: the offline runner's loop with the time inside ``Plant.step`` counted.

``python -m bench.worker --model quad --gait trot --duration 10`` prints one JSON object:
``import_s`` (the project's modules), ``setup_s`` (model, equations, generated code, plant),
``loop_s`` (the whole control loop, as ``RunRecord.meta['wall_s']``), ``step_s`` (inside
``Plant.step`` alone), ``control_s`` (the controller: gait schedule and servo), ``record_s``
(``StateSampler.observe`` and ``RunRecord.store``), the work counters, and ``kernel``: ``'c'`` when
the plant has the model's C kernel, ``'python'`` when it runs the generated Python programs
(``--python`` forces them, as ``Plant(native=False)``; so do ``QUAD_BG_SIM_NATIVE=0`` and a kernel
that could not be built); ``native_solver`` says whether the integrator itself steps in C (the
Rosenbrock methods; the reference methods are scipy's). The loop is quad_bg_sim.runner.run's, line
for line, so ``loop_s`` is comparable with ``simulate``'s ``wall_s``; it exists for what the runner
has no hook for: the time of each part, a constant-reference "gait" (quad3d) and the trajectory
file the accuracy suite compares.

``--gait stand`` holds every joint at a constant reference (``--angle``, 0.1047 rad: the
standing pose of test_spatial.py) instead of running a gait schedule. ``--save FILE.npz`` keeps
the sampled trajectory (t, joint angles, body state) for the accuracy suite.
"""

import argparse
import json
import sys
import time

T_START = time.perf_counter()

import numpy as np  # noqa: E402 (the import time is measured from T_START)

STAND = 'stand'
STAND_ANGLE = 0.1047


class ConstantCurrents:
    """Open loop: the same motor currents at every control instant (reference zero)."""

    def __init__(self, currents: list[float]) -> None:
        self.currents = np.asarray(currents, dtype=float)
        self.ref = np.zeros_like(self.currents)

    def command(self, t: float, theta: np.ndarray, omega: np.ndarray):
        """Return a zero reference (angles and rates) and the constant currents."""
        return self.ref, self.ref, self.currents


class StandController:
    """Hold every joint at one constant reference angle with the model's joint servo."""

    def __init__(self, servo, n_joints: int, angle: float) -> None:
        self.servo = servo
        self.ref = np.full(n_joints, angle)
        self.zeros = np.zeros(n_joints)

    def command(self, t: float, theta: np.ndarray, omega: np.ndarray):
        """Return the constant reference (angles and rates) and the servo currents that hold it."""
        return self.ref, self.zeros, self.servo.currents(theta, omega, self.ref, self.zeros,
                                                         self.zeros)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='python -m bench.worker', description=__doc__.split('\n')[1])
    p.add_argument('--model', required=True)
    p.add_argument('--gait', default=None, help=f"gait name, or '{STAND}'")
    p.add_argument('--currents', type=float, nargs='+', default=None,
                   help='open loop: these constant motor currents, A (joint order)')
    p.add_argument('--set', nargs='+', default=[], metavar='NAME=VALUE',
                   help='parameter overrides, as simulate --set')
    p.add_argument('--angle', type=float, default=STAND_ANGLE, help='stand reference, rad')
    p.add_argument('--duration', type=float, default=10.0)
    p.add_argument('--step', type=float, default=1e-3)
    p.add_argument('--control-period', type=float, default=2e-3)
    p.add_argument('--method', default='ros2')
    p.add_argument('--rtol', type=float, default=None, help='reference methods only')
    p.add_argument('--atol', type=float, default=None, help='reference methods only')
    p.add_argument('--no-record', action='store_true',
                   help='skip the per-sample record (plant and controller only)')
    p.add_argument('--python', action='store_true',
                   help='step on the generated Python programs, not the C kernel')
    p.add_argument('--save', default=None, help='write the trajectory to this .npz file')
    return p


class Session:
    """One prepared run: the model, its controller and plant, ready for :meth:`loop`."""

    def __init__(self, args: argparse.Namespace) -> None:
        from quad_gait.controller import GaitController, servo_builder
        from quad_gait.gaits import resolve_gait
        from quad_gait.servo import load_servo
        from quad_bg_sim.analysis.run_record import RunRecord
        from quad_bg_sim.models import build_model
        from quad_bg_sim.observation import StateSampler
        from quad_bg_sim.plant import Plant
        self.t_import = time.perf_counter()
        from quad_bg_sim.cli.common import parse_assignments
        self.args = args
        model = build_model(args.model, overrides=parse_assignments(args.set))
        if args.currents is not None:
            if len(args.currents) != len(model.joints):
                raise SystemExit(f'--currents: {model.name} has {len(model.joints)} joints')
            controller = ConstantCurrents(args.currents)
            self.gait_name = 'constant_currents'
        elif args.gait == STAND:
            controller = StandController(load_servo(model.name, model.joints),
                                         len(model.joints), args.angle)
            self.gait_name = STAND
        else:
            gait, _ = resolve_gait(args.gait or None, model.name, model.legs)
            controller = GaitController(gait, servo_builder(model.name), joints=model.joints)
            self.gait_name = gait.name
        options = {k: v for k, v in (('rtol', args.rtol), ('atol', args.atol)) if v is not None}
        zeros = np.zeros(len(model.joints))
        start = controller.command(0.0, zeros, zeros)[0]
        self.plant = Plant(model, physics_step=args.step, method=args.method, initial_angles=start,
                           solver_options=options, native=not args.python)
        self.model, self.controller = model, controller
        self.sampler = StateSampler(self.plant, plant_powers=True)
        self.n_sub = int(round(args.control_period / args.step))
        self.n_control = int(round(args.duration / args.control_period))
        self.record = RunRecord.empty(model, self.gait_name if model.walking else None,
                                      self.n_control + 1, self.plant.power_names)
        self.t_setup = time.perf_counter()
        self.loop_s = self.step_s = self.control_s = self.record_s = 0.0
        self.samples = 0
        self.error: str | None = None

    def loop(self) -> None:
        """
        Run the control loop of quad_bg_sim.runner.run, timing its three parts.

        The clock reads (six per control period, about 0.3 µs in all) are the only addition
        to the runner's loop.
        """
        from quad_bg_sim.plant import SimulationError
        plant, controller, record = self.plant, self.controller, self.record
        walking, no_record, n_sub = self.model.walking, self.args.no_record, self.n_sub
        period = self.args.control_period
        clock = time.perf_counter
        step_s = control_s = record_s = 0.0
        wall = clock()
        k = 0
        try:
            for k in range(self.n_control + 1):
                # Exact control instants, as the runner (and the nodes' stamps) use.
                t = round(k * period, 9)
                c0 = clock()
                theta, omega = plant.joint_positions(), plant.joint_velocities()
                ref, _, currents = controller.command(t, theta, omega)
                r0 = clock()
                if no_record:
                    record.t[k] = t
                    record.theta[k] = theta
                    record.omega[k] = omega
                    if walking:
                        record.body[k] = plant.body_state()
                        record.stance[k] = [c.stance for c in plant.contacts.values()]
                else:
                    record.store(k, self.sampler.observe(plant), ref, currents, t)
                r1 = clock()
                control_s += r0 - c0
                record_s += r1 - r0
                if k == self.n_control:
                    break
                plant.set_currents(currents)
                s0 = clock()
                plant.step(n_sub)
                step_s += clock() - s0
        except (SimulationError, FloatingPointError, ValueError) as exc:
            self.error = str(exc)
        self.loop_s = clock() - wall
        self.step_s, self.control_s, self.record_s = step_s, control_s, record_s
        self.samples = k + 1

    def summary(self) -> dict:
        """Return the figures of the run as a JSON-ready dict."""
        args, plant = self.args, self.plant
        solver = plant.solver
        return {
            'model': self.model.name, 'gait': self.gait_name, 'method': args.method,
            'step': args.step, 'control_period_s': args.control_period,
            'duration_s': args.duration, 'simulated_s': float(plant.t),
            'error': self.error, 'import_s': self.t_import - T_START,
            'setup_s': self.t_setup - self.t_import, 'loop_s': self.loop_s,
            'step_s': self.step_s, 'control_s': self.control_s, 'record_s': self.record_s,
            'kernel': 'python' if plant.native is None else 'c',
            'native_solver': solver.kernel is not None,
            'physics_steps': int(round(plant.t / args.step)),
            'n_states': len(plant.equations.states), 'nfev': solver.nfev,
            'njev': solver.njev, 'nlu': solver.nlu, 'contact_switches': plant.contact_switches,
        }

    def save(self, path: str) -> None:
        """Write the sampled trajectory (t, theta, body) to an .npz file."""
        n, r = self.samples, self.record
        np.savez(path, t=r.t[:n], theta=r.theta[:n], omega=r.omega[:n], body=r.body[:n],
                 stance=r.stance[:n],
                 walking=self.model.walking)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """Parse the worker's command line."""
    return _parser().parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    session = Session(parse_args(argv))
    session.loop()
    if session.args.save:
        session.save(session.args.save)
    print(json.dumps(session.summary()))
    return 0


if __name__ == '__main__':
    sys.exit(main())
