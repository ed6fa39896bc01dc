"""Check command-line overrides before Hydra runs: an unknown key or group choice gets a "did you mean".

Hydra would answer a misspelled key (``strenght=0.5``) with "use +strenght=0.5", which only moves
the error into the job. :func:`check_overrides` composes the default config (Compose API, nothing
written) and rejects, with the closest valid name (difflib):

* a key that is not in the composed config (nested keys included), with or without ``+`` / ``++``;
* a choice that is not an option of its config group (``algo=tdd3``, ``hydra/launcher=slrum``).

Keys under ``hydra.`` and overrides with a ``@package`` are left to Hydra. Light: no torch here.

Every entry point that takes training overrides (``python -m armrepro``, ``armrepro.arm``,
``replay`` / ``export`` by a run's fields, the stages' ``--override``) checks them with
:func:`override_problem` / :func:`exit_on_bad_overrides`: one ``<prog>: error: ...`` line, exit 1.
Their own flags are parsed by :class:`CliParser` (an ``argparse`` parser), whose errors are the same
one line and exit status, with the closest option or choice for a misspelled one (:func:`fail`).
"""

from __future__ import annotations

import argparse
import difflib
import re
import sys
from collections.abc import Iterable, Sequence
from typing import Any, NoReturn

from armrepro.config import CONFIG_MODULE, CONFIG_NAME, VERSION_BASE, ConfigError, normalize_overrides


def _flat_keys(node: Any, prefix: str = "") -> Iterable[str]:
    """Every key of a nested dict as a dotted path (``env``, ``env.timeout``, ...)."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix + str(k)
            yield from _flat_keys(v, f"{prefix}{k}.")


def _closest(word: str, candidates: Iterable[str]) -> str | None:
    """The candidate closest to ``word`` (difflib ratio >= 0.6), or None."""
    found = difflib.get_close_matches(word, sorted(set(candidates)), n=1, cutoff=0.6)
    return found[0] if found else None


def _values(ov: Any) -> list[Any]:
    """The values of an override: each element of a sweep (``a,b``, ``choice(a,b)``), else the one value."""
    if ov.is_sweep_override():
        try:
            if not ov.is_discrete_sweep():
                return []
            # a quoted element ("true") is a QuotedString: its text is the value
            return [getattr(v, "text", v) for v in ov.sweep_iterator()]
        except Exception:  # noqa: BLE001 - e.g. a range() sweep on a group: leave it to Hydra
            return []
    return [ov.value()]


class _Schema:
    """The keys of the composed default config, and the options of a config group (looked up lazily)."""

    def __init__(self, loader: Any, cfg: Any) -> None:
        from omegaconf import OmegaConf

        from armrepro.algorithms import kwarg_names

        tree = OmegaConf.to_container(cfg, resolve=False)
        tree.pop("hydra", None)
        # an algorithm's own keyword arguments are keys of its config only (algo=sac): every row's are known
        self.keys = set(_flat_keys(tree)) | {f"algo.kwargs.{n}" for n in kwarg_names()}
        self.lists = {k for k, v in self._items(tree) if isinstance(v, list)}
        self.loader = loader
        self.app_groups = set(loader.list_groups(""))

    @staticmethod
    def _items(tree: dict, prefix: str = "") -> Iterable[tuple[str, Any]]:
        for k, v in tree.items():
            yield prefix + str(k), v
            if isinstance(v, dict):
                yield from _Schema._items(v, f"{prefix}{k}.")

    def groups_under(self, parent: str) -> list[str]:
        """The config groups directly below ``parent`` (``hydra`` -> ``hydra/launcher``, ...)."""
        return [f"{parent}/{g}" for g in self.loader.list_groups(parent)]

    def is_group(self, key: str) -> bool:
        """Is ``key`` a config group (``algo``, ``hydra/launcher``)?"""
        if "/" not in key:
            return key in self.app_groups
        parent = key.rsplit("/", 1)[0]
        return self.is_group(parent) and key in self.groups_under(parent)

    def options(self, group: str) -> list[str]:
        """The choices of a config group."""
        return sorted(self.loader.get_group_options(group))

    def is_key(self, key: str) -> bool:
        """A key of the config, or an element below a list-valued key (``arm.f_max.0``)."""
        parts = key.split(".")
        return key in self.keys or any(".".join(parts[:i]) in self.lists for i in range(1, len(parts)))


def _load_schema() -> _Schema:
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return _Schema(GlobalHydra.instance().config_loader(), compose(CONFIG_NAME))
    with initialize_config_module(CONFIG_MODULE, version_base=VERSION_BASE):
        return _Schema(GlobalHydra.instance().config_loader(), compose(CONFIG_NAME))


def check_overrides(overrides: Sequence[str]) -> None:
    """Raise :class:`ConfigError` for the first override naming an unknown key or group choice.

    The message is one line, e.g. ``unknown config key 'strenght'; did you mean 'strength'?``.
    Overrides Hydra cannot parse are left for Hydra to report.
    """
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    try:
        parsed = OverridesParser.create().parse_overrides(normalize_overrides(list(overrides)))
    except HydraException:
        return
    if not parsed:
        return
    schema = _load_schema()
    for ov in parsed:
        key = ov.key_or_group
        if ov.package is not None:
            continue
        if schema.is_group(key):
            if ov.is_delete():
                continue
            options = schema.options(key)
            # a list-valued group (reading=[a,b]) selects several options: check each
            values = [e for v in _values(ov) for e in (v if isinstance(v, list) else [v])]
            for v in values:
                v = getattr(v, "text", v)
                if isinstance(v, bool) or v in ("True", "False"):  # her=true,maybe: Hydra parsed a bool
                    v = str(v).lower()
                if v is None or str(v) in options:
                    continue
                hint = _closest(str(v), options)
                mean = f"; did you mean '{hint}'?" if hint else ""
                raise ConfigError(f"unknown choice '{v}' for config group '{key}'{mean} "
                                  f"(choices: {', '.join(options)})")
            continue
        if key == "hydra" or key.startswith(("hydra.", "hydra/")):
            if "/" in key:  # a hydra group that does not exist, e.g. hydra/launchr=slurm
                hint = _closest(key, schema.groups_under(key.split("/")[0]))
                mean = f"; did you mean '{hint}'?" if hint else ""
                raise ConfigError(f"unknown config group '{key}'{mean}")
            continue
        if not schema.is_key(key):
            hint = _closest(key, schema.keys | schema.app_groups)
            if hint:
                raise ConfigError(f"unknown config key '{key}'; did you mean '{hint}'?")
            top = sorted(k for k in schema.keys if "." not in k)
            raise ConfigError(f"unknown config key '{key}' (top-level keys: {', '.join(top)}; "
                              f"`python -m armrepro --help` lists them all)")
        if ov.is_add() and not ov.is_force_add():
            value = ov.input_line.split("=", 1)[1] if ov.input_line and "=" in ov.input_line else "..."
            raise ConfigError(f"config key '{key}' exists: set it with {key}={value} (a leading '+' adds "
                              f"a new key, and the config's keys are fixed)")


def check_sweep_seeds(overrides: Sequence[str]) -> None:
    """Raise :class:`ConfigError` if a seed of a ``-m`` sweep is rejected by validation (e.g. batched).

    The config is composed once with the overrides that are not sweeps; each seed of the ``seed``
    axis is validated on it (``seed=5`` with ``backend=batched`` and 4 seeds per condition fails
    before any job starts). If that config does not compose, the jobs report it themselves.
    """
    from dataclasses import replace

    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import HydraException

    from armrepro.config import compose_config, validate

    try:
        parsed = OverridesParser.create().parse_overrides(normalize_overrides(list(overrides)))
    except HydraException:
        return
    seeds = [ov for ov in parsed if ov.key_or_group == "seed" and ov.package is None]
    if not seeds:
        return
    values = _values(seeds[-1])
    fixed = [ov.input_line for ov in parsed
             if not ov.is_sweep_override() and not ov.is_hydra_override() and ov.key_or_group != "seed"]
    try:
        base = compose_config([line for line in fixed if line])
    except Exception:  # noqa: BLE001 - left to the jobs (and Hydra's messages)
        return
    for v in values:
        if isinstance(v, int) and not isinstance(v, bool):
            validate(replace(base, seed=v))


#: Backslashes Hydra's quoted strings read as escapes: before a quote, an interpolation or the closing quote.
_ESCAPED_BACKSLASHES = re.compile(r"(\\+)(?='|\$\{|$)")


def quote_value(text: str) -> str:
    """``text`` as one quoted value of Hydra's override grammar: ``out_root=`` + this reads back ``text``.

    Any character may be in ``text`` (``,``, ``=``, ``'``, spaces, non-ASCII): it is single-quoted,
    a quote is escaped, ``${`` is escaped so it is no interpolation, and the backslashes before either
    (or at the end) are doubled.
    """
    out = _ESCAPED_BACKSLASHES.sub(lambda m: m.group(1) * 2, text)
    return "'" + out.replace("'", "\\'").replace("${", "\\${") + "'"


def path_override(key: str, path: object) -> str:
    """The override ``key='<path>'`` for a filesystem path (POSIX separators), quoted by :func:`quote_value`."""
    from pathlib import Path

    return f"{key}={quote_value(Path(str(path)).as_posix())}"


def one_line(err: BaseException) -> str:
    """Hydra's or OmegaConf's message on one line, without its config search path listing (and its cause)."""
    text = str(err).split("Config search path")[0].strip() or type(err).__name__
    cause = err.__cause__
    if cause is not None and str(cause).strip() and str(cause).strip() not in text:
        text += f": {str(cause).strip()}"
    return " ".join(text.split())


def has_sweep(overrides: Sequence[str]) -> bool:
    """Does any of ``overrides`` sweep (``a,b``, ``range(...)``, ``choice(...)``, a glob)? False when they do not parse."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        return any(o.is_sweep_override() for o in OverridesParser.create().parse_overrides(list(overrides)))
    except Exception:  # noqa: BLE001 - a syntax error is reported by the composition that follows
        return False


def override_problem(overrides: Sequence[str], hydra_errors: bool = True) -> str | None:
    """The one-line error for training overrides that would not compose and validate, or None.

    An unknown key or group choice gets the closest valid one (:func:`check_overrides`); a value
    out of range, the validation's message. Another composition error (a wrong type, a bad
    override syntax) is Hydra's message on one line, or None with ``hydra_errors=False`` (the
    training CLI leaves it to Hydra, which prints it with its context).
    """
    from armrepro.config import compose_config
    from armrepro.validation import check_bounds, check_duplicate_keys, check_readings
    from armrepro.validation.paths import check_out_root

    try:
        check_duplicate_keys(overrides)
        check_readings(overrides)
        if has_sweep(overrides):  # a grid (the stages' seed=range(0,n), a,b lists): its keys and choices only
            check_overrides(overrides)
            return None
        check_out_root(check_bounds(compose_config(list(overrides))).out_root)
        return None
    except ConfigError as err:
        problem: str | None = str(err)
    except Exception as err:  # noqa: BLE001 - Hydra's and OmegaConf's errors, said on one line
        problem = one_line(err) if hydra_errors else None
    try:  # an unknown key or choice: say which valid one was meant
        check_overrides(overrides)
    except ConfigError as err:
        return str(err)
    return problem


def exit_on_bad_overrides(prog: str, overrides: Sequence[str]) -> None:
    """Exit with status 1 and one line ``<prog>: error: ...`` when ``overrides`` are not a valid run."""
    problem = override_problem(overrides)
    if problem is not None:
        fail(prog, problem)


def fail(prog: str, message: object) -> NoReturn:
    """End a command line: ``<prog>: error: <message>`` on one line of stderr (line breaks folded), exit status 1."""
    print(f"{prog}: error: {' '.join(str(message).split())}", file=sys.stderr)
    sys.exit(1)


def _options(parser: argparse.ArgumentParser) -> list[str]:
    return [o for a in parser._actions for o in a.option_strings if o.startswith("--")]  # noqa: SLF001


def _closest_option(word: str, options: list[str]) -> str | None:
    """The option closest to ``word``, compared without their leading dashes (``--bogus`` is not ``--out``)."""
    hint = _closest(word.lstrip("-"), [o.lstrip("-") for o in options])
    return f"--{hint}" if hint else None


_INVALID_CHOICE = re.compile(r"invalid choice: '(?P<value>[^']*)' \(choose from (?P<choices>.*)\)")


def explain_parse_error(parser: argparse.ArgumentParser, message: str) -> str:
    """argparse's ``message`` with what was probably meant: the closest option to an unknown one, the closest
    choice, or for an unknown ``key=value`` that it is a training override (``--override key=value``)."""
    if message.startswith("unrecognized arguments: "):
        word = message.removeprefix("unrecognized arguments: ").split()[0]
        options = _options(parser)
        if word.startswith("-"):
            hint = _closest_option(word.split("=", 1)[0], options)
            mean = f"; did you mean '{hint}'?" if hint else ""
            return f"unknown option '{word}'{mean} (--help lists them)"
        if "=" in word and "--override" in options:
            return (f"'{word}' is not an option: a training override is given as --override {word} "
                    "(--help lists the options)")
        key, _, value = word.partition("=")
        hint = _closest_option(key.lstrip("+"), options) if value else None
        mean = f"; did you mean '{hint} {value}'?" if hint else ""
        return f"unexpected argument '{word}'{mean} (--help lists the arguments)"
    m = _INVALID_CHOICE.search(message)
    if m:
        hint = _closest(m["value"], re.findall(r"'([^']*)'", m["choices"]))
        return message + (f"; did you mean '{hint}'?" if hint else "")
    if message.startswith("the following arguments are required"):
        return message + " (--help says what each is; a stage reads them from params.yaml, or --params PATH)"
    return message


class CliParser(argparse.ArgumentParser):
    """An ``argparse`` parser whose errors are the training CLI's: one ``<prog>: error: ...`` line, exit status 1,
    with the closest option or choice (:func:`explain_parse_error`); no usage block."""

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        fail(self.prog, explain_parse_error(self, message))


__all__ = ["CliParser", "check_overrides", "check_sweep_seeds", "exit_on_bad_overrides", "explain_parse_error", "fail",
           "has_sweep", "one_line", "override_problem", "path_override", "quote_value"]
