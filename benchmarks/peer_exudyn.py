"""A peer for the speed figures: EXUDYN's hydraulic actuator, a one-arm boom.

    python benchmarks/peer_exudyn.py [--duration-s 3.0]     # needs `pip install exudyn`

Built after EXUDYN's own hydraulic actuator examples (a rigid arm on a revolute joint to the
ground, lifted by ``HydraulicActuatorSimple``: two chamber pressures as a GenericODE1 node, a
valve per chamber between supply and tank, its opening set before every step by a position
controller in a pre-step user function), written here with this project's magnitudes: an arm of
2 m and 600 kg, a 63.5 mm bore, 210 bar supply, 1 ms steps by EXUDYN's default implicit
integrator (generalised-alpha with modified Newton), the actuator damped by 100 kN s/m (less
and the proportional valve loop rings from supply to tank and the steps fail). The setpoint
lowers the arm over the run, as lower-fast does. A much simpler circuit than this project's (no
pump, no check valves, no charge circuit, no entrained air, linear valves); the figure is its
wall time per simulated second.
"""

from __future__ import annotations

import argparse
import math
import time


def exudyn_s_per_simulated_s(duration_s: float = 3.0, step_s: float = 1e-3) -> float:
    import exudyn as exu
    from exudyn.itemInterface import (
        LoadForceVector,
        MarkerBodyPosition,
        NodeGenericODE1,
        NodeRigidBody2D,
        ObjectConnectorHydraulicActuatorSimple,
        ObjectGround,
        ObjectJointRevolute2D,
        ObjectRigidBody2D,
    )

    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    length, mass, g = 2.0, 600.0, 9.81
    ground = mbs.AddObject(ObjectGround(referencePosition=[0.0, 0.0, 0.0]))
    node = mbs.AddNode(NodeRigidBody2D(referenceCoordinates=[0.5 * length, 0.0, 0.0]))
    arm = mbs.AddObject(
        ObjectRigidBody2D(mass=mass, inertia=mass * length**2 / 12.0, nodeNumber=node)
    )
    pivot = mbs.AddMarker(MarkerBodyPosition(bodyNumber=arm, localPosition=[-0.5 * length, 0, 0]))
    centre = mbs.AddMarker(MarkerBodyPosition(bodyNumber=arm, localPosition=[0.0, 0.0, 0.0]))
    origin = mbs.AddMarker(MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))
    mbs.AddObject(ObjectJointRevolute2D(markerNumbers=[origin, pivot]))
    mbs.AddLoad(LoadForceVector(markerNumber=centre, loadVector=[0.0, -mass * g, 0.0]))

    base = mbs.AddMarker(MarkerBodyPosition(bodyNumber=ground, localPosition=[0.3, -0.6, 0.0]))
    rod = mbs.AddMarker(MarkerBodyPosition(bodyNumber=arm, localPosition=[-0.2 * length, 0, 0]))
    closed = math.hypot(0.6 - 0.3, 0.6)  # the cylinder's length with the arm level
    area = math.pi * 0.0635**2 / 4.0
    hold = mass * g * 0.5 * length / (0.6 * 0.6 / closed) / area  # moments about the pivot
    pressures = mbs.AddNode(
        NodeGenericODE1(
            referenceCoordinates=[0.0, 0.0],
            initialCoordinates=[hold + 0.64 * 50e5, 50e5],
            numberOfODE1Coordinates=2,
        )
    )
    actuator = mbs.AddObject(
        ObjectConnectorHydraulicActuatorSimple(
            markerNumbers=[base, rod],
            nodeNumbers=[pressures],
            offsetLength=0.5 * closed,
            strokeLength=closed,
            chamberCrossSection0=area,
            chamberCrossSection1=0.64 * area,
            hoseVolume0=1e-3,
            hoseVolume1=1e-3,
            valveOpening0=0.0,
            valveOpening1=0.0,
            oilBulkModulus=1.2e9,
            actuatorDamping=1e5,  # the valve loop rings without it (steps fail)
            nominalFlow=5e-5,
            systemPressure=210e5,
            tankPressure=1e5,
            useChamberVolumeChange=True,
        )
    )

    def pre_step(mbs, t):
        length_now = mbs.GetObjectOutput(actuator, variableType=exu.OutputVariableType.Distance)
        target = closed - 0.05 * min(1.0, t / duration_s)  # lowering over the run
        opening = max(-1.0, min(1.0, 2.0 * (target - length_now)))
        mbs.SetObjectParameter(actuator, "valveOpening0", opening)
        mbs.SetObjectParameter(actuator, "valveOpening1", -opening)
        return True

    mbs.SetPreStepUserFunction(pre_step)
    mbs.Assemble()
    settings = exu.SimulationSettings()
    settings.timeIntegration.numberOfSteps = int(round(duration_s / step_s))
    settings.timeIntegration.endTime = duration_s
    settings.timeIntegration.verboseMode = 0
    newton = settings.timeIntegration.newton
    newton.useModifiedNewton = True
    newton.relativeTolerance = 1e-6
    newton.absoluteTolerance = 1e-10
    newton.numericalDifferentiation.minimumCoordinateSize = 1.0  # pressures of 1e6 Pa
    settings.timeIntegration.generalizedAlpha.spectralRadius = 0.5
    settings.solutionSettings.writeSolutionToFile = False
    t0 = time.perf_counter()
    exu.SolveDynamic(mbs, settings, showHints=False)
    return (time.perf_counter() - t0) / duration_s


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=3.0)
    args = ap.parse_args()
    print(f"EXUDYN: {exudyn_s_per_simulated_s(args.duration_s):.4f} s per simulated second")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
