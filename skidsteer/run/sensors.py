"""Sensors: swash-plate displacement V, pressures p_A and p_B, cylinder position.

Optional white noise and quantisation from a seeded ``numpy.random.Generator``; zero by default
(ideal sensors), so that runs are exact unless noise is asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hydraulics.parameters import Parameters, param


@dataclass(frozen=True)
class SensorParams(Parameters):
    pressure_noise_pa: float = param(
        0.0,
        "Pa",
        "0 = ideal; realistic 0.5 bar (0.1 % of a 400 bar transducer, 1 sigma plus ripple)",
        ge=0.0,
        le=100e5,  # beyond it the transducer's 400 bar range holds noise only
    )
    displacement_noise_m3: float = param(
        0.0,
        "m^3/rev",
        "0 = ideal; realistic 0.2 cm^3/rev (0.7 % of V_max swash sensor)",
        ge=0.0,
        le=28e-6,  # the pump's whole displacement range: beyond it no reading is left
    )
    position_noise_m: float = param(
        0.0,
        "m",
        "0 = ideal; realistic 0.5 mm",
        ge=0.0,
        le=0.63,  # the cylinder's stroke
    )
    pressure_quantum_pa: float = param(
        0.0,
        "Pa",
        "0 = none; a 12-bit ADC on 400 bar gives 0.1 bar",
        ge=0.0,
        le=100e5,  # a 2-bit ADC on 400 bar
    )
    command_noise: float = param(
        0.0,
        "-",
        "0 = none; joystick noise (1 sigma, fraction of full scale), paper's named sensitivity",
        ge=0.0,
        le=0.5,
    )


#: Named sensor sets (``--sensors``, ``sensors = "..."`` in scenario files): overrides of the
#: ``sensors.*`` parameters. "realistic" is the set named in each parameter's source above.
SENSOR_PRESETS: dict[str, dict[str, float]] = {
    "ideal": {
        "sensors.pressure_noise_pa": 0.0,
        "sensors.displacement_noise_m3": 0.0,
        "sensors.position_noise_m": 0.0,
        "sensors.pressure_quantum_pa": 0.0,
    },
    "realistic": {
        "sensors.pressure_noise_pa": 0.5e5,
        "sensors.displacement_noise_m3": 0.2e-6,
        "sensors.position_noise_m": 0.5e-3,
        "sensors.pressure_quantum_pa": 0.1e5,
    },
}


def sensor_overrides(preset: str) -> dict[str, float]:
    """The ``sensors.*`` overrides of a named preset; ValueError naming the allowed ones."""
    try:
        return dict(SENSOR_PRESETS[preset])
    except (KeyError, TypeError):
        raise ValueError(
            f"sensors={preset!r}: allowed presets are {', '.join(SENSOR_PRESETS)}"
        ) from None


def preset_name(params: SensorParams) -> str:
    """The preset ``params`` are (measurement noise and quantum; command noise aside), or
    "custom"."""
    for name, values in SENSOR_PRESETS.items():
        if all(getattr(params, k.split(".", 1)[1]) == v for k, v in values.items()):
            return name
    return "custom"


def sensor_reading(disp_m3, p_a_pa, p_b_pa, x_m, n0, n1, n2, n3, c):
    """What the sensors read from the true values: white noise (standard normal draws n0..n3
    scaled by the noise levels) and the pressures quantised. ``c``:
    :meth:`SensorArray.constants`. Arrays or floats alike: numpy over machines here, compiled
    on floats by :mod:`skidsteer.run.control_sample` (the same operations, the same bits)."""
    noisy, disp_noise, p_noise, x_noise, quantum = c
    if noisy:
        disp_m3 = disp_m3 + disp_noise * n0
        p_a_pa = p_a_pa + p_noise * n1
        p_b_pa = p_b_pa + p_noise * n2
        x_m = x_m + x_noise * n3
    if quantum > 0.0:
        p_a_pa = np.rint(p_a_pa / quantum) * quantum
        p_b_pa = np.rint(p_b_pa / quantum) * quantum
    return disp_m3, p_a_pa, p_b_pa, x_m


class SensorArray:
    """The sensors of N machines over a run of ``n_samples`` control samples: y = (V, p_A,
    p_B) and x measured with the configured noise, and the joystick as the controller reads
    it. Machine i draws from its own generator, seeded with ``seeds[i]``; every draw is made
    up front, in the order a sensor sampling one value at a time draws them (per sample: the
    four measurement noises, then the joystick's), so a seed gives the same numbers however
    the run is batched."""

    def __init__(self, params: SensorParams, seeds: Sequence[int], n_samples: int) -> None:
        self.params = s = params
        self.noisy = bool(s.pressure_noise_pa or s.displacement_noise_m3 or s.position_noise_m)
        width = 4 * self.noisy + bool(s.command_noise)
        self.draws = np.stack(
            [np.random.default_rng(seed).standard_normal((n_samples, width)) for seed in seeds]
        )  # (N, n_samples, width)

    def constants(self) -> tuple[float, ...]:
        """The numbers :func:`sensor_reading` reads, in its order."""
        s = self.params
        return (
            float(self.noisy),
            s.displacement_noise_m3,
            s.pressure_noise_pa,
            s.position_noise_m,
            s.pressure_quantum_pa,
        )

    def measure(
        self, k: int, disp_m3: np.ndarray, p_a_pa: np.ndarray, p_b_pa: np.ndarray, x_m: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The measurements of sample ``k`` from the true values (N,) of every machine."""
        n = self.draws[:, k] if self.noisy else np.zeros((len(self.draws), 4))
        return sensor_reading(
            disp_m3, p_a_pa, p_b_pa, x_m, n[:, 0], n[:, 1], n[:, 2], n[:, 3], self.constants()
        )

    def joystick(self, k: int | slice, u: np.ndarray) -> np.ndarray:
        """The joystick of sample(s) ``k`` as the controller reads it: noisy if asked, limited
        to [-1, 1]; ``u`` (N,) or one value for all (noise-free), or for a slice of samples
        (n,) or (N, n)."""
        c = self.params.command_noise
        if c:
            u = u + c * self.draws[:, k, -1]
        return np.minimum(np.maximum(u, -1.0), 1.0)
