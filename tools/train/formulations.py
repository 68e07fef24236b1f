"""Losses and decoding of the six models (the paper's set-up).

Every ``loss`` takes the model, a float batch ``x`` [B, 3, 68, 264] and the
labels ``y`` [B] (steering-wheel rad) and returns (loss, parts) where parts
is a dict of floats for the log. ``decode`` gives the angle the exported graph
gives (argmax / argmin / best component), for validation.

- regression: L1 (MAE) loss.
- classification: softmax cross-entropy over 512 bins on [-4.5, 4.5] rad;
  the label's class is its nearest bin centre.
- MDN: negative log-likelihood of a 5-Gaussian mixture.
- EBM: energies of 513 candidates, the ground truth followed by the 512 grid
  points; cross-entropy of the softmax of -energies with the ground truth as
  the class (the authors shuffle the candidates first; softmax, cross-entropy
  and the head's BatchNorm do not depend on the order, so it is left out).
- EBM with temporal smoothing: the batch is pairs of consecutive frames
  (rows 2k, 2k+1); L = CE + alpha * L_temp with
  L_temp = mean over pairs and the 512 grid entries of d(e_t - e_{t+1}),
  the ground-truth entries left out (masked), d = squared difference
  (``l2``, torch's MSELoss: the authors' default) or absolute (``l1``);
  alpha = 1.0.
- EBM with soft targets: the same candidates, cross-entropy against
  p* = softmax(-(a - a_GT)^2 / T) over the candidates, T = 2.5e-3.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

import pilotnet as pn

LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def nearest_bin(y: torch.Tensor, n: int = pn.GRID_N) -> torch.Tensor:
    step = (pn.GRID_MAX - pn.GRID_MIN) / (n - 1)
    return torch.clamp(torch.round((y - pn.GRID_MIN) / step), 0, n - 1).long()


def mdn_nll(pi_logits: torch.Tensor, mu: torch.Tensor, sigma: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    z = (y.unsqueeze(1) - mu) / sigma
    log_comp = -0.5 * z * z - torch.log(sigma) - LOG_SQRT_2PI
    return -torch.logsumexp(F.log_softmax(pi_logits, dim=1) + log_comp, dim=1).mean()


class Formulation:
    """The loss and decoding of one model name (pilotnet.MODELS)."""

    def __init__(self, model: str, temporal_alpha: float = 1.0, temporal_norm: str = "l2",
                 soft_temperature: float = 2.5e-3):
        self.model = model
        self.kind = pn.MODELS[model]
        self.temporal_alpha = temporal_alpha
        self.temporal_norm = temporal_norm
        self.soft_temperature = soft_temperature
        self.grid = pn.grid()
        self.needs_pairs = model == "ebm_temporal"

    def loss(self, net: torch.nn.Module, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, dict]:
        k = self.kind
        if k == "regression":
            loss = F.l1_loss(net(x)[:, 0], y)
            return loss, {"loss": loss.item()}
        if k == "classification":
            loss = F.cross_entropy(net(x), nearest_bin(y))
            return loss, {"loss": loss.item()}
        if k == "mdn":
            loss = mdn_nll(*net(x), y)
            return loss, {"loss": loss.item()}
        # EBMs: candidate 0 is the ground truth, 1..512 the grid
        b = y.shape[0]
        cands = torch.cat([y.unsqueeze(1), self.grid.unsqueeze(0).expand(b, -1)], dim=1)  # [B, 513]
        logits = -net(x, cands)
        if self.model == "ebm_soft":
            target = torch.softmax(-((cands - y.unsqueeze(1)) ** 2) / self.soft_temperature, dim=1)
            ce = -(target * F.log_softmax(logits, dim=1)).sum(dim=1).mean()
        else:
            ce = F.cross_entropy(logits, torch.zeros(b, dtype=torch.long))
        parts = {"ce": ce.item()}
        loss = ce
        if self.model == "ebm_temporal":
            d = logits[0::2, 1:] - logits[1::2, 1:]  # ground-truth column masked out
            lt = (d * d).mean() if self.temporal_norm == "l2" else d.abs().mean()
            loss = ce + self.temporal_alpha * lt
            parts["temporal"] = lt.item()
        parts["loss"] = loss.item()
        return loss, parts

    @torch.no_grad()
    def decode(self, net: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
        """The angle [B] (rad) as the exported graph decodes it."""
        k = self.kind
        if k == "regression":
            return net(x)[:, 0]
        if k == "classification":
            return self.grid[torch.argmax(net(x), dim=1)]
        if k == "mdn":
            pi, mu, _ = net(x)
            return mu.gather(1, torch.argmax(pi, dim=1, keepdim=True))[:, 0]
        e = net(x, self.grid)
        return self.grid[torch.argmin(e, dim=1)]
