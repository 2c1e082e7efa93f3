"""The documentation's Python examples run as written (README's library example, docs/extending.md)."""

from __future__ import annotations

import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def python_blocks(path: pathlib.Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def _run(blocks, tmp_path, monkeypatch):
    import sys
    import types

    monkeypatch.chdir(tmp_path)
    module = types.ModuleType("robotmover_docs_example")  # dataclasses look their module up in sys.modules
    monkeypatch.setitem(sys.modules, module.__name__, module)
    namespace = module.__dict__
    for k, code in enumerate(blocks):
        try:
            exec(compile(code, f"block {k}", "exec"), namespace)
        except Exception as e:  # say which block failed
            raise AssertionError(f"example {k} failed: {type(e).__name__}: {e}\n{code}") from e


def test_readme_python_example_runs_on_this_machine(tmp_path, monkeypatch):
    blocks = python_blocks(ROOT / "README.md")
    assert len(blocks) == 1 and "cuda:0\"" not in blocks[0].split("#")[0], "no hard-coded GPU"
    _run(blocks, tmp_path, monkeypatch)


def test_extending_examples_run(tmp_path, monkeypatch):
    from robotmover import methods
    from robotmover.scenes import objects, robot

    blocks = python_blocks(ROOT / "docs" / "extending.md")
    assert len(blocks) == 3, "object from a mesh, robot from an MJCF, reward method"
    registries = (objects._REGISTRY, robot._REGISTRY, methods.METHODS)
    before = [set(r) for r in registries]
    try:
        _run(blocks, tmp_path, monkeypatch)
        assert (tmp_path / "stool.obj").is_file() and (tmp_path / "spot_variant.usda").is_file()
    finally:  # the registries are process-wide: leave them as the other tests expect them
        for registry, names in zip(registries, before, strict=True):
            for name in set(registry) - names:
                del registry[name]


@pytest.mark.parametrize("doc", ["README.md"])
def test_every_documented_command_exists(doc):
    from robotmover.cli import build_parser

    parser = build_parser()
    commands = set(parser._subparsers._group_actions[0].choices)
    shell = "\n".join(re.findall(r"```bash\n(.*?)```", (ROOT / doc).read_text(), flags=re.S))
    used = set(re.findall(r"^robotmover ([\w-]+)", shell, flags=re.M))
    assert used and used <= commands, f"documented but missing: {used - commands}"


def _defaults_table() -> dict[str, str]:
    """The value column of docs/results.md's "Why each default is what it is", by setting."""
    text = (ROOT / "docs" / "results.md").read_text()
    section = text.split("### Why each default is what it is", 1)[1].split("\n#", 1)[0]
    return dict(re.findall(r"^\| `((?:env|ppo)\.[\w.]+)` \| `([^`]+)` \|", section, flags=re.M))


def _disagreements(cfg) -> dict[str, tuple[str, object]]:
    """The table's rows whose value is not ``cfg``'s: {setting: (documented, actual)}."""
    import ast
    import math

    wrong = {}
    for key, literal in _defaults_table().items():
        value = cfg
        for part in key.split("."):
            assert hasattr(value, part), f"docs/results.md documents {key!r}, which TrainConfig does not have"
            value = getattr(value, part)
        doc = ast.literal_eval(literal)
        if isinstance(doc, tuple):
            same = isinstance(value, tuple) and len(doc) == len(value) and all(
                math.isclose(a, b) for a, b in zip(doc, value, strict=True))
        elif isinstance(doc, float):
            same = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isclose(doc, value)
        else:
            same = type(doc) is type(value) and doc == value
        if not same:
            wrong[key] = (literal, value)
    return wrong


def test_the_documented_defaults_are_the_codes():
    from robotmover.train.config import TrainConfig

    rows = _defaults_table()
    assert len(rows) >= 30, f"the defaults table lost its rows: {sorted(rows)}"
    wrong = _disagreements(TrainConfig())
    assert not wrong, f"docs/results.md's defaults table disagrees with the code (documented, actual): {wrong}"


def test_the_defaults_check_reports_a_changed_default():
    import dataclasses

    from robotmover.train.config import TrainConfig

    cfg = TrainConfig()
    changed = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, entropy_coef=0.01),
                                  env=dataclasses.replace(cfg.env, reset=dataclasses.replace(cfg.env.reset, start="open")))
    assert _disagreements(changed) == {"ppo.entropy_coef": ("0.005", 0.01), "env.reset.start": ("'grasped'", "open")}
