"""The plant's real-time mode (sample clock, per-sample accounting) and pacing by acknowledging subscribers."""

import numpy as np
import pytest
import yaml
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from tail_bags.reader import read_bag
from tail_bringup.graph import InProcessGraph
from tail_bringup.graph_spec import GraphSpec
from tail_bringup.recorded_run import Recording, record_run
from tail_common import cdr
from tail_common.acquisition import STANDARD_GRAVITY_M_S2
from tail_common.parameters import TAILS, load_plant_parameters
from tail_common.ros.collector import SampleCollector
from tail_common.ros.qos import LOCKSTEP_QOS
from tail_common.topics import SAMPLE_ACK_TOPIC, strain_topic
from tail_excitation.programs import load_program
from tail_model.rig import RigConfig
from tail_model.simulation import simulate

PROGRAM = {"excitation_program": {
    "output": "shaker",
    "steps": [{"kind": "sine", "amplitude_g": 3.0, "frequency_hz": 18.0, "duration_s": 2.0, "phase_rad": 0.0}],
    "events": [{"kind": "pluck", "at_s": 0.05, "tail": "right", "strain_ue": 20.0}],
}}


@pytest.fixture
def program_file(tmp_path):
    path = tmp_path / "program.yaml"
    path.write_text(yaml.safe_dump(PROGRAM))
    return path


def _reference(program_file, duration_s):
    return simulate(load_plant_parameters(), RigConfig(), load_program(program_file), duration_s)


class Acknowledger(Node):
    """Takes the right tail's samples and acknowledges a sample only when the test says so (``ack``)."""

    def __init__(self, context):
        super().__init__("acknowledger", context=context)
        self.taken: list[int] = []
        self._pub = self.create_publisher(Header, SAMPLE_ACK_TOPIC, LOCKSTEP_QOS)
        self._encoder = cdr.HeaderEncoder("/acknowledger")
        self.create_subscription(JointState, strain_topic("right"), self._on_sample, LOCKSTEP_QOS, raw=True)

    def _on_sample(self, data: bytes) -> None:
        self.taken.append(cdr.decode_joint_state(data)[0] // 500_000)

    def ack(self, k: int) -> None:
        self._pub.publish(self._encoder.encode(k * 500_000))


def test_a_paced_plant_stops_at_its_window_ahead_of_the_acknowledged_sample_and_resumes_by_the_ack(
        program_file, ros_domain):
    window = 40
    plant = {"duration_s": 0.5, "wait_for_controllers": "none", "pacing_subscribers": 1,
             "pacing_window_samples": window}
    spec = GraphSpec.from_parameters(plant, {"program_file": str(program_file)}, {t: None for t in TAILS})
    with InProcessGraph(spec, extra=(Acknowledger,), domain_id=ros_domain) as g:
        acker = g.extra[0]

        def settle(count):
            assert g.spin_until(lambda: len(acker.taken) >= count, timeout_s=60)
            for _ in range(20):  # nothing more comes, however long the plant is given
                g.spin_once(0.02)
            return list(acker.taken)

        # Nothing acknowledged yet (-1): samples 0..39 go out, then the plant waits.
        assert settle(window) == list(range(window))
        acker.ack(100)  # up to 140
        assert settle(141) == list(range(141))
        assert not g.plant.done and g.plant.counters["pacing_lost"] == 0
        acker.ack(999)
        assert g.spin_until(lambda: g.plant.done, timeout_s=120)
        assert g.spin_until(lambda: len(acker.taken) >= 1000, timeout_s=10, stop_when_done=False)
    assert acker.taken == list(range(1000))


def test_an_open_loop_run_with_no_controller_records_every_sample_bit_identical_to_the_simulation(
        program_file, ros_domain, tmp_path):
    # Nothing answers the samples: only the recorder's acknowledgements hold the plant back.
    duration = 1.0
    spec = GraphSpec.from_parameters({"wait_for_controllers": "none"}, {"program_file": str(program_file)},
                                     {t: None for t in TAILS})
    run = record_run(spec, Recording(tmp_path / "bag", duration), domain_id=ros_domain)
    assert run.fault is None and run.stats.dropped == 0
    data = read_bag(tmp_path / "bag")
    ref = _reference(program_file, duration)
    assert np.array_equal(data.t_ns, np.arange(2000) * 500_000)
    assert np.array_equal(data.strain_ue, ref.strain_ue)
    assert np.array_equal(data.base_accel_m_s2, ref.base_accel_g * STANDARD_GRAVITY_M_S2)


def test_realtime_with_zero_law_controllers_gives_the_lockstep_samples_and_accounts_for_every_sample(
        program_file, ros_domain):
    # The zero law answers 0 V whether its command is in time or late (held): the samples cannot depend
    # on the machine's load, so they must be the lockstep reference's exactly.
    plant = {"mode": "realtime", "duration_s": 0.5}
    spec = GraphSpec.from_parameters(plant, {"program_file": str(program_file)}, {t: {"law": "zero"} for t in TAILS})
    with InProcessGraph(spec, extra=(lambda c: SampleCollector(context=c),), domain_id=ros_domain) as g:
        assert g.spin_until(lambda: g.plant.done, timeout_s=120)
        collector = g.extra[0]
        g.spin_until(lambda: len(collector._accel) >= 1000, timeout_s=10, stop_when_done=False)  # (the last one)
        summary = g.plant._rt_account.summary()
        late = g.plant.counters["late_commands"]
        record = collector.record()
    assert np.array_equal(record.strain_ue, _reference(program_file, 0.5).strain_ue)
    assert summary["rt_samples"] == 1000
    assert late == summary["rt_late_right"] + summary["rt_late_left"]
    assert summary["rt_missed_samples"] <= late <= 2 * summary["rt_missed_samples"]
    percentiles = [summary[f"rt_latency_p{q}_us"] for q in ("50", "90", "99", "99.9")]
    assert summary["rt_latency_count"] > 0 and percentiles == sorted(percentiles)
