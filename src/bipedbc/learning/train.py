"""Supervised training of DCM Net or W Net (``bipedbc train``).

Epochs draw up to ``max_train_windows`` training windows without replacement (reshuffled with the
seed every epoch), validation uses up to ``max_val_windows`` fixed windows of the validation split.
A checkpoint is written after every epoch; ``resume=True`` continues an interrupted run exactly where
it stopped (same weights, optimiser state, step count and RNG). Early stopping keeps the weights of
the best validation epoch.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from bipedbc.control.bc.model_dir import WEIGHTS_FILE
from bipedbc.control.scaling import scale_factors
from bipedbc.core.errors import ConfigError, DataError, ModelError
from bipedbc.core.features import FEATURE_NAMES, FELT_NAMES, FELT_UNITS, INPUT_SETS
from bipedbc.core.params import DCM_TIME_CONSTANT
from bipedbc.data.dataset import open_dataset
from bipedbc.learning.artifact import write_meta
from bipedbc.learning.config import WINDOW, ArchConfig, TrainConfig, to_dict
from bipedbc.learning.models import build
from bipedbc.learning.windows import (
    Normalizer,
    WindowSet,
    dataset_fingerprint,
    dataset_schema,
    lead_samples,
    load_split,
    varying_axes,
)


class LogCosh(nn.Module):
    def forward(self, pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        e = pred - target
        return torch.mean(e + nn.functional.softplus(-2.0 * e) - math.log(2.0))


def loss_fn(name: str) -> nn.Module:
    return {"mse": nn.MSELoss(), "huber": nn.HuberLoss(delta=1.0), "logcosh": LogCosh()}[name]


def optimizer_for(cfg: TrainConfig, params) -> torch.optim.Optimizer:
    if cfg.optimizer == "sgd":
        return torch.optim.SGD(params, lr=cfg.lr, momentum=0.9)
    if cfg.optimizer == "rmsprop":
        return torch.optim.RMSprop(params, lr=cfg.lr)
    return torch.optim.Adam(params, lr=cfg.lr)


def axis_scale(targets: np.ndarray, weighting: str, constant: np.ndarray | None = None) -> np.ndarray:
    """Per-axis factor on the normalised error before the loss (``TrainConfig.axis_weighting``).

    ``variance``: 1 / std of the normalised training targets, rescaled so the factors' mean square
    over the varying axes is 1 (the loss keeps its magnitude, so the learning rate keeps its meaning);
    a constant axis (W_z = m g, DCM z) keeps factor 1. ``constant``: axes known to be constant (the
    normaliser's range at its floor, :meth:`Normalizer.constant_axes`): normalised, a float-rounding
    jitter of 1e-7 N looks like a spread and would get a weight 10^5 times the real axes'."""
    if weighting == "range":
        return np.ones(targets.shape[1], dtype=np.float32)
    std = targets.astype(np.float64).std(axis=0)
    varying = varying_axes(targets)
    if constant is not None:
        varying &= ~np.asarray(constant, dtype=bool)
    scale = np.ones_like(std)
    scale[varying] = 1.0 / std[varying]
    if varying.any():
        scale[varying] /= np.sqrt(np.mean(scale[varying] ** 2))
    return scale.astype(np.float32)


class TrainingRun:
    """Everything of one run, built from the dataset and the two configs."""

    def __init__(self, data: str | Path, net: str, arch: ArchConfig, cfg: TrainConfig, out: str | Path):
        self.data, self.net, self.arch, self.cfg, self.out = Path(data), net, arch, cfg, Path(out)
        torch.manual_seed(cfg.seed)
        self.residual_gamma = None
        if net == "dcm" and cfg.dcm_residual:
            self.residual_gamma = [float(g) for g in scale_factors().gamma]
        self.schema = dataset_schema(self.data)
        lead = lead_samples(cfg.target_lead_s, self.schema["sample_period_s"])
        train_split = load_split(self.data, "train", net, self.residual_gamma, arch.inputs, cfg.operator, lead)
        self.norm = Normalizer.fit(train_split)
        self.train_set = WindowSet(train_split, self.norm)
        self.val_set = WindowSet(load_split(self.data, "valid", net, self.residual_gamma, arch.inputs,
                                              cfg.operator, lead), self.norm)
        if len(self.train_set) == 0 or len(self.val_set) == 0:
            raise DataError(f"{self.data}: train and validation splits both need samples")
        rng = np.random.default_rng(cfg.seed + 1)
        n_val = min(len(self.val_set), cfg.max_val_windows)
        self.val_idx = np.sort(rng.choice(len(self.val_set), n_val, replace=False))
        self.model = build(arch, WINDOW)
        self.opt = optimizer_for(cfg, self.model.parameters())
        decay = cfg.decay
        self.sched = torch.optim.lr_scheduler.LambdaLR(self.opt, lambda step: 1.0 / (1.0 + decay * step))
        self.loss = loss_fn(cfg.loss)
        self.axis_scale = torch.from_numpy(axis_scale(self.train_set.targets, cfg.axis_weighting,
                                                      self.norm.constant_axes()))
        self.epoch = 0
        self.best = float("inf")
        self.best_epoch = -1
        self.bad_epochs = 0
        self.history: list[dict] = []
        self.rng = np.random.default_rng(cfg.seed)
        self.fingerprint = dataset_fingerprint(self.data)
        if arch.inputs != "robot":
            self.schema = {**self.schema, "feature_names": list(INPUT_SETS[arch.inputs]),
                           "feature_units": list(self.schema["feature_units"]) + list(FELT_UNITS)}
            assert len(self.schema["feature_names"]) == 9 + len(FELT_NAMES)

    # -- checkpoints ---------------------------------------------------------------------------------
    def save_checkpoint(self) -> None:
        state = {"model": self.model.state_dict(), "opt": self.opt.state_dict(), "sched": self.sched.state_dict(),
                 "epoch": self.epoch, "best": self.best, "best_epoch": self.best_epoch, "bad": self.bad_epochs,
                 "history": self.history, "rng": self.rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
                 "arch": to_dict(self.arch), "train": to_dict(self.cfg), "fingerprint": self.fingerprint}
        tmp = self.out / "checkpoint.pt.tmp"
        torch.save(state, tmp)
        os.replace(tmp, self.out / "checkpoint.pt")

    def load_checkpoint(self) -> None:
        state = torch.load(self.out / "checkpoint.pt", map_location="cpu", weights_only=True)
        if state["fingerprint"] != self.fingerprint:
            raise ConfigError(f"{self.out}: its checkpoint comes from another dataset; train into another directory")
        # a checkpoint written before a TrainConfig field existed has that field's default
        if state["arch"] != to_dict(self.arch) or {**to_dict(TrainConfig()), **state["train"]} != to_dict(self.cfg):
            raise ConfigError(f"{self.out}: its checkpoint has another configuration; resume with the same one")
        self.model.load_state_dict(state["model"])
        self.opt.load_state_dict(state["opt"])
        self.sched.load_state_dict(state["sched"])
        self.epoch, self.best, self.best_epoch, self.bad_epochs = (state["epoch"], state["best"],
                                                                   state["best_epoch"], state["bad"])
        self.history = state["history"]
        self.rng.bit_generator.state = state["rng"]
        torch.set_rng_state(state["torch_rng"])

    # -- one epoch -----------------------------------------------------------------------------------
    def train_epoch(self) -> float:
        self.model.train()
        cfg = self.cfg
        n = min(len(self.train_set), cfg.max_train_windows)
        idx = self.rng.choice(len(self.train_set), n, replace=False)
        total = 0.0
        for i in range(0, n, cfg.batch_size):
            xb, yb = self.train_set.batch(idx[i:i + cfg.batch_size])
            x, y = torch.from_numpy(self.augment(xb)), torch.from_numpy(yb)
            self.opt.zero_grad()
            loss = self.loss(self.model(x) * self.axis_scale, y * self.axis_scale)
            loss.backward()
            self.opt.step()
            self.sched.step()
            total += float(loss.detach()) * len(xb)
        return total / n

    def augment(self, xb: np.ndarray) -> np.ndarray:
        """Training windows (B, window, F) with the augmentations of the config: one sensor-bias, one position and one
        height offset per window, constant over its rows; without augmentation the windows as they are, and no draw
        from the run's generator (so the shuffles of a run do not depend on augmentations it does not use)."""
        cfg = self.cfg
        if cfg.bias_augmentation > 0:
            xb = xb + self._bias_offsets(len(xb))[:, None, :]
        if cfg.position_augmentation > 0:
            xb = xb + self._position_offsets(len(xb))[:, None, :]
        if cfg.height_augmentation > 0:
            xb = xb + self._height_offsets(len(xb))[:, None, :]
        return xb

    def _position_offsets(self, n: int) -> np.ndarray:
        """Constant per-window lateral offsets of CoM x and DCM x (normalised units), see TrainConfig."""
        return self._offsets(n, self.cfg.position_augmentation, FEATURE_NAMES.index("com_x"),
                             FEATURE_NAMES.index("dcm_x"))

    def _height_offsets(self, n: int) -> np.ndarray:
        """Constant per-window vertical offsets of CoM z and DCM z (normalised units), see TrainConfig."""
        return self._offsets(n, self.cfg.height_augmentation, FEATURE_NAMES.index("com_z"),
                             FEATURE_NAMES.index("dcm_z"))

    def _offsets(self, n: int, std: float, *columns: int) -> np.ndarray:
        """One offset of ``std`` (m) per window, on each of ``columns`` alike (normalised units)."""
        raw = np.zeros((n, len(self.norm.x_std)))
        d = std * self.rng.normal(size=n)
        for c in columns:
            raw[:, c] = d
        return (raw / self.norm.x_std).astype(np.float32)

    def _bias_offsets(self, n: int) -> np.ndarray:
        """Constant per-window offsets of the nine features (normalised units), see TrainConfig."""
        k = self.cfg.bias_augmentation
        r = self.rng.normal(size=(n, 4))
        dx, dz = 0.0015 * k * r[:, 0], 0.0005 * k * r[:, 1]
        dth, dom = 0.0026 * k * r[:, 2], 0.0017 * k * r[:, 3]
        zero = np.zeros(n)
        raw = np.stack([dx, dz, zero, zero, dth, dom, dx, dz, dth + DCM_TIME_CONSTANT * dom], axis=1)
        extra = len(self.norm.x_std) - raw.shape[1]
        if extra:  # the felt wrench is not biased by the sensors' offsets
            raw = np.concatenate([raw, np.zeros((n, extra))], axis=1)
        return (raw / self.norm.x_std).astype(np.float32)

    def evaluate(self, windows: WindowSet, idx: np.ndarray) -> tuple[float, np.ndarray]:
        """Validation loss (normalised) and RMSE per axis in physical units."""
        self.model.eval()
        preds = []
        with torch.no_grad():
            for i in range(0, len(idx), 4096):
                xb, _ = windows.batch(idx[i:i + 4096])
                preds.append(self.model(torch.from_numpy(xb)).numpy())
        pred = np.concatenate(preds)
        target = windows.targets[idx]
        s = self.axis_scale.numpy()
        loss = float(self.loss(torch.from_numpy(pred * s), torch.from_numpy(target * s)))
        rmse = np.sqrt(np.mean((self.norm.y_inverse(pred) - self.norm.y_inverse(target)) ** 2, axis=0))
        return loss, rmse

    def run(self, progress: bool = True, on_epoch=None) -> dict:
        cfg = self.cfg
        bar = tqdm(total=cfg.epochs, initial=self.epoch, unit="epoch", disable=not progress, desc=f"train {self.net}")
        t0 = time.perf_counter()
        while self.epoch < cfg.epochs and self.bad_epochs < cfg.patience:
            train_loss = self.train_epoch()
            val_loss, rmse = self.evaluate(self.val_set, self.val_idx)
            self.epoch += 1
            if not math.isfinite(val_loss):
                raise ModelError(f"training diverged at epoch {self.epoch} (validation loss {val_loss})")
            self.history.append({"epoch": self.epoch, "train_loss": train_loss, "val_loss": val_loss,
                                 "val_rmse": rmse.tolist(), "lr": self.sched.get_last_lr()[0]})
            if val_loss < self.best:
                self.best, self.best_epoch, self.bad_epochs = val_loss, self.epoch, 0
                torch.save(self.model.state_dict(), self.out / WEIGHTS_FILE)
                write_meta(self.out, self.net, self.arch, cfg, self.norm, self.schema, self.fingerprint, WINDOW,
                           {"residual_gamma": self.residual_gamma, "coupling": self.schema["coupling"],
                            "best_epoch": self.best_epoch, "val_loss": self.best, "val_rmse": rmse.tolist(),
                            "history": self.history, "dataset_path": str(self.data)})
            else:
                self.bad_epochs += 1
            self.save_checkpoint()
            bar.update(1)
            bar.set_postfix(train=f"{train_loss:.4g}", val=f"{val_loss:.4g}", best=f"{self.best:.4g}",
                            s=f"{time.perf_counter() - t0:.0f}")
            if on_epoch is not None:
                on_epoch(self.epoch, val_loss)
        bar.close()
        return {"net": self.net, "epochs": self.epoch, "best_epoch": self.best_epoch, "val_loss": self.best,
                "out": str(self.out)}


def train(data: str | Path, net: str, arch: ArchConfig, cfg: TrainConfig, out: str | Path, resume: bool = False,
          progress: bool = True, on_epoch=None) -> dict:
    open_dataset(data).close()  # a missing, corrupt or foreign file fails here, before anything is written
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not resume:
        raise ConfigError(f"{out} is not empty: resume its run, or train into another directory")
    out.mkdir(parents=True, exist_ok=True)
    run = TrainingRun(data, net, arch, cfg, out)
    if resume and (out / "checkpoint.pt").exists():
        run.load_checkpoint()
    return run.run(progress, on_epoch)
