"""The run record: the rig's channels of one run, aligned on the sample instants."""

from __future__ import annotations

import dataclasses

import numpy as np

from .acquisition import STANDARD_GRAVITY_M_S2

__all__ = ["RunRecord"]


@dataclasses.dataclass
class RunRecord:
    """A run's time-aligned samples: rows are sample instants t_k (ascending).

    What every source of a run gives: the live collector
    (:class:`tail_common.ros.collector.SampleCollector`), a bag
    (``tail_bags.reader.read_bag``) and a simulation
    (``tail_model.simulation.SimulationResult.record``).

    Attributes
    ----------
    t_ns : (n,) int64 sample times, ns
    strain_ue : (n, 2) measured strain, columns (right, left)
    excitation_force_ue_per_s2 : (n, 2) measured direct excitation on each tail
    base_accel_m_s2 : (n,) measured base acceleration, m/s^2
    voltage_v : (n, 2) the command that answered each sample (NaN where none arrived, e.g. a missing
        controller)
    """

    t_ns: np.ndarray
    strain_ue: np.ndarray
    excitation_force_ue_per_s2: np.ndarray
    base_accel_m_s2: np.ndarray
    voltage_v: np.ndarray

    @property
    def t_s(self) -> np.ndarray:
        return self.t_ns * 1e-9

    @property
    def base_accel_g(self) -> np.ndarray:
        """Base acceleration in g (published in m/s^2)."""
        return self.base_accel_m_s2 / STANDARD_GRAVITY_M_S2
