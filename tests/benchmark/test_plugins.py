"""`v2xsim bench --plugin`: a method of one's own, registered by a module the bench imports,
trains and scores like ours, in spawned workers too; its mistakes are one line each."""

from __future__ import annotations

import dataclasses
import hashlib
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


def _plugin_file(path: Path, method: str) -> Path:
    path.write_text(
        "from models.collaboration.mean import MeanFusion\n"
        "from models.registry import MethodSpec, register_method\n"
        f"register_method(MethodSpec({method!r}, 'Mine', 'intermediate', 'single', "
        "lambda c: MeanFusion()))\n"
    )
    return path


def test_plugins_are_loaded_and_handed_on_in_the_order_given(tmp_path: Path) -> None:
    """Workers import `loaded_plugins()` in order: a later plugin may build on an earlier one."""
    late = _plugin_file(tmp_path / "b_first.py", "zz-mean")
    early = _plugin_file(tmp_path / "a_second.py", "aa-mean")
    assert plugins.load_plugins([str(late), str(early)]) == ["zz-mean", "aa-mean"]
    assert plugins.loaded_plugins() == (str(late), str(early))


def test_two_plugin_files_of_one_name_keep_a_module_each(tmp_path: Path) -> None:
    """`--plugin a/mine.py --plugin b/mine.py`: the second does not take the first's place
    in sys.modules, where its functions and classes are looked up by their module's name."""
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first = _plugin_file(tmp_path / "a" / "mine.py", "first-mean")
    second = _plugin_file(tmp_path / "b" / "mine.py", "second-mean")
    assert plugins.load_plugins([str(first), str(second)]) == ["first-mean", "second-mean"]
    modules = [
        sys.modules[METHODS[m].build_collaboration.__module__]
        for m in ("first-mean", "second-mean")
    ]
    assert [Path(m.__file__) for m in modules] == [first, second]


def test_a_plugins_own_value_error_is_named_and_leaves_no_half_loaded_module(
    tmp_path: Path,
) -> None:
    taken = _plugin_file(tmp_path / "taken.py", "disconet")
    with pytest.raises(ValueError) as info:
        plugins.load_plugins([str(taken)])
    assert str(info.value).startswith(f"--plugin {taken}: method name 'disconet' is taken")
    assert "\n" not in str(info.value)
    assert not [name for name in sys.modules if name.startswith("v2xsim_plugin_taken")]
    assert plugins.loaded_plugins() == ()


def test_a_dotted_plugin_name_in_the_working_folder_comes_before_others(
    tmp_path: Path, monkeypatch
) -> None:
    """As `python -m`: the working folder is searched first, ahead of sys.path's folders."""
    work, other = tmp_path / "work", tmp_path / "other"
    for folder in (work, other):
        folder.mkdir()
        (folder / "v2xsim_shadowed_plugin.py").write_text(f"WHERE = {folder.name!r}\n")
    monkeypatch.chdir(work)
    path = [p for p in sys.path if p not in ("", str(work))]
    monkeypatch.setattr(sys, "path", [str(other), *path])
    try:
        assert plugins.load_plugins(["v2xsim_shadowed_plugin"]) == []
        assert sys.modules["v2xsim_shadowed_plugin"].WHERE == "work"
    finally:
        sys.modules.pop("v2xsim_shadowed_plugin", None)


@pytest.mark.slow
def test_bench_trains_and_scores_a_plugin_method(tmp_path: Path, capsys) -> None:
    data, out = tmp_path / "data", tmp_path / "bench"
    generate_dataset(
        SyntheticSource(seed=0, frames=2), GenerateOptions(out_dir=data, scenes=10, progress=False)
    )
    args = ["bench", "gated-mean", "--config", "smoke", "--data", str(data), "--out", str(out)]
    assert main(args) == 2  # not known without its plugin
    assert "(a method of your own: --plugin MODULE, docs/models.md)" in capsys.readouterr().err
    empty = tmp_path / "empty.py"
    empty.write_text("X = 1\n")  # registers nothing: it read as if --plugin were forgotten
    assert main([*args, "--plugin", str(empty)]) == 2
    assert f"(--plugin {empty} registered no method; a method" in capsys.readouterr().err
    assert main([*args, "--plugin", str(EXAMPLE)]) == 0, capsys.readouterr().err
    stdout = capsys.readouterr().out
    assert f"plugins {EXAMPLE}: methods gated-mean" in stdout
    doc = json.loads((out / "gated-mean" / "results.json").read_text())
    rows = doc["results"]
    # which code of the plugin scored: git's source_revision does not see a file outside
    assert doc["meta"]["plugins"] == {
        str(EXAMPLE): hashlib.sha256(EXAMPLE.read_bytes()).hexdigest()
    }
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
    # `bench all --plugin` trained the paper's rows only, silently: now it says so, and how
    from benchmark.runner import _announce_config

    said: list[str] = []
    for target in ("all", "gated-mean"):
        _announce_config(
            said.append, target, SMOKE, SMOKE, "float32", [str(EXAMPLE)], ["gated-mean"]
        )
    notes = [line for line in said if "trains the paper's rows only" in line]
    assert notes == [
        "  (all trains the paper's rows only: bench gated-mean alone with the same --out, and "
        "`v2xsim seeds` puts both in one table)"
    ]


def test_a_plugin_file_imports_its_siblings(tmp_path: Path) -> None:
    """`--plugin kd_plugin.py` importing its neighbour `fusion_parts` said "No module named
    'fusion_parts'" unless PYTHONPATH held its folder (a plugin audit); `python kd_plugin.py`
    finds it."""
    (tmp_path / "fusion_parts.py").write_text("from models.collaboration.mean import MeanFusion\n")
    plugin = tmp_path / "kd_plugin.py"
    plugin.write_text(
        "from fusion_parts import MeanFusion\n"
        "from models.registry import MethodSpec, register_method\n"
        "register_method(MethodSpec('sibling-mean', 'Sibling', 'intermediate', 'single', "
        "lambda c: MeanFusion()))\n"
    )
    try:
        assert plugins.load_plugins([str(plugin)]) == ["sibling-mean"]
    finally:
        METHODS.pop("sibling-mean", None)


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


def test_a_method_that_pins_its_rounds_or_compression_is_counted_as_it_is_built() -> None:
    """The bytes in the results table come from the method's pinned settings, as its network
    is built (the count read the config's 3 V2VNet rounds for a method pinned to 1, and the
    config's compression for one pinned to 16x, while the network sent 1 round / 16x)."""
    from models.collaboration.v2vnet import V2VNetFusion

    one_round = dataclasses.replace(
        METHODS["v2vnet"], name="v2vnet-one-round", fixed_settings=(("v2v_rounds", 1),)
    )
    squeezed = dataclasses.replace(
        METHODS["mean"], name="mean-r16", fixed_settings=(("compression_ratio", 16),)
    )
    register_method(one_round)
    register_method(squeezed)
    config = JobFactory(SMOKE, "data").model_config
    assert config.v2v_rounds == 3 and config.compression_ratio == 1
    three = message_bytes_per_frame("v2vnet", config=config)
    assert message_bytes_per_frame("v2vnet-one-round", config=config) == three // 3
    model = registry.build_model("v2vnet-one-round", config=config)
    assert isinstance(model.collaboration, V2VNetFusion)
    assert model.message_bytes == three // 3
    mean = message_bytes_per_frame("mean", config=config)
    assert message_bytes_per_frame("mean-r16", config=config) == mean // 16
    assert registry.build_model("mean-r16", config=config).message_bytes == mean // 16
