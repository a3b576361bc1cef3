"""One configuration object describes any point of table 1's search space.

``ArchConfig`` is the network (MLP, CNN-MLP or LSTM-MLP); ``TrainConfig`` the training process. Both
are plain dataclasses that round-trip through JSON (``--config FILE`` or inline JSON on the command
line), and both travel inside every saved model.

Learning-rate decay: the paper's "decay" numbers (0.005219, 0.009715, 1e-6) are Keras' legacy
``decay`` argument, i.e. inverse-time decay per optimiser step: lr_t = lr / (1 + decay * t).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from bipedbc.control.bc.model_dir import NETS
from bipedbc.core.errors import ConfigError
from bipedbc.core.features import INPUT_SETS

ARCHS = ("mlp", "cnn_mlp", "lstm_mlp")
ACTIVATIONS = ("tanh", "relu", "linear")
LOSSES = ("mse", "huber", "logcosh")
OPTIMIZERS = ("sgd", "adam", "rmsprop")
AXIS_WEIGHTINGS = ("range", "variance")
WINDOW = 100
"""Input window: the last 100 control steps including the current one (figure 6a)."""


@dataclass
class ConvBlock:
    """One convolution-pooling block of CNN-MLP (table 1)."""

    n_conv: int = 1
    """Convolution layers in the block: 1, 2 or 3."""
    filters: int = 16
    kernel: int = 5
    """3, 5 or 7."""
    activation: str = "relu"
    pool_size: int = 2
    """2, 3, 4 or 5."""
    pool: str = "max"
    """'max' or 'average'."""
    padding: bool = True
    """'same' padding on (True) or no padding (False)."""


@dataclass
class ArchConfig:
    kind: str = "mlp"
    fc_layers: list[int] = field(default_factory=lambda: [256, 256, 128])
    """Widths of the fully connected hidden layers."""
    activation: str = "relu"
    """Activation of the fully connected layers."""
    output_activation: str = "linear"
    conv_blocks: list[ConvBlock] = field(default_factory=list)
    lstm_layers: int = 1
    """Stacked LSTM layers: 1, 2 or 3."""
    lstm_units: int = 32
    inputs: str = "robot"
    """Input set (control.estimator.INPUT_SETS): "robot", the paper's nine features, or "robot+felt",
    those plus the robot's felt external force and moment (its momentum observer, what the BFI feeds
    the operator). A window of kinematics alone holds no memory of a force that has been steady for
    longer than the window; the felt wrench carries it (docs/bc.md, "Why memory")."""
    stride: int = 1
    """With ``stride`` s > 1 the net reads the window as blocks of s consecutive rows, each replaced by its
    mean, oldest to newest, followed by the newest row itself (stride 4: 25 block means and the current
    state, 26 rows, the same 180 ms of history). The first fully connected layer of an MLP holds most of
    the multiply-adds of a tick (1100 inputs x 256); the blocks divide them. Means, not every s-th row:
    a subsample's rows change phase every tick, and sensor noise reaches the output at the tick rate
    (the measured comparison: docs/bc.md, "A student for a robot's computer")."""

    @property
    def n_features(self) -> int:
        return len(INPUT_SETS[self.inputs])

    def rows(self, window: int = WINDOW) -> int:
        """Rows the net reads from a ``window``-step window: the window itself, or its block means and the
        newest row."""
        return window if self.stride == 1 else window // self.stride + 1

    def validate(self) -> None:
        if self.kind not in ARCHS:
            raise ConfigError(f"arch kind must be one of {ARCHS}, not {self.kind!r}")
        if self.inputs not in INPUT_SETS:
            raise ConfigError(f"inputs must be one of {tuple(INPUT_SETS)}, not {self.inputs!r}")
        for a in (self.activation, self.output_activation, *(b.activation for b in self.conv_blocks)):
            if a not in ACTIVATIONS:
                raise ConfigError(f"activation must be one of {ACTIVATIONS}, not {a!r}")
        if not (isinstance(self.stride, int) and self.stride >= 1 and WINDOW % self.stride == 0):
            raise ConfigError(f"stride must be a whole divisor of the {WINDOW}-step window, not {self.stride!r}")
        if not self.fc_layers or any(w < 1 for w in self.fc_layers):
            raise ConfigError("fc_layers needs at least one positive width")
        if self.kind == "cnn_mlp":
            if not self.conv_blocks:
                raise ConfigError("cnn_mlp needs at least one conv block")
            for b in self.conv_blocks:
                if b.n_conv not in (1, 2, 3) or b.kernel not in (3, 5, 7) or b.pool_size not in (2, 3, 4, 5) \
                        or b.pool not in ("max", "average") or b.filters < 1:
                    raise ConfigError(f"invalid conv block {b}")
        if self.kind == "lstm_mlp" and (self.lstm_layers not in (1, 2, 3) or self.lstm_units < 1):
            raise ConfigError("lstm_mlp needs 1-3 layers of at least 1 unit")

    @staticmethod
    def from_dict(d: dict) -> ArchConfig:
        d = dict(d)
        d["conv_blocks"] = [ConvBlock(**b) for b in d.get("conv_blocks", [])]
        cfg = ArchConfig(**d)
        cfg.validate()
        return cfg


MAX_LEAD_MS = 200.0
"""The longest target lead (TrainConfig.target_lead_s, ``--w-lead``): beyond the operator's reflex (60 ms) and its
slower loop (150 ms) a lead anticipates responses to forces that have gone."""


def check_lead_ms(ms) -> float:
    """A ``--w-lead`` value (ms) as a float, or ConfigError (one line)."""
    if not (isinstance(ms, (int, float)) and 0.0 <= ms <= MAX_LEAD_MS):
        raise ConfigError(f"--w-lead: a lead in ms from 0 to {MAX_LEAD_MS:g}, not {ms!r}")
    return float(ms)


@dataclass
class TrainConfig:
    loss: str = "mse"
    optimizer: str = "adam"
    lr: float = 1e-3
    decay: float = 0.0
    """Inverse-time decay per step: lr / (1 + decay * step) (Keras' legacy ``decay``)."""
    batch_size: int = 256
    epochs: int = 20
    patience: int = 5
    """Early stopping: epochs without a better validation loss before stopping."""
    seed: int = 0
    max_train_windows: int = 200_000
    """Windows drawn (without replacement, reshuffled each epoch) per training epoch; caps epoch time."""
    max_val_windows: int = 50_000
    bias_augmentation: float = 0.0
    """Scale of the sensor-bias augmentation (0 = off): each training window gets one constant offset,
    drawn like the estimate's error under ``realistic`` sensing (CoM 1.5 mm in x, 0.5 mm in z, trunk
    angle 0.15 deg, rate 0.1 deg/s, times this factor; the DCM features consistently), while its target
    stays. It teaches the nets that a robot whose sensors are biased is still standing upright."""
    position_augmentation: float = 0.0
    """Standard deviation (m) of a constant lateral offset added to a training window's CoM x and DCM x
    inputs (0 = off), its targets unchanged. The operator feels forces through the BFI and never sees
    where the robot stands, so its xi_ref and W_ref do not depend on the robot's lateral position; in
    teleoperation data they still correlate with it (the robot follows the operator's lean), and a net
    that reads the lean off the robot's position copies the robot instead of leading it. The offsets
    break that shortcut (docs/bc.md)."""
    height_augmentation: float = 0.0
    """Standard deviation (m) of a constant vertical offset added to a training window's CoM z and DCM z inputs
    (0 = off), its targets unchanged. How high a robot stands depends on what the controllers do not know (a 20 %
    heavier trunk reads 5.7 mm low, 15 % weaker motors sag 5.5 mm), while the operator's xi_ref and W_ref do not
    depend on it; the offsets keep a net from reading a lean off the height. Tried on one net: it cost 2 N of the
    nominal 100 ms pulse and did not remove the standing lean (docs/robustness.md, "Choosing on the range")."""
    axis_weighting: str = "range"
    """How the loss weighs the three target axes. ``range``: equally in the net's output units (each
    target scaled to +-0.9 of its training range so a tanh can reach it), the paper's setting; an axis
    whose range is wide against its spread, such as the trunk moment W_y (std 0.05 of its half range,
    against 0.27 for W_x), then carries ~1/27 of the weight of W_x in the loss. ``variance``: each
    axis' error is divided by the standard deviation of its training targets, so the loss is the
    mean of the squared *normalised* errors, the metric of ``bipedbc nets-report`` (docs/learning.md)."""
    dcm_residual: bool = False
    """DCM Net learns xi_ref - gamma (.) xi_R (the robot's own DCM, last sample of the window, scaled
    as in equation 4) and adds gamma (.) xi_R back, inside the saved model and its ONNX graph: its
    output is still xi_ref. Motivation: under teleoperation the robot tracks the operator, so xi_ref
    is almost gamma xi_R, and a net that copies the robot's DCM scores well offline but in closed loop
    follows a push instead of resisting it (measured: xi_ref 0.24 m into a 4 N ramp where the operator
    said 0.02 m). Off by default: tried on the 400-episode DAgger set it made standing unstable (the
    learnt residual's error feeds K directly; the robot fell within 0.7 s; CHANGELOG.md, 0.1.0 development record)."""

    target_lead_s: float = 0.0
    """How far after a window's last sample its target is taken (s, 0 to MAX_LEAD_MS; 0: at that sample, the paper's
    cloning). The synthetic operator answers a felt force through its reflex path, 60 ms late
    (``HumanParams.reflex_delay``), and a 30 ms low-pass; its wrench W_H, and so W_ref, carries that delay, which is the
    person's reaction time and not part of the strategy. A W Net that learns W_ref 90 ms ahead from the same window
    answers the force when the operator would have, had it felt the force at once (the study's default, StudySize.
    w_lead_s; the sweep in docs/bc.md, "Cloning without the operator's reaction time"). DCM Net stays at 0: a xi_ref
    ahead of the robot's DCM turns equation 4's feedback into a push along the motion, and the robot fell at 1 N."""
    operator: str = "all"
    """Whose demonstrations to learn from: ``human`` (recorded at ``bipedbc console``), ``synthetic`` or ``all``.
    Aborted episodes never train (:func:`bipedbc.data.dataset.trains`)."""

    def validate(self) -> None:
        if self.operator not in ("human", "synthetic", "all"):
            raise ConfigError(f"operator must be human, synthetic or all, not {self.operator!r}")
        if self.loss not in LOSSES:
            raise ConfigError(f"loss must be one of {LOSSES}, not {self.loss!r}")
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(f"optimizer must be one of {OPTIMIZERS}, not {self.optimizer!r}")
        if self.axis_weighting not in AXIS_WEIGHTINGS:
            raise ConfigError(f"axis_weighting must be one of {AXIS_WEIGHTINGS}, not {self.axis_weighting!r}")
        if not (isinstance(self.target_lead_s, (int, float)) and 0.0 <= self.target_lead_s <= MAX_LEAD_MS / 1e3):
            raise ConfigError(f"target_lead_s must be a time from 0 to {MAX_LEAD_MS / 1e3:g} s, not "
                              f"{self.target_lead_s!r}")
        for name in ("bias_augmentation", "position_augmentation", "height_augmentation"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a number >= 0 (0 = off), not {v!r}")
        if not (self.lr > 0 and self.decay >= 0 and self.batch_size >= 1 and self.epochs >= 1):
            raise ConfigError("lr > 0, decay >= 0, batch_size >= 1 and epochs >= 1 are required")

    @staticmethod
    def from_dict(d: dict) -> TrainConfig:
        # a model or checkpoint written before axis_weighting existed was trained with "range"
        cfg = TrainConfig(**{"axis_weighting": "range", **d})
        cfg.validate()
        return cfg


def paper_defaults(net: str) -> tuple[ArchConfig, TrainConfig]:
    """The paper's simulator models (section 3.1.1, figure 10). Layer widths are not in the text:
    ours taper from 256 (documented choice)."""
    if net == "dcm":
        return (ArchConfig("mlp", [256, 256, 128, 128, 64, 32], "relu", "linear"),
                TrainConfig("mse", "adam", 0.000719, 0.005219, 1024))
    if net == "w":
        return (ArchConfig("mlp", [256, 128, 128, 64, 32], "tanh", "tanh"),
                TrainConfig("mse", "adam", 0.002875, 0.009715, 128))
    raise ConfigError(f"net must be one of {NETS}, not {net!r}")


def robot_preset(net: str) -> tuple[ArchConfig, TrainConfig]:
    """The paper's actual-robot models (section 3.1.2, figure 12): CNN-MLP with two (DCM Net) or four
    (W Net) conv-pooling pairs and nine FC layers, RMSprop, LR 1e-4, decay 1e-6, batch 1024."""
    n_blocks = {"dcm": 2, "w": 4}[net]
    blocks = [ConvBlock(1, 32, 5, "relu", 2, "max", True) for _ in range(n_blocks)]
    return (ArchConfig("cnn_mlp", [256, 256, 128, 128, 64, 64, 32, 32, 16], "relu", "linear", blocks),
            TrainConfig("mse", "rmsprop", 1e-4, 1e-6, 1024))


def default_for(net: str, arch: str) -> tuple[ArchConfig, TrainConfig]:
    """Starting configuration of ``bipedbc train --arch``: the paper's simulator MLP for mlp, the
    robot preset for cnn_mlp, a 2-layer LSTM of 64 units with the MLP head of the net for lstm_mlp."""
    if arch == "mlp":
        return paper_defaults(net)
    if arch == "cnn_mlp":
        return robot_preset(net)
    if arch == "lstm_mlp":
        a, t = paper_defaults(net)
        return ArchConfig("lstm_mlp", [64, 32], a.activation, a.output_activation, lstm_layers=2, lstm_units=64), t
    raise ConfigError(f"arch must be one of {ARCHS}, not {arch!r}")


def to_dict(cfg) -> dict:
    return dataclasses.asdict(cfg)


def load_config_override(text: str | None) -> dict:
    """A configuration override: the path of a JSON file or an inline JSON object, with optional keys 'arch'
    and 'train' (each a partial ArchConfig or TrainConfig)."""
    if not text:
        return {}
    p = Path(text)
    try:
        raw = p.read_text() if p.exists() else text
        d = json.loads(raw)
    except (OSError, json.JSONDecodeError) as e:
        raise ConfigError(f"neither a JSON file nor valid JSON ({e})") from None
    if not isinstance(d, dict) or not set(d) <= {"arch", "train"}:
        raise ConfigError("expected a JSON object with keys 'arch' and/or 'train'")
    return d
