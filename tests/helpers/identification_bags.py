"""Bags of simulated identification runs, written directly (no node graph): the offline tool's test input.

Each bag holds what the recorder stores of a rig run -- both strain topics (JointState: position =
strain, effort = direct excitation), the base accelerometer (AccelStamped, m/s^2), the excitation
segments -- and the experiment metadata with the plant's ``rig.*`` and ``model.*`` parameters. The
messages are serialized once and their stamp and values patched in place (the rig's messages have a
fixed layout), so a 70 000-sample run is written in about a second.
"""

from __future__ import annotations

import atexit
import functools
import pathlib
import shutil
import struct
import tempfile

import numpy as np
from bag_testing import cdr, header, joint_state_bytes, string_bytes
from helpers.identification_rig import plan_runs
from tail_identification.bag_metadata import EXPERIMENT_KEY, encode_metadata, experiment_metadata
from tail_identification.bag_writer import BagWriter, typestore
from tail_identification.identification import IdentificationRun
from tail_plant_sim.config import flatten, to_mapping
from tail_plant_sim.excitation import program_to_mapping
from tail_plant_sim.parameters import TAILS
from tail_plant_sim.ros_io import BASE_ACCEL_TOPIC, SEGMENTS_TOPIC, strain_topic
from tail_plant_sim.segments import encode

G = 9.80665
_SEC, _NSEC, _A, _B = 0x01020304, 0x05060708, 1.2345678901234567e-7, 7.6543210987654321e-7


def _template(data: bytes) -> tuple[bytearray, int, int, int]:
    """The message with the sentinels' offsets: stamp, first value, second value (-1 if absent)."""
    stamp = data.find(struct.pack("<iI", _SEC, _NSEC))
    first, second = data.find(struct.pack("<d", _A)), data.find(struct.pack("<d", _B))
    assert stamp >= 0 and first >= 0
    return bytearray(data), stamp, first, second


def _accel_bytes(t_ns: int, z: float) -> bytes:
    store = typestore()
    vector = store.types["geometry_msgs/msg/Vector3"]
    accel = store.types["geometry_msgs/msg/Accel"](linear=vector(x=0.0, y=0.0, z=z), angular=vector(x=0.0, y=0.0,
                                                                                                  z=0.0))
    return cdr("geometry_msgs/msg/AccelStamped", header=header(t_ns, "shaker_head"), accel=accel)


def write_run_bag(path, run: IdentificationRun, *, rig_overrides: dict | None = None, skip_topics=(),
                  keep: np.ndarray | None = None) -> None:
    """Write ``run`` as a rig bag; ``keep`` masks samples (to lose some), ``skip_topics`` drops whole topics."""
    t_ns = np.round(np.asarray(run.t_s) * 1e9).astype(np.int64)
    keep = np.ones(len(t_ns), bool) if keep is None else keep
    writer = BagWriter(path, segment_duration_s=1e9)
    stamp_ns = _SEC * 10**9 + _NSEC
    streams = []
    for i, tail in enumerate(TAILS):
        if strain_topic(tail) not in skip_topics:
            topic = writer.add_topic(strain_topic(tail), "sensor_msgs/msg/JointState")
            streams.append((topic, _template(joint_state_bytes(tail, stamp_ns, _A, _B, f"{tail}_tail_gage")),
                            run.strain_ue[:, i], np.zeros(len(t_ns))))
    if BASE_ACCEL_TOPIC not in skip_topics:
        topic = writer.add_topic(BASE_ACCEL_TOPIC, "geometry_msgs/msg/AccelStamped")
        streams.append((topic, _template(_accel_bytes(stamp_ns, _A)), G * np.asarray(run.base_accel_g), None))
    if SEGMENTS_TOPIC not in skip_topics:
        topic = writer.add_topic(SEGMENTS_TOPIC, "std_msgs/msg/String")
        for seg in run.segments:
            writer.put(topic, string_bytes(encode(seg)), int(seg.start_ns))
    for k in np.flatnonzero(keep):
        sec, nsec = divmod(int(t_ns[k]), 10**9)
        for topic, (template, at_stamp, at_first, at_second), first, second in streams:
            struct.pack_into("<iI", template, at_stamp, sec, nsec)
            struct.pack_into("<d", template, at_first, float(first[k]))
            if second is not None:
                struct.pack_into("<d", template, at_second, float(second[k]))
            writer.put(topic, bytes(template), int(t_ns[k]))
    rig = {**flatten(to_mapping(run.rig)), **(rig_overrides or {})}
    plant = {**{f"rig.{k}": v for k, v in rig.items()},
             **{f"model.{k}": v for k, v in flatten(to_mapping(run.true_parameters)).items()}}
    document = experiment_metadata(wall_clock_start_ns=1_800_000_000_000_000_000,
                                   nodes={"/plant_simulator": {"parameters": plant, "source": "direct"}},
                                   excitation_program=program_to_mapping(run.program), packages={}, revision=None)
    writer.set_custom_data(EXPERIMENT_KEY, encode_metadata(document))
    writer.close()


@functools.lru_cache(maxsize=None)
def plan_bags(case: str) -> dict[str, pathlib.Path]:
    """The plan's three runs of ``CASES[case]`` written as bags once per test session: kind -> bag path."""
    folder = pathlib.Path(tempfile.mkdtemp(prefix=f"identification_bags_{case}_"))
    atexit.register(shutil.rmtree, folder, True)
    paths = {}
    for run in plan_runs(case):
        write_run_bag(folder / run.name, run)
        paths[run.kind] = folder / run.name
    return paths
