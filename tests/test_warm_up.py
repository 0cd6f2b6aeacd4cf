"""``skidsteer warm-up``: every compiled kernel, in the one specialisation the commands use."""

from observer import alarms
from observer import identification as ident
from skidsteer.cli import main
from skidsteer.run import control_callback, control_sample
from skidsteer.run.batch import simulate_batch
from skidsteer.run.practitioners import PressurePI
from skidsteer.run.simulation import simulate
from skidsteer.run.warm_up import KERNELS, warm_up


def test_warm_up_compiles_the_specialisation_every_run_uses():
    done = warm_up()
    assert [name for name, _ in done] == [name for name, _ in KERNELS]
    # the run's sample runs inside MuJoCo's control callback (one C signature), compiled
    assert control_callback._callback is not None
    assert len(ident._simulate_compiled.signatures) == 1
    assert len(alarms._alarm_compiled.signatures) == 1
    # a machine, a fleet on threads, either controller, a transport delay: no other
    simulate("hold", payload_kg=0.0)
    simulate("hold", payload_kg=100.0, overrides={"control.transport_delay_s": 0.012})
    simulate_batch("lower-fast", [0.0, 200.0, 400.0, 600.0], controller="predictive", threads=2)
    # called from Python only by a controller of the interface, with the same types
    assert len(control_sample._control_sample.signatures) <= 1
    simulate("hold", controller=PressurePI())
    assert len(control_sample._control_sample.signatures) == 1


def test_warm_up_command_lists_each_kernel(capsys):
    assert main(["warm-up"]) == 0
    out = capsys.readouterr().out
    for name, _ in KERNELS:
        assert name in out
    assert main(["warm-up", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
