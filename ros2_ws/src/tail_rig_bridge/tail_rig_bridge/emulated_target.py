"""An emulated real-time target: the simulated twin tails behind the wire protocol (ROS-free).

What a lab's target does, with the simulated rig (:class:`tail_model.rig.RigSimulator`) in place of the
tails, gages and amplifiers, so that the bridge, the tests and a new user have a rig to talk to:

* it waits for a HELLO, binds to that session and to the sender's address, and starts its sample clock
  (sample 0 at the HELLO's arrival); a HELLO of another session while bound is ignored (counted);
* at every sample instant t_k (paced by the clock it is given: the wall clock in :func:`run`, an explicit
  one in tests) it integrates [t_k-1, t_k) with the PZT voltages that answered sample k-1 -- a tail whose
  command had not arrived holds its previous voltage, counted as late and flagged in the next sample's
  status -- then reads the sensors at t_k and sends sample k as raw volts (:mod:`.calibration` converts);
* a command is applied only to the sample it names: one for an older sample is late (counted, dropped),
  one for a sample not yet sent is refused (counted); unarmed commands drive 0 V; with no command at all
  for ``watchdog_samples`` the outputs go to 0 V (the target's own watchdog, for a bridge that died);
* the emulated amplifiers clip at ``amplifier_clip_v`` (counted, flagged);
* the network is emulated on both directions (:class:`DelayLine`): latency, jitter, loss, duplication
  and reordering, all from one seeded generator;
* excitation segments arrive as SEGMENT datagrams (kept in index order; a gap waits for the missing one).

With ``record_wire`` it keeps every command datagram as it came off the wire (PZT volts, before the
amplifier's clip), so that tests check what the bridge put on the wire, from the target's side; the
command's ``--wire-record FILE`` writes it as CSV when the process ends.

The process (:func:`main`) runs as a real target's loop would: under SCHED_FIFO at ``realtime_priority``
with locked memory (``lock_memory``; :func:`tail_common.realtime_os.configure_realtime`, the plant
simulator's defaults), its socket with a ``receive_buffer_bytes`` receive buffer (:mod:`.udp_socket`);
what the OS granted or refused is printed, one line each.
"""

from __future__ import annotations

import argparse
import dataclasses
import heapq
import math
import select
import socket
import sys
import time

import numpy as np

from tail_common.config import param, validate
from tail_common.errors import ConfigError, EscapeFault, TestbedError
from tail_common.parameters import PlantParameters, load_plant_parameters
from tail_common.process_lifetime import exit_with_parent
from tail_common.realtime_os import configure_realtime
from tail_common.segments import decode as decode_segment
from tail_model.rig import RigConfig, RigSimulator

from . import protocol
from .calibration import RigCalibration, load_calibration
from .udp_socket import set_receive_buffer

__all__ = ["NetworkConfig", "TargetConfig", "DelayLine", "EmulatedTarget", "run", "main"]


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """The emulated network, one direction (the same on both)."""

    latency_s: float = param(0.0, description="one-way delay of every datagram", unit="s", ge=0.0, le=1.0)
    jitter_s: float = param(0.0, description="extra delay, uniform in [0, jitter_s]", unit="s", ge=0.0, le=1.0)
    loss: float = param(0.0, description="probability a datagram is lost", unit="-", ge=0.0, le=1.0)
    duplicate: float = param(0.0, description="probability a datagram arrives twice", unit="-", ge=0.0, le=1.0)
    reorder: float = param(0.0, description="probability a datagram is held back by reorder_delay_s (arrives "
                           "after its successors)", unit="-", ge=0.0, le=1.0)
    reorder_delay_s: float = param(0.002, description="how long a reordered datagram is held back", unit="s",
                                   ge=0.0, le=1.0)
    seed: int = param(0, description="seed of the network's random draws", ge=0)

    def __post_init__(self) -> None:
        validate(self)


@dataclasses.dataclass(frozen=True)
class TargetConfig:
    """How the emulated target runs (the rig it emulates is the calibration's and the model's).

    The initial state is the emulated plant's (an identification experiment starts a sweep on its
    response: :mod:`tail_identification.plan`); a real rig gets there by its own means (a pluck, a sweep).
    """

    strain_noise_rms_v: float = param(1e-3, description="gage conditioner noise", unit="V", ge=0.0)
    accelerometer_noise_rms_g: float = param(0.002, description="base accelerometer noise", unit="g", ge=0.0)
    amplifier_clip_v: float = param(250.0, description="the emulated PZT amplifiers clip at +/- this", unit="V",
                                    gt=0.0)
    watchdog_samples: int = param(1000, description="no command for this many samples: outputs to 0 V", ge=1)
    integrator_substeps: int = param(1, description="RK4 steps per sample", ge=1, le=64)
    seed: int = param(0, description="seed of the sensor noise", ge=0)
    initial_strain_ue: tuple[float, ...] = param((0.0, 0.0), description="(right, left) strain of the emulated "
                                                 "tails at sample 0", unit="ue")
    initial_velocity_ue_per_s: tuple[float, ...] = param((0.0, 0.0), description="(right, left) strain rate of the "
                                                         "emulated tails at sample 0", unit="ue/s")
    receive_buffer_bytes: int = param(4 * 1024 * 1024, description="UDP receive buffer asked of the OS (the "
                                      "process); 0 = the OS default", unit="bytes", ge=0)
    realtime_priority: int = param(50, description="SCHED_FIFO priority of the process; 0 = the default "
                                   "scheduler", ge=0, le=99)
    lock_memory: bool = param(True, description="lock the process's memory (mlockall)")
    network: NetworkConfig = param(default_factory=NetworkConfig, description="the emulated network")

    def __post_init__(self) -> None:
        validate(self)


class DelayLine:
    """Datagrams through an emulated network: each comes out at its release time (or never, or twice)."""

    def __init__(self, config: NetworkConfig, rng: np.random.Generator):
        self.config = config
        self._rng = rng
        self._heap: list[tuple[int, int, bytes]] = []
        self._seq = 0
        self.lost = self.duplicated = self.reordered = 0

    def submit(self, data: bytes, now_ns: int) -> None:
        """Send ``data`` into the network at ``now_ns``."""
        c = self.config
        draws = self._rng.random(4)  # (always four draws: the sequence does not depend on the outcomes)
        if draws[0] < c.loss:
            self.lost += 1
            return
        copies = 2 if draws[1] < c.duplicate else 1
        self.duplicated += copies - 1
        delay_s = c.latency_s + c.jitter_s * draws[2]
        if draws[3] < c.reorder:
            delay_s += c.reorder_delay_s
            self.reordered += 1
        for _ in range(copies):
            heapq.heappush(self._heap, (now_ns + int(round(delay_s * 1e9)), self._seq, data))
            self._seq += 1

    def due(self, now_ns: int) -> list[bytes]:
        """The datagrams whose release time has come, in release order."""
        out = []
        while self._heap and self._heap[0][0] <= now_ns:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def next_release_ns(self) -> int | None:
        """When the next datagram comes out (None if none is in flight)."""
        return self._heap[0][0] if self._heap else None


def rig_config_of(calibration: RigCalibration, config: TargetConfig) -> RigConfig:
    """The simulated rig's configuration for this calibration and target (noise from the target's settings)."""
    return RigConfig(
        sample_rate_hz=calibration.sample_rate_hz, integrator_substeps=config.integrator_substeps, seed=config.seed,
        clamped_tail=calibration.clamped_tail, initial_strain_ue=tuple(config.initial_strain_ue),
        initial_velocity_ue_per_s=tuple(config.initial_velocity_ue_per_s),
        max_base_accel_g=calibration.max_base_accel_g,
        max_pzt_voltage_v=calibration.max_pzt_voltage_v, max_pzt_slew_v_per_s=calibration.max_pzt_slew_v_per_s,
        strain_gage=dataclasses.replace(calibration.strain_gage, noise_rms_v=config.strain_noise_rms_v),
        acquisition_filter=calibration.acquisition_filter,
        accelerometer_noise_rms_g=config.accelerometer_noise_rms_g)


class EmulatedTarget:
    """The target's loop over a bound UDP socket (module docstring); :meth:`tick` serves what is due."""

    def __init__(self, sock: socket.socket, calibration: RigCalibration, params: PlantParameters,
                 config: TargetConfig = TargetConfig(), *, record_wire: bool = False):
        self.sock = sock
        self.sock.setblocking(False)
        self.calibration = calibration
        self.config = config
        self.rig = RigSimulator(params, rig_config_of(calibration, config))
        self.period_ns = self.rig.period_ns
        rng = np.random.default_rng(config.network.seed)
        self._to_bridge = DelayLine(config.network, rng)
        self._from_bridge = DelayLine(config.network, rng)
        self.session = 0  # the bound session (0: unbound)
        self.peer: tuple | None = None
        self.last_heard_ns: int | None = None  # the newest datagram of the bound session from the bridge
        self.start_ns: int | None = None
        self.k = -1  # the newest sample sent
        self.armed = False
        self._answer: dict[int, float] = {}  # tail index -> PZT volts for sample k (the newest sent)
        self._last_command_k = -1
        self.output_v = [0.0, 0.0]  # what the amplifiers drive now
        self._late_flag = False
        self._segments: dict[int, str] = {}
        self._next_segment = 0
        self.fault: EscapeFault | None = None
        self.record_wire = record_wire
        self.datagrams_in = self.datagrams_out = 0  # on the socket (before / after the emulated network)
        self.wire: list[tuple[int, int, float, float]] = []  # (sample, status, right V, left V) as received
        self.applied: list[tuple[int, float, float]] = []  # (sample, right V, left V) held over [t_k, t_k+1)
        self.counters = {"samples_sent": 0, "commands": 0, "late_commands_right": 0, "late_commands_left": 0,
                         "stale_commands": 0, "future_commands": 0, "foreign_hellos": 0, "foreign_datagrams": 0,
                         "bad_datagrams": 0, "amplifier_clipped": 0, "watchdog_samples": 0, "segments": 0,
                         "bad_segments": 0}

    # -- input ------------------------------------------------------------------------------
    def _receive(self, now_ns: int) -> None:
        while True:
            try:
                data, address = self.sock.recvfrom(protocol.MAX_DATAGRAM_BYTES + 1)
            except (BlockingIOError, InterruptedError):
                break
            self.datagrams_in += 1
            self._from_bridge.submit((data, address), now_ns)
        for data, address in self._from_bridge.due(now_ns):
            self._handle(data, address, now_ns)

    def _handle(self, data: bytes, address, now_ns: int) -> None:
        try:
            d = protocol.decode(data)
        except protocol.ProtocolError:
            self.counters["bad_datagrams"] += 1
            return
        if d.kind == protocol.HELLO:
            if self.session == 0:
                self.session, self.peer, self.start_ns = d.session, address, now_ns
            elif d.session != self.session:
                self.counters["foreign_hellos"] += 1
                return
            else:
                self.peer = address
            self.last_heard_ns = now_ns
            return
        if d.session != self.session or self.session == 0:
            self.counters["foreign_datagrams"] += 1
            return
        self.last_heard_ns = now_ns
        if d.kind == protocol.SEGMENT:
            self._segments.setdefault(d.counter, d.text)
            self._push_segments()
        elif d.kind == protocol.COMMAND:
            self._command(d)
        else:
            self.counters["bad_datagrams"] += 1

    def _command(self, d: protocol.Datagram) -> None:
        self.counters["commands"] += 1
        volts = [self.calibration.pzt_v(v) for v in d.values]
        if self.record_wire:
            self.wire.append((d.counter, d.status, volts[0], volts[1]))
        if d.counter > self.k:
            self.counters["future_commands"] += 1
            return
        if d.counter < self.k:
            self.counters["stale_commands"] += 1
            return
        self._last_command_k = d.counter
        self.armed = bool(d.status & protocol.ARMED)
        for i, bit in enumerate(protocol.VALID_BITS):
            if d.status & bit:
                self._answer[i] = volts[i]

    def _push_segments(self) -> None:
        while self._next_segment in self._segments:
            text = self._segments.pop(self._next_segment)
            self._next_segment += 1
            try:
                self.rig.push_segment(decode_segment(text))
                self.counters["segments"] += 1
            except TestbedError:
                self.counters["bad_segments"] += 1

    # -- the sample loop ----------------------------------------------------------------------
    def due_ns(self, k: int) -> int | None:
        """When sample ``k`` is due (None before the target is bound)."""
        return None if self.start_ns is None else self.start_ns + k * self.period_ns

    def tick(self, now_ns: int) -> None:
        """Take what arrived, serve every sample whose instant has come, release what the network delivers."""
        self._receive(now_ns)
        while self.fault is None and self.start_ns is not None and self.due_ns(self.k + 1) <= now_ns:
            self._serve()
            self._send_due(now_ns)
        self._send_due(now_ns)

    def _outputs(self) -> tuple[float, float]:
        """The voltages held over the interval of sample k (the newest sent), from the commands that answered it."""
        status_late = False
        watchdog = self.k - self._last_command_k >= self.config.watchdog_samples
        for i, tail in enumerate(("right", "left")):
            if watchdog or not self.armed:
                self.output_v[i] = 0.0
            elif i in self._answer:
                v = self._answer[i]
                clip = self.config.amplifier_clip_v
                if not -clip <= v <= clip:
                    self.counters["amplifier_clipped"] += 1
                    v = clip if v > 0 else -clip
                self.output_v[i] = v
            else:
                self.counters[f"late_commands_{tail}"] += 1
                status_late = True
        if watchdog:
            self.counters["watchdog_samples"] += 1
        self._late_flag = status_late
        return self.output_v[0], self.output_v[1]

    def _serve(self) -> None:
        if self.k >= 0:
            volts = self._outputs()
            self.applied.append((self.k, volts[0], volts[1]))
            try:
                self.rig.advance(volts)
            except EscapeFault as fault:
                self.fault = fault
                return
        self._answer = {}
        if self.rig.needs_segment():
            self.rig.hold_excitation()
        s = self.rig.measure()
        cal = self.calibration
        raw = (cal.gage_v(s.strain_ue[0]), cal.gage_v(s.strain_ue[1]), s.base_accel_g * cal.accelerometer_v_per_g,
               s.excitation_force_ue_per_s2[0] / cal.force_ue_per_s2_per_v,
               s.excitation_force_ue_per_s2[1] / cal.force_ue_per_s2_per_v)
        status = protocol.LATE_COMMAND if self._late_flag else 0
        if any(abs(v) >= cal.strain_gage.full_scale_v for v in raw[:2]):
            status |= protocol.OVERRANGE
        if any(abs(v) >= self.config.amplifier_clip_v for v in self.output_v):
            status |= protocol.OUTPUT_CLIPPED
        if not self.armed:
            status |= protocol.OUTPUTS_DISABLED
        self.k = s.k
        self._to_bridge.submit(protocol.encode_sample(self.session, s.k, status, raw), self.due_ns(s.k))
        self.counters["samples_sent"] += 1

    def _send_due(self, now_ns: int) -> None:
        for data in self._to_bridge.due(now_ns):
            try:
                self.sock.sendto(data, self.peer)
                self.datagrams_out += 1
            except OSError:  # (the bridge's port is closed: a datagram lost, as on a real network)
                pass

    def next_event_ns(self) -> int | None:
        """The next instant something is due: a sample, or a datagram leaving the emulated network."""
        times = [t for t in (self._to_bridge.next_release_ns(), self._from_bridge.next_release_ns(),
                             self.due_ns(self.k + 1) if self.fault is None else None) if t is not None]
        return min(times) if times else None


def run(target: EmulatedTarget, duration_s: float = 0.0, clock=time.monotonic_ns,
        exit_after_silence_s: float = 0.0) -> str:
    """Pace ``target`` by ``clock`` until ``duration_s`` of samples (0: forever), a fault, or a silent bridge.

    ``exit_after_silence_s`` > 0: once bound to a bridge, stop when nothing of its session has arrived
    for that long (the bridge is gone: an emulator left behind by a killed bring-up stops by itself
    instead of simulating for nobody). A real target would keep sampling at 0 V; the emulator is a
    process of the bring-up. Returns why it stopped.
    """
    n = int(round(duration_s * 1e9 / target.period_ns)) if duration_s > 0 else None
    silence_ns = int(exit_after_silence_s * 1e9)
    while target.fault is None and (n is None or target.k < n):
        now = clock()
        if silence_ns > 0 and target.last_heard_ns is not None and now - target.last_heard_ns > silence_ns:
            return f"nothing from the bridge for {exit_after_silence_s:g} s: stopping"
        target.tick(now)
        nxt = target.next_event_ns()
        wait_s = 0.05 if nxt is None else max(0.0, (nxt - clock()) * 1e-9)
        if wait_s > 0:
            select.select([target.sock], [], [], min(wait_s, 0.05))
    return "fault" if target.fault is not None else "duration reached"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tail_emulated_target", description=__doc__.splitlines()[0])
    p.add_argument("--bind", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=25000, help="UDP port to listen on (default 25000)")
    p.add_argument("--calibration", default=None, help="calibration file (default: the shipped one)")
    p.add_argument("--model-file", default=None, help="plant parameter file (default: the shipped identified set)")
    p.add_argument("--duration-s", type=float, default=0.0, help="stop after this much rig time (0: never)")
    p.add_argument("--exit-after-silence-s", type=float, default=60.0,
                   help="once bound, stop when the bridge has sent nothing for this long (0: never; default 60)")
    p.add_argument("--wire-record", default=None, metavar="FILE",
                   help="write every command datagram received (sample,status,right_v,left_v) to FILE (CSV) at exit")
    for f in dataclasses.fields(TargetConfig):
        if isinstance(f.default, tuple):  # (right, left)
            p.add_argument(f"--{f.name.replace('_', '-')}", type=float, nargs=2, default=f.default,
                           metavar=("RIGHT", "LEFT"), help=f"{f.metadata['description']} (default {f.default})")
        elif f.name != "network":
            kind = _bool if isinstance(f.default, bool) else type(f.default)
            p.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=f.default,
                           help=f"{f.metadata['description']} (default {f.default})")
    for f in dataclasses.fields(NetworkConfig):
        p.add_argument(f"--net-{f.name.replace('_', '-')}", type=type(f.default), default=f.default,
                       help=f"network: {f.metadata['description']} (default {f.default})")
    return p


def _bool(text: str) -> bool:
    """A boolean option's value: true / false (what a bring-up writes for ``True`` / ``False``), 1 / 0."""
    value = {"true": True, "1": True, "false": False, "0": False}.get(text.strip().lower())
    if value is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not a boolean (true or false)")
    return value


def write_wire_record(target: EmulatedTarget, path: str) -> None:
    """The target's wire record as CSV: one line per command datagram received, as it came off the wire."""
    with open(path, "w") as f:
        f.write("sample,status,right_v,left_v\n")
        f.writelines(f"{k},{status},{right!r},{left!r}\n" for k, status, right, left in target.wire)


def main(argv=None) -> int:
    """Entry point of ``tail_emulated_target``: one line and exit code 2 for a bad argument or file."""
    exit_with_parent("tail_emulated_target")
    args = _parser().parse_args(argv)
    try:
        if not (math.isfinite(args.exit_after_silence_s) and args.exit_after_silence_s >= 0):
            raise ConfigError(f"--exit-after-silence-s = {args.exit_after_silence_s:g}: must be >= 0 (0: never)")
        network = NetworkConfig(**{f.name: getattr(args, f"net_{f.name}") for f in dataclasses.fields(NetworkConfig)})
        fields = [f.name for f in dataclasses.fields(TargetConfig) if f.name != "network"]
        config = TargetConfig(network=network, **{name: getattr(args, name) for name in fields})
        calibration = load_calibration(args.calibration)
        params = load_plant_parameters(args.model_file)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((args.bind, args.port))
        except OSError as err:
            raise ConfigError(f"cannot listen on {args.bind}:{args.port} ({err.strerror}); choose another --port")
        target = EmulatedTarget(sock, calibration, params, config, record_wire=args.wire_record is not None)
    except ConfigError as err:
        print(f"tail_emulated_target: error: {err}", file=sys.stderr)
        return 2
    print(f"tail_emulated_target: listening on {args.bind}:{sock.getsockname()[1]} at "
          f"{calibration.sample_rate_hz:g} Hz", file=sys.stderr, flush=True)
    _, buffer_line = set_receive_buffer(sock, config.receive_buffer_bytes, "tail_emulated_target")
    for level, line in (buffer_line, *configure_realtime(config.realtime_priority, config.lock_memory,
                                                         what="tail_emulated_target").lines):
        print(f"{'warning: ' if level == 'warn' else ''}{line}", file=sys.stderr, flush=True)
    try:
        why = run(target, args.duration_s, exit_after_silence_s=args.exit_after_silence_s)
        if why.startswith("nothing from the bridge"):
            print(f"tail_emulated_target: {why}", file=sys.stderr)
    except KeyboardInterrupt:
        pass
    finally:
        sock.close()
        if args.wire_record is not None:
            write_wire_record(target, args.wire_record)
    if target.fault is not None:
        print(f"tail_emulated_target: {target.fault}", file=sys.stderr)
        return 3
    print("tail_emulated_target: " + ", ".join(f"{k} {v}" for k, v in target.counters.items()), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
