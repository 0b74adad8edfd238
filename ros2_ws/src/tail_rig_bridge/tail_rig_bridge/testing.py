"""A bridge core and an emulated target wired over UDP on 127.0.0.1, stepped on an explicit clock (for tests).

Nothing here waits on the wall clock for a decision: time is :attr:`Loop.now_ns`, advanced one sample
period per :meth:`Loop.step`; the only waits are for datagrams known to be on their way over loopback
(bounded, so that a lost one fails the test instead of hanging it).
"""

from __future__ import annotations

import dataclasses
import select
import socket
from typing import Callable

from tail_common.parameters import PlantParameters, load_plant_parameters
from tail_common.segments import encode as encode_segment

from .bridge_core import BridgeCore, BridgeSample, BridgeSettings
from .calibration import RigCalibration, load_calibration
from .emulated_target import EmulatedTarget, TargetConfig

__all__ = ["Loop", "record_program"]

#: Longest wait for a datagram known to be on its way over loopback (a bound, not a timing assumption).
DELIVERY_BOUND_S = 5.0


def _udp() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


class Loop:
    """Bridge core + emulated target + a stand-in for the controllers (``answer(sample) -> {tail: volts}``)."""

    def __init__(self, calibration: RigCalibration | None = None, target_config: TargetConfig = TargetConfig(),
                 settings: BridgeSettings = BridgeSettings(), session_id: str = "stest",
                 answer: Callable[[BridgeSample], dict] | None = None, start_ns: int = 10**12,
                 params: PlantParameters | None = None):
        self.calibration = calibration or load_calibration()
        self.params = params or load_plant_parameters()
        self.now_ns = start_ns
        self.target_sock, self.bridge_sock = _udp(), _udp()
        self.target = EmulatedTarget(self.target_sock, self.calibration, self.params, target_config,
                                     record_wire=True)
        self.target_config = target_config
        self.target_alive = True
        self.sent = 0
        address = self.target_sock.getsockname()

        def send(data: bytes) -> None:
            self.bridge_sock.sendto(data, address)
            self.sent += 1

        self.bridge = BridgeCore(self.calibration, settings, session_id, send, clock=lambda: self.now_ns * 1e-9)
        self.answer = answer
        self.received = 0
        self.link_up = True
        self.published: list[BridgeSample] = []
        #: What the graph lacks before the run may start (the node's count of subscribers, controllers), "" = none.
        self.graph_missing = ""

    def close(self) -> None:
        """Close both sockets."""
        self.target_sock.close()
        self.bridge_sock.close()

    def _wait(self, sock: socket.socket, done: Callable[[], bool], take: Callable[[], None]) -> None:
        while True:
            take()
            if done():
                return
            if not select.select([sock], [], [], DELIVERY_BOUND_S)[0]:
                raise AssertionError("a datagram sent over loopback did not arrive")

    def _bridge_takes(self) -> None:
        while True:
            try:
                data = self.bridge_sock.recv(70000)
            except BlockingIOError:
                return
            self.received += 1
            if not self.link_up:
                continue  # (lost on the wire)
            sample = self.bridge.on_datagram(data, self.now_ns)
            if sample is not None:
                self.published.append(sample)
                if self.answer is not None:
                    for tail, volts in self.answer(sample).items():
                        self.bridge.on_command(tail, sample.t_ns, volts, self.now_ns)

    def step(self, n: int = 1) -> None:
        """Advance the clock by ``n`` sample periods, one at a time: supervision, target, bridge, commands."""
        for _ in range(n):
            self.now_ns += self.calibration.sample_period_ns
            self.bridge.poll(self.graph_missing)
            if not self.target_alive:
                continue
            self._deliver_to_target()
            self.target.tick(self.now_ns)
            self._wait(self.bridge_sock, lambda: self.received >= self.target.datagrams_out, self._bridge_takes)
            self._deliver_to_target()

    def _deliver_to_target(self) -> None:
        """Let the target's socket take every datagram the bridge sent (into its emulated network)."""
        self._wait(self.target_sock, lambda: self.target.datagrams_in >= self.sent,
                   lambda: self.target._receive(self.now_ns))

    def cut_link(self) -> None:
        """The network between them goes down: the target keeps sampling, nothing reaches the bridge."""
        self.link_up = False

    def restore_link(self) -> None:
        """The network comes back: the target's next samples reach the bridge, its counter moved on."""
        self.link_up = True

    def kill_target(self) -> None:
        """The target process dies: nothing is read or sent on its port any more."""
        self.target_alive = False

    def restart_target(self) -> None:
        """A new target process on the same port: unbound, its sample counter from 0."""
        address = self.target_sock.getsockname()
        self.target_sock.close()
        self.target_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.target_sock.bind(address)
        self.target_sock.setblocking(False)
        self.target = EmulatedTarget(self.target_sock, self.calibration, self.params, self.target_config,
                                     record_wire=True)
        self.sent = 0
        self.received = 0
        self.target_alive = True


def record_program(loop: Loop, segments, n_samples: int) -> list[BridgeSample]:
    """Run an excitation program's ``segments`` through ``loop`` (open loop) until ``n_samples`` are published.

    What a recording through the bridge holds, on the explicit clock: the segments go to the bridge as
    the generator would publish them (bound to the loop's session) before the target is started, the
    outputs stay disarmed (0 V: no controller in the loop), and the published samples are returned -- with
    holes where the emulated network lost samples. The loop steps until the target has sent
    ``n_samples`` samples and the last of them is through the bridge.
    """
    for segment in segments:
        loop.bridge.forward_segment(encode_segment(dataclasses.replace(segment, session_id=loop.bridge.session_id)))
    while loop.target.k < n_samples - 1:
        loop.step()
    return [s for s in loop.published if s.k < n_samples]
