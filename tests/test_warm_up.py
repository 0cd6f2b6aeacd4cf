"""``skidsteer warm-up``: every compiled kernel, in the one specialisation the commands use."""

from observer import alarms
from observer import identification as ident
from skidsteer.cli import main
from skidsteer.run import control_sample
from skidsteer.run.batch import simulate_batch
from skidsteer.run.simulation import simulate
from skidsteer.run.warm_up import KERNELS, warm_up


def test_warm_up_compiles_the_specialisation_every_run_uses():
    done = warm_up()
    assert [name for name, _ in done] == [name for name, _ in KERNELS]
    sample = list(control_sample._control_sample.signatures)
    assert len(sample) == 1
    assert len(ident._simulate_compiled.signatures) == 1
    assert len(alarms._alarm_compiled.signatures) == 1
    # a machine, a fleet on threads, either controller, a transport delay: no other
    simulate("hold", payload_kg=0.0)
    simulate("hold", payload_kg=100.0, overrides={"control.transport_delay_s": 0.012})
    simulate_batch("lower-fast", [0.0, 200.0, 400.0, 600.0], controller="predictive", threads=2)
    assert list(control_sample._control_sample.signatures) == sample


def test_warm_up_command_lists_each_kernel(capsys):
    assert main(["warm-up"]) == 0
    out = capsys.readouterr().out
    for name, _ in KERNELS:
        assert name in out
    assert main(["warm-up", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
