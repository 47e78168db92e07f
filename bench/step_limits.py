"""
Measure each model's physics-step and control-period limits (quad_bg_sim/config/step_limits.yaml).

For every model (its default gait, the default integrator), runs of DURATION simulated seconds
over a grid of physics steps (control period = max(step, 2 ms)) and of control periods (step
1 ms). A run is *stable* when it completes with every quantity finite, every link angle within
pi rad of the vertical (a leg that swings over its hip has diverged) and an energy-balance
error below 0.5 (half the energy that went through the plant unaccounted for). Its accuracy is
the metrics' ``energy_balance_rel``. Prints one JSON line per run.

    python bench/step_limits.py > /tmp/step_limits.jsonl
    python bench/step_limits.py --duration 10 --steps 0.012 0.014 --periods 0.012 -- quad

(``--steps``/``--periods`` replace the grids; the models come last.)
"""

import argparse
import json
import math
import sys

from quad_bg_sim.analysis.metrics import compute_metrics
from quad_bg_sim.models import MODELS
from quad_bg_sim.plant import SimulationError
from quad_bg_sim.runner import run, RunConfig

DURATION = 4.0
STEPS = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 4e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1)
PERIODS = (1e-3, 2e-3, 4e-3, 5e-3, 1e-2, 2e-2, 5e-2, 0.1)


def measure(model: str, step: float, period: float, duration: float = DURATION) -> dict:
    out = {'model': model, 'step': step, 'control_period': period}
    try:
        m = compute_metrics(run(RunConfig(model=model, duration=duration, physics_step=step,
                                          control_period=period)))
    except (SimulationError, ArithmeticError, ValueError) as exc:
        return {**out, 'stable': False, 'failure': str(exc)[:120]}
    angles = list(m['max_angle_rad'].values()) + list(m['min_angle_rad'].values())
    finite = all(math.isfinite(a) for a in angles) and math.isfinite(m['energy_balance_rel'])
    bounded = finite and max(abs(a) for a in angles) < math.pi
    out.update(energy_balance_rel=m['energy_balance_rel'], max_abs_angle=max(
        abs(a) for a in angles), distance_x_m=m.get('distance_x_m'),
        stable=bool(bounded and m['energy_balance_rel'] < 0.5))
    return out


def main() -> int:
    p = argparse.ArgumentParser(description='Measure the step and control-period limits.')
    p.add_argument('--duration', type=float, default=DURATION)
    p.add_argument('--steps', type=float, nargs='*', default=STEPS)
    p.add_argument('--periods', type=float, nargs='*', default=PERIODS)
    p.add_argument('models', nargs='*', default=list(MODELS))
    args = p.parse_args()
    for model in args.models:
        for step in args.steps:
            print(json.dumps(measure(model, step, max(step, 2e-3), args.duration)), flush=True)
        for period in args.periods:
            print(json.dumps(measure(model, 1e-3, period, args.duration)), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
