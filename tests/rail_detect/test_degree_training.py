"""Stage-2 and stage-3 training: real learning checks on small synthetic multi-wheelset spans.

The data are synthetic stand-ins for axle-box spans (the dataset factory is not needed):
4 wheelsets x 5 channels, unit white noise in every acceleration channel, and in the measured
channels a narrow-band tone delayed from wheelset to wheelset (passage order). The class is a
subtle spectral property of that tone (its frequency, or its amplitude). All runs are seeded and
use one CPU thread (deterministic).
"""

import numpy as np
import pytest
import torch

from rail_detect.degree_training import (adapt_batchnorm, crop_inputs, evaluate_accuracy, fit_degree_model, fit_transfer,
                                         ordinal_soft_labels, plot_training_history, predict_labels, stratified_split)

TINY = dict(width=8, layers=(1, 1, 1, 1), fc_dims=(32, 16), dropout=0.0)


def _spans(n_per_class, seed, *, freqs=None, amps=None, L=256, gain=1.0, nw=4):
    """Synthetic spans; class c has tone frequency freqs[c] (cycles/sample) and amplitude amps[c]."""
    n_classes = len(freqs if freqs is not None else amps)
    freqs = freqs if freqs is not None else [0.1] * n_classes
    amps = amps if amps is not None else [0.6] * n_classes
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(n_classes), n_per_class)
    X = np.zeros((y.size, nw, 5, L), np.float32)
    t = np.arange(L)
    for k, c in enumerate(y):
        phase = rng.uniform(0, 2 * np.pi)
        X[k, :, 0] = 0.13  # corrugation wavelength channel, m
        for i in range(nw):
            tone = amps[c] * np.sin(2 * np.pi * freqs[c] * (t - 3 * i) + phase)
            noise = rng.standard_normal((4, L))
            X[k, i, 1:3] = noise[:2]          # normal-condition reference
            X[k, i, 3] = noise[2] + tone       # measured vertical
            X[k, i, 4] = noise[3] + 0.5 * tone  # measured lateral
    X[:, :, 1:] *= gain  # a vehicle with another response gain scales all accelerations
    return X, y


def test_network_overfits_a_tiny_dataset_with_a_subtle_spectral_class():
    # 32 spans, 3 classes that differ only in tone frequency (0.080 / 0.092 / 0.104 cycles/sample,
    # amplitude 0.6 in unit noise)
    X, y = _spans(11, seed=10, freqs=[0.080, 0.092, 0.104])
    X, y = X[:32], y[:32]
    model, hist = fit_degree_model(X, y, num_classes=3, val_fraction=0.0, epochs=60, batch_size=8, lr=1e-3,
                                   patience=60, model_kwargs=TINY, seed=0, progress=False, num_threads=1,
                                   stop_at_train_accuracy=1.0)
    assert evaluate_accuracy(model, X, y) == 1.0
    assert len(hist["epoch"]) < 60  # reached within the bound
    # an untrained network of the same seed is at chance level: the fit did the work
    untrained, _ = fit_degree_model(X, y, num_classes=3, val_fraction=0.0, epochs=1, batch_size=32, lr=0.0,
                                    patience=1, model_kwargs=TINY, seed=0, progress=False, num_threads=1)
    assert evaluate_accuracy(untrained, X, y) < 0.6


def test_ordinal_soft_labels_follow_the_gaussian_formula():
    q = ordinal_soft_labels(7, 0.5).double().numpy()
    k = np.arange(7)
    for y in range(7):
        ref = np.exp(-(k - y) ** 2 / (2 * 0.5 ** 2))
        np.testing.assert_allclose(q[y], ref / ref.sum(), rtol=1e-6)
    np.testing.assert_allclose(q.sum(1), 1.0, rtol=1e-6)
    assert q[3, 3] == pytest.approx(0.7866, abs=1e-4) and q[3, 2] == pytest.approx(0.1065, abs=1e-4)
    # an edge class keeps the mass its missing neighbour would have had
    assert q[0, 0] > q[3, 3]
    # a narrow Gaussian is the one-hot label
    np.testing.assert_allclose(ordinal_soft_labels(5, 0.05).numpy(), np.eye(5), atol=1e-6)
    for bad in (-0.5, 0.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="ordinal_sigma"):
            ordinal_soft_labels(5, bad)


def test_training_on_soft_ordinal_labels_reads_the_classes_and_cannot_reach_zero_loss():
    """Cross-entropy against a soft target q is H(q) + KL(q || p) >= H(q): a network fitted on soft
    labels keeps a training loss above the labels' entropy, where one-hot labels go towards 0,
    and it still reads every training span's class."""
    X, y = _spans(11, seed=10, freqs=[0.080, 0.092, 0.104])
    X, y = X[:32], y[:32]
    kw = dict(num_classes=3, val_fraction=0.0, epochs=50, batch_size=8, lr=2e-3, patience=50,
              model_kwargs=TINY, seed=0, progress=False, num_threads=1)
    sigma = 0.7
    q = ordinal_soft_labels(3, sigma).double().numpy()
    entropy = -(q * np.log(q)).sum(1)
    floor = float(np.mean(entropy[y]))  # the least mean training loss soft labels allow
    soft, h_soft = fit_degree_model(X, y, ordinal_sigma=sigma, **kw)
    hard, h_hard = fit_degree_model(X, y, **kw)
    assert evaluate_accuracy(soft, X, y) == 1.0 and evaluate_accuracy(hard, X, y) == 1.0
    assert min(h_soft["train_loss"]) >= floor - 0.05 * floor  # batches skip none here: 32 / 8
    assert min(h_soft["train_loss"]) < floor + 0.25  # and it is fitted close to that floor
    assert min(h_hard["train_loss"]) < 0.5 * floor
    with torch.no_grad():
        p = torch.softmax(soft(torch.as_tensor(X)), 1).numpy()
    # it keeps the labels' mass on the neighbouring classes (measured 0.680 against q's 0.676)
    assert abs(p[np.arange(len(y)), y].mean() - q[y, y].mean()) < 0.08
    with pytest.raises(ValueError, match="ordinal_sigma"):
        fit_degree_model(X, y, ordinal_sigma=-1.0, **dict(kw, epochs=1))


def test_the_validation_loss_of_soft_ordinal_labels_is_their_cross_entropy():
    """The epoch picked on the validation loss must be judged by the objective trained: the recorded
    validation loss is the cross-entropy against the soft labels, which stays above their entropy
    (the plain cross-entropy of a network fitted to soft labels rises as it learns them, so it would
    pick the first epochs)."""
    X, y = _spans(11, seed=10, freqs=[0.080, 0.092, 0.104])
    sigma = 0.7
    q = ordinal_soft_labels(3, sigma).double().numpy()
    model, hist = fit_degree_model(X, y, num_classes=3, val_fraction=0.25, epochs=12, batch_size=8, lr=2e-3,
                                   patience=12, model_kwargs=TINY, seed=0, progress=False, num_threads=1,
                                   ordinal_sigma=sigma)
    val = np.asarray(hist["val_indices"])
    with torch.no_grad():  # the returned network is the best epoch's
        logp = torch.log_softmax(model(torch.as_tensor(X[val])), 1).double().numpy()
    soft_ce = float(np.mean(-(q[y[val]] * logp).sum(1)))
    plain_ce = float(np.mean(-logp[np.arange(len(val)), y[val]]))
    best = hist["val_loss"][hist["epoch"].index(hist["best_epoch"])]
    assert best == pytest.approx(soft_ce, rel=1e-5) and abs(best - plain_ce) > 1e-3
    floor = float(np.mean(-(q * np.log(q)).sum(1)[y[val]]))
    assert min(hist["val_loss"]) >= floor - 1e-6

def test_mfmm_transfer_beats_no_transfer_on_an_unlabelled_target_domain():
    amps = [0.4, 0.8, 1.2]  # degree = tone amplitude
    kw = dict(width=8, layers=(0, 0, 0, 0), fc_dims=(32, 16), dropout=0.0)
    Xs, ys = _spans(40, seed=1, amps=amps)
    Xt, _hidden = _spans(40, seed=50, amps=amps, gain=1.5)   # target vehicle: 1.5x response gain
    Xt_test, yt_test = _spans(30, seed=99, amps=amps, gain=1.5)
    source, _ = fit_degree_model(Xs, ys, num_classes=3, val_fraction=0.2, epochs=20, batch_size=16, lr=1e-3,
                                 patience=100, model_kwargs=kw, seed=0, progress=False, num_threads=1)
    Xs_test, ys_test = _spans(30, seed=199, amps=amps)
    assert evaluate_accuracy(source, Xs_test, ys_test) > 0.85  # it learned the source task
    no_transfer = evaluate_accuracy(source, Xt_test, yt_test)

    common = dict(epochs=15, batch_size=16, lr=1e-3, seed=0, progress=False, num_threads=1)
    finetuned, _ = fit_transfer(source, Xs, ys, Xt, k1=0.0, k2=0.0, k3=0.0, **common)
    adapted, hist = fit_transfer(source, Xs, ys, Xt, k1=1.0, k2=1.0, k3=1.0, **common)
    acc_finetuned = evaluate_accuracy(finetuned, Xt_test, yt_test)
    acc_mfmm = evaluate_accuracy(adapted, Xt_test, yt_test)
    assert no_transfer < 0.5
    assert acc_mfmm > no_transfer + 0.25
    # the gain comes from the moment matching, not from the extra source epochs / mixed batches
    assert acc_mfmm > acc_finetuned + 0.1
    assert hist["mmd"][-1] < hist["mmd"][0] and hist["mom"][-1] < hist["mom"][0]
    # the source model itself is untouched (shared weights live in a copy)
    assert evaluate_accuracy(source, Xt_test, yt_test) == no_transfer
    # target BatchNorm statistics alone (AdaBN) also undo a pure gain change
    assert evaluate_accuracy(adapt_batchnorm(source, Xt), Xt_test, yt_test) > no_transfer + 0.25


def test_adapt_batchnorm_uses_the_exact_target_statistics_and_leaves_weights_alone():
    X, y = _spans(8, seed=4, freqs=[0.08, 0.1])
    model, _ = fit_degree_model(X, y, val_fraction=0.0, epochs=2, batch_size=8, model_kwargs=TINY, seed=0,
                                progress=False, num_threads=1)
    Xt = 2.0 * X + 0.5
    adapted = adapt_batchnorm(model, Xt, batch_size=5)  # uneven batches: cumulative average is exact
    stem_conv, stem_bn = adapted.stems[0][0], adapted.stems[0][1]
    with torch.no_grad():
        z = stem_conv(adapted._scaled(torch.as_tensor(Xt))[:, 0])
    # cumulative average of per-batch means over batches of 5, 5, 5, 1 samples (momentum=None)
    batch_means = [z[i:i + 5].mean(dim=(0, 2)) for i in range(0, 16, 5)]
    torch.testing.assert_close(stem_bn.running_mean, torch.stack(batch_means).mean(0), rtol=1e-5, atol=1e-6)
    for (k, a), (_, b) in zip(model.state_dict().items(), adapted.state_dict().items()):
        if "running" not in k and "num_batches" not in k:
            torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    assert not torch.equal(model.stems[0][1].running_mean, stem_bn.running_mean)  # original untouched


def test_same_seed_gives_identical_weights_on_cpu_and_keeps_the_callers_rng():
    X, y = _spans(6, seed=3, freqs=[0.08, 0.1])
    torch.manual_seed(123)
    before = torch.rand(1)
    torch.manual_seed(123)
    runs = [fit_degree_model(X, y, val_fraction=0.25, epochs=2, batch_size=4, model_kwargs=TINY, seed=7,
                             progress=False, num_threads=1)[0] for _ in range(2)]
    assert torch.rand(1) == before  # the caller's torch RNG state is not consumed
    for (k, a), (_, b) in zip(runs[0].state_dict().items(), runs[1].state_dict().items()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    other = fit_degree_model(X, y, val_fraction=0.25, epochs=2, batch_size=4, model_kwargs=TINY, seed=8,
                             progress=False, num_threads=1)[0]
    assert not torch.equal(other.head.fc3.weight, runs[0].head.fc3.weight)


def test_early_stopping_restores_the_best_validation_epoch_and_writes_checkpoints(tmp_path):
    rng = np.random.default_rng(0)
    X = rng.standard_normal((40, 4, 5, 128)).astype(np.float32)
    y = rng.integers(0, 4, 40)  # labels unrelated to the inputs: validation loss cannot keep improving
    old_threads = torch.get_num_threads()
    model, hist = fit_degree_model(X, y, num_classes=4, val_fraction=0.25, epochs=40, batch_size=8, lr=3e-3,
                                   patience=3, model_kwargs=TINY, seed=0, progress=False, num_threads=1,
                                   checkpoint_dir=tmp_path)
    assert torch.get_num_threads() == old_threads
    assert hist["stopped_early"] and len(hist["epoch"]) < 40
    best = int(np.argmin(hist["val_loss"]))
    assert hist["best_epoch"] == hist["epoch"][best]
    assert len(hist["epoch"]) == hist["best_epoch"] + 3
    ckpt = torch.load(tmp_path / "best.pt", weights_only=True)
    assert ckpt["epoch"] == hist["best_epoch"]
    for k, v in model.state_dict().items():
        torch.testing.assert_close(v, ckpt["state_dict"][k])
    assert (tmp_path / "last.pt").is_file()
    png = plot_training_history(hist, tmp_path / "curves.png", title="random labels")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    val = np.array(hist["val_indices"])
    assert len(val) == 10 and not set(val) & set(hist["train_indices"])


def test_stratified_split_and_input_checks():
    y = np.repeat(np.arange(4), 10)
    tr, va = stratified_split(y, 0.2, seed=0)
    assert np.bincount(y[va]).tolist() == [2, 2, 2, 2] and len(tr) == 32
    X, yy = _spans(2, seed=0, freqs=[0.1, 0.2])
    with pytest.raises(ValueError, match=r"X must have shape \(N, n_wheelsets, channels, L\)"):
        fit_degree_model(X[:, 0], yy, progress=False)
    with pytest.raises(ValueError, match="y must be an integer array of shape"):
        fit_degree_model(X, yy[:3], progress=False)
    with pytest.raises(ValueError, match="val_fraction"):
        fit_degree_model(X, yy, val_fraction=1.0, progress=False)
    m = fit_degree_model(X, yy, val_fraction=0.0, epochs=1, model_kwargs=TINY, progress=False, num_threads=1)[0]
    assert predict_labels(m, X).shape == (4,)
    with pytest.raises(ValueError, match="Xt_unlabelled must have per-sample shape"):
        fit_transfer(m, X, yy, X[:, :, :, :100], progress=False)


def test_selecting_on_validation_accuracy_keeps_the_most_accurate_epoch():
    X, y = _spans(12, 3, amps=[0.5, 1.0, 1.5], freqs=[0.05, 0.1, 0.15], L=128)
    model, hist = fit_degree_model(X, y, num_classes=3, val_fraction=0.25, epochs=30, batch_size=8, lr=3e-3,
                                   patience=30, model_kwargs=TINY, seed=0, progress=False, num_threads=1,
                                   select_on="val_accuracy")
    acc, loss = np.array(hist["val_acc"]), np.array(hist["val_loss"])
    top = np.flatnonzero(np.isclose(acc, acc.max()))
    best = top[np.argmin(loss[top])]  # ties go to the lower validation loss
    assert hist["best_epoch"] == hist["epoch"][best]
    assert best != int(np.argmin(loss))  # on this data the loss criterion would keep another epoch
    val = np.array(hist["val_indices"])
    assert evaluate_accuracy(model, X[val], y[val]) == pytest.approx(acc.max())  # those weights restored
    with pytest.raises(ValueError, match="select_on must be 'val_loss' or 'val_accuracy'"):
        fit_degree_model(X, y, select_on="accuracy", progress=False)


def _bursts(n_per_class, seed, widths, L, margin, nw=4):
    """Spans of L + 2 margin samples where the class is the width of a burst that starts at sample
    ``margin + 24`` (a defect of that length at the true start, as the dataset inputs have it)."""
    rng = np.random.default_rng(seed)
    y = np.repeat(np.arange(len(widths)), n_per_class)
    X = np.zeros((y.size, nw, 5, L + 2 * margin), np.float32)
    for k, c in enumerate(y):
        noise = 0.3 * rng.standard_normal((nw, 4, L + 2 * margin))
        X[k, :, 1:] = noise
        s = margin + 24
        X[k, :, 3, s:s + widths[c]] += 1.0  # measured vertical: a step response of that length
    return X, y


def test_training_on_jittered_crops_reads_the_length_wherever_the_span_starts():
    """An exactly aligned model can read a length from where the step ends; with the span start
    off by up to 16 samples only a model trained on jittered crops still reads the width
    (measured: 100 % against 47 % on shifted spans; 97 % and 90 % on exact starts, on an AVX2 CPU;
    on AVX-512 the float rounding of the kernels differs, and the aligned model reads 80 % of the
    exact starts)."""
    widths, L, margin = [12, 24, 36], 128, 16
    X, y = _bursts(24, 0, widths, L, margin)
    Xte, yte = _bursts(10, 1, widths, L, margin)
    offsets = np.random.default_rng(2).integers(0, 2 * margin + 1, len(yte))
    shifted = crop_inputs(torch.as_tensor(Xte), offsets, L)
    kw = dict(num_classes=3, val_fraction=0.25, epochs=50, batch_size=8, lr=3e-3, patience=50,
              model_kwargs=dict(TINY, head_positions=8), seed=0, progress=False, num_threads=1,
              select_on="val_accuracy")
    jit, hist = fit_degree_model(X, y, crop_length=L, **kw)
    aligned, _ = fit_degree_model(X[..., margin:margin + L], y, **kw)
    acc_jit = evaluate_accuracy(jit, shifted, yte)
    acc_aligned = evaluate_accuracy(aligned, shifted, yte)
    assert acc_jit >= 0.9
    assert acc_jit > acc_aligned + 0.15
    assert evaluate_accuracy(jit, Xte[..., margin:margin + L], yte) >= 0.9  # and an exact start too
    assert evaluate_accuracy(aligned, Xte[..., margin:margin + L], yte) >= 0.75  # which it learnt (chance 1/3)
    with pytest.raises(ValueError, match="crop_length"):
        fit_degree_model(X, y, crop_length=L + 2 * margin + 1, **kw)


def test_crop_inputs_cuts_each_sample_at_its_offset():
    X = torch.arange(2 * 3 * 10, dtype=torch.float32).reshape(2, 1, 3, 10)
    c = crop_inputs(X, [0, 3], 4)
    assert torch.equal(c[0], X[0, ..., 0:4]) and torch.equal(c[1], X[1, ..., 3:7])


def test_crop_inputs_rms_normalise_matches_the_numpy_normalisation():
    from rail_detect.degree_data import normalise_reference_rms

    rng = np.random.default_rng(0)
    X = rng.normal(size=(3, 4, 5, 40)).astype(np.float32) * np.array([1, 2, 3, 4, 5], np.float32)[:, None]
    offs = [0, 5, 10]
    Xt = torch.as_tensor(X.copy())
    c = crop_inputs(Xt, offs, 30, rms_normalise=True).numpy()
    assert np.array_equal(Xt.numpy(), X)  # the inputs are left as they were
    for i, k in enumerate(offs):
        expected = normalise_reference_rms(X[i, ..., k:k + 30].copy())
        np.testing.assert_allclose(c[i], expected, rtol=1e-5)
        np.testing.assert_array_equal(c[i, :, 0], X[i, :, 0, k:k + 30])  # wavelength channel untouched
    assert np.sqrt(np.mean(c[:, :, 1:3].astype(np.float64) ** 2, axis=(1, 2, 3))) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="rms_normalise"):
        crop_inputs(torch.zeros(2, 1, 3, 10), [0, 1], 4, rms_normalise=True)


def test_a_run_cut_off_and_resumed_ends_as_the_uninterrupted_run(tmp_path):
    # dropout and random crops: the resumed run must also restore both random streams
    X, y = _spans(6, seed=4, freqs=[0.08, 0.1])
    kw = dict(num_classes=2, val_fraction=0.25, batch_size=4, lr=3e-3, patience=50, seed=5, progress=False,
              num_threads=1, model_kwargs=dict(TINY, dropout=0.3), crop_length=200)
    whole, h_whole = fit_degree_model(X, y, epochs=6, checkpoint_dir=tmp_path / 'whole', **kw)
    fit_degree_model(X, y, epochs=3, checkpoint_dir=tmp_path / 'cut', **kw)  # the session ends here
    resumed, h_res = fit_degree_model(X, y, epochs=6, checkpoint_dir=tmp_path / 'cut', resume=True, **kw)
    assert h_res['epoch'] == [1, 2, 3, 4, 5, 6] and h_res['best_epoch'] == h_whole['best_epoch']
    np.testing.assert_array_equal(h_res['val_loss'], h_whole['val_loss'])
    for (k, a), (_, b) in zip(whole.state_dict().items(), resumed.state_dict().items()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    # without the resume flag the same directory starts afresh
    fresh, h_fresh = fit_degree_model(X, y, epochs=3, checkpoint_dir=tmp_path / 'cut', **kw)
    assert h_fresh['epoch'] == [1, 2, 3]


def test_resume_refuses_other_data_and_keeps_an_early_stop(tmp_path):
    X, y = _spans(6, seed=4, freqs=[0.08, 0.1])
    kw = dict(num_classes=2, val_fraction=0.25, batch_size=4, seed=5, progress=False, num_threads=1,
              model_kwargs=TINY)
    with pytest.raises(ValueError, match="checkpoint_dir"):
        fit_degree_model(X, y, epochs=2, resume=True, **kw)
    fit_degree_model(X, y, epochs=2, checkpoint_dir=tmp_path, **kw)
    with pytest.raises(ValueError, match="same data"):
        fit_degree_model(X[:-2], y[:-2], epochs=4, checkpoint_dir=tmp_path, resume=True, **kw)
    # lr 0: only the BatchNorm statistics move, and patience 2 soon stops the run
    _, h = fit_degree_model(X, y, epochs=20, lr=0.0, patience=2, checkpoint_dir=tmp_path / 'stop', **kw)
    assert h['stopped_early'] and h['epoch'][-1] < 20
    _, h2 = fit_degree_model(X, y, epochs=40, lr=0.0, patience=2, checkpoint_dir=tmp_path / 'stop',
                             resume=True, **kw)
    assert h2['stopped_early'] and h2['epoch'] == h['epoch'] and h2['best_epoch'] == h['best_epoch']


def test_resume_refuses_other_settings_or_other_inputs_of_the_same_count(tmp_path):
    X, y = _spans(6, seed=4, freqs=[0.08, 0.1])
    kw = dict(num_classes=2, val_fraction=0.25, batch_size=4, seed=5, progress=False, num_threads=1,
              model_kwargs=TINY)
    fit_degree_model(X, y, epochs=2, checkpoint_dir=tmp_path, **kw)
    with pytest.raises(ValueError, match=r"ordinal_sigma \(checkpoint 0.0, given 1.0\)"):
        fit_degree_model(X, y, epochs=4, checkpoint_dir=tmp_path, resume=True, ordinal_sigma=1.0, **kw)
    with pytest.raises(ValueError, match=r"lr \(checkpoint 0.001, given 0.002\).*only epochs may change"):
        fit_degree_model(X, y, epochs=4, checkpoint_dir=tmp_path, resume=True, lr=2e-3, **kw)
    # the same count of other values (e.g. another span configuration): other data
    with pytest.raises(ValueError, match="other inputs"):
        fit_degree_model(np.asarray(X) * 0.5, y, epochs=4, checkpoint_dir=tmp_path, resume=True, **kw)
    # the refusals left the checkpoint as it was: the same data and settings go on from it
    _, h = fit_degree_model(X, y, epochs=4, checkpoint_dir=tmp_path, resume=True, **kw)
    assert h["epoch"] == [1, 2, 3, 4]


def test_the_start_shift_head_learns_where_the_crop_starts_and_leaves_the_classifier_alone():
    """offset_weight adds a start-shift regression on the adaptation features; on bursts whose
    start moves with the crop it learns the shift (a constant guess errs by 8 samples on average)."""
    widths, L, margin = [12, 24, 36], 128, 16
    X, y = _bursts(24, 0, widths, L, margin)
    kw = dict(num_classes=3, val_fraction=0.25, epochs=40, batch_size=8, lr=3e-3, patience=40,
              model_kwargs=dict(TINY, head_positions=8), seed=0, progress=False, num_threads=1,
              crop_length=L)
    model, hist = fit_degree_model(X, y, offset_weight=1.0, **kw)
    assert hist["val_offset_mae"][0] > 2 * min(hist["val_offset_mae"])
    assert min(hist["val_offset_mae"]) < 4.0
    assert len(hist["val_offset_mae"]) == len(hist["epoch"])
    assert set(model.state_dict()) == set(fit_degree_model(X, y, **dict(kw, epochs=1))[0].state_dict())
    with pytest.raises(ValueError, match="offset_weight"):
        fit_degree_model(X[..., :L], y, offset_weight=1.0, **dict(kw, crop_length=None))
    with pytest.raises(ValueError, match="offset_weight"):
        fit_degree_model(X, y, offset_weight=-1.0, **kw)
    with pytest.raises(ValueError, match="ClassifierHead"):
        fit_degree_model(X, y, offset_weight=1.0, model=torch.nn.Linear(1, 1), **kw)


def test_the_place_head_learns_a_per_sample_target_and_leaves_the_classifier_alone(tmp_path):
    """place_targets add a regression of a property of each sample that no crop changes; here where
    the burst starts (uniform over 32 samples, as a fraction in [-1, 1]; a constant guess misses by
    0.5 on average; the head halves that)."""
    widths, L, margin = [12, 24, 36], 128, 16
    X, y = _bursts(24, 0, widths, L, margin)
    rng = np.random.default_rng(3)
    X = np.zeros_like(X)
    X[:, :, 1:] = 0.3 * rng.standard_normal(X[:, :, 1:].shape)
    starts = rng.integers(margin + 8, margin + 40, len(y))
    for k, (c, s) in enumerate(zip(y, starts)):
        X[k, :, 3, s:s + widths[c]] += 1.0
    targets = ((starts - (margin + 24)) / 16.0)[:, None]
    kw = dict(num_classes=3, val_fraction=0.25, epochs=40, batch_size=8, lr=3e-3, patience=40,
              model_kwargs=dict(TINY, head_positions=8), seed=0, progress=False, num_threads=1)
    model, hist = fit_degree_model(X, y, place_targets=targets, place_weight=1.0, **kw)
    assert len(hist["val_place_mae"]) == len(hist["epoch"])
    assert hist["val_place_mae"][0] > 0.4 and min(hist["val_place_mae"]) < 0.25  # measured 0.50 -> 0.20
    assert set(model.state_dict()) == set(fit_degree_model(X, y, **dict(kw, epochs=1))[0].state_dict())
    with pytest.raises(ValueError, match="place_weight"):
        fit_degree_model(X, y, place_targets=targets, **kw)
    with pytest.raises(ValueError, match="place_weight"):
        fit_degree_model(X, y, place_weight=1.0, **kw)
    with pytest.raises(ValueError, match="place_targets"):
        fit_degree_model(X, y, place_targets=targets[:-1], place_weight=1.0, **kw)
    with pytest.raises(ValueError, match="ClassifierHead"):
        fit_degree_model(X, y, place_targets=targets, place_weight=1.0, model=torch.nn.Linear(1, 1), **kw)
    # resumed from a cut run, it ends as the whole run; a checkpoint without the target refuses it
    kw_r = dict(kw, epochs=4, place_targets=targets, place_weight=1.0)
    whole, h_whole = fit_degree_model(X, y, checkpoint_dir=tmp_path / "whole", **kw_r)
    fit_degree_model(X, y, checkpoint_dir=tmp_path / "cut", **dict(kw_r, epochs=2))
    resumed, h_res = fit_degree_model(X, y, checkpoint_dir=tmp_path / "cut", resume=True, **kw_r)
    np.testing.assert_array_equal(h_res["val_place_mae"], h_whole["val_place_mae"])
    for (k, a), (_, b) in zip(whole.state_dict().items(), resumed.state_dict().items()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    with pytest.raises(ValueError, match="place_weight"):
        fit_degree_model(X, y, checkpoint_dir=tmp_path / "cut", resume=True, **dict(kw, epochs=6))


def test_a_run_with_the_start_shift_target_resumes_as_the_uninterrupted_run(tmp_path):
    X, y = _spans(6, seed=4, freqs=[0.08, 0.1])
    kw = dict(num_classes=2, val_fraction=0.25, batch_size=4, lr=3e-3, patience=50, seed=5, progress=False,
              num_threads=1, model_kwargs=dict(TINY, dropout=0.3), crop_length=200, offset_weight=1.0)
    whole, h_whole = fit_degree_model(X, y, epochs=5, checkpoint_dir=tmp_path / 'whole', **kw)
    fit_degree_model(X, y, epochs=2, checkpoint_dir=tmp_path / 'cut', **kw)
    resumed, h_res = fit_degree_model(X, y, epochs=5, checkpoint_dir=tmp_path / 'cut', resume=True, **kw)
    np.testing.assert_array_equal(h_res['val_offset_mae'], h_whole['val_offset_mae'])
    for (k, a), (_, b) in zip(whole.state_dict().items(), resumed.state_dict().items()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    with pytest.raises(ValueError, match="offset_weight"):  # a checkpoint written without the target
        fit_degree_model(X, y, epochs=6, checkpoint_dir=tmp_path / 'cut', resume=True, **dict(kw, offset_weight=0.0))


def _marked(n, L, sign, seed):
    """Spans whose wheelset-0 wavelength channel reads ``sign * (10000 (i + 1) + t)`` at sample t of span i."""
    X = np.random.default_rng(seed).standard_normal((n, 4, 5, L)).astype(np.float32)
    X[:, 0, 0] = sign * (10000.0 * (np.arange(n)[:, None] + 1) + np.arange(L)[None, :])
    return X


def test_transfer_on_inputs_with_margins_cuts_every_run_afresh_at_every_step():
    from rail_detect.resnet1d import MultiWheelsetResNet1d

    L, crop = 96, 64
    Xs, Xt = _marked(12, L, 1.0, seed=1), _marked(10, L, -1.0, seed=2)
    ys = np.arange(12) % 3
    model = MultiWheelsetResNet1d(3, n_wheelsets=4, in_channels=5, **TINY)
    model.set_input_scale(torch.ones(5))  # the stem then sees the crop itself
    seen = []
    model.stems[0].register_forward_pre_hook(lambda mod, args: seen.append(args[0][:, 0].detach().clone()))
    fit_transfer(model, Xs, ys, Xt, epochs=3, batch_size=4, lr=1e-3, seed=0, progress=False, num_threads=1,
                 crop_length=crop, target_batchnorm=True)
    starts: dict[tuple[int, int], set[int]] = {}
    for batch in seen:
        assert batch.shape[-1] == crop
        for row in batch.numpy().astype(np.int64):
            code = np.abs(row)
            assert np.all(np.diff(code) == 1)  # a contiguous cut of one run
            i, k = int(code[0] // 10000) - 1, int(code[0] % 10000)
            assert 0 <= k <= L - crop
            starts.setdefault((int(np.sign(row[0])), i), set()).add(k)
    # every source run was read in each of the 3 epochs; the target runs in training and by AdaBN
    assert {i for s, i in starts if s > 0} == set(range(12)) and {i for s, i in starts if s < 0} == set(range(10))
    assert sum(len(v) > 1 for (s, _), v in starts.items() if s > 0) >= 10  # cut at new starts, not once
    assert sum(len(v) > 1 for (s, _), v in starts.items() if s < 0) >= 8


def test_transfer_with_a_crop_of_the_whole_input_is_the_plain_transfer():
    X, y = _spans(6, seed=3, freqs=[0.08, 0.1])
    Xt, _ = _spans(6, seed=4, freqs=[0.08, 0.1], gain=1.3)
    source, _ = fit_degree_model(X, y, val_fraction=0.0, epochs=2, batch_size=4, model_kwargs=TINY, seed=0,
                                 progress=False, num_threads=1)
    common = dict(epochs=2, batch_size=4, lr=1e-3, seed=5, progress=False, num_threads=1, target_batchnorm=True)
    plain, _ = fit_transfer(source, X, y, Xt, **common)
    whole, hist = fit_transfer(source, X, y, Xt, crop_length=X.shape[-1], **common)
    assert hist["crop_length"] == X.shape[-1]
    for (k, a), (_, b) in zip(plain.state_dict().items(), whole.state_dict().items()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    with pytest.raises(ValueError, match="crop_length"):
        fit_transfer(source, X, y, Xt, crop_length=X.shape[-1] + 1, **common)


def test_pseudo_labels_are_the_teachers_confident_classes_by_the_numpy_softmax():
    from rail_detect.degree_training import pseudo_labels
    from rail_detect.ensemble import SeedEnsemble
    from rail_detect.resnet1d import MultiWheelsetResNet1d

    X, _ = _spans(8, seed=7, freqs=[0.08, 0.1, 0.12])
    torch.manual_seed(3)
    members = [MultiWheelsetResNet1d(3, n_wheelsets=4, in_channels=5, **TINY).eval() for _ in range(2)]
    with torch.no_grad():
        logits = [m(torch.as_tensor(X)).numpy().astype(np.float64) for m in members]
    e = [np.exp(z - z.max(1, keepdims=True)) for z in logits]
    p = np.mean([a / a.sum(1, keepdims=True) for a in e], axis=0)  # the ensemble: mean member probability
    threshold = float(np.median(p.max(1)))  # half the runs labelled
    labels, conf = pseudo_labels(SeedEnsemble.from_models(members), X, threshold)
    np.testing.assert_allclose(conf, p.max(1), rtol=1e-5)
    np.testing.assert_array_equal(labels, np.where(p.max(1) >= threshold, p.argmax(1), -1))
    assert 0 < (labels >= 0).sum() < len(X)
    assert (pseudo_labels(members[0], X, 1.0)[0] == -1).all()
    with pytest.raises(ValueError, match="threshold"):
        pseudo_labels(members[0], X, 0.0)


def test_transfer_learns_the_pseudo_labels_of_the_target_runs_they_belong_to():
    kw = dict(width=8, layers=(0, 0, 0, 0), fc_dims=(32, 16), dropout=0.0)
    Xs, ys = _spans(30, seed=1, amps=[0.4, 0.8, 1.2])          # source: the class is the tone amplitude
    Xt, yt = _spans(60, seed=2, freqs=[0.06, 0.1, 0.14])       # target: the class is the tone frequency
    source, _ = fit_degree_model(Xs, ys, num_classes=3, val_fraction=0.0, epochs=10, batch_size=16, lr=1e-3,
                                 model_kwargs=kw, seed=0, progress=False, num_threads=1)
    common = dict(epochs=25, batch_size=16, lr=2e-3, seed=0, progress=False, num_threads=1, k1=0.0, k2=0.0, k3=0.0)
    half = np.where(np.arange(len(yt)) % 2 == 0, yt, -1)         # every other target run labelled
    on = half >= 0
    plain, _ = fit_transfer(source, Xs, ys, Xt, **common)
    taught, hist = fit_transfer(source, Xs, ys, Xt, yt_pseudo=half, **common)
    assert hist["pseudo_labelled"] == int(on.sum()) and hist["pseudo_ce"][-1] < 0.2 * hist["pseudo_ce"][0]
    # the frequency classes come only from the pseudo-labels: the plain transfer does not read them
    assert evaluate_accuracy(plain, Xt[on], half[on]) < 0.6
    assert evaluate_accuracy(taught, Xt[on], half[on]) > 0.95
    # the same labels given to other runs are learnt on those runs: each label goes with its own run
    shuffled = np.random.default_rng(0).permutation(half)
    moved, _ = fit_transfer(source, Xs, ys, Xt, yt_pseudo=shuffled, **common)
    on_s = shuffled >= 0
    assert evaluate_accuracy(moved, Xt[on_s], shuffled[on_s]) > 0.9
    assert evaluate_accuracy(moved, Xt[on_s], yt[on_s]) < 0.6
    # no run labelled: the plain transfer, weight for weight
    none, _ = fit_transfer(source, Xs, ys, Xt, yt_pseudo=np.full(len(yt), -1), **common)
    for (k, a), (_, b) in zip(plain.state_dict().items(), none.state_dict().items()):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=k)
    with pytest.raises(ValueError, match="yt_pseudo"):
        fit_transfer(source, Xs, ys, Xt, yt_pseudo=half[:-1], **common)
    with pytest.raises(ValueError, match="pseudo_weight"):
        fit_transfer(source, Xs, ys, Xt, yt_pseudo=half, pseudo_weight=0.0, **common)
