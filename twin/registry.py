"""The twin's registries: name -> default config -> constructed object, for trailers and scenarios.

Like mujoco_playground's ``locomotion`` registry and dm_control's suite, a name picks a default
config and :meth:`Registry.load` builds the object from it with keyword overrides::

    from twin.registry import SCENARIOS, TRAILERS

    TRAILERS.config("suitcase", payload_kg=20.0)      # TwinConfig(trailer="suitcase", payload_kg=20.0)
    tw = TRAILERS.load("suitcase", payload_kg=20.0)   # twin.sim.Twin of that config
    SCENARIOS.config("demo", payload_kg=5.0)          # the shipped scenarios/demo.toml, payload 5 kg
    tw = SCENARIOS.load("demo")                       # the Twin of that scenario's world

A registry is a read-only mapping name -> the file the entry comes from (a trailer's MJCF, a
scenario's TOML), iterated in name order; ``twin.TRAILERS`` is the tuple of its trailer names.
Entries are found, never listed by hand: every trailer folder (:mod:`twin.trailers`), every shipped
scenario file (:func:`twin.scenario.shipped_scenarios_dir`). Unknown names and bad overrides are one
:class:`twin.errors.TwinConfigError` (a ``ValueError``) line naming what is valid.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Generic, TypeVar

from twin.config import TwinConfig
from twin.errors import TwinConfigError
from twin.scenario import Scenario, load_scenario, shipped_scenarios_dir
from twin.sim import Twin
from twin.trailers import FILES

C = TypeVar("C")

__all__ = ["SCENARIOS", "TRAILERS", "Registry"]


class Registry(Mapping[str, Path], Generic[C]):
    """Entries of one ``kind``: ``find()`` gives name -> source file (called once, on first use),
    ``default(name, path)`` the entry's default config, ``override(config, **kw)`` a config with
    fields replaced (re-validated), ``build(config)`` the object :meth:`load` returns."""

    def __init__(
        self,
        kind: str,
        find: Callable[[], Mapping[str, Path]],
        default: Callable[[str, Path], C],
        override: Callable[[C, dict[str, Any]], C],
        build: Callable[[C], Any],
    ) -> None:
        self.kind = kind
        self._find = find
        self._default = default
        self._override = override
        self._build = build
        self._entries: dict[str, Path] | None = None

    @property
    def entries(self) -> dict[str, Path]:
        if self._entries is None:
            self._entries = dict(sorted(self._find().items()))
        return self._entries

    def __getitem__(self, name: str) -> Path:
        return self.entries[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def check(self, name: str) -> str:
        """``name``, or TwinConfigError (one line listing the valid names)."""
        if name not in self.entries:
            raise TwinConfigError(f"unknown {self.kind} {name!r}; valid: {', '.join(self.entries)}")
        return name

    def config(self, name: str, **overrides: Any) -> C:
        """The entry's default config, with ``overrides`` (config fields) applied."""
        cfg = self._default(self.check(name), self.entries[name])
        return self._override(cfg, overrides) if overrides else cfg

    def load(self, name: str, **overrides: Any) -> Any:
        """The object the entry's config (with ``overrides``) builds."""
        return self._build(self.config(name, **overrides))


def _replace(cfg: Any, overrides: dict[str, Any]) -> Any:
    unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(cfg)})
    if unknown:
        raise TwinConfigError(f"{type(cfg).__name__} has no field {unknown[0]!r}")
    return dataclasses.replace(cfg, **overrides)


def _trailer_config(name: str, path: Path) -> TwinConfig:
    return TwinConfig(trailer=name)


def _twin(cfg: TwinConfig) -> Twin:
    return Twin(cfg)


def _scenario_files() -> Mapping[str, Path]:
    return {p.stem: p for p in shipped_scenarios_dir().glob("*.toml")}


def _scenario(name: str, path: Path) -> Scenario:
    return load_scenario(path)


def _scenario_override(sc: Scenario, overrides: dict[str, Any]) -> Scenario:
    new = _replace(sc, overrides)
    new = dataclasses.replace(new, overrides={**sc.overrides, **overrides})
    new.twin_config()  # the twin's own checks (rating, ranges), as a one-line ScenarioError
    new.check_payload()
    return new


def _scenario_twin(sc: Scenario) -> Twin:
    return _twin(sc.twin_config())


TRAILERS: Registry[TwinConfig] = Registry("trailer", lambda: FILES, _trailer_config, _replace, _twin)
SCENARIOS: Registry[Scenario] = Registry("scenario", _scenario_files, _scenario, _scenario_override, _scenario_twin)
