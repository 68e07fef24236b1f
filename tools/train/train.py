#!/usr/bin/env python3
"""Train one of the paper's six steering models on an e2e-steer dataset.

    python tools/train/train.py MODEL --data DIR [--out out/train/MODEL] [options]

MODEL is one of regression, classification, mdn, ebm, ebm_temporal,
ebm_soft. PyTorch on the CPU, seeded. The paper's set-up: Adam-family
optimiser with lr 1e-3, betas (0.9, 0.999), weight decay 1e-2; early
stopping on the validation MAE with patience 10. Validation is whole
recordings (the split fields of meta.json, else whole tracks held out).

Writes into --out: MODEL.onnx (the export, checked against onnxruntime),
MODEL.pt (best weights + what is needed to re-export), MODEL.json (the
summary: epochs, minutes, best validation MAE and whiteness, seed, the
export check), MODEL-curves.png. See tools/train/README.md.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import math
import os
import platform
import sys
import time

import numpy as np
import torch

import e2e_dataset
import export_onnx
import formulations
import pilotnet as pn


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", choices=sorted(pn.MODELS))
    ap.add_argument("--data", required=True, help="dataset directory (docs/dataset-format.md)")
    ap.add_argument("--out", help="output directory (default out/train/MODEL)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (1 or 2 on this machine)")
    g = ap.add_argument_group("budget")
    g.add_argument("--batch-size", type=int, default=128, help="frames per step (pairs of frames for ebm_temporal)")
    g.add_argument("--epoch-samples", type=int, default=16384,
                   help="training frames per epoch, drawn without replacement (0 = the whole training split)")
    g.add_argument("--max-epochs", type=int, default=100)
    g.add_argument("--patience", type=int, default=10, help="early stopping: epochs without a better val MAE")
    g.add_argument("--max-minutes", type=float, default=30.0,
                   help="no new epoch once training + validation would pass this (0 = no limit)")
    g.add_argument("--val-max-samples", type=int, default=4096,
                   help="validation frames, as evenly spread runs of consecutive frames (0 = all)")
    g = ap.add_argument_group("optimiser")
    g.add_argument("--lr", type=float, default=1e-3)
    g.add_argument("--weight-decay", type=float, default=1e-2)
    g.add_argument("--optimizer", choices=["auto", "adam", "adamw"], default="auto",
                   help="auto: AdamW for regression/classification/MDN, Adam for the EBMs (as the authors' code)")
    g.add_argument("--plateau-patience", type=int, default=-1,
                   help="lr x0.1 after this many epochs without a better val MAE (the authors' code: 2, "
                        "with 16x larger epochs); -1 = off")
    g.add_argument("--ebm-step-lr", choices=["on", "off"], default="on",
                   help="EBMs: lr x0.99 every 100 steps (authors' StepLR)")
    g = ap.add_argument_group("formulation")
    g.add_argument("--temporal-alpha", type=float, default=1.0)
    g.add_argument("--temporal-norm", choices=["l2", "l1"], default="l2",
                   help="ebm_temporal: mean squared (l2, the authors' default) or absolute difference")
    g.add_argument("--soft-temperature", type=float, default=2.5e-3)
    g = ap.add_argument_group("data")
    g.add_argument("--val-recordings", help="comma-separated recording names to validate on (overrides split fields)")
    g.add_argument("--val-fraction", type=float, default=0.2, help="without split fields: share of samples held out")
    g.add_argument("--exclude-style", action="append", default=[], help="leave recordings of this style out entirely")
    g.add_argument("--no-recovery", action="store_true", help="drop rows with a non-zero recovery offset/heading")
    g = ap.add_argument_group("export")
    g.add_argument("--ebm-form", choices=["concat", "reference"], default="concat")
    g.add_argument("--check-images", type=int, default=32)
    g.add_argument("--channels-last", choices=["on", "off"], default="on", help="NHWC conv kernels (faster on CPU)")
    g.add_argument("--quiet", action="store_true")
    return ap.parse_args(argv)


def to_input(u8: np.ndarray, channels_last: bool) -> torch.Tensor:
    """uint8 NHWC -> float32 NCHW / 255, exactly as the node (float32(u8) / 255)."""
    t = torch.from_numpy(u8).permute(0, 3, 1, 2).float().div_(255.0)
    return t if channels_last else t.contiguous()


def val_subset(ds: e2e_dataset.Dataset, val: np.ndarray, cap: int, run: int = 32) -> np.ndarray:
    """At most ``cap`` validation samples as evenly spread runs of ``run``
    consecutive rows (so consecutive pairs survive for the whiteness)."""
    if cap <= 0 or len(val) <= cap:
        return val
    runs = [val[i:i + run] for i in range(0, len(val), run)]
    pick = np.unique(np.linspace(0, len(runs) - 1, max(1, cap // run)).round().astype(int))
    return np.concatenate([runs[i] for i in pick])


def pair_positions(ds: e2e_dataset.Dataset, samples: np.ndarray) -> np.ndarray:
    """Positions j in ``samples`` (sorted) where samples[j], samples[j+1] are consecutive frames."""
    starts = set(ds.pair_starts(samples).tolist())
    j = np.flatnonzero(samples[1:] == samples[:-1] + 1)
    return np.array([k for k in j if int(samples[k]) in starts], dtype=np.int64)


class Batches:
    """Seeded epochs of training batches: frames, or pairs (i, i+1) interleaved."""

    def __init__(self, ds: e2e_dataset.Dataset, train: np.ndarray, pairs: bool, rng: np.random.Generator):
        self.ds, self.pairs, self.rng = ds, pairs, rng
        self.pool = ds.pair_starts(train) if pairs else train
        if len(self.pool) == 0:
            raise SystemExit("no training samples" + (" with a consecutive next frame" if pairs else ""))
        self.order = rng.permutation(self.pool)
        self.pos = 0

    def _take(self, n: int) -> np.ndarray:
        out = []
        while n > 0:
            if self.pos >= len(self.order):
                self.order, self.pos = self.rng.permutation(self.pool), 0
            k = min(n, len(self.order) - self.pos)
            out.append(self.order[self.pos:self.pos + k])
            self.pos += k
            n -= k
        return np.concatenate(out)

    def epoch(self, frames: int, batch: int):
        per = 2 if self.pairs else 1
        steps = max(1, frames // batch)
        for _ in range(steps):
            s = self._take(batch // per)
            if self.pairs:
                s = np.stack([s, s + 1], axis=1).reshape(-1)
            yield s


def evaluate(net, form, ds, samples, pairs_pos, channels_last, batch=256) -> dict:
    net.eval()
    preds = []
    for i in range(0, len(samples), batch):
        x = to_input(ds.images(samples[i:i + batch]), channels_last)
        preds.append(form.decode(net, x).numpy().astype(np.float64))
    p = np.concatenate(preds)
    y = ds.index["steering_rad"][samples]
    st = ds.index["stamp_ns"][samples]
    err = np.degrees(p - y)
    return {
        "mae_deg": float(np.mean(np.abs(err))),
        "rmse_deg": float(np.sqrt(np.mean(err ** 2))),
        "whiteness_deg_s": e2e_dataset.whiteness_deg_s(p, st, pairs_pos),
        "expert_whiteness_deg_s": e2e_dataset.whiteness_deg_s(y, st, pairs_pos),
    }


def plot(history: list[dict], path: str, title: str, expert_w: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    ax[0].plot(ep, [h["train_loss"] for h in history], "o-")
    ax[0].set(title="training loss", xlabel="epoch")
    ax[1].plot(ep, [h["val_mae_deg"] for h in history], "o-", label="MAE")
    ax[1].plot(ep, [h["val_rmse_deg"] for h in history], ".--", label="RMSE")
    best = min(history, key=lambda h: h["val_mae_deg"])
    ax[1].plot([best["epoch"]], [best["val_mae_deg"]], "r*", ms=12, label=f"best {best['val_mae_deg']:.2f}")
    ax[1].set(title="validation error (deg)", xlabel="epoch")
    ax[1].legend()
    ax[2].plot(ep, [h["val_whiteness_deg_s"] for h in history], "o-", label="model")
    ax[2].axhline(expert_w, color="k", ls=":", label=f"expert {expert_w:.1f}")
    ax[2].set(title="validation whiteness (deg/s)", xlabel="epoch")
    ax[2].legend()
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def sha256_file(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for b in iter(lambda: fh.read(1 << 20), b""):
            h.update(b)
    return h.hexdigest()


def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    t_start = time.time()
    log = (lambda *_: None) if a.quiet else (lambda *m: print(*m, flush=True))
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
    rng = np.random.default_rng(a.seed)
    out = a.out or os.path.join("out", "train", a.model)
    os.makedirs(out, exist_ok=True)
    channels_last = a.channels_last == "on"

    ds = e2e_dataset.Dataset(a.data)
    split = e2e_dataset.split_recordings(ds, a.val_fraction, a.seed,
                                         a.val_recordings.split(",") if a.val_recordings else None, a.exclude_style)
    train = ds.samples_of(split["train"])
    val_all = ds.samples_of(split["val"])
    if a.no_recovery:
        keep = np.ones(ds.n, dtype=bool)
        for c in ("recovery_offset_m", "recovery_heading_rad"):
            if c in ds.index:
                v = ds.index[c]
                keep &= ~(np.nan_to_num(v) != 0)
        train, val_all = train[keep[train]], val_all[keep[val_all]]
    val = val_subset(ds, val_all, a.val_max_samples)
    val_pairs = pair_positions(ds, val)
    form = formulations.Formulation(a.model, a.temporal_alpha, a.temporal_norm, a.soft_temperature)
    batches = Batches(ds, train, form.needs_pairs, rng)
    epoch_frames = a.epoch_samples if a.epoch_samples > 0 else len(train)
    log(f"{a.model}: {len(train)} training frames ({len(split['train'])} recordings), "
        f"{len(val)}/{len(val_all)} validation frames ({len(split['val'])} recordings, {len(val_pairs)} consecutive pairs); "
        f"{epoch_frames} frames per epoch, batch {a.batch_size}, {a.threads} thread(s)")

    net = pn.build(a.model)
    if channels_last:
        net = net.to(memory_format=torch.channels_last)
    opt_kind = a.optimizer if a.optimizer != "auto" else ("adam" if form.kind == "ebm" else "adamw")
    opt_cls = torch.optim.Adam if opt_kind == "adam" else torch.optim.AdamW
    opt = opt_cls(net.parameters(), lr=a.lr, betas=(0.9, 0.999), eps=1e-8, weight_decay=a.weight_decay)
    step_lr = (torch.optim.lr_scheduler.StepLR(opt, step_size=100, gamma=0.99)
               if form.kind == "ebm" and a.ebm_step_lr == "on" else None)
    plateau = (torch.optim.lr_scheduler.ReduceLROnPlateau(opt, "min", factor=0.1, patience=a.plateau_patience)
               if a.plateau_patience >= 0 else None)

    history: list[dict] = []
    best, best_state, since_best = math.inf, None, 0
    stop = "max epochs"
    t_train0 = time.time()
    last_epoch_s = 0.0
    steps = 0
    for epoch in range(1, a.max_epochs + 1):
        if a.max_minutes > 0 and (time.time() - t_train0 + last_epoch_s) / 60 > a.max_minutes:
            stop = "time budget"
            break
        t0 = time.time()
        net.train()
        sums: dict[str, float] = {}
        n = 0
        for s in batches.epoch(epoch_frames, a.batch_size):
            x = to_input(ds.images(s), channels_last)
            y = torch.from_numpy(ds.index["steering_rad"][s].astype(np.float32))
            loss, parts = form.loss(net, x, y)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if step_lr is not None:
                step_lr.step()
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + v
            n += 1
            steps += 1
            if not math.isfinite(parts["loss"]):
                raise SystemExit(f"{a.model}: loss is {parts['loss']} at epoch {epoch}")
        t1 = time.time()
        m = evaluate(net, form, ds, val, val_pairs, channels_last)
        t2 = time.time()
        h = {"epoch": epoch, "train_loss": sums["loss"] / n,
             **{f"train_{k}": v / n for k, v in sums.items() if k != "loss"},
             **{f"val_{k}": v for k, v in m.items() if k != "expert_whiteness_deg_s"},
             "lr": opt.param_groups[0]["lr"], "train_s": round(t1 - t0, 2), "val_s": round(t2 - t1, 2),
             "train_frames_s": round(n * a.batch_size / (t1 - t0), 1)}
        history.append(h)
        better = m["mae_deg"] < best
        if better:
            best, since_best = m["mae_deg"], 0
            best_state = copy.deepcopy(net.state_dict())
        else:
            since_best += 1
        log(f"{'*' if better else ' '}epoch {epoch:3d} loss {h['train_loss']:.4f} val MAE {m['mae_deg']:.3f} deg "
            f"W {m['whiteness_deg_s']:.1f} deg/s (expert {m['expert_whiteness_deg_s']:.1f}) lr {h['lr']:.2g} "
            f"[{h['train_s']:.0f}+{h['val_s']:.0f} s, {h['train_frames_s']:.0f} frames/s]")
        if plateau is not None:
            plateau.step(m["mae_deg"])
        last_epoch_s = t2 - t0
        if since_best >= a.patience:
            stop = f"early stopping (patience {a.patience})"
            break
    train_minutes = (time.time() - t_train0) / 60
    net.load_state_dict(best_state)
    net = net.to(memory_format=torch.contiguous_format)
    best_h = min(history, key=lambda h: h["val_mae_deg"])
    expert_w = e2e_dataset.whiteness_deg_s(ds.index["steering_rad"][val], ds.index["stamp_ns"][val], val_pairs)

    idx_path = os.path.join(a.data, "index.csv")
    dataset_info = {
        "created_by": ds.meta.get("created_by", ""), "name": ds.meta.get("name", os.path.basename(os.path.normpath(a.data))),
        "samples": ds.n, "index_sha256": sha256_file(idx_path),
    }
    training = {
        "model": a.model, "formulation": form.kind, "seed": a.seed, "epochs": len(history),
        "best_epoch": best_h["epoch"], "stopped": stop, "steps": steps, "batch_size": a.batch_size, "epoch_samples": epoch_frames,
        "optimizer": opt_kind, "lr": a.lr, "weight_decay": a.weight_decay, "patience": a.patience,
        "plateau_patience": a.plateau_patience, "ebm_step_lr": a.ebm_step_lr if form.kind == "ebm" else None,
        "temporal": {"alpha": a.temporal_alpha, "norm": a.temporal_norm} if a.model == "ebm_temporal" else None,
        "soft_temperature": a.soft_temperature if a.model == "ebm_soft" else None,
        "threads": a.threads, "channels_last": channels_last,
    }
    val_info = {"mae_deg": best_h["val_mae_deg"], "rmse_deg": best_h["val_rmse_deg"],
                "whiteness_deg_s": best_h["val_whiteness_deg_s"], "expert_whiteness_deg_s": expert_w,
                "samples": int(len(val)), "consecutive_pairs": int(len(val_pairs))}
    meta = {
        "e2e_steer.formulation": form.kind,
        "e2e_steer.model": a.model,
        "e2e_steer.contract": "+".join(export_onnx.OUTPUTS[form.kind]),
        "e2e_steer.trained": "true",
        "e2e_steer.seed": str(a.seed),
        "e2e_steer.units": "steering-wheel angle rad, positive = left",
        "e2e_steer.epochs": str(len(history)),
        "e2e_steer.best_epoch": str(best_h["epoch"]),
        "e2e_steer.val_mae_deg": f"{best_h['val_mae_deg']:.4f}",
        "e2e_steer.val_whiteness_deg_s": f"{best_h['val_whiteness_deg_s']:.3f}",
        "e2e_steer.dataset": json.dumps(dataset_info, sort_keys=True),
        "e2e_steer.training": json.dumps(training, sort_keys=True),
    }
    if form.kind in ("classification", "ebm"):
        meta["e2e_steer.grid"] = f"float32(numpy.linspace({pn.GRID_MIN}, {pn.GRID_MAX}, {pn.GRID_N}))"
    doc = (f"PilotNet {a.model} ({form.kind}), TRAINED by e2e-steer tools/train/train.py on dataset "
           f"{dataset_info['name']} ({len(train)} training frames), seed {a.seed}, {len(history)} epochs, "
           f"best validation MAE {best_h['val_mae_deg']:.3f} deg. Input x float32 [1,3,68,264] RGB /255 NCHW; "
           "steering-wheel angle in rad, positive = left.")
    onnx_path = os.path.join(out, f"{a.model}.onnx")
    t_e = time.time()
    export_onnx.export(a.model, net, onnx_path, meta, doc, a.ebm_form)
    ck_idx = val[np.linspace(0, len(val) - 1, min(a.check_images, len(val))).astype(np.int64)]
    check = export_onnx.check(a.model, net, onnx_path, ds.images(ck_idx), a.ebm_form)
    export_s = time.time() - t_e
    torch.save({"model": a.model, "state_dict": net.state_dict(), "metadata": meta, "doc": doc},
               os.path.join(out, f"{a.model}.pt"))
    plot(history, os.path.join(out, f"{a.model}-curves.png"),
         f"{a.model}: {len(train)} training frames, seed {a.seed}", expert_w)
    summary = {
        "model": a.model, "formulation": form.kind, "seed": a.seed,
        "epochs": len(history), "best_epoch": best_h["epoch"], "stopped": stop,
        "minutes": round((time.time() - t_start) / 60, 2), "train_minutes": round(train_minutes, 2),
        "best_val_mae_deg": best_h["val_mae_deg"], "val": val_info,
        "onnx": {"file": os.path.basename(onnx_path), "sha256": sha256_file(onnx_path), "export_s": round(export_s, 2),
                 **check},
        "dataset": dataset_info, "split": split, "train_samples": int(len(train)),
        "params": pn.param_count(net), "training": training, "history": history,  # training has no times:
        # it goes into the ONNX metadata, so the same data, seed and options give the same file
        "host": {"torch": torch.__version__, "python": platform.python_version(), "cpus": os.cpu_count(),
                 "load_avg_at_end": os.getloadavg()},
    }
    with open(os.path.join(out, f"{a.model}.json"), "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1)
        fh.write("\n")
    log(f"{a.model}: {len(history)} epochs ({stop}), {train_minutes:.1f} min training; best epoch {best_h['epoch']} "
        f"val MAE {best_h['val_mae_deg']:.3f} deg, W {best_h['val_whiteness_deg_s']:.1f} deg/s; "
        f"{onnx_path} ({check['bytes']} bytes) onnxruntime vs PyTorch max abs diff "
        + ", ".join(f"{k} {v:.2g}" for k, v in check["max_abs_diff"].items())
        + f", index mismatches {check['index_mismatches']}/{check['images']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
