"""The config package (issue 35, item 5): schema, registration, validation, composition; one import path for all."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import armrepro.config as config
from armrepro.runs.identity import FINGERPRINT_SOURCES, source_files

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "armrepro"


def _imported_from_config() -> set[str]:
    names: set[str] = set()
    for folder in ("src", "tests", "benchmarks"):
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and node.module == "armrepro.config":
                    names |= {a.name for a in node.names}
    return names


def test_every_name_imported_from_armrepro_config_resolves() -> None:
    names = _imported_from_config()
    assert {"Config", "compose_config", "ConfigError", "_number", "_g", "FLOAT32_MAX"} <= names
    assert [n for n in names if not hasattr(config, n)] == []
    assert all(hasattr(config, n) for n in config.__all__)


@pytest.mark.parametrize("module, names", [
    ("schema", ["Config", "AlgoConf", "ArmConf", "Backend", "AlgoName", "NON_RESULT_KEYS", "CONFIG_MODULE"]),
    ("registration", ["backends_help", "launcher_choices", "DEFAULT_LAUNCHER"]),
    ("validation", ["validate", "ConfigError", "arm_params", "FLOAT32_MAX"]),
    ("composition", ["compose_config", "to_config", "normalize_overrides", "env_kwargs"]),
])
def test_each_module_holds_what_its_name_says(module: str, names: list[str]) -> None:
    import importlib

    mod = importlib.import_module(f"armrepro.config.{module}")
    for n in names:
        assert getattr(config, n) is getattr(mod, n), n


def test_the_registration_runs_on_import() -> None:
    from hydra.core.config_store import ConfigStore
    from omegaconf import OmegaConf

    assert "base_config.yaml" in ConfigStore.instance().list("")
    assert OmegaConf.has_resolver("armrepro.backends") and OmegaConf.has_resolver("armrepro.launchers")


def test_the_fingerprint_covers_the_whole_package() -> None:
    assert "config" in FINGERPRINT_SOURCES and "config.py" not in FINGERPRINT_SOURCES
    files = {f.relative_to(PACKAGE).as_posix() for f in source_files()}
    assert {f"config/{m}.py" for m in ("__init__", "schema", "registration", "validation", "composition")} <= files
    assert all((PACKAGE / s).exists() for s in FINGERPRINT_SOURCES)
