"""The neurocontroller of chapter 4 as a control law (``law:=neural``).

At each sample y_k the law answers ``f = C(y_k, y_(k-1))``: the trained 2-5-1
network (:class:`~tail_controllers.neuro_models.Neurocontroller`) fed the
measured strain and the previous one, the command held over [t_k, t_(k+1))
-- the network's f(k+1) in the emulator's indexing
(:mod:`tail_analysis.neural_training.data`). The first sample uses y_(k-1) = y_k.
The network's tanh output bounds its command by the voltage scale it was
trained with; the controller's safety layer (amplitude, slew) still acts
after it, as after every law.

The weights come from the tail's weight file (``neural.weights_file``,
default the shipped ``config/neural_weights_<tail>.json``) and the network
trained for ``neural.reference``. The file must be this tail's and trained
at the controller's sample rate; otherwise the law does not start and says
which (:func:`~tail_controllers.neural_weights.load_weights`). A file is read
once per (file, reference) and re-read only when either changes.
"""

from __future__ import annotations

from ..neural_weights import load_weights, shipped_weights_path
from ..settings import ControllerSettings
from .base import ControlLaw, LawInput

__all__ = ["NeurocontrollerLaw"]


class NeurocontrollerLaw(ControlLaw):
    """Chapter 4's neurocontroller on the measured strain (module docstring)."""

    name = "neural"

    def __init__(self, tail, settings: ControllerSettings):
        self._loaded = None
        self._previous_ue: float | None = None
        super().__init__(tail, settings)

    def configure(self, settings: ControllerSettings) -> None:
        neural = settings.neural
        path = neural.weights_file or str(shipped_weights_path(self.tail.tail))
        if self._loaded != (path, neural.reference):
            weights = load_weights(path, self.tail.tail, self.tail.sample_rate_hz)
            self.controller = weights.controller(neural.reference)
            self._loaded = (path, neural.reference)

    def step(self, sample: LawInput) -> float:
        y1 = sample.strain_ue
        y2 = y1 if self._previous_ue is None else self._previous_ue
        self._previous_ue = y1
        return self.controller.voltage(y1, y2)

    def reset(self) -> None:
        self._previous_ue = None
