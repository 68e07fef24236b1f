"""PilotNet and the heads of the paper's formulations (PyTorch).

One backbone for every model (models/README.md, ../shared/facts/reference-stack.md):
Conv 24, 36, 48 (5x5, stride 2), Conv 64, 64 (3x3), each BatchNorm +
LeakyReLU (slope 0.01); flatten to 1664 features. Then the fully connected
part 100-BN-50-BN-10 with LeakyReLU, and the output layer of the
formulation:

- regression: 10 -> 1 (rad);
- classification: 10 -> 512 logits over the grid;
- MDN: three 10 -> 5 layers: weight logits, means (rad), sigmas
  (ELU + 1 + 1e-4, so > 0);
- EBM: the fully connected part takes 1665 inputs (the 1664 features and
  one candidate angle) and ends in 10 -> 1, an energy per candidate; as in
  the authors' PilotnetEBM, with BatchNorm after the first two layers.

The EBM's first layer is one Linear(1665, 100), so the export can append the
candidate column to the features inside the graph (the reference form). In
training it is computed split (features times their columns once, plus the
candidate times its column), the same sum without 513 copies of the features.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

H, W = 68, 264
N_FEATURES = 1664
GRID_N, GRID_MIN, GRID_MAX = 512, -4.5, 4.5
N_MDN = 5
SIGMA_FLOOR = 1e-4  # rad, keeps the MDN's NLL finite

FORMULATIONS = ("regression", "classification", "mdn", "ebm")
# model name -> formulation
MODELS = {
    "regression": "regression",
    "classification": "classification",
    "mdn": "mdn",
    "ebm": "ebm",
    "ebm_temporal": "ebm",
    "ebm_soft": "ebm",
}


def grid() -> torch.Tensor:
    """float32(numpy.linspace(-4.5, 4.5, 512)): the bin centres / candidates of the contracts."""
    return torch.from_numpy(np.linspace(GRID_MIN, GRID_MAX, GRID_N).astype(np.float32))


def backbone() -> nn.Sequential:
    layers: list[nn.Module] = []
    c_in = 3
    for c_out, k, s in ((24, 5, 2), (36, 5, 2), (48, 5, 2), (64, 3, 1), (64, 3, 1)):
        layers += [nn.Conv2d(c_in, c_out, k, stride=s), nn.BatchNorm2d(c_out), nn.LeakyReLU(0.01)]
        c_in = c_out
    layers.append(nn.Flatten())
    return nn.Sequential(*layers)


def fc_part(n_in: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(n_in, 100), nn.BatchNorm1d(100), nn.LeakyReLU(0.01),
        nn.Linear(100, 50), nn.BatchNorm1d(50), nn.LeakyReLU(0.01),
        nn.Linear(50, 10), nn.LeakyReLU(0.01),
    )


class PilotNet(nn.Module):
    """Regression (n_out 1) or classification (n_out 512)."""

    def __init__(self, n_out: int):
        super().__init__()
        self.features = backbone()
        self.fc = fc_part(N_FEATURES)
        self.out = nn.Linear(10, n_out)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out(self.fc(self.features(x)))


class PilotNetMDN(nn.Module):
    def __init__(self, n_components: int = N_MDN):
        super().__init__()
        self.features = backbone()
        self.fc = fc_part(N_FEATURES)
        self.pi = nn.Linear(10, n_components)
        self.mu = nn.Linear(10, n_components)
        self.sigma = nn.Linear(10, n_components)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        h = self.fc(self.features(x))
        return self.pi(h), self.mu(h), F.elu(self.sigma(h)) + (1.0 + SIGMA_FLOOR)


class PilotNetEBM(nn.Module):
    def __init__(self):
        super().__init__()
        self.features = backbone()
        self.head = nn.Sequential(
            nn.Linear(N_FEATURES + 1, 100), nn.BatchNorm1d(100), nn.LeakyReLU(0.01),
            nn.Linear(100, 50), nn.BatchNorm1d(50), nn.LeakyReLU(0.01),
            nn.Linear(50, 10), nn.LeakyReLU(0.01),
            nn.Linear(10, 1),
        )

    def energies(self, feat: torch.Tensor, cands: torch.Tensor) -> torch.Tensor:
        """Energies [B, N] of candidates ``cands`` [B, N] (or [N], shared)
        for features ``feat`` [B, 1664]; the first layer computed split."""
        fc1 = self.head[0]
        w_f, w_c = fc1.weight[:, :N_FEATURES], fc1.weight[:, N_FEATURES]
        b = feat.shape[0]
        if cands.dim() == 1:
            cands = cands.unsqueeze(0).expand(b, -1)
        n = cands.shape[1]
        h = F.linear(feat, w_f, fc1.bias).unsqueeze(1) + cands.unsqueeze(2) * w_c  # [B, N, 100]
        h = self.head[1:](h.reshape(b * n, -1))
        return h.view(b, n)

    def forward(self, x: torch.Tensor, cands: torch.Tensor) -> torch.Tensor:
        return self.energies(self.features(x), cands)


def build(model: str) -> nn.Module:
    f = MODELS[model]
    if f == "regression":
        return PilotNet(1)
    if f == "classification":
        return PilotNet(GRID_N)
    if f == "mdn":
        return PilotNetMDN()
    return PilotNetEBM()


def param_count(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())
