"""Validation of the identification on hidden plants (docs/identification.md, the tests).

Each hidden plant is this project's truth with parameters the identification does not know
(bulk modulus, seal friction, tau_p, line volume, payload). Its "measured" log is a simulated
run with the realistic sensors, written as a machine's CSV with foreign column names and units
(psi, mm, percent of V_max, ms), read back through :func:`skidsteer.records.logs.import_log`, and
identified. The exact model is the plant's own parameters (m_eq: the truth's mean over the
log). Run ``python -m skidsteer.studies.id_validation`` for the tables of the report.
"""

from __future__ import annotations

import csv
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hydraulics.cylinder import chamber_volumes
from observer.identification import (
    PARAMETER_NAMES,
    IdentifiedModel,
    exact_values,
    identify,
    model_overrides,
)
from observer.replay import replay
from skidsteer.records.logs import PSI_PA
from skidsteer.run.params import RunParams
from skidsteer.run.sensors import sensor_overrides


@dataclass(frozen=True)
class HiddenPlant:
    name: str
    bulk: float  # factors on the nominal values
    friction: float
    tau_p_s: float
    line: float
    payload_kg: float

    def overrides(self) -> dict[str, float]:
        h = RunParams().hydraulics
        fr = h.friction
        return {
            "hydraulics.bulk_modulus_pa": h.bulk_modulus_pa * self.bulk,
            "hydraulics.friction.coulomb_n": fr.coulomb_n * self.friction,
            "hydraulics.friction.breakaway_n": fr.breakaway_n * self.friction,
            "hydraulics.friction.viscous_n_s_m": fr.viscous_n_s_m * self.friction,
            "hydraulics.pump.tau_s": self.tau_p_s,
            "hydraulics.cylinder.line_volume_m3": h.cylinder.line_volume_m3 * self.line,
        }


#: Five plants spanning the validation's ranges (K +-20 %, friction +-30 %, tau_p 25-40 ms, line
#: volume +-30 %); the payload is what the identification log carries, unknown to the fit.
PLANTS = (
    HiddenPlant("P1", 0.8, 1.3, 0.025, 0.7, 400.0),
    HiddenPlant("P2", 1.2, 0.7, 0.040, 1.3, 500.0),
    HiddenPlant("P3", 1.0, 1.0, 0.033, 1.0, 300.0),
    HiddenPlant("P4", 0.9, 1.2, 0.028, 1.3, 600.0),
    HiddenPlant("P5", 1.1, 0.8, 0.037, 0.7, 450.0),
)


def random_plants(count: int, seed: int) -> list[HiddenPlant]:
    """``count`` plants drawn uniformly from the validation's ranges (K +-20 %, friction +-30 %,
    tau_p 25-40 ms, line volume +-30 %; payload 300-600 kg in 100 kg steps): plants the
    tests were not written on."""
    rng = np.random.default_rng(seed)
    return [
        HiddenPlant(
            f"R{i + 1}",
            float(rng.uniform(0.8, 1.2)),
            float(rng.uniform(0.7, 1.3)),
            float(rng.uniform(0.025, 0.040)),
            float(rng.uniform(0.7, 1.3)),
            float(rng.choice([300.0, 400.0, 500.0, 600.0])),
        )
        for i in range(count)
    ]


ID_SCENARIO = "lift-lower"  # lift and lower a load at 50-60 % joystick
HELD_OUT_SCENARIO = "raise-lower"


def simulate_plant(plant: HiddenPlant, scenario: str, payload_kg: float, seed: int):
    from skidsteer.run.simulation import simulate

    return simulate(
        scenario,
        payload_kg=payload_kg,
        overrides=sensor_overrides("realistic"),
        seed=seed,
        plant_overrides=plant.overrides(),
    )


MAP_TOML = """[log]
time_column = "time_ms"
time_unit = "ms"

[signals.p_a_pa]
column = "PA_psi"
unit = "psi"

[signals.p_b_pa]
column = "PB_psi"
unit = "psi"

[signals.disp_m3]
column = "swash_pct"
unit = "percent"

[signals.disp_cmd_m3]
column = "swash_cmd_pct"
unit = "percent"

[signals.x_m]
column = "stroke_mm"
unit = "mm"

[signals.operator_cmd]
column = "joystick_pct"
unit = "percent"
"""


def write_machine_csv(run: Any, path: Path) -> None:
    """The run's measured signals as a machine logger would write them (foreign names and
    units, 200 Hz, 6-7 significant digits)."""
    o, b = run.observer, run.boom
    v_max = run.params.hydraulics.pump.displacement_max_m3
    joy = b["operator_cmd"][np.searchsorted(b["t_s"], o["t_s"])]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "time_ms",
                "PA_psi",
                "PB_psi",
                "swash_pct",
                "swash_cmd_pct",
                "stroke_mm",
                "joystick_pct",
            ]
        )
        for k in range(len(o["t_s"])):
            w.writerow(
                [
                    f"{o['t_s'][k] * 1e3:.4f}",
                    f"{o['p_a_meas_pa'][k] / PSI_PA:.5f}",
                    f"{o['p_b_meas_pa'][k] / PSI_PA:.5f}",
                    f"{100 * o['disp_meas_m3'][k] / v_max:.6f}",
                    f"{100 * o['disp_applied_m3'][k] / v_max:.6f}",
                    f"{o['x_meas_m'][k] * 1e3:.5f}",
                    f"{100 * joy[k]:.5f}",
                ]
            )


def import_run(run: Any, workdir: Path, name: str):
    """(recording path, MeasuredLog) of ``run`` through CSV and ``import``."""
    from skidsteer.records.logs import import_log, measured_log
    from skidsteer.records.recording import read_recording
    from skidsteer.records.run_file import decode_metadata

    log_csv = workdir / f"{name}.csv"
    map_path = workdir / "map.toml"
    map_path.write_text(MAP_TOML)
    write_machine_csv(run, log_csv)
    rec_path = workdir / f"{name}.mcap"
    import_log(log_csv, map_path, rec_path)
    rec = read_recording(rec_path)
    return rec_path, measured_log(rec, decode_metadata(rec.metadata))


def hidden_values(plant: HiddenPlant, run: Any, model: IdentifiedModel) -> dict[str, float]:
    """The plant's truth in the model's terms. K: the bulk modulus that, on the model's
    nominal volumes of Eq. 7-8 at the log's piston positions (the fit's volumes), gives the
    plant's mean cap-side stiffness K_eff(p_A) / V_A over the log (the truth's chamber
    volumes, its line volume and dead volume, and the oil's entrained air at p_A); m_eq: the
    truth's mean over the log; c_v, tau_p, K_Li: the plant's."""
    from hydraulics.fluid import effective_bulk_modulus

    rp = RunParams()
    plant_h = rp.with_overrides(plant.overrides()).hydraulics
    nominal = rp.hydraulics.cylinder
    x = np.asarray(run.boom["x_m"])
    vol_a, _ = chamber_volumes(x, plant_h.cylinder)
    k_a = effective_bulk_modulus(np.asarray(run.boom["p_a_pa"]), plant_h.fluid)
    model_vol_a = nominal.line_volume_m3 + nominal.piston_area_m2 * np.clip(x, 0.0, None)
    k_eff = float(np.mean(k_a / np.asarray(vol_a)) / np.mean(1.0 / model_vol_a))
    out = exact_values(plant_h, float(np.mean(run.boom["m_eq_kg"])))
    out["bulk_modulus_pa"] = k_eff
    return out


def prediction_rms_pa(log: Any, hydraulics: Any, values: dict[str, float], n: int) -> float:
    """RMS of the observer's n-step prediction of dp against the measured dp n samples later
    (Eq. 19-23 with the model ``values`` on the machine specification ``hydraulics``)."""
    rp = RunParams(hydraulics=hydraulics).with_overrides(
        {**model_overrides(values), "observer.horizon_steps": float(n)}
    )
    y = np.column_stack([log.disp_m3, log.p_a_pa, log.p_b_pa])
    o = replay(rp.hydraulics, rp.observer, log.t_s, y, log.u_m3)
    dp = log.p_a_pa - log.p_b_pa
    err = o["dp_pred_pa"][:-n] - dp[n:]
    return float(np.sqrt(np.mean(err**2)))


def observer_score(run: Any, hydraulics: Any, values: dict[str, float]) -> dict[str, Any]:
    """The observer (default settings) with the model ``values`` over a run's measurements,
    scored against the run's truth."""
    from observer.alarms import measurement_noise_std, observer_prediction_sigma_pa
    from observer.predictive import PredictiveObserver
    from skidsteer.run.scoring import score_arrays

    rp = run.params.with_overrides({})
    rp = RunParams(hydraulics=hydraulics, sensors=rp.sensors, observer=rp.observer).with_overrides(
        model_overrides(values)
    )
    o = run.observer
    s = rp.sensors
    noise = measurement_noise_std(
        s.pressure_noise_pa, s.displacement_noise_m3, s.pressure_quantum_pa
    )
    sigma = observer_prediction_sigma_pa(PredictiveObserver(rp.hydraulics, rp.observer), noise)
    y = np.column_stack([o["disp_meas_m3"], o["p_a_meas_pa"], o["p_b_meas_pa"]])
    r = replay(rp.hydraulics, rp.observer, o["t_s"], y, o["disp_applied_m3"], None, None, sigma)
    obs = {**o, **r, "horizon_s": np.full(len(o["t_s"]), rp.observer.horizon_s)}
    sc = score_arrays(run.boom, obs, params=rp)
    return sc["observer"]


def validate_plant(plant: HiddenPlant, seed: int = 1) -> dict[str, Any]:
    """Identify one hidden plant and compare with its exact model (see the module doc)."""
    rp = RunParams()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        run_id = simulate_plant(plant, ID_SCENARIO, plant.payload_kg, seed)
        _, log_id = import_run(run_id, work, "identification")
        model = identify(log_id, rp.hydraulics, source=f"{plant.name} {ID_SCENARIO}")
        run_ho = simulate_plant(plant, HELD_OUT_SCENARIO, plant.payload_kg, seed + 100)
        _, log_ho = import_run(run_ho, work, "held_out")
    hidden = hidden_values(plant, run_id, model)
    plant_h = rp.with_overrides(plant.overrides()).hydraulics
    exact_ho = exact_values(plant_h, float(np.mean(run_ho.boom["m_eq_kg"])))
    pred = {}
    for n in (1, 6):
        pred[n] = {
            "identified": prediction_rms_pa(log_ho, rp.hydraulics, model.values, n),
            "exact": prediction_rms_pa(log_ho, plant_h, exact_ho, n),
        }
    leads = {}
    for scenario, payload in (
        ("lower-fast", 0.0),
        ("lower-fast", 75.0),
        ("lower-fast", 400.0),
        ("lower-slow", 0.0),
    ):
        run = simulate_plant(plant, scenario, payload, seed + 200)
        exact = exact_values(plant_h, float(np.mean(run.boom["m_eq_kg"])))
        leads[(scenario, payload)] = {
            "identified": observer_score(run, rp.hydraulics, model.values),
            "exact": observer_score(run, plant_h, exact),
            "duration_s": float(run.boom["t_s"][-1]),
        }
    return {"plant": plant, "model": model, "hidden": hidden, "prediction": pred, "leads": leads}


def _fmt(k: str, v: float) -> str:
    scale = {
        "bulk_modulus_pa": (1e-9, "GPa"),
        "m_eq_kg": (1e-3, "t"),
        "c_v_n_s_m": (1e-3, "kN s/m"),
        "tau_p_s": (1e3, "ms"),
        "k_li_m3_s_pa": (1e12, "e-12 m^3/(s Pa)"),
    }[k]
    return f"{v * scale[0]:.3g}"


def report(results: list[dict[str, Any]]) -> str:
    """The markdown tables of docs/identification.md."""
    lines = [
        "| plant | K factor | friction | tau_p | line volume | payload |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        p = r["plant"]
        lines.append(
            f"| {p.name} | {p.bulk:.2f} | {p.friction:.2f} | {1e3 * p.tau_p_s:.0f} ms | "
            f"{p.line:.2f} | {p.payload_kg:g} kg |"
        )
    lines += [
        "",
        "| plant | parameter | hidden | identified +- SE | z | excited |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in results:
        m, h = r["model"], r["hidden"]
        for k in PARAMETER_NAMES:
            se = m.standard_errors[k]
            if m.excited[k]:
                fitted = f"{_fmt(k, m.values[k])} +- {_fmt(k, se)}"
                z = f"{(m.values[k] - h[k]) / se:+.1f}" if se > 0 else "-"
            else:  # held at the specification: no standard error
                fitted, z = f"{_fmt(k, m.values[k])} (held)", "-"
            lines.append(
                f"| {r['plant'].name} | {k} | {_fmt(k, h[k])} | {fitted} | {z} | "
                f"{'yes' if m.excited[k] else 'no'} |"
            )
    lines += [
        "",
        "| plant | 1-step RMS id / exact [bar] | ratio | 6-step RMS id / exact [bar] | ratio |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in results:
        p1, p6 = r["prediction"][1], r["prediction"][6]
        lines.append(
            f"| {r['plant'].name} | {p1['identified'] / 1e5:.2f} / {p1['exact'] / 1e5:.2f} | "
            f"{p1['identified'] / p1['exact']:.2f} | {p6['identified'] / 1e5:.2f} / "
            f"{p6['exact'] / 1e5:.2f} | {p6['identified'] / p6['exact']:.2f} |"
        )
    lines += [
        "",
        "| plant | run | first lead id / exact [ms] | missed id / exact | false alarms "
        "id / exact |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in results:
        for (sc, pay), d in r["leads"].items():
            i, e = d["identified"], d["exact"]

            def first(s: dict[str, Any]) -> str:
                return "/".join(f"{1e3 * x:.0f}" for x in s["first_lead_s"]) or "-"

            lines.append(
                f"| {r['plant'].name} | {sc} {pay:g} kg | {first(i)} / {first(e)} | "
                f"{i['missed']} / {e['missed']} | {i['false_alarms']} / {e['false_alarms']} |"
            )
    return "\n".join(lines)


#: The worked example's machine (docs/examples): plant P4, its logs as a logger writes them.
EXAMPLE_PLANT = PLANTS[3]
EXAMPLE_LOGS = {
    "machine.csv": (ID_SCENARIO, EXAMPLE_PLANT.payload_kg),
    "lowering.csv": (HELD_OUT_SCENARIO, 0.0),
    "empty.csv": (ID_SCENARIO, 0.0),
}


def write_example(directory: Path) -> list[Path]:
    """The worked example's files: ``map.toml`` and the "measured" logs of
    :data:`EXAMPLE_PLANT` (realistic sensors; a loaded lift and lower to identify on, an empty
    raise and fast lowering to observe, and the empty bucket's lift and lower)."""
    directory.mkdir(parents=True, exist_ok=True)
    written = [directory / "map.toml"]
    written[0].write_text(MAP_TOML)
    for seed, (name, (scenario, payload_kg)) in enumerate(EXAMPLE_LOGS.items(), start=1):
        write_machine_csv(
            simulate_plant(EXAMPLE_PLANT, scenario, payload_kg, seed), directory / name
        )
        written.append(directory / name)
    return written


def main(argv: list[str] | None = None) -> None:
    """``python -m skidsteer.studies.id_validation [--random N [--seed S]] [--example DIR]``: the
    report's tables for the five plants of the tests, or for N plants drawn from the
    validation's ranges; ``--example`` writes the worked example's files instead."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m skidsteer.studies.id_validation")
    ap.add_argument("--random", type=int, default=0, help="N plants drawn from the ranges")
    ap.add_argument("--seed", type=int, default=2027, help="seed of the draw")
    ap.add_argument("--example", metavar="DIR", help="write the worked example's map and logs")
    args = ap.parse_args(argv)
    if args.example:
        print("\n".join(str(p) for p in write_example(Path(args.example))))
        return
    plants = random_plants(args.random, args.seed) if args.random > 0 else list(PLANTS)
    print(report([validate_plant(p) for p in plants]))


if __name__ == "__main__":
    main()
