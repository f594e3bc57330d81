#!/usr/bin/env python
"""Is a CA void's place in its slab learnable from the stage-2 inputs, and what would it be worth?

    python tools/ca_void_place.py probe  [--vehicle CRH2] [--epochs 40]
    python tools/ca_void_place.py oracle --arm A|B [--vehicle CRH2] [--epochs 80] [--warm MODEL]

Both read ``data/degree_ca_anywhere`` (voids anywhere in a slab; 275 / 325 km/h held out) with the
shipped CA span settings (555 samples over 13 m from 3.4 m ahead, start jitter 2.5 m, 2 % noise,
measured minus reference), one network of the shipped CA architecture (width 8, head_positions 16).
README_degree, "CA voids: telling the network where the void lies in its slab", has the readings.

* ``probe``: the network from scratch with a linear head on its adaptation features, trained on the
  place target alone (:func:`rail_detect.degree_data.defect_place_targets`: cos / sin of the void
  start's phase in the 6.5 m slab pitch and in the 0.65 m fastener spacing; smooth L1, no classifier
  loss) on training crops within the margins. Prints every 5 epochs the error per component and the
  slab phase's mean circular error in m (a constant guess: 0.637 and 1.625 m), on the validation
  split and on the held-out runs.
* ``oracle``: the classifier, trained with cross-entropy as stage 2 is. Arm A has the 5 channels;
  arm B adds cos / sin(2 pi x / 6.5 m) per wheelset, x the true track coordinate of each sample, so
  the network is told where the slab joints lie in its crop. ``--warm MODEL`` starts from member 0 of
  a shipped stage-2 CA model (B's oracle channels enter with zero stem weights, so B starts as that
  member) for ``--epochs`` at lr 0.0005, patience 40; without it, from scratch at lr 0.002. Prints
  one JSON line: exact and within-one accuracy on the held-out runs (drawn and exact starts) and on
  ``data/degree_ca_anywhere_test_large`` (drawn starts, seed 0).
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

CA_SPAN = dict(span_length_m=13.0, samples=555, span_before_m=3.4, start_jitter_m=2.5, noise_percent=2.0,
               measured_minus_reference=True, wavelength_method="spectral_peak")
SLAB_PITCH_M = 6.5
NET = dict(width=8, head_positions=16, fc_dims=(64, 32))


def _data(path: str, vehicle: str, oracle: bool, workers: int):
    from rail_detect.degree_data import DegreeSpanConfig, build_degree_data, runs_of

    span = DegreeSpanConfig(**CA_SPAN)
    d = build_degree_data(path, "ca_void", span, vehicles=[vehicle], workers=workers, progress=False)
    if not oracle:
        return d
    starts = np.array([float(s.defect["start_m"]) for _, s in runs_of(d.dataset, d.run_id)])
    dx = span.span_length_m / span.samples
    x = starts[:, None] - span.span_before_m - d.margin * dx + np.arange(d.X.shape[-1])[None, :] * dx
    a = 2 * np.pi * x / SLAB_PITCH_M
    extra = np.stack([np.cos(a), np.sin(a)], 1)[:, None].repeat(d.X.shape[1], 1).astype(np.float32)
    return replace(d, X=np.concatenate([d.X, extra], 2))


def _split(d):
    from rail_detect.degree_data import held_out_split

    tr, te = held_out_split(d, (275, 325))
    return d.subset(tr), d.subset(te)


def probe(args: argparse.Namespace) -> None:
    import torch
    import torch.nn.functional as F

    from rail_detect.degree_data import defect_place_targets
    from rail_detect.degree_training import _features_and_logits, channel_rms, crop_inputs, stratified_split
    from rail_detect.resnet1d import MultiWheelsetResNet1d

    torch.set_num_threads(args.threads)
    train, test = _split(_data(args.data, args.vehicle, False, args.workers))
    P, Pte = torch.as_tensor(defect_place_targets(train)), torch.as_tensor(defect_place_targets(test))
    X, Xte = torch.as_tensor(train.X), torch.as_tensor(test.X)
    crop = X.shape[-1] - 2 * train.margin
    spare = X.shape[-1] - crop
    tri, vai = stratified_split(train.y, 0.2, 0)
    torch.manual_seed(0)
    net = MultiWheelsetResNet1d(20, n_wheelsets=4, in_channels=5, **NET)
    net.set_input_scale(channel_rms(crop_inputs(X[tri], np.full(len(tri), spare // 2), crop)))
    head = torch.nn.Linear(net.head.fc3.in_features, P.shape[1])
    opt = torch.optim.AdamW(list(net.parameters()) + list(head.parameters()), lr=2e-3, weight_decay=1e-4)
    rng = np.random.default_rng(1)
    Xva = crop_inputs(X[vai], np.random.default_rng(2).integers(0, spare + 1, len(vai)), crop)
    Xho = crop_inputs(Xte, np.random.default_rng(3).integers(0, spare + 1, len(Xte)), crop)

    @torch.no_grad()
    def errors(x, p):
        net.eval(), head.eval()
        pred = torch.cat([head(_features_and_logits(net, x[i:i + 64])[0]) for i in range(0, len(x), 64)])
        net.train(), head.train()
        d = torch.remainder(torch.atan2(pred[:, 1], pred[:, 0]) - torch.atan2(p[:, 1], p[:, 0]) + np.pi,
                            2 * np.pi) - np.pi
        return (pred - p).abs().mean(0).numpy(), float(d.abs().mean() * SLAB_PITCH_M / (2 * np.pi))

    print(f"{args.vehicle}: {len(tri)} train / {len(vai)} val / {len(Xte)} held-out runs; a constant guess "
          f"errs by 0.637 per component and 1.625 m in the slab phase")
    for ep in range(1, args.epochs + 1):
        t0 = time.perf_counter()
        perm = torch.as_tensor(rng.permutation(tri))
        for i in range(0, len(perm), 16):
            bi = perm[i:i + 16]
            if len(bi) < 2:
                continue
            xb = crop_inputs(X[bi], rng.integers(0, spare + 1, len(bi)), crop)
            loss = F.smooth_l1_loss(head(_features_and_logits(net, xb)[0]), P[bi], beta=0.1)
            opt.zero_grad()
            loss.backward()
            opt.step()
        if ep % 5 == 0 or ep == 1:
            (cv, ev), (ch, eh) = errors(Xva, P[vai]), errors(Xho, Pte)
            print(f"epoch {ep:3d} ({time.perf_counter() - t0:.1f} s): val slab cos/sin {cv[0]:.3f}/{cv[1]:.3f} "
                  f"fastener {cv[2]:.3f}/{cv[3]:.3f}, slab phase {ev:.2f} m | held-out slab {ch[0]:.3f}/{ch[1]:.3f} "
                  f"fastener {ch[2]:.3f}/{ch[3]:.3f}, slab phase {eh:.2f} m", flush=True)


def _widened(path: str, in_channels: int):
    """Member 0 of a stage-2 model file with ``in_channels`` per wheelset; the new channels' stem
    weights are zero (and their input scale 1), so it reads as the member does."""
    import torch

    from rail_detect.model_store import load_torch_model
    from rail_detect.resnet1d import MultiWheelsetResNet1d

    member = load_torch_model(path)[0].members[0]
    net = MultiWheelsetResNet1d(member.config["num_classes"], n_wheelsets=member.config["n_wheelsets"],
                                in_channels=in_channels, **{k: v for k, v in member.config.items()
                                                             if k not in ("num_classes", "n_wheelsets", "in_channels")})
    state = net.state_dict()
    for k, v in member.state_dict().items():
        if state[k].shape == v.shape:
            state[k] = v.clone()
        elif k == "input_scale":
            state[k] = torch.ones_like(state[k])
            state[k][:v.shape[0]] = v
        else:  # a stem's first convolution, (out, channels, kernel)
            state[k] = torch.zeros_like(state[k])
            state[k][:, :v.shape[1]] = v
    net.load_state_dict(state)
    return net


def oracle(args: argparse.Namespace) -> None:
    from rail_detect.degree_pipeline import classification_metrics
    from rail_detect.degree_training import fit_degree_model, predict_labels

    with_oracle = args.arm == "B"
    train, test = _split(_data(args.data, args.vehicle, with_oracle, args.workers))
    large = _data(args.test_large, args.vehicle, with_oracle, args.workers)
    common = dict(num_classes=20, crop_length=CA_SPAN["samples"], val_fraction=0.2, epochs=args.epochs,
                  batch_size=8, select_on="val_accuracy", seed=0, progress=False, num_threads=args.threads)
    if args.warm:
        model, hist = fit_degree_model(train.X, train.y, model=_widened(args.warm, train.X.shape[2]), lr=5e-4,
                                       patience=40, **common)
    else:
        model, hist = fit_degree_model(train.X, train.y, model_kwargs=NET, lr=2e-3, patience=args.epochs, **common)
    out = {"arm": args.arm, "warm": args.warm, "channels": int(train.X.shape[2]), "best_epoch": hist["best_epoch"],
           "val_acc_best": max(hist["val_acc"])}
    for name, d, exact in (("heldout_drawn", test, False), ("test_large_drawn", large, False),
                           ("heldout_exact", test, True)):
        x = d.centred().X if exact else d.crops(d.start_offsets(0, within_m=2.5)).X
        pred = predict_labels(model, x)
        m = classification_metrics(d.y, pred, 20)
        out[name] = {"n": m["n"], "exact": int(np.sum(pred == d.y)), "accuracy": m["accuracy"],
                     "within_one": float(np.mean(np.abs(pred - d.y) <= 1))}
    print(json.dumps(out))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    verbs = p.add_subparsers(dest="verb", required=True)
    for name in ("probe", "oracle"):
        v = verbs.add_parser(name)
        v.add_argument("--vehicle", default="CRH2", choices=("CRH3", "CRH2"))
        v.add_argument("--data", default="data/degree_ca_anywhere")
        v.add_argument("--epochs", type=int, default=40 if name == "probe" else 80)
        v.add_argument("--workers", type=int, default=1, help="processes building the inputs")
        v.add_argument("--threads", type=int, default=1, help="torch CPU threads")
    o = verbs.choices["oracle"]
    o.add_argument("--arm", required=True, choices=("A", "B"), help="A: the 5 channels; B: with the slab oracle")
    o.add_argument("--test-large", default="data/degree_ca_anywhere_test_large")
    o.add_argument("--warm", default=None, help="start from member 0 of this stage-2 CA model file")
    args = p.parse_args()
    (probe if args.verb == "probe" else oracle)(args)


if __name__ == "__main__":
    main()
