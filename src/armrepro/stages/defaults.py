"""Stage option defaults from ``params.yaml``: the single place the pipeline's settings are typed.

A stage's command in ``dvc.yaml`` passes top-level keys and whole sections of ``params.yaml`` as
``--key value`` flags; :func:`stage_parser` reads the same keys from the ``params.yaml`` of the
working directory (or ``--params PATH``) and makes them the defaults of those options. Without
the file the options are required.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

import yaml

PARAMS_FILE = Path("params.yaml")


def params_path(argv: Sequence[str] | None) -> Path:
    """The ``--params`` file named in ``argv`` (default ``params.yaml`` in the working directory)."""
    pre = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    pre.add_argument("--params", type=Path, default=PARAMS_FILE)
    try:
        return pre.parse_known_args(argv)[0].params
    except argparse.ArgumentError:  # `--params` without a value: the stage's own parser says so, on one line
        return PARAMS_FILE


def load_defaults(path: Path, sources: Sequence[str]) -> dict[str, Any]:
    """Option defaults from ``path``: each source is a top-level key or a section whose keys are options."""
    return {k: v for k, (v, _) in _defaults_with_origin(path, sources).items()}


def _defaults_with_origin(path: Path, sources: Sequence[str]) -> dict[str, tuple[Any, str]]:
    """{option: (default, where in the params file: ``section.key`` or ``key``)} for ``sources``."""
    if not path.is_file():
        return {}
    params = yaml.safe_load(path.read_text()) or {}
    out: dict[str, tuple[Any, str]] = {}
    for src in sources:
        value = params.get(src)
        if isinstance(value, dict):
            out.update({k: (v, f"{src}.{k}") for k, v in value.items()})
        elif value is not None:
            out[src] = (value, src)
    return out


def group_names(group: str) -> list[str]:
    """The options of a config group (``conf/<group>/<name>.yaml``), sorted."""
    import importlib.resources

    return sorted(p.name[:-5] for p in (importlib.resources.files("armrepro.conf") / group).iterdir()
                  if p.name.endswith(".yaml"))


def profile_names() -> list[str]:
    """The training profiles there are (``conf/profile/<name>.yaml``), sorted."""
    return group_names("profile")


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` lists each option's default, unless it is None/off or the help text states it already."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default in (None, False, []) or "default" in text:
            return text
        return super()._get_help_string(action)

    def _split_lines(self, text: str, width: int) -> list[str]:
        """Wrap at spaces only: ``pipeline.allow-bad-inputs`` and long paths stay whole."""
        import textwrap

        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False, break_long_words=False)


class StageParser(argparse.ArgumentParser):
    """Argument parser of a stage: option defaults from ``params.yaml``, shown by ``--help``; its errors are one
    line with exit status 1 and the closest option or choice, as :class:`armrepro.cli.overrides.CliParser`'s."""

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        """One line ``<prog>: error: ...`` and exit status 1 (imported here: the stages' DVC deps stay as listed)."""
        from armrepro.cli.overrides import explain_parse_error, fail

        fail(self.prog, explain_parse_error(self, message))

    def __init__(self, prog: str, description: str, sources: Sequence[str],
                 argv: Sequence[str] | None = None) -> None:
        super().__init__(prog=prog, description=description, formatter_class=DefaultsFormatter)
        path = params_path(argv)
        self.params_file = path
        self._origin = _defaults_with_origin(path, sources)
        self.param_defaults = {k: v for k, (v, _) in self._origin.items()}
        self._top = (yaml.safe_load(path.read_text()) or {}) if path.is_file() else {}
        where = f"{path}: {', '.join(sources)}" if self.param_defaults else f"{path} not found: options required"
        self.add_argument("--params", type=Path, default=PARAMS_FILE,
                          help=f"file whose values are the defaults marked 'from {path}' (read: {where}; "
                               f"default: {PARAMS_FILE} of the working directory)")

    def from_params(self, key: str, shown: str = "%(default)s") -> str:
        """``(default: <shown>, from params.yaml section.key)``, for the help of an option read from there."""
        where = self._origin[key][1] if key in self._origin else key
        return f"(default: {shown}, from {self.params_file} {where})"

    def parse_known_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                         namespace: argparse.Namespace | None = None) -> tuple[argparse.Namespace, list[str]]:
        """Parse, then check ``--profile`` (if the parser has it) names a profile of ``conf/profile``."""
        ns, rest = super().parse_known_args(args, namespace)
        profile = getattr(ns, "profile", None)
        if profile is not None and profile not in profile_names():
            import difflib

            near = difflib.get_close_matches(str(profile), profile_names(), n=1)
            self.error(f"--profile {profile!r} is not a profile" + (f"; did you mean {near[0]!r}?" if near else "")
                       + f" (there are: {', '.join(profile_names())}; conf/profile/<name>.yaml)")
        overrides = self.training_overrides(ns)
        if overrides:  # as the training CLI: one line with the closest valid key or choice, exit 1
            from armrepro.cli.overrides import exit_on_bad_overrides

            exit_on_bad_overrides(self.prog, overrides)
        return ns, rest

    def training_overrides(self, ns: argparse.Namespace) -> list[str] | None:
        """The training overrides the parsed ``--override`` options make (with profile and backend), or None."""
        extra = list(getattr(ns, "override", None) or [])
        if not extra:
            return None
        fixed = [f"profile={v}" for v in [getattr(ns, "profile", None)] if v]
        fixed += [f"backend={v}" for v in [getattr(ns, "study_backend", None) or getattr(ns, "backend", None)]
                  if isinstance(v, str)]
        return [*fixed, *extra]

    def top_level(self, key: str) -> Any:
        """A top-level value of the params file (None if absent), e.g. ``backend``."""
        value = self._top.get(key)
        return None if isinstance(value, dict) else value

    def section_value(self, section: str, key: str) -> Any:
        """``section.key`` of the params file (None if absent), e.g. ``sensitivity.root``."""
        sec = self._top.get(section)
        return sec.get(key) if isinstance(sec, dict) else None

    def add_param(self, flag: str, **kwargs: Any) -> argparse.Action:
        """Add ``--key``; its default is ``key`` of params.yaml, else it is required (flags default off)."""
        key = flag.lstrip("-")
        if key in self.param_defaults:
            kwargs["default"] = self.param_defaults[key]
            flag_on = "on" if self.param_defaults[key] else "off"
            shown = flag_on if kwargs.get("action") == "store_true" else "%(default)s"
            kwargs["help"] = f"{kwargs.get('help', '')} {self.from_params(key, shown)}".strip()
        elif kwargs.get("action") != "store_true":
            kwargs.update(required=True, default=argparse.SUPPRESS)  # no "(default: None)" in --help
        return self.add_argument(flag, **kwargs)
