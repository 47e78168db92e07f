"""
A small bond-graph engine: build a graph, derive its state equations, integrate them.

The three rooms are separate modules: :mod:`.graph` (elements, bonds, parameters) and
:mod:`.loader` (the same from YAML), :mod:`.causality` and :mod:`.equations` (sequential causality
assignment, state equations in the energy variables, generated straight-line code), and
:mod:`.integrate` (fixed-step stiff steppers and a scipy reference). :mod:`.export` prints the
equations and draws the graph.
"""

from .graph import BondGraph, BondGraphError, ELEMENT_KINDS

__all__ = ['BondGraph', 'BondGraphError', 'ELEMENT_KINDS']
