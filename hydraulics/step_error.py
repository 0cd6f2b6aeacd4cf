"""How well one circuit step solved its own equations: the tolerance it is held to.

The circuit's step (:func:`hydraulics.circuit.linearly_implicit_step`) is a linearly-implicit
Euler step: it solves the backward-Euler oil balance Delta m = h g(end of step) with g
linearised at the step's start, (I - h J) Delta m = h g(start). Where g is smooth over the
step that is all backward Euler needs; where a valve snaps open or a pilot piston crosses its
stroke within the step, the linearisation misses what g does at the end, and the step lands
on a state that does not balance its own flows. The step measures that: the residual
r = h g(end) - Delta m of the backward-Euler equations at the state it reached, taken
through the same factored (I - h J), is the correction one Newton iteration would make,
delta = (I - h J)^-1 r: the error of the linearisation, in each state's unit (the
linearly-implicit step's error against backward Euler; the filter (I - h J)^-1 keeps a stiff
mode that the step resolves from counting as an error).

A step whose correction exceeds the tolerance below (pressures, and the relief openings in
their pressure unit; pilot-piston travel in full lifts) is taken again in sub-steps
(:data:`hydraulics.circuit.REFINE_SUBSTEPS`, then as many again), each held to the same
tolerance; a step that misses it even then is reported (:class:`StepToleranceParams`), and a
run refuses its results rather than give a number that depends on its step.
"""

from __future__ import annotations

from dataclasses import dataclass

from hydraulics.parameters import Parameters, param


@dataclass(frozen=True)
class StepToleranceParams(Parameters):
    """The local tolerance of the circuit's step (dotted names ``hydraulics.step.*``)."""

    pressure_tolerance_pa: float = param(
        2e5,
        "Pa",
        "chosen: the Newton correction a step may leave in any pressure (and relief opening); "
        "2 bar, the observer alarm's hysteresis",
        gt=1.0,
        le=1e7,
    )
    lift_tolerance: float = param(
        0.1,
        "full lifts",
        "chosen: the Newton correction a step may leave in a pilot piston's travel, a tenth "
        "of its stroke",
        gt=1e-6,
        le=10.0,
    )
