"""`terl sweep`: many variants of one experiment's config, each a resumable run directory.

A sweep is a list of **variants**, each a named set of config fields on top of the
sweep's experiment, preset, seeds, models, ``--trials-per-task`` and ``--set``
overrides.  The list is either the Cartesian product of ``--grid key=v1,v2,...``
options (its **axes**) or the named variants of a ``--grid-file`` (TOML)::

    baseline = "reproduce"           # optional: the variant others are compared with
    [variants.reproduce]             # no field: the sweep's own config
    [variants.noise-eq7]
    description = "noise: eq. 7 mixture"
    agent.noise = "eq7"              # any config field, as in a config file
    [variants.paper]
    preset = "paper"                 # a variant may change the preset

Layout of a sweep directory::

    sweep.toml              the sweep (settings and every variant's fields)
    variants/NAME/          one run directory per variant (the layout and resume rules of
                            `terl run`: config.toml, run.json, lanes/)
    sweep.parquet           every finished lane, with columns ``variant`` and one per
                            swept field (the variant's value)
    summary.md, summary.json, summary.png, profile.png (and heatmap.png with two axes)
                            written by :mod:`terl.analysis.sweep`

Rerunning the same sweep into its directory resumes it (finished lanes are skipped,
whichever executor ran them); a sweep that differs is refused unless it only adds
variants.
"""

from __future__ import annotations

import itertools
import re
import tomllib
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import tomli_w

from ..config import SECTIONS, Config, ConfigError, check_path_part
from ..experiments.protocols import PROTOCOLS, make_config, trial_overrides
from ..experiments.runner import LaneErrors, check_runs, run_many
from ..experiments.store import (
    atomic_write,
    directory_lock,
    load_results,
    parquet_bytes,
    remove_temporaries,
)

SWEEP_FILE = "sweep.toml"
VARIANTS_DIR = "variants"
FIELD_SECTIONS = (*SECTIONS, "targets")


class SweepChangedError(ConfigError):
    """A sweep directory holds a different sweep (other settings, or variants removed or
    changed)."""


@dataclass(frozen=True)
class Variant:
    """One point of a sweep: a name (its directory) and the config fields it sets."""

    name: str
    fields: tuple[tuple[str, Any], ...] = ()  #: (dotted config key, value), in order
    preset: str | None = None  #: None: the sweep's preset
    description: str = ""

    def assignments(self) -> list[str]:
        """The fields as ``--set`` assignments (values in TOML)."""
        return [f"{key}={toml_value(value)}" for key, value in self.fields]

    def to_dict(self) -> dict:
        out: dict = {}
        if self.description:
            out["description"] = self.description
        if self.preset is not None:
            out["preset"] = self.preset
        for key, value in self.fields:
            section, name = key.split(".", 1)
            out.setdefault(section, {})[name] = value
        return out


@dataclass(frozen=True)
class Sweep:
    """The variants of one experiment and the settings they share."""

    experiment: str
    variants: tuple[Variant, ...]
    preset: str | None = "reproduce"  #: None: the --config file's own agent fields
    seeds: tuple[int, ...] | None = None  #: None: the protocol's
    models: tuple[str, ...] | None = None  #: None: the protocol's
    trials_per_task: int | None = None
    overrides: tuple[str, ...] = ()  #: ``--set``, applied before each variant's fields
    baseline: str | None = None  #: the variant compared with [default: the first]
    axes: tuple[str, ...] = ()  #: the swept keys of a ``--grid`` product
    base: dict | None = None  #: a ``--config`` file's config (replaces the protocol's)

    def __post_init__(self):
        names = [v.name for v in self.variants]
        if not names:
            raise ConfigError("a sweep needs at least one variant (--grid or --grid-file)")
        duplicated = sorted({n for n in names if names.count(n) > 1})
        if duplicated:
            raise ConfigError(f"variant name(s) {', '.join(duplicated)} appear more than once")
        for name in names:
            check_path_part(name, "variant name")
        if self.baseline is not None and self.baseline not in names:
            raise ConfigError(
                f"baseline {self.baseline!r} is not a variant: choose one of {', '.join(names)}"
            )

    @property
    def baseline_name(self) -> str:
        return self.baseline or self.variants[0].name

    @property
    def swept_fields(self) -> list[str]:
        """Every config key some variant sets, in order of first appearance."""
        return list(dict.fromkeys(k for v in self.variants for k, _ in v.fields))

    def configs(self) -> dict[str, Config]:
        """{variant name: its validated config} (every error names the variant)."""
        out = {}
        base = Config.from_dict(self.base) if self.base is not None else None
        for variant in self.variants:
            try:
                out[variant.name] = make_config(
                    self.experiment,
                    preset=variant.preset or self.preset,
                    seeds=self.seeds,
                    models=self.models,
                    base=base,
                    overrides=[
                        *trial_overrides(self.experiment, self.trials_per_task, base),
                        *self.overrides,
                        *variant.assignments(),
                    ],
                )
            except ConfigError as err:
                raise ConfigError(f"variant {variant.name!r}: {err}") from None
        return out

    def settings(self) -> dict:
        """What every variant shares (compared on resume)."""
        out = {"experiment": self.experiment, "overrides": list(self.overrides)}
        if self.preset is not None:
            out["preset"] = self.preset
        if self.seeds is not None:
            out["seeds"] = list(self.seeds)
        if self.models is not None:
            out["models"] = list(self.models)
        if self.trials_per_task is not None:
            out["trials_per_task"] = self.trials_per_task
        if self.base is not None:
            out["base"] = self.base
        return out

    def to_toml(self) -> str:
        data = {**self.settings()}
        if self.baseline is not None:
            data["baseline"] = self.baseline
        if self.axes:
            data["axes"] = list(self.axes)
        data["variants"] = {v.name: v.to_dict() for v in self.variants}
        return tomli_w.dumps(data)

    @classmethod
    def from_toml(cls, path: str | Path) -> Sweep:
        data = _read_toml(path)
        return cls(
            experiment=data["experiment"],
            preset=data.get("preset"),
            seeds=tuple(data["seeds"]) if "seeds" in data else None,
            models=tuple(data["models"]) if "models" in data else None,
            trials_per_task=data.get("trials_per_task"),
            overrides=tuple(data.get("overrides", ())),
            baseline=data.get("baseline"),
            axes=tuple(data.get("axes", ())),
            base=data.get("base"),
            variants=variants_from_tables(data.get("variants", {}), str(path)),
        )


def toml_value(value) -> str:
    """``value`` written as a TOML value (the right-hand side of an assignment)."""
    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


def _read_toml(path) -> dict:
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"grid file {str(path)!r} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"grid file {str(path)!r} is not valid TOML: {err}") from None


# --- grids -------------------------------------------------------------------------------


def split_values(raw: str) -> list[str]:
    """``3,6,12`` -> ['3', '6', '12']; commas inside [...] or quotes do not split."""
    parts, depth, quote, current = [], 0, None, ""
    for ch in raw:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(current.strip())
            current = ""
            continue
        current += ch
    parts.append(current.strip())
    return parts


def parse_grid_option(text: str) -> tuple[str, tuple]:
    """``--grid section.key=v1,v2,...`` -> (key, values); values parsed as TOML, else text."""
    if "=" not in text or "." not in text.split("=", 1)[0]:
        raise ConfigError(
            f"--grid {text!r} is not allowed: use section.key=v1,v2,..., e.g. agent.zeta=3,6,12"
        )
    key, raw = (part.strip() for part in text.split("=", 1))
    if key.split(".", 1)[0] not in FIELD_SECTIONS:
        raise ConfigError(
            f"--grid {text!r}: unknown config section {key.split('.', 1)[0]!r}; "
            f"allowed: {', '.join(FIELD_SECTIONS)}"
        )
    raws = split_values(raw)
    if any(not r for r in raws):
        raise ConfigError(
            f"--grid {text!r} is not allowed: give one or more comma-separated values, none empty"
        )
    values = tuple(_parse_value(r) for r in raws)
    if len(set(map(toml_value, values))) != len(values):
        raise ConfigError(f"--grid {text!r} is not allowed: a value appears twice")
    return key, values


def _parse_value(raw: str):
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


def _label(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (list, tuple)):
        return "-".join(_label(v) for v in value)
    return re.sub(r"[^A-Za-z0-9._+-]", "-", str(value))


def grid_variants(options) -> tuple[tuple[Variant, ...], tuple[str, ...]]:
    """The Cartesian product of ``--grid`` options: (variants, axes).  A variant is
    named ``leaf=value_leaf=value`` (``zeta=3_n_experts=5``; the full key where two
    axes share a leaf name)."""
    grid = [parse_grid_option(text) for text in options]
    keys = [k for k, _ in grid]
    repeated = sorted({k for k in keys if keys.count(k) > 1})
    if repeated:
        raise ConfigError(
            f"--grid names {', '.join(repeated)} more than once: give each field "
            f"once, with all its values"
        )
    leaves = [k.split(".", 1)[1] for k in keys]
    short = [leaf if leaves.count(leaf) == 1 else key for key, leaf in zip(keys, leaves)]
    variants = []
    for values in itertools.product(*(vals for _, vals in grid)):
        name = "_".join(f"{s}={_label(v)}" for s, v in zip(short, values))
        variants.append(Variant(name, tuple(zip(keys, values))))
    return tuple(variants), tuple(keys)


def variants_from_tables(tables: dict, source: str) -> tuple[Variant, ...]:
    """Variants from the ``[variants.NAME]`` tables of a grid file (or sweep.toml)."""
    if not isinstance(tables, dict):
        raise ConfigError(f"{source}: 'variants' must be a table of [variants.NAME] tables")
    variants = []
    for name, table in tables.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{source}: variants.{name} must be a table")
        table = dict(table)
        preset, description = table.pop("preset", None), table.pop("description", "")
        fields = []
        for section, values in table.items():
            if section not in FIELD_SECTIONS or not isinstance(values, dict):
                raise ConfigError(
                    f"{source}: variants.{name}.{section} is not allowed: a "
                    f"variant sets preset, description or fields of the "
                    f"sections {', '.join(FIELD_SECTIONS)} (e.g. agent.zeta = 6)"
                )
            fields += [(f"{section}.{key}", value) for key, value in values.items()]
        variants.append(Variant(str(name), tuple(fields), preset, str(description)))
    return tuple(variants)


def grid_file_variants(path) -> tuple[tuple[Variant, ...], str | None]:
    """(variants, baseline) of a ``--grid-file``."""
    data = _read_toml(path)
    unknown = sorted(set(data) - {"variants", "baseline"})
    if unknown:
        raise ConfigError(
            f"grid file {str(path)!r}: unknown key(s) {', '.join(unknown)}; "
            f"allowed: baseline, [variants.NAME] tables"
        )
    if "variants" not in data:
        raise ConfigError(f"grid file {str(path)!r} defines no [variants.NAME] table")
    return variants_from_tables(data["variants"], str(path)), data.get("baseline")


def make_sweep(
    experiment: str | None,
    grid=(),
    grid_file=None,
    preset: str | None = None,
    seeds=None,
    models=None,
    trials_per_task=None,
    overrides=(),
    baseline=None,
    config_file=None,
) -> Sweep:
    """The sweep of the CLI's options, every variant's config validated (before any work).

    ``config_file`` (a TOML config, e.g. of a ``gym`` plant) replaces the protocol's
    defaults, as ``terl run --config`` does; ``preset`` then defaults to the file's."""
    base = None
    if config_file is not None:
        loaded = Config.from_toml(config_file)
        if experiment is not None and experiment != loaded.experiment.name:
            raise ConfigError(
                f"EXPERIMENT {experiment!r} disagrees with the --config file's "
                f"experiment.name = {loaded.experiment.name!r}"
            )
        experiment, base = loaded.experiment.name, loaded.to_dict()
    elif experiment not in PROTOCOLS:
        raise ConfigError(
            f"experiment {experiment!r} is not allowed: choose one of "
            f"{', '.join(PROTOCOLS)} (or give --config FILE)"
        )
    if bool(grid) == bool(grid_file):
        raise ConfigError(
            "give either --grid options (a product of values) or one --grid-file (named variants)"
        )
    if grid:
        (variants, axes), file_baseline = grid_variants(grid), None
    else:
        (variants, file_baseline), axes = grid_file_variants(grid_file), ()
    sweep = Sweep(
        experiment,
        variants,
        preset or (None if base else "reproduce"),
        tuple(seeds) if seeds is not None else None,
        tuple(models) if models is not None else None,
        trials_per_task,
        tuple(overrides),
        baseline or file_baseline,
        axes,
        base,
    )
    sweep.configs()
    return sweep


# --- running -------------------------------------------------------------------------------


def variant_dir(out: Path, name: str) -> Path:
    return Path(out) / VARIANTS_DIR / name


def prepare_sweep_dir(out: Path, sweep: Sweep) -> None:
    """Write ``sweep.toml``, or check that the directory's sweep is this one or a subset of
    its variants with the same settings (then it is extended).  Called with the directory's
    lock held: temporary files a killed writer left are removed."""
    out.mkdir(parents=True, exist_ok=True)
    remove_temporaries(out)
    path = out / SWEEP_FILE
    if path.exists():
        previous = Sweep.from_toml(path)
        old, new = previous.settings(), sweep.settings()
        changed = [
            f"{key}: {old.get(key)!r} -> {new.get(key)!r}"
            for key in sorted(set(old) | set(new))
            if old.get(key) != new.get(key)
        ]
        mine = {v.name: v for v in sweep.variants}
        changed += [
            f"variant {v.name!r} " + ("is missing" if v.name not in mine else "has other fields")
            for v in previous.variants
            if mine.get(v.name) != v
        ]
        if changed:
            raise SweepChangedError(
                f"{str(out)!r} holds a different sweep ({'; '.join(changed)}). A sweep "
                f"directory may only gain variants; choose another --out"
            )
    atomic_write(path, sweep.to_toml().encode())


def sweep_runs(sweep: Sweep, out: Path) -> list[tuple[Config, Path, str]]:
    """(config, run directory, label) of every variant."""
    return [
        (config, variant_dir(out, name), f"variant {name}")
        for name, config in sweep.configs().items()
    ]


def run_sweeps(
    sweeps,
    workers=None,
    progress=True,
    executor="local",
    address=None,
    allow_code_change=False,
    label="sweep",
    summary=True,
) -> dict:
    """Run several ``(sweep, out)`` through one executor and one progress bar; write each
    sweep's ``sweep.parquet`` (and summary) even when lanes failed, then raise
    :class:`terl.experiments.runner.LaneErrors` if any did.  Returns {out: {variant:
    table}}."""
    runs = [(sweep, *run) for sweep, out in sweeps for run in sweep_runs(sweep, Path(out))]
    check_runs([c for _, c, _, _ in runs], executor, address)  # before the first write
    errors: list[str] = []
    with ExitStack() as locks:
        for sweep, out in sweeps:
            locks.enter_context(directory_lock(Path(out)))
            prepare_sweep_dir(Path(out), sweep)
        try:
            run_many(
                [(c, d) for _, c, d, _ in runs],
                workers,
                progress,
                label=label,
                allow_code_change=allow_code_change,
                executor=executor,
                address=address,
                labels=[f"{s.experiment} {name}" for s, _, _, name in runs],
            )
        except LaneErrors as err:
            errors = err.errors
        results = {Path(out): write_sweep_outputs(Path(out), summary=summary) for _, out in sweeps}
    if errors:
        raise LaneErrors(errors)
    return results


def sweep_tables(out: Path, sweep: Sweep) -> dict[str, pa.Table]:
    """{variant: its finished lanes} of a sweep directory (variants without any are left
    out)."""
    tables = {}
    for variant in sweep.variants:
        try:
            tables[variant.name] = load_results(variant_dir(out, variant.name))
        except FileNotFoundError:
            continue
    return tables


def write_sweep_outputs(out: Path, summary: bool = True) -> dict[str, pa.Table]:
    """``sweep.parquet`` (and the summary) of the finished lanes of a sweep directory."""
    out = Path(out)
    path = out / SWEEP_FILE
    if not path.exists():
        raise FileNotFoundError(
            f"{str(out)!r} holds no sweep ({SWEEP_FILE} written by `terl sweep`)"
        )
    sweep = Sweep.from_toml(path)
    tables = sweep_tables(out, sweep)
    if tables:
        atomic_write(out / "sweep.parquet", parquet_bytes(sweep_table(sweep, tables)))
    if summary:
        from ..analysis.sweep import write_summary

        write_summary(out, sweep, tables)
    return tables


def sweep_table(sweep: Sweep, tables: dict[str, pa.Table]) -> pa.Table:
    """All lanes with a ``variant`` column and one column per swept field (the value in
    that variant's config, so variants that leave a field alone show the default)."""
    configs = sweep.configs()
    keys = sweep.swept_fields
    parts = []
    for name, table in tables.items():
        data = configs[name].to_dict()
        part = table.append_column("variant", pa.array([name] * len(table)))
        for key in keys:
            section, leaf = key.split(".", 1)
            value = data[section].get(leaf) if section != "targets" else data["targets"].get(leaf)
            part = part.append_column(key, pa.array([value] * len(table)))
        parts.append(part)
    return pa.concat_tables(parts, promote_options="permissive")
