"""`v2xsim bench --plugin`: a method of one's own, registered by a module the bench imports,
trains and scores like ours, in spawned workers too; its mistakes are one line each."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest
from bench_fixtures import FakeReader

from benchmark import plugins, scheduler
from benchmark.cache import anchors_khw5, build_cache
from benchmark.configs import SMOKE
from benchmark.data import FrameDataset
from benchmark.plan import JobFactory
from models import registry
from models.bandwidth import message_bytes_per_frame
from models.collaboration.mean import MeanFusion
from models.registry import METHODS, MethodSpec, register_method
from v2xsim.cli import main
from v2xsim.generation import GenerateOptions, generate_dataset
from v2xsim.sources import SyntheticSource

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "gated_mean_plugin.py"


@pytest.fixture(autouse=True)
def own_registry(monkeypatch):
    """Each test registers into the one registry; it and the loaded plugins are as before after
    (in place: modules hold the registry dict itself)."""
    saved = dict(METHODS)
    monkeypatch.setattr(plugins, "_LOADED", {})
    yield
    METHODS.clear()
    METHODS.update(saved)


def _spec(name: str) -> MethodSpec:
    return MethodSpec(name, name.title(), "intermediate", "single", lambda c: MeanFusion())


def test_a_registered_method_is_built_and_counted_like_ours() -> None:
    register_method(_spec("my-mean"))
    config = JobFactory(SMOKE, "data").model_config
    model = registry.build_model("my-mean", config=config)
    assert isinstance(model.collaboration, MeanFusion)
    assert message_bytes_per_frame("my-mean", config=config) == message_bytes_per_frame(
        "mean", config=config
    )


@pytest.mark.parametrize(
    "name, message",
    [
        ("disconet", "method name 'disconet' is taken"),
        ("all", "method name 'all' is taken"),
        ("My Net", "method name 'My Net': use lower-case letters"),
        ("", "method name '': use lower-case letters"),
        ("café", "method name 'café': use lower-case letters"),  # str.isalnum took these
        ("net²", "method name 'net²': use lower-case letters"),
    ],
)
def test_a_name_that_is_taken_or_odd_is_refused(name: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        register_method(_spec(name))


def test_a_plugin_loads_once_and_its_errors_are_one_line(tmp_path: Path) -> None:
    assert plugins.load_plugins([str(EXAMPLE)]) == ["gated-mean"]
    assert plugins.load_plugins([str(EXAMPLE)]) == ["gated-mean"]  # not registered twice
    assert plugins.loaded_plugins() == (str(EXAMPLE),)
    assert plugins.load_plugins([str(EXAMPLE), str(EXAMPLE)]) == ["gated-mean"]  # named once
    broken = tmp_path / "broken.py"
    broken.write_text("raise RuntimeError('no GPU here')\n")
    for ref, message in (
        (str(tmp_path / "none.py"), f"--plugin {tmp_path / 'none.py'}: no such file"),
        ("no_such_module.fusion", "--plugin no_such_module.fusion: ModuleNotFoundError: No module"),
        (str(broken), f"--plugin {broken}: RuntimeError: no GPU here"),
    ):
        with pytest.raises(ValueError) as info:
            plugins.load_plugins([ref])
        assert str(info.value).startswith(message) and "\n" not in str(info.value)


def test_a_dotted_plugin_name_is_found_from_the_working_folder(tmp_path: Path, monkeypatch) -> None:
    """`v2xsim bench --plugin examples.gated_mean_plugin` from the repository root said "No
    module named 'examples'": the console script's sys.path does not hold the working folder."""
    package = tmp_path / "mine"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "fusion_plugin.py").write_text("LOADED = True\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", [p for p in sys.path if p not in ("", str(tmp_path))])
    assert plugins.load_plugins(["mine.fusion_plugin"]) == []
    assert sys.modules["mine.fusion_plugin"].LOADED
    assert str(tmp_path) not in sys.path  # looked up there, not left there


@pytest.mark.slow
def test_bench_trains_and_scores_a_plugin_method(tmp_path: Path, capsys) -> None:
    data, out = tmp_path / "data", tmp_path / "bench"
    generate_dataset(
        SyntheticSource(seed=0, frames=2), GenerateOptions(out_dir=data, scenes=10, progress=False)
    )
    args = ["bench", "gated-mean", "--config", "smoke", "--data", str(data), "--out", str(out)]
    assert main(args) == 2  # not known without its plugin
    assert "unknown method 'gated-mean'" in capsys.readouterr().err
    assert main([*args, "--plugin", str(EXAMPLE)]) == 0, capsys.readouterr().err
    stdout = capsys.readouterr().out
    assert f"plugins {EXAMPLE}: methods gated-mean" in stdout
    rows = json.loads((out / "gated-mean" / "results.json").read_text())["results"]
    assert [r["label"] for r in rows] == ["Gated mean"]
    config = JobFactory(SMOKE, "data").model_config
    assert rows[0]["bytes_per_frame"] == message_bytes_per_frame("disconet", config=config)
    assert (out / "checkpoints" / "gated-mean.pt").is_file()
    # the scoring scripts take the plugin too, and read the network bench trained
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "bootstrap_ap.py"
    common = [f"gated-mean@{out}", "--config", "smoke", "--data", str(data), "--samples", "20"]
    scored = subprocess.run(
        [sys.executable, str(script), *common, "--plugin", str(EXAMPLE)],
        capture_output=True,
        text=True,
    )
    assert scored.returncode == 0 and "Gated mean" in scored.stdout, scored.stderr
    unknown = subprocess.run([sys.executable, str(script), *common], capture_output=True, text=True)
    assert unknown.returncode != 0 and "bad network 'gated-mean@" in unknown.stderr
    assert main([*args, "--plugin", str(tmp_path / "none.py")]) == 2
    assert capsys.readouterr().err.strip().endswith("no such file")


@pytest.mark.slow
def test_spawned_workers_load_the_plugins_of_the_bench(tmp_path: Path, monkeypatch) -> None:
    """A worker process starts with our registry alone: without the plugin it could not build
    the plugin's network ("unknown method")."""
    monkeypatch.setattr(scheduler, "available_cores", lambda: 2)
    plugins.load_plugins([str(EXAMPLE)])
    config = dataclasses.replace(
        SMOKE, train=dataclasses.replace(SMOKE.train, epochs=1, steps_per_epoch=2)
    )
    cache = build_cache(FakeReader(frames=2), "fake", config, tmp_path / "cache", progress=False)
    data = FrameDataset(cache, "train", config.grid, anchors_khw5(config), max_frames=4)
    factory = JobFactory(config, "fake")
    order = [factory.plain("gated-mean"), factory.plain("lower-bound")]
    done = scheduler.train_all(order, config, data, tmp_path / "two", progress=False, jobs=2)
    assert list(done) == ["gated-mean", "lower-bound"]
    assert all(r.epochs == 1 and not r.reused for r in done.values())
