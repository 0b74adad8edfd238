"""The offline reader: channels aligned by stamp as an independent per-message decode gives them; bad bags."""

import math
import subprocess

import numpy as np
import pytest

from tail_bags.cli.bag_info import main
from tail_bags.reader import BagError, bag_info, parameter_changes, read_bag
from tail_bags.testing import cdr, header, joint_state_bytes, string_bytes
from tail_bags.writer import BagWriter, typestore
from tail_common.segments import encode
from tail_common.testing import installed_executable
from tail_excitation.programs import sine_program

PERIOD_NS = 500_000
N = 400


def _accel(t_ns, z):
    store = typestore()
    vector = store.types["geometry_msgs/msg/Vector3"]
    accel_type = store.types["geometry_msgs/msg/Accel"]
    accel = accel_type(linear=vector(x=0.0, y=0.0, z=z), angular=vector(x=0.0, y=0.0, z=0.0))
    return cdr("geometry_msgs/msg/AccelStamped", header=header(t_ns, "shaker_head"), accel=accel)


def _rig_bag(path):
    """A rig-like bag with the irregularities the reader must handle; returns what was written, by topic."""
    writer = BagWriter(path, segment_duration_s=0.05)
    topics = {"/right_tail/strain": "sensor_msgs/msg/JointState", "/left_tail/strain": "sensor_msgs/msg/JointState",
              "/right_tail/command": "sensor_msgs/msg/JointState", "/base/accel": "geometry_msgs/msg/AccelStamped",
              "/excitation/segments": "std_msgs/msg/String"}
    ids = {t: writer.add_topic(t, m) for t, m in topics.items()}
    written = {t: [] for t in topics}

    def put(topic, data):
        writer.put(ids[topic], data)
        written[topic].append(data)

    for seg in list(sine_program(3.0, 18.0, 0.1).segments()):
        put("/excitation/segments", string_bytes(encode(seg)))
    for k in range(N):
        t = k * PERIOD_NS
        # At k = 300 the frame id differs but not the length: same size, other structure bytes.
        frame = "right_tail_gagX" if k == 300 else "right_tail_gage"
        put("/right_tail/strain", joint_state_bytes("right", t, math.sin(k), 10.0 + k, frame))
        if k == 100:  # a message of another structure (two joints): decoded on its own
            put("/left_tail/strain", joint_state_bytes("left", t, -1.0, -2.0, names=("left_tail", "spare")))
        else:
            put("/left_tail/strain", joint_state_bytes("left", t, math.cos(k), 20.0 + k, "left_tail_gage"))
        if k == 200:  # the plant re-sent sample 199 (here with other values): the first message counts
            put("/right_tail/strain", joint_state_bytes("right", t - PERIOD_NS, 99.0, 99.0, "right_tail_gage"))
        if k != 5:  # an accelerometer sample lost: that instant is not a full sample
            put("/base/accel", _accel(t, 9.80665 * math.sin(0.5 * k)))
        if k != 7:  # a controller that did not answer sample 7
            put("/right_tail/command", joint_state_bytes("right", t, None, 0.01 * k))
    writer.close()
    return written


def test_channels_are_aligned_by_stamp_exactly_as_an_independent_per_message_decode_gives_them(tmp_path):
    written = _rig_bag(tmp_path / "bag")
    data = read_bag(tmp_path / "bag")
    assert data.info.complete and len(data.info.files) > 3

    # Reference: deserialize every message with rosbags' CDR deserializer, align with dictionaries.
    store = typestore()

    def first_by_stamp(topic, msgtype):
        out = {}
        for raw in written[topic]:
            m = store.deserialize_cdr(raw, msgtype)
            out.setdefault(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m)
        return out

    right = first_by_stamp("/right_tail/strain", "sensor_msgs/msg/JointState")
    left = first_by_stamp("/left_tail/strain", "sensor_msgs/msg/JointState")
    accel = first_by_stamp("/base/accel", "geometry_msgs/msg/AccelStamped")
    command = first_by_stamp("/right_tail/command", "sensor_msgs/msg/JointState")
    stamps = sorted(set(right) & set(left) & set(accel))
    assert data.t_ns.tolist() == stamps
    assert 5 * PERIOD_NS not in stamps and len(stamps) == N - 1
    np.testing.assert_array_equal(data.strain_ue, [[right[s].position[0], left[s].position[0]] for s in stamps])
    np.testing.assert_array_equal(data.excitation_force_ue_per_s2, [[right[s].effort[0], left[s].effort[0]]
                                                                    for s in stamps])
    np.testing.assert_array_equal(data.base_accel_m_s2, [accel[s].accel.linear.z for s in stamps])
    np.testing.assert_array_equal(data.voltage_v[:, 0], [command[s].effort[0] if s in command else np.nan
                                                         for s in stamps])
    assert np.isnan(data.voltage_v[:, 1]).all()  # no left controller was recorded
    assert data.strain_ue[stamps.index(199 * PERIOD_NS), 0] == math.sin(199)  # not the re-sent 99.0
    assert data.strain_ue[stamps.index(100 * PERIOD_NS), 1] == -1.0  # the odd-structure message
    assert data.strain_ue[stamps.index(300 * PERIOD_NS), 0] == math.sin(300)  # decoded on its own
    np.testing.assert_allclose(data.base_accel_g, [math.sin(0.5 * s / PERIOD_NS) for s in stamps], rtol=1e-15)
    assert data.segments == tuple(sine_program(3.0, 18.0, 0.1).segments())
    np.testing.assert_array_equal(data.t_s, data.t_ns * 1e-9)  # a RunRecord, as the live collector gives
    assert set(data.channels) == {"right_strain_ue", "left_strain_ue", "right_excitation_force_ue_per_s2",
                                  "left_excitation_force_ue_per_s2", "right_voltage_v", "left_voltage_v",
                                  "base_accel_m_s2"}


def test_parameter_declarations_and_changes_come_back_in_bag_time_order(tmp_path):
    writer = BagWriter(tmp_path / "bag")
    events = writer.add_topic("/parameter_events", "rcl_interfaces/msg/ParameterEvent")
    clock = writer.add_topic("/right_tail/strain", "sensor_msgs/msg/JointState")
    writer.put(clock, joint_state_bytes("right", 5 * 10**9, 0.0, 0.0))
    store = typestore()
    value, param = store.types["rcl_interfaces/msg/ParameterValue"], store.types["rcl_interfaces/msg/Parameter"]

    def event(new=(), changed=()):
        return cdr("rcl_interfaces/msg/ParameterEvent", stamp=header(0).stamp, node="/right_tail/tail_controller",
                   new_parameters=list(new), changed_parameters=list(changed), deleted_parameters=[])

    def parameter(name, kind, **v):
        fields = dict(bool_value=False, integer_value=0, double_value=0.0, string_value="",
                      byte_array_value=np.array([], np.uint8), bool_array_value=np.array([], bool),
                      integer_array_value=np.array([], np.int64), double_array_value=np.array([], np.float64),
                      string_array_value=[])
        return param(name=name, value=value(type=kind, **{**fields, **v}))

    writer.put(events, event(new=[parameter("law", 4, string_value="ppf")]))
    writer.put(clock, joint_state_bytes("right", 6 * 10**9, 0.0, 0.0))
    writer.put(events, event(changed=[parameter("cubic_velocity.gain_s_per_ue2", 3, double_value=2e-4)]))
    writer.close()
    changes = parameter_changes(tmp_path / "bag")
    assert [(c.t_ns, c.node, c.name, c.value, c.kind) for c in changes] == [
        (5 * 10**9, "/right_tail/tail_controller", "law", "ppf", "new"),
        (6 * 10**9, "/right_tail/tail_controller", "cubic_velocity.gain_s_per_ue2", 2e-4, "changed")]


def _assert_one_line(err, *needles):
    text = str(err.value)
    assert "\n" not in text
    for needle in needles:
        assert needle in text


def test_missing_or_corrupt_bags_fail_with_one_line_naming_the_bag(tmp_path, capsys):
    with pytest.raises(BagError) as err:
        bag_info(tmp_path / "nowhere")
    _assert_one_line(err, "does not exist", "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagError) as err:
        read_bag(tmp_path / "empty")
    _assert_one_line(err, "not a rosbag2 bag", "empty")

    _rig_bag(tmp_path / "bag")
    info = bag_info(tmp_path / "bag")
    truncated = info.files[1]
    truncated.write_bytes(truncated.read_bytes()[:-100])
    with pytest.raises(BagError) as err:
        read_bag(tmp_path / "bag")
    _assert_one_line(err, "cannot be read", str(tmp_path / "bag"))

    (tmp_path / "bag" / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed")
    with pytest.raises(BagError) as err:
        bag_info(tmp_path / "bag")
    _assert_one_line(err, "metadata.yaml is corrupt", str(tmp_path / "bag"))

    with pytest.raises(SystemExit) as code:
        main([str(tmp_path / "bag")])
    assert code.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_bag_info_command_describes_a_bag_and_refuses_a_missing_one(tmp_path):
    _rig_bag(tmp_path / "bag")
    exe = str(installed_executable("tail_bags", "bag_info"))
    ok = subprocess.run([exe, str(tmp_path / "bag")], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert "state:      closed" in ok.stdout
    rows = {line.split()[0]: line.split()[1:] for line in ok.stdout.splitlines() if line.startswith("  /")}
    assert rows["/right_tail/strain"] == ["sensor_msgs/msg/JointState", str(N + 1)]  # with the re-sent sample
    assert rows["/base/accel"] == ["geometry_msgs/msg/AccelStamped", str(N - 1)]
    bad = subprocess.run([exe, str(tmp_path / "missing")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "does not exist" in bad.stderr
