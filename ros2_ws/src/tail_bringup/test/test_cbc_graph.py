"""Control-based continuation through the node graph (lockstep, in one executor) against the ROS-free run.

The science is tested on :func:`tail_analysis.cbc_simulation.simulate_cbc`
(``tail_analysis/test/test_cbc.py``); this proves that the graph -- plant node, two
controller nodes on the ``cbc`` law, the driver node in the generator's place, the
recorder -- runs the same continuation sample for sample, and that the bag holds
every point beside the raw data.
"""

import dataclasses

import pytest

from tail_analysis.cbc_simulation import simulate_cbc
from tail_bags.reader import read_bag
from tail_bringup.cbc import run_cbc
from tail_bringup.graph_spec import PlantSpec
from tail_common.parameters import load_plant_parameters
from tail_controllers.cbc_driver import PRIMARY_S_CURVE, default_driver_settings
from tail_model.rig import load_rig_config

PLANT = load_plant_parameters()
#: The first point on the unstable middle branch (model: 75 ue at 1.290 g): its first trial, the fixed-point
#: guess of the other references, the four Jacobian probes, then ``not_converged`` (max_iterations = 1). The
#: accepted points are tested on the ROS-free run, which this proves the graph's equal. A 500 Hz rig and 0.3 s /
#: 0.6 s windows: 8 s of rig time in 4000 samples, so that the test also holds on a loaded machine.
SETTINGS = default_driver_settings(PLANT, **dict(PRIMARY_S_CURVE, start_ue=75.0, stop_ue=75.0, step_ue=5.0,
                                                 initial_forcing_g=1.3, gain_check=False, max_iterations=1,
                                                 settle_s=0.3, measure_s=0.6))
RIG = dataclasses.replace(load_rig_config(None), sample_rate_hz=500.0)


def test_the_graph_runs_the_continuation_of_the_ros_free_driver_sample_for_sample(tmp_path, ros_domain):
    graph = run_cbc(SETTINGS, tmp_path / "bag", plant=PlantSpec(rig=RIG), max_rig_time_s=60.0, domain_id=ros_domain,
                    timeout_s=600.0)
    alone = simulate_cbc(PLANT, RIG, SETTINGS, max_rig_time_s=60.0)
    assert graph.run.fault is None and graph.run.stopped_early  # ended by the driver, not the plant's limit
    assert [p["status"] for p in graph.points] == [p.status for p in alone.points] == ["not_converged"]
    assert [it["kind"] for it in graph.points[0]["iterations"]] == ["newton"] * 2 + ["probe"] * 4
    for recorded, expected in zip(graph.points, alone.points):
        # same samples, same decisions: every number of the point and of its iterations
        assert recorded == expected.to_document()
    data = read_bag(graph.run.bag_path)
    assert data.info.complete and data.info.recording["dropped"] == 0
    assert data.t_ns[0] == 0 and data.t_ns[-1] * 1e-9 >= alone.rig_time_s - 1e-3
    point = graph.points[0]
    start, end = point["window_s"]
    window = (data.t_ns * 1e-9 >= start) & (data.t_ns * 1e-9 < end)
    # the raw data of the point's window
    assert window.sum() == pytest.approx((end - start) * RIG.sample_rate_hz, abs=1)
    assert 0.0 < max(abs(data.voltage_v[window, 0])) < 200.0
