"""A run through the rig bridge that stops early (Ctrl-C, an error, the job's stop) is disarmed before teardown.

The bridge and the emulated target as processes (:func:`tail_bringup.recorded_run.record_run`, ``rig =
"emulator"``); the run is interrupted by a KeyboardInterrupt from its ``stop`` callback once the arming
step has armed the bridge. What is checked is the bridge's own log, written before its process was
stopped: the disarm request, the ramp to 0 V and the disarm, in that order. Without the disarm the
bridge goes down armed (its log has no e-stop; only the target's watchdog would drive 0 V, 1000
samples later). No wall-clock assumption: every wait is a bound.

The race of a stop before the arming step succeeded (it could arm after the disarm) is checked on
stand-in processes: the arming step is ended before the disarm is asked.
"""

import signal
import subprocess

import pytest

from tail_bringup import recorded_run
from tail_bringup.emulated_rig import through_emulator
from tail_bringup.graph_spec import GraphSpec, PlantSpec
from tail_bringup.recorded_run import Recording, record_run
from tail_common.parameters import TAILS
from tail_excitation.generator_settings import GeneratorSettings
from tail_excitation.programs import ExcitationProgram, SineStep, write_program


def test_a_bridge_run_interrupted_by_ctrl_c_ramps_to_zero_and_disarms_before_the_graph_goes(tmp_path, ros_domain):
    program = tmp_path / "program.yaml"
    write_program(program, ExcitationProgram(output="shaker", steps=(SineStep(1.0, 18.0, 0.0, 0.0),)))
    graph = GraphSpec(PlantSpec.from_parameters({"rig.sample_rate_hz": 500.0, "wait_for_controllers": "none"}),
                      GeneratorSettings(program_file=str(program)), {t: None for t in TAILS})
    graph = through_emulator(graph, tmp_path)
    logs = tmp_path / "logs"

    def stop(_collector):
        arming = logs / "rig_arming.log"
        if arming.exists() and "armed (armed)" in arming.read_text(errors="replace"):
            raise KeyboardInterrupt
        return False

    with pytest.raises(KeyboardInterrupt):
        record_run(graph, Recording(tmp_path / "bag", 600.0, processes=True, log_dir=logs, timeout_s=300.0),
                   domain_id=ros_domain, stop=stop)
    log = (logs / "rig_bridge.log").read_text(errors="replace")
    asked, done = log.find("e-stop (disarm)"), log.find("outputs at 0 V, disarmed")
    assert 0 <= asked < done, log[-2000:]


class _Process:
    """Stands in for a Popen: records what is done to it, in one shared order."""

    def __init__(self, name, order, running=True, exits_on_sigint=True):
        self.name, self.order, self.running, self.exits_on_sigint = name, order, running, exits_on_sigint

    def poll(self):
        return None if self.running else 0

    def send_signal(self, sig):
        self.order.append((self.name, f"signal {sig}"))
        self.running = self.running and not self.exits_on_sigint

    def wait(self, timeout=None):
        if self.running:
            raise subprocess.TimeoutExpired("stand-in", timeout)
        self.order.append((self.name, "ended"))
        return 0

    def kill(self):
        self.order.append((self.name, "killed"))
        self.running = False


@pytest.mark.parametrize("exits_on_sigint", [True, False])
def test_a_stop_before_the_arming_step_succeeded_ends_it_before_the_disarm(monkeypatch, exits_on_sigint):
    # The race: Ctrl-C while tail_arm_rig still asks; were it left running it could arm after the disarm.
    order = []
    monkeypatch.setattr(recorded_run, "_disarm_bridge", lambda *args: order.append(("bridge", "disarm")) or True)
    monkeypatch.setattr(recorded_run, "ARMING_STOP_S", 0.0)
    bridge = _Process("bridge", order)
    arming = _Process("arming", order, exits_on_sigint=exits_on_sigint)
    with pytest.raises(KeyboardInterrupt):
        with recorded_run._disarmed_at_exit(bridge, None, None, {}, arming=arming):
            raise KeyboardInterrupt
    stop = [("arming", f"signal {signal.SIGINT}"), ("arming", "ended" if exits_on_sigint else "killed")]
    assert order[:len(stop)] == stop and order[-1] == ("bridge", "disarm") and not arming.running


def test_an_arming_step_that_already_armed_and_exited_is_left_alone(monkeypatch):
    order = []
    monkeypatch.setattr(recorded_run, "_disarm_bridge", lambda *args: order.append(("bridge", "disarm")) or True)
    with recorded_run._disarmed_at_exit(_Process("bridge", order), None, None, {},
                                        arming=_Process("arming", order, running=False)) as disarm:
        disarm()
    assert order == [("bridge", "disarm")]  # (once: the exit does not disarm again)
