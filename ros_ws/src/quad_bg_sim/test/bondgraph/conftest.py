"""Textbook bond graphs shared by the engine tests (the ``textbook`` fixture)."""

import sys
import types

import pytest

from quad_bg_sim.bondgraph import BondGraph


@pytest.fixture
def textbook() -> types.ModuleType:
    """Return this module, whose functions build the textbook graphs."""
    return sys.modules[__name__]


def mass_spring_damper(m: float = 2.0, k: float = 50.0, b: float = 3.0) -> BondGraph:
    """Build Se(F) on a 1-junction with I(m), C(1/k), R(b): m x'' + b x' + k x = F."""
    g = BondGraph('msd')
    g.parameter('m', m)
    g.parameter('k', k)
    g.parameter('b', b)
    g.add_input('F')
    g.add('Se', 'force', effort='F')
    g.add('1', 'v')
    g.add('I', 'mass', inertia='m')
    g.add('C', 'spring', k='k')
    g.add('R', 'damper', r='b')
    for head in ('mass', 'spring', 'damper'):
        g.connect('v', head)
    g.connect('force', 'v')
    return g


def rc(r: float = 2.0, c: float = 0.5, q0: float = 1.0) -> BondGraph:
    """Build a charged capacitor discharging through a resistor (a 1-junction loop)."""
    g = BondGraph('rc')
    g.parameter('R', r)
    g.parameter('Cap', c)
    g.add('C', 'cap', c='Cap', initial=q0)
    g.add('1', 'loop')
    g.add('R', 'res', r='R')
    g.connect('cap', 'loop')
    g.connect('loop', 'res')
    return g


def rl(r: float = 4.0, ind: float = 0.5) -> BondGraph:
    """Build a voltage step on a series R-L circuit."""
    g = BondGraph('rl')
    g.parameter('R', r)
    g.parameter('L', ind)
    g.add_input('V')
    g.add('Se', 'src', effort='V')
    g.add('1', 'loop')
    g.add('R', 'res', r='R')
    g.add('I', 'coil', inertia='L')
    for head in ('res', 'coil'):
        g.connect('loop', head)
    g.connect('src', 'loop')
    return g


def dc_motor(r: float = 1.0, ind: float = 0.5, k: float = 0.1, j: float = 0.01,
             b: float = 0.001) -> BondGraph:
    """Build a DC motor on a voltage source: electrical 1-junction, GY, mechanical 1-junction."""
    g = BondGraph('motor')
    for name, value in (('R', r), ('L', ind), ('k', k), ('J', j), ('b', b)):
        g.parameter(name, value)
    g.add_input('V')
    g.add('Se', 'src', effort='V')
    g.add('1', 'coil_current')
    g.add('R', 'armature', r='R')
    g.add('I', 'coil', inertia='L')
    g.add('GY', 'gy', modulus='k')
    g.add('1', 'shaft')
    g.add('I', 'rotor', inertia='J')
    g.add('R', 'friction', r='b')
    g.add('Df', 'speed', integral='angle')
    for tail, head in [('src', 'coil_current'), ('coil_current', 'armature'),
                       ('coil_current', 'coil'), ('coil_current', 'gy'), ('gy', 'shaft'),
                       ('shaft', 'rotor'), ('shaft', 'friction'), ('shaft', 'speed')]:
        g.connect(tail, head)
    return g


def oscillator(m: float = 1.5, k: float = 20.0, x0: float = 0.1) -> BondGraph:
    """Build an undamped mass-spring oscillator displaced by x0."""
    g = BondGraph('oscillator')
    g.parameter('m', m)
    g.parameter('k', k)
    g.add('1', 'v')
    g.add('I', 'mass', inertia='m')
    g.add('C', 'spring', k='k', initial=x0)
    g.connect('v', 'mass')
    g.connect('v', 'spring')
    return g


def current_driven_resistors(r1: float = 0.1, r2: float = 0.3) -> BondGraph:
    """Build Sf into a shunt R1 in parallel with R2 in series with a gyrator and a rotor.

    The two resistors meet with no storage between them: a linear algebraic loop.
    """
    g = BondGraph('shunt')
    g.parameter('R1', r1)
    g.parameter('R2', r2)
    g.parameter('mu', 0.7)
    g.parameter('J', 2.0)
    g.add_input('i')
    g.add('Sf', 'src', flow='i')
    g.add('0', 'node')
    g.add('R', 'shunt', r='R1')
    g.add('1', 'branch')
    g.add('R', 'series', r='R2')
    g.add('GY', 'motor', modulus='mu')
    g.add('1', 'shaft')
    g.add('I', 'rotor', inertia='J')
    for tail, head in [('src', 'node'), ('node', 'shunt'), ('node', 'branch'),
                       ('branch', 'series'), ('branch', 'motor'), ('motor', 'shaft'),
                       ('shaft', 'rotor')]:
        g.connect(tail, head)
    return g
