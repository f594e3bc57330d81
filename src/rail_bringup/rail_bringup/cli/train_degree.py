"""``railmon train stage2 | stage3`` and the degree part of ``railmon evaluate`` (seed 000 §5.2-5.3).

Wiring (done in cli/train.py and cli/evaluate.py)::

    from rail_bringup.cli.train_degree import add_stage2_parser, add_stage3_parser
    add_stage2_parser(verbs); add_stage3_parser(verbs)      # verbs = train's subparsers

    from rail_bringup.cli.train_degree import add_degree_evaluate_arguments, evaluate_degree
    add_degree_evaluate_arguments(parser)                   # --degree-data ... options
    evaluate_degree(args)                                   # -> 0 or an error string

``railmon train stage2 --defect TYPE --data DIR --out MODEL`` trains the Fig. 13 network on one
vehicle's runs of a dataset (held-out test speeds are left out of training and reported), writes
checkpoints next to the model (``MODEL.ckpt/best.pt``, ``last.pt``) and the training curve
(``MODEL.history.png``). ``railmon train stage3 --source-model MODEL --target-data DIR --out MODEL``
adapts it to the other vehicle of the target dataset without its labels.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

DEFECTS = ("corrugation", "fastener_looseness", "ca_void")
DEFAULT_TEST_SPEEDS = (275.0, 325.0)


def add_parser(stages: Any) -> None:
    """Hook of cli/train.py (it calls ``add_parser`` of every ``train_*`` module): stage2 and stage3."""
    add_stage2_parser(stages)
    add_stage3_parser(stages)


def _span_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--span-length", type=float, default=12.0, help="track per input, m (default 12)")
    p.add_argument("--samples", type=int, default=1024, help="samples per input along the span (default 1024)")
    p.add_argument("--span-before", type=float, default=1.0,
                   help="track ahead of the defect start in the span, m (default 1)")
    p.add_argument("--start-jitter", type=float, default=0.0, metavar="M",
                   help="train for a span start off by up to +-M m, as the stage-1 span start is (default 0; "
                        "--span-before must leave room for it)")
    p.add_argument("--sampling-hz", type=float, default=None,
                   help="decimate the dataset to this rate first (5000, 2500; default: the dataset's)")
    p.add_argument("--noise-percent", type=float, default=2.0,
                   help="white measurement noise on measured and reference records, %% RMS (default 2)")
    p.add_argument("--measured-minus-reference", action="store_true",
                   help="channels 3-4 carry measured minus reference (same information, recombined)")
    p.add_argument("--reference-rms-normalise", action="store_true",
                   help="divide each input's accelerations by the RMS of its reference channels")
    p.add_argument("--gain-normalise", action="store_true",
                   help="corrugation: divide each wheelset's channels by the simulated corrugation gain at the "
                        "run's speed and wavelength (inputs in 0.1 mm of depth; the gain is cached as "
                        "DATA/corrugation_gain_<vehicle>.json, simulated in ~7 min when absent)")
    p.add_argument("--log-amplitude", type=float, default=None, metavar="A0",
                   help="compress accelerations as sign(x) log(1 + |x| / A0), A0 in m/s^2")
    p.add_argument("--wavelength-method", default="eemd", choices=("eemd", "spectral_peak"),
                   help="corrugation: how the wavelength channel is estimated (default eemd; the shipped "
                        "models use spectral_peak)")
    p.add_argument("--side-channels", action="store_true",
                   help="add the half difference of the left and right axle boxes' vertical accelerations "
                        "(reference and measured) as two more channels per wheelset; needs data generated "
                        "with axle_box_sides: true")
    p.add_argument("--residual-lowpass", type=float, default=None, metavar="M",
                   help="with --measured-minus-reference: keep only wavelengths longer than M m in the residual "
                        "channels (zero-phase 4th-order Butterworth along the track; default: off)")


def _train_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--test-speeds", type=float, nargs="+", default=list(DEFAULT_TEST_SPEEDS),
                   help="speeds (km/h) held out of training with their irregularity seeds (default 275 325)")
    p.add_argument("--epochs", type=int, default=60)
    p.add_argument("--patience", type=int, default=12, help="early-stopping patience, epochs (default 12)")
    p.add_argument("--width", type=int, default=16, help="network width (default 16)")
    p.add_argument("--head-positions", type=int, default=1,
                   help="positions kept by the network's final pool (default 1: global average; "
                        "16 for fastener counts and CA void lengths)")
    p.add_argument("--select-on", default="val_loss", choices=("val_loss", "val_accuracy"),
                   help="what picks the best epoch on the validation split (default val_loss)")
    p.add_argument("--offset-weight", type=float, default=0.0,
                   help="stage 2 with --start-jitter: weight of an auxiliary target, where in each training "
                        "crop the defect starts (a regression head used only in training; default 0: none)")
    p.add_argument("--place-weight", type=float, default=0.0,
                   help="stage 2: weight of an auxiliary target, where each defect starts against the slab "
                        "joints and fasteners (from the runs' defect.start_m; used only in training; default 0: none)")
    p.add_argument("--ordinal-sigma", type=float, default=0.0,
                   help="stage 2: train on soft ordinal labels, a Gaussian over the degree classes of this "
                        "width in classes centred on each label (e.g. 0.5; default 0: one-hot labels)")
    p.add_argument("--batch-size", type=int, default=16)
    p.add_argument("--lr", type=float, default=2e-3, help="learning rate (stage 3: --lr / 4)")
    p.add_argument("--dropout", type=float, default=0.2)
    p.add_argument("--feature-activation", default="sigmoid", choices=("sigmoid", "relu", "tanh"))
    p.add_argument("--transfer-epochs", type=int, default=15, help="stage 3 epochs (default 15)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--ensemble", type=int, default=1,
                   help="stage 2: train a seed ensemble of this many networks (seeds SEED, SEED+1, ...) and "
                        "average their probabilities (default 1: one network); stage 3 adapts each member")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    p.add_argument("--jobs", type=int, default=1,
                   help="processes training (stage 3: adapting) the ensemble members side by side; the "
                        "members are the same as with one (default 1)")
    p.add_argument("--workers", type=int, default=1, help="processes building the inputs (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def add_stage2_parser(verbs: Any) -> None:
    """Register ``stage2`` under ``railmon train``."""
    p = verbs.add_parser("stage2", help="Train a stage-2 defect-degree network (seed 000 §5.2)")
    p.add_argument("--defect", required=True, choices=DEFECTS)
    p.add_argument("--data", required=True, nargs="+", metavar="DIR",
                   help="dataset directory (railmon dataset generate); several: their runs together")
    p.add_argument("--out", required=True, help="model file to write (.pt)")
    p.add_argument("--vehicle", default=None, help="vehicle type to train on (default: the dataset's first)")
    p.add_argument("--checkpoint-dir", default=None, help="default: OUT.ckpt/")
    p.add_argument("--resume", action="store_true",
                   help="go on from the checkpoints of an earlier run of the same command (each member's "
                        "last.pt); with a larger --epochs it trains on; the result is that of one "
                        "uninterrupted run. Other settings (any but --epochs) or other inputs are refused")
    p.add_argument("--init-model", default=None, metavar="MODEL",
                   help="warm start: begin from the weights of this stage-2 model file (same defect, vehicle, "
                        "input and architecture; an ensemble gives each member its own) with a fresh optimizer "
                        "at --lr, instead of a fresh initialisation; the model's version is recorded")
    _span_args(p)
    _train_args(p)
    p.set_defaults(func=cmd_stage2)


def add_stage3_parser(verbs: Any) -> None:
    """Register ``stage3`` under ``railmon train``."""
    p = verbs.add_parser("stage3", help="Adapt a stage-2 model to another vehicle type without labels (MFMM, §5.3)",
                         description="Adapt a stage-2 model to another vehicle type without its labels (MFMM, "
                                     "seed 000 §5.3), then record whether to use the adaptation at all: deep "
                                     "embedded validation on the source's held-out runs and the target's unlabelled "
                                     "runs (extra.transfer_choice; the detector node follows it).")
    p.add_argument("--source-model", required=True, help="stage-2 model file")
    p.add_argument("--target-data", required=True, nargs="+", metavar="DIR",
                   help="dataset(s) with the target vehicle's runs")
    p.add_argument("--out", required=True, help="adapted model file to write (.pt)")
    p.add_argument("--source-data", default=None, nargs="+", metavar="DIR",
                   help="dataset(s) with the labelled source runs (default: those in the source model's metadata)")
    p.add_argument("--target-vehicle", default=None,
                   help="target vehicle type (default: the target dataset's vehicle that is not the source's)")
    p.add_argument("--method", default="mfmm", choices=("mmd", "coral", "mom", "mfmm"))
    p.add_argument("--k", type=float, nargs=3, default=[1.0, 1.0, 1.0], metavar=("K1", "K2", "K3"),
                   help="multipliers of the MMD, CORAL, MOM weights (default 1 1 1)")
    p.add_argument("--no-target-batchnorm", action="store_true",
                   help="keep the source BatchNorm statistics (default: re-estimate them on the target runs)")
    p.add_argument("--transfer-redraw", action="store_true",
                   help="models trained for an uncertain start: cut every run at a start drawn afresh every "
                        "step, as stage 2 trains (default: each run cut once, before training)")
    p.add_argument("--pseudo-threshold", type=float, default=None, metavar="P",
                   help="self-training: target runs that the teacher reads with top-class probability >= P "
                        "(0 < P <= 1) are learnt with the teacher's class (default: off)")
    p.add_argument("--pseudo-weight", type=float, default=1.0,
                   help="weight of the pseudo-label cross-entropy (default 1)")
    p.add_argument("--pseudo-labels-from", default=None, metavar="MODEL",
                   help="teacher for --pseudo-threshold: a stage-3 model of the same defect adapted to the "
                        "target vehicle, or a stage-2 model of the same defect (default: the source model)")
    p.add_argument("--checkpoint-dir", default=None, help="default: OUT.ckpt/")
    _train_args(p)
    p.set_defaults(func=cmd_stage3)


def _teacher(args: argparse.Namespace, defect: str, span: Any, target_vehicle: str) -> tuple[Any, dict[str, Any]]:
    """The model of ``--pseudo-labels-from`` (or None) and the metadata entry that names it."""
    if args.pseudo_labels_from is None:
        return None, {}
    if args.pseudo_threshold is None:
        raise ValueError("--pseudo-labels-from needs --pseudo-threshold (the teacher is used for pseudo-labels only)")
    from rail_detect.model_store import load_torch_model

    model, meta = load_torch_model(args.pseudo_labels_from)
    kinds = (f"stage2_degree/{defect}", f"stage3_degree/{defect}")
    if meta.model_kind not in kinds:
        raise ValueError(f"--pseudo-labels-from: {args.pseudo_labels_from} is a {meta.model_kind!r} model; "
                         f"allowed: {list(kinds)}")
    if meta.model_kind.startswith("stage3") and meta.vehicle_type != target_vehicle:
        raise ValueError(f"--pseudo-labels-from: {args.pseudo_labels_from} is adapted to {meta.vehicle_type!r}, "
                         f"not the target vehicle {target_vehicle!r}")
    if meta.extra.get("span") != span.to_dict():
        raise ValueError(f"--pseudo-labels-from: {args.pseudo_labels_from} reads spans built otherwise than the "
                         f"source model's (span settings differ)")
    return model, {"pseudo_labels_from": f"{args.pseudo_labels_from} ({meta.model_kind}, {meta.vehicle_type}, "
                                         f"manifest {meta.training_manifest_sha256[:12]})"}


def _settings(args: argparse.Namespace, **extra: Any) -> Any:
    from rail_detect.degree_pipeline import DegreeTrainSettings

    return DegreeTrainSettings(width=args.width, epochs=args.epochs, patience=args.patience, seed=args.seed,
                               num_threads=args.threads, batch_size=args.batch_size, lr=args.lr,
                               transfer_lr=args.lr / 4, dropout=args.dropout,
                               feature_activation=args.feature_activation, head_positions=args.head_positions,
                               select_on=args.select_on, offset_weight=args.offset_weight,
                               place_weight=args.place_weight, ordinal_sigma=args.ordinal_sigma,
                               ensemble=args.ensemble, jobs=args.jobs,
                               transfer_epochs=args.transfer_epochs, **extra)


def _vehicles_of(path: Any) -> list[str]:
    """Vehicle types of the dataset(s) ``path`` names, in order of appearance."""
    from rail_detect.degree_data import dataset_dirs
    from rail_sim.dataset.store import Dataset

    seen: list[str] = []
    for d in dataset_dirs(path):
        with Dataset(d) as ds:
            for s in ds.specs:
                if s.vehicle not in seen:
                    seen.append(s.vehicle)
    return seen


def _gains(span: Any, data_dir: Any, vehicles: list[str], workers: int, progress: bool) -> dict[str, Any]:
    """Corrugation gains of ``vehicles`` when ``span`` is gain-normalised (cached in the first
    dataset directory of ``data_dir``)."""
    if not span.gain_normalise:
        return {}
    from rail_detect.corrugation_gain import vehicle_gains
    from rail_detect.degree_data import dataset_dirs

    return vehicle_gains(dataset_dirs(data_dir)[0], vehicles, workers, progress)


def _init_model(path: str | None, defect: str, vehicle: str, data: Any) -> tuple[Any, dict[str, Any]]:
    """The stage-2 model of ``--init-model`` (or None) and the metadata entry that names it."""
    if path is None:
        return None, {}
    from rail_detect.degree_pipeline import load_warm_start

    try:
        model, version = load_warm_start(path, defect, vehicle, data)
    except ValueError as exc:
        raise ValueError(f"--init-model: {exc}") from None
    return model, {"initialised_from": version}


def cmd_stage2(args: argparse.Namespace) -> int | str:
    """Train, evaluate on the held-out speeds, save model + metadata + curve."""
    from rail_detect.degree_data import DegreeSpanConfig, build_degree_data, held_out_split
    import numpy as np
    from rail_detect.degree_pipeline import (best_epoch_and_val_accuracy, evaluate_degree, stage2_metadata,
                                             train_degree)
    from rail_detect.degree_training import plot_training_history
    from rail_detect.model_store import save_torch_model

    try:
        span = DegreeSpanConfig(span_length_m=args.span_length, samples=args.samples, sampling_hz=args.sampling_hz,
                                span_before_m=args.span_before, start_jitter_m=args.start_jitter,
                                noise_percent=args.noise_percent,
                                measured_minus_reference=args.measured_minus_reference,
                                log_amplitude_mps2=args.log_amplitude,
                                reference_rms_normalise=args.reference_rms_normalise,
                                gain_normalise=args.gain_normalise, wavelength_method=args.wavelength_method,
                                side_channels=args.side_channels, residual_lowpass_m=args.residual_lowpass)
        vehicle = args.vehicle or _vehicles_of(args.data)[0]
        data = build_degree_data(args.data, args.defect, span, vehicles=[vehicle], workers=args.workers,
                                 progress=not args.no_progress,
                                 gains=_gains(span, args.data, [vehicle], args.workers, not args.no_progress))
        tr, te = held_out_split(data, args.test_speeds)
    except (ValueError, FileNotFoundError) as exc:
        return f"railmon train stage2: {exc}"
    try:
        st = _settings(args)
        init, init_extra = _init_model(args.init_model, args.defect, vehicle, data)
    except ValueError as exc:
        return f"railmon train stage2: {exc}"
    out = Path(args.out)
    ckpt = Path(args.checkpoint_dir) if args.checkpoint_dir else out.with_name(out.name + ".ckpt")
    train, test = data.subset(tr), data.subset(te)
    print(f"stage 2 {args.defect} on {vehicle}: {len(train)} training runs, {len(test)} held-out runs "
          f"(speeds {args.test_speeds} km/h), input {data.input_shape} at {data.fs_hz:g} Hz"
          + (f" with {data.margin} samples of margin each side (start jitter {span.start_jitter_m:g} m)"
             if data.margin else ""))
    if init is not None:
        print(f"warm start from {init_extra['initialised_from']}")
    try:
        model, hist = train_degree(train, settings=st, checkpoint_dir=ckpt, progress=not args.no_progress,
                                   resume=args.resume, init_model=init)
    except ValueError as exc:
        which = " / ".join(o for o, on in (("--init-model", init is not None), ("--resume", args.resume)) if on)
        return f"railmon train stage2: {which + ': ' if which else ''}{exc}"
    met = evaluate_degree(model, test)
    best, val = best_epoch_and_val_accuracy(hist)
    vals = [v for v in (val if isinstance(val, list) else [val]) if v is not None]
    val_acc = float(np.mean(vals)) if vals else float("nan")  # an ensemble: mean over its members
    metrics = {"test_accuracy": met["accuracy"], "macro_precision": met["macro_precision"],
               "macro_recall": met["macro_recall"], "val_accuracy": val_acc, "best_epoch": best,
               "test_speeds_kmh": list(args.test_speeds), "n_train": len(train), "n_test": len(test)}
    save_torch_model(out, model, stage2_metadata(model, train, vehicle, metrics, st, extra=init_extra))
    plot_training_history(hist, out.with_name(out.name + ".history.png"), f"stage 2 {args.defect} {vehicle}")
    print(f"wrote {out}: held-out accuracy {100 * met['accuracy']:.2f}% (validation {100 * val_acc:.2f}%, "
          f"best epoch {best})")
    return 0


def cmd_stage3(args: argparse.Namespace) -> int | str:
    """Adapt a stage-2 model to the target vehicle; report no-transfer vs adapted on held-out target runs."""
    from rail_detect.degree_data import DegreeSpanConfig, build_degree_data, held_out_split
    from rail_detect.degree_pipeline import evaluate_degree, stage3_metadata, transfer_choice, transfer_degree
    from rail_detect.degree_training import plot_training_history
    from rail_detect.model_store import ModelFileError, load_torch_model, model_version, save_torch_model

    try:
        src_model, src_meta = load_torch_model(args.source_model)
        if not src_meta.model_kind.startswith("stage2_degree/"):
            return f"railmon train stage3: {args.source_model} is a {src_meta.model_kind!r} model, not stage 2"
        defect = src_meta.model_kind.split("/", 1)[1]
        span = DegreeSpanConfig(**src_meta.extra["span"])
        source_data = args.source_data or src_meta.extra.get("dataset")
        if not source_data:
            return "railmon train stage3: --source-data is needed (the source model names no dataset)"
        src_vehicle = src_meta.vehicle_type
        tgt_vehicle = args.target_vehicle or next(
            (v for v in _vehicles_of(args.target_data) if v != src_vehicle), None)
        if tgt_vehicle is None or tgt_vehicle == src_vehicle:
            return f"railmon train stage3: the target data has no vehicle type other than {src_vehicle!r}"
        progress = not args.no_progress
        src = build_degree_data(source_data, defect, span, vehicles=[src_vehicle], workers=args.workers,
                                progress=progress, gains=_gains(span, source_data, [src_vehicle], args.workers,
                                                                progress))
        tgt = build_degree_data(args.target_data, defect, span, vehicles=[tgt_vehicle], workers=args.workers,
                                progress=progress, gains=_gains(span, args.target_data, [tgt_vehicle], args.workers,
                                                                progress))
        s_tr, s_te = held_out_split(src, args.test_speeds)
        t_tr, t_te = held_out_split(tgt, args.test_speeds)
        teacher, teacher_extra = _teacher(args, defect, span, tgt_vehicle)
    except (ValueError, FileNotFoundError, ModelFileError, KeyError) as exc:
        return f"railmon train stage3: {exc}"
    try:
        st = _settings(args, k_scale=tuple(args.k), target_batchnorm=not args.no_target_batchnorm,
                       transfer_redraw=args.transfer_redraw, pseudo_threshold=args.pseudo_threshold,
                       pseudo_weight=args.pseudo_weight)
    except ValueError as exc:
        return f"railmon train stage3: {exc}"
    out = Path(args.out)
    ckpt = Path(args.checkpoint_dir) if args.checkpoint_dir else out.with_name(out.name + ".ckpt")
    target_test = tgt.subset(t_te)
    before = evaluate_degree(src_model, target_test)["accuracy"]
    print(f"stage 3 {defect}: {src_vehicle} -> {tgt_vehicle} by {args.method}; {int(s_tr.sum())} labelled source "
          f"runs, {int(t_tr.sum())} unlabelled target runs, {len(target_test)} held-out target runs")
    model, hist = transfer_degree(src_model, src.subset(s_tr), tgt.subset(t_tr), args.method, st,
                                  checkpoint_dir=ckpt, progress=progress, teacher=teacher)
    if st.pseudo_threshold is not None:
        h0 = hist["members"][0] if "members" in hist else hist
        print(f"pseudo-labels: {h0['pseudo_labelled']} of {int(t_tr.sum())} target runs at probability >= "
              f"{st.pseudo_threshold:g}, from {teacher_extra.get('pseudo_labels_from', args.source_model)}")
    after = evaluate_degree(model, target_test)
    choice = {}
    if model is not src_model:  # adapt or not, read without the target labels
        choice = {"transfer_choice": transfer_choice(src_model, model, src.subset(s_te), tgt.subset(t_tr))}
        c = choice["transfer_choice"]
        if c["chosen"] is None:
            print(f"adapt or not: not estimated ({c['skipped']})")
        else:
            at = "; ".join(f"C {k}: {100 * (1 - e['not transfer']['risk']):.2f}% without transfer, "
                           f"{100 * (1 - e['adapted']['risk']):.2f}% adapted" for k, e in c["estimates"].items())
            print(f"adapt or not, by deep embedded validation on {c['n_source_val']} held-out source runs (no target "
                  f"labels), estimated {tgt_vehicle} accuracy at each C of the domain classifier: {at}; "
                  f"chosen {c['chosen']!r} (not transfer only where it wins at every C)")
    metrics = {"target_test_accuracy": after["accuracy"], "no_transfer_accuracy": before,
               "macro_precision": after["macro_precision"], "macro_recall": after["macro_recall"],
               "test_speeds_kmh": list(args.test_speeds)}
    source_version = model_version(args.source_model, src_meta.training_manifest_sha256)
    save_torch_model(out, model, stage3_metadata(model, src_meta, tgt.subset(t_tr), tgt_vehicle, args.method, st,
                                                 metrics, {"source_model": str(args.source_model), **teacher_extra,
                                                           **choice},
                                                 source_version=source_version))
    plot_training_history(hist, out.with_name(out.name + ".history.png"), f"stage 3 {defect} {src_vehicle}->{tgt_vehicle}")
    print(f"wrote {out}: held-out {tgt_vehicle} accuracy {100 * before:.2f}% without transfer -> "
          f"{100 * after['accuracy']:.2f}% with {args.method}")
    return 0


def add_degree_evaluate_arguments(p: argparse.ArgumentParser) -> None:
    """Options of the degree part of ``railmon evaluate`` (all prefixed ``--degree-``)."""
    p.add_argument("--degree-data", default=None, nargs="+", metavar="DIR",
                   help="dataset(s) with both vehicles for Tables 11-14 (e.g. data/degree_small); several: "
                        "each defect's runs of all of them")
    p.add_argument("--degree-out", default=None, help="report directory (default: --out or reports/degree)")
    p.add_argument("--degree-tables", nargs="+", default=["11", "12", "13", "14"], choices=["11", "12", "13", "14"])
    p.add_argument("--degree-defects", nargs="+", default=list(DEFECTS), choices=DEFECTS)
    p.add_argument("--degree-test-speeds", type=float, nargs="+", default=list(DEFAULT_TEST_SPEEDS))
    p.add_argument("--degree-epochs", type=int, default=60)
    p.add_argument("--degree-jobs", type=int, default=None,
                   help="processes for the members of an ensemble (default: the settings' jobs, 1)")
    p.add_argument("--degree-transfer-methods", nargs="+", default=None, choices=("mmd", "coral", "mom", "mfmm"),
                   help="Table 14 methods to run (default all; 'not transfer' always runs)")
    p.add_argument("--degree-no-svm", action="store_true", help="skip the feature-vector SVM row (slow FEA2)")
    p.add_argument("--degree-models-out", default=None,
                   help="also keep the 4-wheelset stage-2 and MFMM stage-3 models in this directory")
    p.add_argument("--degree-checkpoints", default=None, metavar="DIR",
                   help="keep checkpoints of the 4-wheelset stage-2 models in DIR/<defect>_<vehicle>/")
    p.add_argument("--degree-resume", action="store_true",
                   help="with --degree-checkpoints: go on from them (the same command run again, or with more "
                        "epochs); the models equal those of one uninterrupted run")
    p.add_argument("--degree-init-models", default=None, metavar="DIR",
                   help="warm-start the 4-wheelset stage-2 models from DIR/stage2_<defect>_<vehicle>.pt (same "
                        "span and network settings; a fresh optimizer at the settings' lr; 'shipped': the "
                        "shipped models); the report names them")
    p.add_argument("--degree-results", nargs="+", default=None,
                   help="write the report from existing degree_results.json file(s) (merged) instead of training")
    p.add_argument("--degree-settings", default=None,
                   help='JSON text or file: {"span": {DegreeSpanConfig fields}, "settings": {DegreeTrainSettings '
                        'fields}} (default: the library defaults)')
    p.add_argument("--degree-results-out", default=None,
                   help="results JSON rewritten after every step (default OUT/degree_results_partial.json)")
    p.add_argument("--degree-models", nargs="?", const="shipped", default=None, metavar="MODEL_DIR",
                   help="read the saved stage-2 / stage-3 models of MODEL_DIR (default: the shipped ones) on "
                        "--degree-data instead of training: degree_models.md")
    p.add_argument("--degree-all-speeds", action="store_true",
                   help="with --degree-models: every run, not only those at --degree-test-speeds")
    p.add_argument("--degree-group-by", default=None, metavar="FIELD",
                   help="with --degree-models: also per value of this defect field (e.g. rail, wavelength_m), "
                        "or wheel_flat (whether the run's vehicle has a flat wheel)")
    p.add_argument("--degree-start-jitter", type=float, default=0.0, metavar="M",
                   help="with --degree-models: read each run with its span start drawn within +-M m of the exact "
                        "one, as a stage-1 span start gives it (default 0: exact)")
    p.add_argument("--degree-start-shifts", type=float, nargs="+", default=None, metavar="M",
                   help="with --degree-models: start shifts (m) whose readings a model trained for an uncertain start "
                        "averages (default: the detector node's, DEFAULT_START_SHIFTS_M: one read)")


def _init_dir(name: str | None) -> Path | None:
    """``--degree-init-models``: a directory, or the shipped models for 'shipped'."""
    if name != "shipped":
        return None if name is None else Path(name)
    from rail_detect.degree_estimator import default_model_dir

    return default_model_dir()


def evaluate_degree(args: argparse.Namespace) -> int | str:
    """Run the Tables 11-14 experiments (or read their results) and write the degree report."""
    from rail_detect.degree_report import write_degree_report

    report = getattr(args, "report", None)
    out = Path(getattr(args, "degree_out", None) or (Path(report) / "degree" if report else None)
               or getattr(args, "out", None) or "reports/degree")
    if getattr(args, "degree_results", None):
        from rail_detect.degree_pipeline import merge_results

        md = write_degree_report(merge_results(*(json.loads(Path(p).read_text()) for p in args.degree_results)), out)
        print(f"wrote {md}")
        return 0
    if not getattr(args, "degree_data", None):
        return "railmon evaluate: --degree-data DIR (or --degree-results JSON) is needed for the degree tables"
    if getattr(args, "degree_models", None):
        return _evaluate_saved_models(args, out)
    from rail_detect.degree_data import DegreeSpanConfig
    from rail_detect.degree_pipeline import DegreeTrainSettings, run_degree_experiments

    try:
        cfg: dict[str, Any] = {}
        if getattr(args, "degree_settings", None):
            text = args.degree_settings
            cfg = json.loads(Path(text).read_text() if Path(text).is_file() else text)
        st_kw = {"epochs": args.degree_epochs, **cfg.get("settings", {})}
        if getattr(args, "degree_jobs", None) is not None:
            st_kw["jobs"] = args.degree_jobs
        for key in ("layers", "fc_dims", "k_scale"):
            if key in st_kw:
                st_kw[key] = tuple(st_kw[key])
        res = run_degree_experiments(
            args.degree_data, defects=args.degree_defects, test_speeds_kmh=args.degree_test_speeds,
            tables=args.degree_tables, span=DegreeSpanConfig(**cfg.get("span", {})),
            settings=DegreeTrainSettings(**st_kw), svm=not args.degree_no_svm, models_out=args.degree_models_out,
            results_path=getattr(args, "degree_results_out", None) or out / "degree_results_partial.json",
            transfer_methods=getattr(args, "degree_transfer_methods", None),
            checkpoint_dir=getattr(args, "degree_checkpoints", None),
            resume=bool(getattr(args, "degree_resume", False)),
            init_models=_init_dir(getattr(args, "degree_init_models", None)),
            progress=not getattr(args, "no_progress", False))
    except (ValueError, FileNotFoundError, TypeError) as exc:
        return f"railmon evaluate: {exc}"
    md = write_degree_report(res, out)
    print(f"wrote {md}")
    return 0


def _evaluate_saved_models(args: argparse.Namespace, out: Path) -> int | str:
    """``--degree-models``: the saved models on the dataset, no training."""
    from rail_detect.degree_model_evaluation import evaluate_degree_models, write_degree_model_report
    from rail_detect.model_store import ModelFileError

    model_dir = None if args.degree_models == "shipped" else args.degree_models
    try:
        res = evaluate_degree_models(args.degree_data, model_dir,
                                     None if args.degree_all_speeds else args.degree_test_speeds,
                                     progress=not getattr(args, "no_progress", False),
                                     group_by=getattr(args, "degree_group_by", None),
                                     defects=args.degree_defects,
                                     start_jitter_m=getattr(args, "degree_start_jitter", 0.0),
                                     start_shifts_m=getattr(args, "degree_start_shifts", None))
    except (ValueError, FileNotFoundError, ModelFileError) as exc:
        return f"railmon evaluate: {exc}"
    md = write_degree_model_report(res, out)
    for name, r in res["models"].items():
        print(f"{name}: {r['n']} runs, accuracy {100 * r['accuracy']:.2f}%, within one class "
              f"{100 * r['within_one_class']:.2f}%, mean error {r['mean_signed_error']:+.3g} {r['unit']}")
    print(f"wrote {md}")
    return 0


def main(argv: list[str] | None = None) -> int | str:
    """Stand-alone entry (until train.py / evaluate.py wire this in):
    ``python -m rail_bringup.cli.train_degree {stage2|stage3|evaluate} ...``."""
    parser = argparse.ArgumentParser(prog="python -m rail_bringup.cli.train_degree")
    verbs = parser.add_subparsers(dest="verb", required=True)
    add_stage2_parser(verbs)
    add_stage3_parser(verbs)
    ev = verbs.add_parser("evaluate", help="degree tables 11-14 report")
    ev.add_argument("--out", default=None)
    ev.add_argument("--no-progress", action="store_true")
    add_degree_evaluate_arguments(ev)
    ev.set_defaults(func=evaluate_degree)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    import sys

    sys.exit(main())
