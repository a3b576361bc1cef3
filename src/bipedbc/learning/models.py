"""The three candidate structures of DCM Net and W Net (table 1), built from an :class:`ArchConfig`.

Every network maps a window (B, 100, F) of normalised inputs (F = 9 robot features, or 11 with the
felt wrench: ArchConfig.inputs) to 3 normalised targets.
- MLP: flatten (900) -> fully connected layers -> output.
- CNN-MLP: conv-pooling blocks over time (features as channels) -> flatten -> FC layers -> output.
- LSTM-MLP: stacked LSTM over time -> last hidden state -> FC layers -> output.
With ``ArchConfig.stride`` s > 1 any of them sees the window's means over blocks of s rows and then the
newest row (:class:`BlockMeans`): the same history at a fraction of the first layer's cost.
"""

from __future__ import annotations

import torch
from torch import nn

from bipedbc.core.errors import ConfigError
from bipedbc.learning.config import WINDOW, ArchConfig

N_OUTPUTS = 3


def activation(name: str) -> nn.Module:
    return {"tanh": nn.Tanh(), "relu": nn.ReLU(), "linear": nn.Identity()}[name]


def _head(in_features: int, cfg: ArchConfig) -> nn.Sequential:
    layers: list[nn.Module] = []
    width = in_features
    for w in cfg.fc_layers:
        layers += [nn.Linear(width, w), activation(cfg.activation)]
        width = w
    layers += [nn.Linear(width, N_OUTPUTS), activation(cfg.output_activation)]
    return nn.Sequential(*layers)


class MLP(nn.Module):
    def __init__(self, cfg: ArchConfig, window: int = WINDOW):
        super().__init__()
        self.head = _head(window * cfg.n_features, cfg)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(x.flatten(1))


class CNNMLP(nn.Module):
    def __init__(self, cfg: ArchConfig, window: int = WINDOW):
        super().__init__()
        layers: list[nn.Module] = []
        channels, length = cfg.n_features, window
        for b in cfg.conv_blocks:
            for _ in range(b.n_conv):
                pad = b.kernel // 2 if b.padding else 0
                layers += [nn.Conv1d(channels, b.filters, b.kernel, padding=pad), activation(b.activation)]
                channels = b.filters
                length = length if b.padding else length - b.kernel + 1
            pool = nn.MaxPool1d(b.pool_size) if b.pool == "max" else nn.AvgPool1d(b.pool_size)
            layers.append(pool)
            length //= b.pool_size
            if length < 1:
                raise ConfigError("cnn_mlp: the conv-pooling blocks shrink the 100-step window to nothing")
        self.conv = nn.Sequential(*layers)
        self.head = _head(channels * length, cfg)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.conv(x.transpose(1, 2)).flatten(1))


class LSTMMLP(nn.Module):
    def __init__(self, cfg: ArchConfig, window: int = WINDOW):
        super().__init__()
        self.lstm = nn.LSTM(cfg.n_features, cfg.lstm_units, num_layers=cfg.lstm_layers, batch_first=True)
        self.head = _head(cfg.lstm_units, cfg)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.lstm(x)
        return self.head(out[:, -1])


class BlockMeans(nn.Module):
    """(B, window, F) -> (B, window / stride + 1, F): the mean of each block of ``stride`` rows, oldest first,
    then the newest row, into ``inner``. One matrix product with a constant (rows, window) matrix: one
    operator in the ONNX graph, where reshape, mean, slice and concatenate were four plus their shapes."""

    def __init__(self, inner: nn.Module, stride: int, window: int):
        super().__init__()
        self.inner, self.stride = inner, stride
        blocks = window // stride
        pick = torch.zeros(blocks + 1, window)
        for b in range(blocks):
            pick[b, b * stride:(b + 1) * stride] = 1.0 / stride
        pick[blocks, window - 1] = 1.0
        self.register_buffer("pick", pick, persistent=False)  # a constant of the structure, not a weight

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.inner(torch.matmul(self.pick, x))


def build(cfg: ArchConfig, window: int = WINDOW) -> nn.Module:
    cfg.validate()
    net = {"mlp": MLP, "cnn_mlp": CNNMLP, "lstm_mlp": LSTMMLP}[cfg.kind](cfg, cfg.rows(window))
    return net if cfg.stride == 1 else BlockMeans(net, cfg.stride, window)
