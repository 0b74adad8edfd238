"""The rig description: the facts of the rig that every node takes from the rig, never from its own settings.

The side that drives the hardware -- the plant simulator, or a rig bridge --
publishes one :class:`RigDescription` at start on ``/rig/description``
(``std_msgs/String``, versioned JSON, latched). It is the single owner of:

* the **sample rate** (stamps are exact integer nanoseconds: the rate must divide 1e9);
* the **acquisition filter** every measured channel passed (controllers compensate its lag, the
  identification its gain and phase);
* the **strain channels' full scale** (what a fit treats as clipped);
* the **clamped tail** (which experiment a run is: a tail held fixed to identify the other);
* the **hardware limits**: the PZT amplifiers' largest voltage and slew rate, the shaker's largest base
  acceleration (every controller limit is bounded by them; the plant or bridge clips and counts anything
  beyond them: :mod:`tail_common.actuator_limits`);
* a bridge's **calibration** (raw target volts to engineering units; empty for the simulator);
* a **session id** naming this run of the rig, and when it started (wall clock): every message that
  must not cross from one graph to another carries the session id (:mod:`tail_common.session`), and of
  two rigs on one domain the later one refuses to start.

Controllers design their discrete laws for the description's rate and refuse
to start when told another one; the recorder stores the description with
every bag; the identification reads the run's kind from it. Nothing else on
the graph declares these facts.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

from .acquisition import LowPassConfig, check_sample_rate_hz, sample_period_ns
from .config import from_mapping, param, to_mapping, validate
from .errors import ConfigError
from .json_documents import decode_document, encode_document
from .parameters import TAILS
from .session import check_session_id

__all__ = ["SCHEMA", "Sampling", "RigDescription", "encode", "decode", "check_rate_matches"]

SCHEMA = "tail_rig_description/1"
#: Largest JSON document accepted (a description is a few hundred bytes).
MAX_DOCUMENT_BYTES = 65536


class Sampling(Protocol):
    """What a discrete-time law or estimator needs of the rig: its sample rate and acquisition filter.

    A :class:`RigDescription` is one; so is the simulator's own ``RigConfig``.
    """

    sample_rate_hz: float
    acquisition_filter: LowPassConfig


@dataclasses.dataclass(frozen=True)
class RigDescription:
    """The rig's facts as published on ``/rig/description`` (module docstring)."""

    session_id: str = param(description="names this run of the rig (random hex at start)")
    source: str = param(description="what drives the hardware: plant_simulator or a bridge's name")
    sample_rate_hz: float = param(description="acquisition and control sample rate", unit="Hz", gt=0.0)
    acquisition_filter: LowPassConfig = param(description="anti-aliasing filter of every measured channel")
    strain_full_scale_ue: float = param(description="strain channels clip at +/- this", unit="ue", gt=0.0)
    clamped_tail: str = param(description="tail held fixed (none, right, left)", choices=("none",) + TAILS)
    max_base_accel_g: float = param(description="the shaker's largest base acceleration", unit="g", gt=0.0)
    max_pzt_voltage_v: float = param(description="the PZT amplifiers' largest output, +/-", unit="V", gt=0.0)
    max_pzt_slew_v_per_s: float = param(description="the PZT amplifiers' largest slew rate", unit="V/s", gt=0.0)
    session_started_unix_ns: int = param(0, description="wall-clock time the session started (orders two rigs on "
                                         "one domain)", unit="ns", ge=0)
    calibration: str = param("", description="a rig bridge's calibration from raw target volts to engineering units "
                             "(compact JSON, tail_rig_bridge.calibration); empty for the simulator")

    def __post_init__(self) -> None:
        validate(self)
        check_sample_rate_hz(self.sample_rate_hz)
        if not self.session_id:
            raise ConfigError("rig description: session_id is empty; the rig must name its session")
        check_session_id(self.session_id, "rig description session_id")

    @property
    def sample_period_ns(self) -> int:
        """Sample period, exact, ns."""
        return sample_period_ns(self.sample_rate_hz)

    @property
    def clamped(self) -> tuple[str, ...]:
        """Tails held fixed (empty or one name)."""
        return () if self.clamped_tail == "none" else (self.clamped_tail,)


def encode(description: RigDescription) -> str:
    """JSON text of a description."""
    return encode_document(SCHEMA, to_mapping(description))


def decode(text: Any) -> RigDescription:
    """Parse and check a description; raises :class:`ConfigError` with a one-line reason for anything else."""
    doc = decode_document(text, SCHEMA, "rig description", MAX_DOCUMENT_BYTES)
    # (fields with a default may be absent: descriptions recorded before they existed stay readable)
    return from_mapping(RigDescription, doc, where="rig description", require_all=False)


def check_rate_matches(expected_hz: float, description: RigDescription, who: str) -> None:
    """Refuse a node told to run at ``expected_hz`` (> 0) on a rig that samples at another rate."""
    if expected_hz > 0.0 and expected_hz != description.sample_rate_hz:
        raise ConfigError(
            f"{who} was started for sample_rate_hz = {expected_hz:g} but the rig ({description.source}, session "
            f"{description.session_id}) samples at {description.sample_rate_hz:g} Hz; start it with "
            f"sample_rate_hz:={description.sample_rate_hz:g} or 0 (take the rig's)")
