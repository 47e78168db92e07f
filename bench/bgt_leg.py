"""
The actuated leg (MODEL.md sections 3-4) in BondGraphTools, built, derived and simulated.

Runs inside bench/.venv-bgt (BondGraphTools 0.4.6, scikits.odes 2.7.0, sympy 1.12); imports
nothing of this project. ``python bench/bgt_leg.py --duration 10 --i1 1 --i2 0.5`` prints one
JSON object: the time of each phase and the sampled link velocities and knee-spring deflection.

The graph is ours element for element: per link Sf(i) -> 0_elec [R_sh] -> 1_coil [R_m] ->
GY(mu) -> 1_rotor [I_m] -> 0_coupling [R(b)] -> 1_link [I_w], and a 0-junction with the knee
spring C(1/K_1) between the two link junctions, its flow w1 - w2. BondGraphTools has no
integrating flow sensor, so the link angles are not states there; the comparison uses the
link angular velocities (momentum / I_w) and the knee deflection, which both tools integrate.
"""

import argparse
import json
import sys
import time

T0 = time.perf_counter()

import BondGraphTools as bgt  # noqa: E402 (import time is measured from T0)
import numpy as np  # noqa: E402

LEG = {'C_m': 10.0, 'I_m': 1.0, 'I_w': 5.0, 'K_1': 10.0, 'R_m': 0.1,
       'b1': 1.0e8, 'b2': 1.0e7, 'mu1': 0.7, 'mu2': 1.95}


def build(p: dict) -> tuple[object, dict]:
    """Return the leg's BondGraph and the names of the components the output is read from."""
    model = bgt.new(name='leg')
    names = {}

    def new(kind, name, **value):
        comp = bgt.new(kind, name=name, **value)
        bgt.add(model, comp)
        return comp

    links = []
    for k, (mu, b) in enumerate(((p['mu1'], p['b1']), (p['mu2'], p['b2'])), start=1):
        source = new('Sf', f'source{k}')
        elec = new('0', f'elec{k}')
        shunt = new('R', f'shunt{k}', value=1.0 / p['C_m'])
        coil = new('1', f'coil{k}')
        armature = new('R', f'armature{k}', value=p['R_m'])
        # BondGraphTools' gyrator is e_1 = -r f_0, e_0 = r f_1 (power in at both ports): the
        # modulus -mu gives ours, e_rotor = mu i, so the links turn the same way in both tools.
        motor = new('GY', f'motor{k}', value=-mu)
        rotor = new('1', f'rotor{k}')
        rotor_inertia = new('I', f'rotor_inertia{k}', value=p['I_m'])
        coupling = new('0', f'coupling{k}')
        damper = new('R', f'damper{k}', value=b)
        link = new('1', f'link{k}')
        link_inertia = new('I', f'link_inertia{k}', value=p['I_w'])
        bgt.connect(source, elec)
        bgt.connect(elec, shunt)
        bgt.connect(elec, coil)
        bgt.connect(coil, armature)
        bgt.connect(coil, (motor, 0))
        bgt.connect((motor, 1), rotor)
        bgt.connect(rotor, rotor_inertia)
        bgt.connect(rotor, coupling)
        bgt.connect(coupling, damper)
        bgt.connect(coupling, link)
        bgt.connect(link, link_inertia)
        names[f'link_inertia{k}'] = link_inertia
        names[f'source{k}'] = source
        links.append(link)
    knee = new('0', 'knee')
    spring = new('C', 'knee_spring', value=1.0 / p['K_1'])
    bgt.connect(links[0], knee)
    bgt.connect(knee, spring)
    bgt.connect(knee, links[1])
    names['knee_spring'] = spring
    return model, names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='bgt_leg')
    ap.add_argument('--duration', type=float, default=10.0)
    ap.add_argument('--dt', type=float, default=0.01, help='output sample period, s')
    ap.add_argument('--i1', type=float, default=1.0, help='link1 motor current, A')
    ap.add_argument('--i2', type=float, default=0.5, help='link2 motor current, A')
    ap.add_argument('--b1', type=float, default=LEG['b1'], help='link1 coupling damping')
    ap.add_argument('--b2', type=float, default=LEG['b2'], help='link2 coupling damping')
    args = ap.parse_args(argv)
    t_import = time.perf_counter()
    params = dict(LEG, b1=args.b1, b2=args.b2)
    out = {'tool': 'BondGraphTools', 'version': bgt.version, 'b1': args.b1, 'b2': args.b2,
           'i1': args.i1, 'i2': args.i2, 'duration_s': args.duration,
           'import_s': t_import - T0, 'error': None}
    model, names = build(params)
    t_build = time.perf_counter()
    out['build_s'] = t_build - t_import
    relations = model.constitutive_relations
    t_derive = time.perf_counter()
    out['derive_s'] = t_derive - t_build
    out['n_states'] = len(model.state_vars)
    out['n_relations'] = len(relations)
    states = {f'x_{i}': (comp.name, var) for i, (comp, var) in
              enumerate(model.state_vars.values())}
    controls = {key: comp.name for key, (comp, _) in model.control_vars.items()}
    out['states'] = states
    out['controls'] = controls
    # The source's relation is f_0 + f = 0 with the port's power positive inwards: a current
    # i delivered into the graph is f = i on the component (its port flow is -i).
    currents = {'source1': args.i1, 'source2': args.i2}
    control_values = {key: currents[name] for key, name in controls.items()}
    x0 = [0.0] * len(model.state_vars)
    try:
        t, x = bgt.simulate(model, timespan=[0.0, args.duration], x0=x0, dt=args.dt,
                            control_vars=control_values)
    except Exception as exc:  # the tool's own failure is the measurement
        out['error'] = f'{type(exc).__name__}: {exc}'
        out['simulate_s'] = time.perf_counter() - t_derive
        print(json.dumps(out))
        return 0
    out['simulate_s'] = time.perf_counter() - t_derive
    x = np.asarray(x)
    out['finite'] = bool(np.isfinite(x).all())
    index = {comp_var: int(k[2:]) for k, comp_var in states.items()}
    series = {'t': np.asarray(t).ravel().tolist()}
    for k in (1, 2):
        col = index[(f'link_inertia{k}', 'p_0')]
        series[f'omega{k}'] = (x[:, col] / params['I_w']).tolist()
    series['knee_q'] = x[:, index[('knee_spring', 'q_0')]].tolist()
    out['series'] = series
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
