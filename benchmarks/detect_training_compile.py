"""Stage-2 training steps, eager against ``torch.compile`` (inductor), on the shipped fastener network.

The network is the shipped fastener member (``MultiWheelsetResNet1d``, width 8, layers 1-1-1-1, FC 64-32,
positional head 16, 15 classes) on inputs of the shipped fastener span, (4 wheelsets, 5 channels, 725);
``--n`` random spans (default 256), batch 8, AdamW, cross-entropy, one CPU thread (as a member trains).
Prints seconds per pass over the spans for each epoch, the compile time (the first compiled epoch less
the median of the others) and the ratio of the medians (compiled / eager; below 1: compiled is faster).

Run: ``.venv/bin/python benchmarks/detect_training_compile.py [--n 256] [--epochs 4] [--threads 1]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
import torch.nn.functional as F

from rail_detect.resnet1d import MultiWheelsetResNet1d


def _network() -> torch.nn.Module:
    torch.manual_seed(0)
    return MultiWheelsetResNet1d(15, width=8, layers=(1, 1, 1, 1), fc_dims=(64, 32), head_positions=16)


def _epochs(model: torch.nn.Module, forward, X: torch.Tensor, y: torch.Tensor, epochs: int,
            batch: int) -> list[float]:
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    model.train()
    out = []
    for _ in range(epochs):
        t = time.perf_counter()
        for i in range(0, len(X), batch):
            opt.zero_grad()
            F.cross_entropy(forward(X[i:i + batch]), y[i:i + batch]).backward()
            opt.step()
        out.append(time.perf_counter() - t)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=256, help="spans per epoch")
    ap.add_argument("--epochs", type=int, default=4, help="epochs per variant (the first is warm-up)")
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    if args.epochs < 2:
        ap.error("--epochs must be >= 2 (the first epoch is warm-up / compilation)")
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    X = torch.as_tensor(rng.standard_normal((args.n, 4, 5, 725)).astype(np.float32))
    y = torch.as_tensor(rng.integers(0, 15, args.n))
    print(f"torch {torch.__version__}; {args.n} spans x (4, 5, 725), batch {args.batch}, {args.threads} thread(s)")
    eager_net = _network()
    eager = _epochs(eager_net, eager_net, X, y, args.epochs, args.batch)
    compiled_net = _network()
    compiled = _epochs(compiled_net, torch.compile(compiled_net), X, y, args.epochs, args.batch)
    e, c = float(np.median(eager[1:])), float(np.median(compiled[1:]))
    print("eager    s/epoch: " + " ".join(f"{t:.3f}" for t in eager))
    print("compiled s/epoch: " + " ".join(f"{t:.3f}" for t in compiled) + f"  (compile ~{compiled[0] - c:.1f} s)")
    print(f"median of epochs 2..: eager {e:.3f} s, compiled {c:.3f} s; compiled / eager = {c / e:.2f}")


if __name__ == "__main__":
    main()
