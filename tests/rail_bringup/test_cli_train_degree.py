"""`railmon train stage2` / `stage3` on a generated two-vehicle dataset: model files, ensembles, errors."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from rail_bringup.cli import main as railmon  # the `railmon` entry point, in process
from rail_detect.degree_model_evaluation import evaluate_degree_models
from rail_detect.ensemble import SeedEnsemble
from rail_detect.model_store import load_torch_model
from rail_sim.dataset.factory import generate
from rail_sim.dataset.sweep import SweepConfig

PAIR = {
    "name": "cli_pair", "seed": 5, "vehicles": ["CRH3", "CRH2"], "psds": ["chinese_hsr"],
    "speeds_kmh": [250, 300, 350], "seeds_per_speed": 1, "sampling_hz": 2500,
    "track": {"length_m": 32, "defect_start_m": 4}, "healthy_twins": True,
    "defects": {"ca_mortar_disengagement": {"length_m": [1.3, 3.25]}},
}
SPAN = ["--span-length", "8", "--samples", "256"]  # stage 3 takes the span from the source model
COMMON = ["--test-speeds", "300", "--width", "4", "--epochs", "2", "--patience", "2", "--batch-size", "4",
          "--transfer-epochs", "1", "--no-progress"]


@pytest.fixture(scope="module")
def pair_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli_pair") / "data"
    generate(SweepConfig.from_mapping(PAIR), out, workers=1, progress=False, shard_size=8)
    return out


def test_train_stage2_writes_a_seed_ensemble_and_stage3_adapts_it_to_the_other_vehicle(pair_dataset, tmp_path,
                                                                                      capsys):
    m2 = tmp_path / "stage2_ca_void_CRH3.pt"
    rc = railmon.main(["train", "stage2", "--defect", "ca_void", "--data", str(pair_dataset), "--vehicle", "CRH3",
                       "--out", str(m2), "--ensemble", "2", *SPAN, *COMMON])
    assert rc == 0, rc
    model, meta = load_torch_model(m2, expected_kind="stage2_degree/ca_void", expected_input_shape=[4, 5, 256])
    assert isinstance(model, SeedEnsemble) and len(model.members) == 2
    assert meta.vehicle_type == "CRH3" and meta.extra["settings"]["ensemble"] == 2
    assert len(meta.metrics["best_epoch"]) == 2 and 0.0 <= meta.metrics["test_accuracy"] <= 1.0
    assert (tmp_path / "stage2_ca_void_CRH3.pt.ckpt" / "member1" / "best.pt").is_file()
    assert (tmp_path / "stage2_ca_void_CRH3.pt.history.png").is_file()
    assert "held-out accuracy" in capsys.readouterr().out

    m3 = tmp_path / "stage3_ca_void_CRH3_to_CRH2.pt"
    rc = railmon.main(["train", "stage3", "--source-model", str(m2), "--target-data", str(pair_dataset),
                       "--out", str(m3), "--jobs", "2", *COMMON])  # members adapted side by side
    assert rc == 0, rc
    adapted, meta3 = load_torch_model(m3, expected_kind="stage3_degree/ca_void")
    assert isinstance(adapted, SeedEnsemble) and len(adapted.members) == 2
    assert meta3.vehicle_type == "CRH2" and meta3.extra["source_vehicle_type"] == "CRH3"
    # adapt or not: 2 held-out source runs are too few to estimate from, and the file says so
    assert meta3.extra["transfer_choice"]["chosen"] is None
    assert "got 2 and" in meta3.extra["transfer_choice"]["skipped"]

    # the saved models read on the dataset again, without training, give the held-out accuracies
    # the training commands recorded
    report = tmp_path / "saved"
    rc = railmon.main(["evaluate", "--report", str(tmp_path), "--degree-out", str(report), "--degree-data",
                       str(pair_dataset), "--degree-models", str(tmp_path), "--degree-test-speeds", "300",
                       "--degree-group-by", "length_m", "--no-progress"])
    assert rc == 0, rc
    res = json.loads((report / "degree_models.json").read_text())
    assert res["models"][m2.name]["n"] == 2 and res["models"][m3.name]["n"] == 2  # 1.3 and 3.25 m at 300 km/h
    assert res["models"][m2.name]["accuracy"] == pytest.approx(meta.metrics["test_accuracy"])
    assert res["models"][m3.name]["accuracy"] == pytest.approx(meta3.metrics["target_test_accuracy"])
    assert res["models"][m3.name]["vehicle"] == "CRH2" and res["models"][m3.name]["stage"] == 3
    # Table 14's "not transfer": the source file the stage-3 model names, read on the same target runs,
    # equals what `train stage3` measured before adapting
    none = res["models"][m3.name]["not_transfer"]
    assert res["models"][m3.name]["transfer_choice"] is None  # too few runs to choose: none recorded
    assert meta3.extra["source_model_version"].startswith("stage2_ca_void_CRH3@")
    assert none["model"] == m2.name and none["matched_by"] == "version" and none["n"] == 2
    assert none["accuracy"] == pytest.approx(meta3.metrics["no_transfer_accuracy"])
    md = (report / "degree_models.md").read_text()
    assert "## Beside seed 000: Tables 11 and 14, Fig. 14" in md
    assert f"| `{m3.name}` | CA mortar disengagement (length) | CRH3->CRH2 | 2 | " \
           f"{100 * none['accuracy']:.2f}% (76.25%) | {100 * res['models'][m3.name]['accuracy']:.2f}% (99.58%) | MFMM |" in md
    assert f"| `{m2.name}` | CA mortar disengagement (length) | CRH3 | 2 | " \
           f"{100 * res['models'][m2.name]['accuracy']:.2f}% (99.58%) |" in md
    groups = res["models"][m2.name]["groups"]  # per void length: one run each
    assert set(groups) == {"1.3", "3.25"} and all(g["n"] == 1 for g in groups.values())
    assert sum(g["accuracy"] for g in groups.values()) / 2 == pytest.approx(res["models"][m2.name]["accuracy"])
    assert (report / "degree_models.md").is_file() and (report / f"confusion_{m2.stem}.png").is_file()
    assert "degree_models.md" in capsys.readouterr().out
    # --degree-defects picks the models read; one the directory lacks is named
    msg = railmon.main(["evaluate", "--report", str(tmp_path), "--degree-out", str(tmp_path / "none"),
                        "--degree-data", str(pair_dataset), "--degree-models", str(tmp_path),
                        "--degree-defects", "corrugation", "--no-progress"])
    assert isinstance(msg, str) and "no degree model of ['corrugation']" in msg and "ca_void" in msg
    with pytest.raises(ValueError, match=r"defects: unknown \['rust'\]; allowed"):
        evaluate_degree_models(pair_dataset, tmp_path, defects=["rust"])


def test_train_stage2_names_a_bad_ensemble_size_and_a_missing_dataset(pair_dataset, tmp_path):
    out = tmp_path / "m.pt"
    msg = railmon.main(["train", "stage2", "--defect", "ca_void", "--data", str(pair_dataset), "--out", str(out),
                        "--ensemble", "0", *SPAN, *COMMON])
    assert isinstance(msg, str) and "ensemble must be an integer >= 1" in msg and not out.exists()
    msg = railmon.main(["train", "stage2", "--defect", "ca_void", "--data", str(tmp_path / "nowhere"),
                        "--out", str(out), *SPAN, *COMMON])
    assert isinstance(msg, str) and msg.startswith("railmon train stage2:")
    msg = railmon.main(["train", "stage2", "--defect", "ca_void", "--data", str(pair_dataset),
                        str(tmp_path / "nowhere"), "--out", str(out), *SPAN, *COMMON])  # one of two missing
    assert isinstance(msg, str) and "nowhere" in msg and not out.exists()


@pytest.mark.parametrize("good, recorded, bad, refusal, resumed_without", [
    # soft ordinal labels: their width is recorded, a negative one refused, a resume without it refused
    (["--ordinal-sigma", "0.5"], ("settings", "ordinal_sigma", 0.5), ["--ordinal-sigma", "-1"],
     "ordinal_sigma must be a finite number >= 0", "ordinal_sigma (checkpoint 0.5, given 0.0)"),
    # the low-passed residual: its cut-off is recorded, it needs the residual, and other inputs do not resume
    (["--measured-minus-reference", "--residual-lowpass", "2"], ("span", "residual_lowpass_m", 2.0),
     ["--residual-lowpass", "2"], "residual_lowpass_m needs measured_minus_reference", "written for other inputs"),
], ids=["ordinal_sigma", "residual_lowpass"])
def test_train_stage2_records_an_option_in_the_model_file_and_refuses_a_bad_one(pair_dataset, tmp_path, good,
                                                                                recorded, bad, refusal,
                                                                                resumed_without):
    def stage2(out, options):
        return railmon.main(["train", "stage2", "--defect", "ca_void", "--data", str(pair_dataset), "--vehicle",
                             "CRH3", "--out", str(out), *options, *SPAN, *COMMON])

    out, bad_out = tmp_path / "m.pt", tmp_path / "bad.pt"
    rc = stage2(out, good)
    assert rc == 0, rc
    _, meta = load_torch_model(out, expected_kind="stage2_degree/ca_void")
    section, key, value = recorded
    assert meta.extra[section][key] == value
    msg = stage2(bad_out, bad)
    assert isinstance(msg, str) and refusal in msg and not bad_out.exists()
    # resumed without the option (the residual kept): refused, and the model file is left as it was
    kept = [o for o in good if o == "--measured-minus-reference"]
    before = out.read_bytes()
    msg = stage2(out, [*kept, "--resume"])
    assert isinstance(msg, str) and resumed_without in msg and out.read_bytes() == before


def test_railmon_evaluate_runs_the_transfer_table_with_an_ensemble_and_keeps_its_models(pair_dataset, tmp_path):
    import json

    settings = {"span": {"span_length_m": 8.0, "samples": 256},
                "settings": {"width": 4, "fc_dims": [16, 8], "epochs": 2, "patience": 2, "batch_size": 4,
                             "transfer_epochs": 1, "ensemble": 2}}
    out, models = tmp_path / "degree", tmp_path / "models"
    rc = railmon.main(["evaluate", "--report", str(tmp_path), "--degree-data", str(pair_dataset),
                       "--degree-defects", "ca_void", "--degree-tables", "14", "--degree-test-speeds", "300",
                       "--degree-settings", json.dumps(settings), "--degree-models-out", str(models),
                       "--degree-jobs", "2", "--no-progress"])
    assert rc == 0, rc
    res = json.loads((out / "degree_results.json").read_text())
    assert res["setup"]["tables"] == ["14"]
    assert len(res["confusion"]["ca_void"]["CRH2"]["member_accuracy"]) == 2
    assert set(res["table14"]["ca_void"]["CRH3->CRH2"]) == {"none", "mmd", "coral", "mom", "mfmm", "adabn_only"}
    text = (out / "degree_report.md").read_text()
    assert "## Table 14" in text and "## Table 13" not in text and "members alone reach" in text
    for name in ("stage2_ca_void_CRH3.pt", "stage2_ca_void_CRH2.pt", "stage3_ca_void_CRH3_to_CRH2.pt"):
        model, _ = load_torch_model(models / name)
        assert isinstance(model, SeedEnsemble) and len(model.members) == 2
    # each kept stage-3 file names the kept stage-2 file it was adapted from, and the saved models read
    # its MFMM and not-transfer figures again
    read = evaluate_degree_models(pair_dataset, models, speeds_kmh=[300], progress=False)["models"]
    for src, tgt in (("CRH3", "CRH2"), ("CRH2", "CRH3")):
        row = read[f"stage3_ca_void_{src}_to_{tgt}.pt"]
        assert row["not_transfer"]["model"] == f"stage2_ca_void_{src}.pt" and row["not_transfer"]["matched_by"] == "version"
        assert row["accuracy"] == pytest.approx(res["table14"]["ca_void"][f"{src}->{tgt}"]["mfmm"])
        assert row["not_transfer"]["accuracy"] == pytest.approx(res["table14"]["ca_void"][f"{src}->{tgt}"]["none"])
        # the adapt-or-not record, as railmon train stage3 writes it: 2 held-out source runs are too few
        choice = res["transfer_choice"]["ca_void"][f"{src}->{tgt}"]
        assert choice["chosen"] is None and choice["n_source_val"] == 2
        assert load_torch_model(models / f"stage3_ca_void_{src}_to_{tgt}.pt")[1].extra["transfer_choice"] == choice


def test_railmon_evaluate_runs_only_the_transfer_methods_asked_for(pair_dataset, tmp_path):
    import json

    settings = {"span": {"span_length_m": 8.0, "samples": 256},
                "settings": {"width": 4, "fc_dims": [16, 8], "epochs": 1, "patience": 1, "batch_size": 4,
                             "transfer_epochs": 1}}
    out = tmp_path / "degree"
    rc = railmon.main(["evaluate", "--report", str(tmp_path), "--degree-data", str(pair_dataset),
                       "--degree-defects", "ca_void", "--degree-tables", "14", "--degree-test-speeds", "300",
                       "--degree-settings", json.dumps(settings), "--degree-transfer-methods", "mfmm",
                       "--no-progress"])
    assert rc == 0, rc
    res = json.loads((out / "degree_results.json").read_text())
    assert set(res["table14"]["ca_void"]["CRH2->CRH3"]) == {"none", "mfmm", "adabn_only"}
    text = (out / "degree_report.md").read_text()
    assert "| MFMM |" in text and "| Not transfer |" in text and "| MMD |" not in text and "| CORAL |" not in text


def test_saved_models_that_cannot_read_the_dataset_say_why(pair_dataset, tmp_path):
    """The shipped models read 10 kHz records; the pair dataset is sampled at 2.5 kHz."""
    msg = railmon.main(["evaluate", "--report", str(tmp_path), "--degree-data", str(pair_dataset),
                        "--degree-models", "--degree-all-speeds", "--no-progress"])
    assert isinstance(msg, str) and msg.startswith("railmon evaluate: no degree model")
    assert "stage2_ca_void_CRH3.pt: model at 10000 Hz" in msg and "2500" in msg
    assert "no generated rail_corrugation runs" in msg  # and no corrugation runs at all
    msg = railmon.main(["evaluate", "--report", str(tmp_path), "--degree-data", str(pair_dataset),
                        "--degree-models", "--no-progress"])  # the default speeds: 275 and 325 km/h
    assert "at speeds [275.0, 325.0] km/h" in msg
    assert not (tmp_path / "degree" / "degree_models.md").exists()


def test_train_stage2_for_an_uncertain_span_start_and_read_it_with_misplaced_starts(pair_dataset, tmp_path):
    m2 = tmp_path / "stage2_ca_void_CRH3.pt"
    rc = railmon.main(["train", "stage2", "--defect", "ca_void", "--data", str(pair_dataset), "--vehicle", "CRH3",
                       "--out", str(m2), "--span-before", "2", "--start-jitter", "1", *SPAN, *COMMON])
    assert rc == 0, rc
    # the file is for the node's span (256 samples), the margins were training data only
    _, meta = load_torch_model(m2, expected_input_shape=[4, 5, 256])
    assert meta.extra["span"]["start_jitter_m"] == 1.0 and meta.extra["span"]["span_before_m"] == 2.0
    rc = railmon.main(["evaluate", "--report", str(tmp_path), "--degree-out", str(tmp_path / "jit"), "--degree-data",
                       str(pair_dataset), "--degree-models", str(tmp_path), "--degree-test-speeds", "300",
                       "--degree-start-jitter", "0.5", "--no-progress"])
    assert rc == 0, rc
    res = json.loads((tmp_path / "jit" / "degree_models.json").read_text())
    assert res["start_jitter_m"] == 0.5 and res["models"][m2.name]["n"] == 2
    assert "+-0.5 m of the exact one" in (tmp_path / "jit" / "degree_models.md").read_text()
    m3 = tmp_path / "stage3_ca_void_CRH3_to_CRH2.pt"  # adapted on crops cut afresh at every step
    rc = railmon.main(["train", "stage3", "--source-model", str(m2), "--target-data", str(pair_dataset),
                       "--out", str(m3), "--transfer-redraw", *COMMON])
    assert rc == 0, rc
    _, meta3 = load_torch_model(m3, expected_input_shape=[4, 5, 256])
    assert meta3.extra["settings"]["transfer_redraw"] is True
    # self-training on the target runs the adapted model labels confidently
    m4 = tmp_path / "stage3_ca_void_CRH3_to_CRH2_pseudo.pt"
    rc = railmon.main(["train", "stage3", "--source-model", str(m2), "--target-data", str(pair_dataset),
                       "--out", str(m4), "--pseudo-threshold", "0.01", "--pseudo-weight", "0.5",
                       "--pseudo-labels-from", str(m3), *COMMON])
    assert rc == 0, rc
    _, meta4 = load_torch_model(m4, expected_input_shape=[4, 5, 256])
    assert meta4.extra["settings"]["pseudo_threshold"] == 0.01 and meta4.extra["settings"]["pseudo_weight"] == 0.5
    assert meta4.extra["pseudo_labels_from"].startswith(f"{m3} (stage3_degree/ca_void, CRH2, manifest ")
    shipped = Path(__file__).parents[2] / "src" / "rail_detect" / "models"
    for teacher, says in ((shipped / "stage2_corrugation_CRH3.pt", "allowed: ['stage2_degree/ca_void'"),
                          (shipped / "stage3_ca_void_CRH2_to_CRH3.pt", "not the target vehicle 'CRH2'"),
                          (shipped / "stage2_ca_void_CRH3.pt", "span settings differ")):
        msg = railmon.main(["train", "stage3", "--source-model", str(m2), "--target-data", str(pair_dataset),
                            "--out", str(tmp_path / "no.pt"), "--pseudo-threshold", "0.9",
                            "--pseudo-labels-from", str(teacher), *COMMON])
        assert isinstance(msg, str) and msg.startswith("railmon train stage3: --pseudo-labels-from") and says in msg
    msg = railmon.main(["train", "stage3", "--source-model", str(m2), "--target-data", str(pair_dataset),
                        "--out", str(tmp_path / "no.pt"), "--pseudo-labels-from", str(m3), *COMMON])
    assert isinstance(msg, str) and "needs --pseudo-threshold" in msg
    msg = railmon.main(["train", "stage3", "--source-model", str(m2), "--target-data", str(pair_dataset),
                        "--out", str(tmp_path / "no.pt"), "--pseudo-threshold", "2", *COMMON])
    assert isinstance(msg, str) and "pseudo_threshold must be in (0, 1]" in msg
    assert not (tmp_path / "no.pt").exists()
    msg = railmon.main(["train", "stage2", "--defect", "ca_void", "--data", str(pair_dataset), "--out",
                        str(tmp_path / "bad.pt"), "--start-jitter", "5", *SPAN, *COMMON])
    assert isinstance(msg, str) and "start_jitter_m must be in [0, span_length_m / 2]" in msg


def test_train_stage2_resumes_an_ensemble_and_trains_on_to_more_epochs(pair_dataset, tmp_path):
    import torch

    args = ["train", "stage2", "--defect", "ca_void", "--data", str(pair_dataset), "--vehicle", "CRH3",
            "--ensemble", "2", *SPAN, *COMMON, "--patience", "10", "--wavelength-method", "spectral_peak"]
    whole, cut = tmp_path / "whole.pt", tmp_path / "cut.pt"
    assert railmon.main([*args, "--out", str(whole), "--epochs", "4"]) == 0
    assert railmon.main([*args, "--out", str(cut), "--epochs", "2"]) == 0  # cut off after 2 epochs
    assert railmon.main([*args, "--out", str(cut), "--epochs", "4", "--resume"]) == 0
    a, _ = load_torch_model(whole, expected_kind="stage2_degree/ca_void")
    b, meta = load_torch_model(cut, expected_kind="stage2_degree/ca_void")
    for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
        torch.testing.assert_close(x, y, rtol=0, atol=0, msg=k)
    assert meta.extra["span"]["wavelength_method"] == "spectral_peak"
    last = torch.load(tmp_path / "cut.pt.ckpt" / "member1" / "last.pt", weights_only=False)
    assert last["epoch"] == 4 and last["history"]["epoch"] == [1.0, 2.0, 3.0, 4.0]


def test_railmon_evaluate_resumes_its_stage2_models_from_checkpoints(pair_dataset, tmp_path):
    import torch

    def run(name, epochs, *extra):
        settings = {"span": {"span_length_m": 8.0, "samples": 256},
                    "settings": {"width": 4, "fc_dims": [16, 8], "epochs": epochs, "patience": 10, "batch_size": 4,
                                 "transfer_epochs": 1, "ensemble": 2}}
        return railmon.main(["evaluate", "--report", str(tmp_path), "--degree-data", str(pair_dataset),
                             "--degree-defects", "ca_void", "--degree-tables", "14", "--degree-test-speeds", "300",
                             "--degree-transfer-methods", "mfmm", "--degree-settings", json.dumps(settings),
                             "--degree-models-out", str(tmp_path / name), "--degree-jobs", "2",
                             "--degree-out", str(tmp_path / f"report_{name}"), "--no-progress", *extra])

    ck = tmp_path / "ckpt"
    assert run("whole", 4) == 0
    assert run("cut", 2, "--degree-checkpoints", str(ck)) == 0  # cut off after 2 epochs
    assert (ck / "ca_void_CRH2" / "member1" / "last.pt").is_file()
    assert run("cut", 4, "--degree-checkpoints", str(ck), "--degree-resume") == 0
    for name in ("stage2_ca_void_CRH3.pt", "stage2_ca_void_CRH2.pt"):
        a, _ = load_torch_model(tmp_path / "whole" / name)
        b, _ = load_torch_model(tmp_path / "cut" / name)
        for (k, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
            torch.testing.assert_close(x, y, rtol=0, atol=0, msg=f"{name} {k}")
    msg = run("nope", 2, "--degree-resume")
    assert isinstance(msg, str) and "--degree-checkpoints" in msg


def test_train_stage2_warm_starts_each_member_from_a_model_file_and_records_it(pair_dataset, tmp_path):
    import torch

    from rail_detect.degree_estimator import DegreeModel
    from rail_detect.model_store import file_sha256

    args = ["train", "stage2", "--defect", "ca_void", "--data", str(pair_dataset), "--ensemble", "2", *SPAN,
            *COMMON, "--epochs", "1"]
    first = tmp_path / "first.pt"
    assert railmon.main([*args, "--vehicle", "CRH3", "--out", str(first)]) == 0
    init, init_meta = load_torch_model(first, expected_kind="stage2_degree/ca_void")
    # a learning rate of 1e-12 leaves a warm-started member where it began; a fresh one is elsewhere
    warm, fresh = tmp_path / "warm.pt", tmp_path / "fresh.pt"
    assert railmon.main([*args, "--vehicle", "CRH3", "--out", str(warm), "--init-model", str(first),
                         "--lr", "1e-12", "--seed", "7"]) == 0
    assert railmon.main([*args, "--vehicle", "CRH3", "--out", str(fresh), "--lr", "1e-12", "--seed", "7"]) == 0
    w, meta = load_torch_model(warm, expected_kind="stage2_degree/ca_void")
    f, _ = load_torch_model(fresh, expected_kind="stage2_degree/ca_void")
    weights = [k for k, _ in init.named_parameters()]
    assert any(k.startswith("members.1.") for k in weights)
    for k in weights:
        torch.testing.assert_close(w.state_dict()[k], init.state_dict()[k], rtol=0, atol=1e-8, msg=k)
    assert any(not torch.allclose(f.state_dict()[k], init.state_dict()[k], atol=1e-3) for k in weights)
    assert meta.extra["initialised_from"] == DegreeModel(init, init_meta, first, file_sha256(first)).version

    # what does not match is named, and nothing is written
    bad = tmp_path / "bad.pt"
    msg = railmon.main([*args, "--vehicle", "CRH2", "--out", str(bad), "--init-model", str(first)])
    assert isinstance(msg, str) and "trained on vehicle 'CRH3'" in msg and "'CRH2'" in msg
    msg = railmon.main([*args, "--vehicle", "CRH3", "--out", str(bad), "--init-model", str(first),
                        "--ensemble", "3"])
    assert isinstance(msg, str) and "2 member network(s); settings.ensemble is 3" in msg
    msg = railmon.main([*args, "--vehicle", "CRH3", "--out", str(bad), "--init-model", str(first),
                        "--noise-percent", "1"])
    assert isinstance(msg, str) and "noise_percent 2.0 (here 1.0)" in msg
    msg = railmon.main([*args, "--vehicle", "CRH3", "--out", str(bad), "--init-model", str(first),
                        "--width", "6"])
    assert isinstance(msg, str) and "--init-model" in msg and "config" in msg
    msg = railmon.main([*args, "--vehicle", "CRH3", "--out", str(bad), "--init-model", str(tmp_path / "no.pt")])
    assert isinstance(msg, str) and "--init-model" in msg and "no.pt" in msg
    assert not bad.exists()


def test_railmon_evaluate_warm_starts_its_stage2_models_and_the_report_names_them(pair_dataset, tmp_path):
    import torch

    from rail_detect.degree_estimator import DegreeModel
    from rail_detect.model_store import file_sha256

    def run(name, lr, *extra):
        settings = {"span": {"span_length_m": 8.0, "samples": 256},
                    "settings": {"width": 4, "fc_dims": [16, 8], "epochs": 1, "patience": 10, "batch_size": 4,
                                 "transfer_epochs": 1, "ensemble": 2, "lr": lr}}
        return railmon.main(["evaluate", "--report", str(tmp_path), "--degree-data", str(pair_dataset),
                             "--degree-defects", "ca_void", "--degree-tables", "14", "--degree-test-speeds", "300",
                             "--degree-transfer-methods", "mfmm", "--degree-settings", json.dumps(settings),
                             "--degree-models-out", str(tmp_path / name), "--degree-jobs", "2",
                             "--degree-out", str(tmp_path / f"report_{name}"), "--no-progress", *extra])

    assert run("first", 2e-3) == 0
    assert run("warm", 1e-12, "--degree-init-models", str(tmp_path / "first")) == 0
    versions = []
    for v in ("CRH3", "CRH2"):  # every member of both vehicles starts where the first run's ended
        path = tmp_path / "first" / f"stage2_ca_void_{v}.pt"
        a, meta_a = load_torch_model(path)
        b, meta_b = load_torch_model(tmp_path / "warm" / path.name)
        for k, _ in a.named_parameters():
            torch.testing.assert_close(b.state_dict()[k], a.state_dict()[k], rtol=0, atol=1e-8, msg=f"{v} {k}")
        versions.append(DegreeModel(a, meta_a, path, file_sha256(path)).version)
        assert meta_b.extra["initialised_from"] == versions[-1]
    res = json.loads((tmp_path / "report_warm" / "degree_results_partial.json").read_text())
    assert res["setup"]["per_defect"]["ca_void"]["initialised_from"] == dict(zip(("CRH3", "CRH2"), versions))
    text = (tmp_path / "report_warm" / "degree_report.md").read_text()
    assert f"warm-started from `{versions[0]}`, `{versions[1]}`" in text
    msg = run("bad", 2e-3, "--degree-init-models", str(tmp_path / "nowhere"))
    assert isinstance(msg, str) and "nowhere" in msg and "stage2_ca_void_CRH3.pt" in msg


def test_saved_models_can_be_read_per_wheel_flat_of_the_runs():
    from rail_detect.degree_model_evaluation import _group_value
    from rail_sim.dataset.sweep import expand

    runs = expand(SweepConfig.from_mapping({**PAIR, "wheel_flats": {"fraction": 0.5}}))
    values = {(r.wheel_flat is not None, _group_value(r, "wheel_flat")) for r in runs if r.defect}
    assert values == {(True, "yes"), (False, "no")}
    assert {_group_value(r, "length_m") for r in runs if r.defect} == {"1.3", "3.25"}
