"""Settings of a study (the ``study:`` section of an experiment config), beside
:mod:`ndclf.config` (floor 7), which parses the section with them: the config loader does not
reach up into the study package. ``ndclf.study.settings`` re-exports these names.

A study is a set of *variants* times K seeds. A variant is a name and a mapping of config
overrides (dotted keys, as ``--set`` takes them) applied on top of the experiment config; every
other setting is shared, so a baseline and a shaped variant differ only in what they name. The
runner sets ``rl.seed`` itself (seeds ``first_seed … first_seed + seeds − 1``; a variant may
name its own ``seeds`` and ``first_seed``, e.g. headline rows on fresh seeds, which ``--seeds``
does not change).

.. code-block:: yaml

    study:
      seeds: 5
      criterion: {metric: success_rate, threshold: 0.9}
      variants:
        - {name: sac-none-g0.99, overrides: {rl.shaping: none, rl.gamma: 0.99}}
        - {name: sac-dclf-g0.9, overrides: {rl.shaping: dclf, rl.gamma: 0.9},
           baseline: sac-none-g0.9}
        - {name: sac-none-g0.99-fresh, overrides: {rl.shaping: none, rl.gamma: 0.99},
           first_seed: 100, seeds: 10}
      comparisons:
        - {variant: sac-dclf-g0.9, against: sac-none-g0.99, label: paper pair}

Kept free of heavy imports so that configs load fast.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Literal, Optional, get_args

from ndclf.validation import check_choice, check_integer, check_number

Metric = Literal["success_rate", "mean_return"]
Backend = Literal["local", "ray"]
METRICS: tuple[str, ...] = get_args(Metric)
#: the values each criterion metric can take (a threshold outside can never be met, or always is)
METRIC_RANGES = {"success_rate": (0.0, 1.0), "mean_return": (-math.inf, math.inf)}
REPORTABLE = ("success_rate", "mean_return", "final_distance", "episode_length")
BACKENDS: tuple[str, ...] = get_args(Backend)
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+=-]*$")
RESERVED_KEYS = ("rl.seed", "rl.log_dir", "rl.progress")


@dataclass
class CriterionSettings:
    """When a run has learned the task (``study.criterion``), on the env's own reward.

    Attributes:
        metric: evaluation metric compared with the threshold: ``"success_rate"`` (fraction of
            deterministic evaluation episodes reaching the goal) or ``"mean_return"`` (mean
            undiscounted env return).
        threshold: the criterion holds at an evaluation where ``metric >= threshold``.
        report: evaluation metrics reported at the end of every run besides ``metric`` (Lunar
            Lander: the landing rate, ``success_rate``).
    """

    metric: Metric = "success_rate"
    threshold: float = 0.9
    report: list[str] = field(default_factory=lambda: ["success_rate", "mean_return"])

    def validate(self) -> "CriterionSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        check_choice(self, "metric", METRICS)
        lo, hi = METRIC_RANGES[self.metric]
        check_number(self, "threshold", lo, hi)  # finite, and within the metric's range
        for i, m in enumerate(self.report):
            if m not in REPORTABLE:
                raise ValueError(f"report[{i}]: got {m!r}; allowed values: "
                                 + ", ".join(map(repr, REPORTABLE)))
        return self


@dataclass
class VariantSettings:
    """One variant of a study (an entry of ``study.variants``).

    Attributes:
        name: unique, file-name safe (letters, digits, ``_ . + = -``); names the variant's run
            folders and result files.
        overrides: dotted config keys and values applied to every run of this variant, e.g.
            ``{rl.shaping: none, rl.gamma: 0.99}`` (``rl.seed``, ``rl.log_dir``, ``rl.progress``
            and ``study.*`` are set by the runner and may not appear).
        baseline: name of the variant this one is compared with (probability of improvement);
            None for a baseline.
        claim: the paper's figure for this row, as text (shown beside the measured one).
        seeds: this variant's own number of seeds (None: ``study.seeds``, which ``--seeds``
            sets); a variant that names its own is not changed by ``--seeds``.
        first_seed: this variant's own first seed (None: ``study.first_seed``), e.g. 100 for
            headline rows on fresh seeds 100 … 109 beside the tuning rows on seeds 0 … 4.
    """

    name: str
    overrides: dict = field(default_factory=dict)
    baseline: Optional[str] = None
    claim: Optional[str] = None
    seeds: Optional[int] = None
    first_seed: Optional[int] = None

    def validate(self) -> "VariantSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        if not isinstance(self.name, str) or not NAME_PATTERN.match(self.name):
            raise ValueError(f"name must be letters, digits and _ . + = - (starting with a letter "
                             f"or digit), got {self.name!r}")
        for key in self.overrides:
            if not isinstance(key, str) or not key or key.startswith("study.") or key == "study" \
                    or key in RESERVED_KEYS:
                raise ValueError(f"overrides: key {key!r} is not allowed (the runner sets "
                                 f"{', '.join(RESERVED_KEYS)} and study.*)")
        check_integer(self, "seeds", 1, allow_none=True)
        check_integer(self, "first_seed", 0, allow_none=True)
        return self

    def override_list(self) -> list[str]:
        """The overrides as ``key=value`` strings for ``load_config`` (values as JSON = YAML)."""
        import json
        return [f"{k}={json.dumps(v)}" for k, v in self.overrides.items()]


@dataclass
class ComparisonSettings:
    """A comparison of two variants declared by the study (an entry of ``study.comparisons``),
    reported beside each variant's same-discount one (its ``baseline``): e.g. the paper's pair
    (shaped at its discount against the baseline at another) or the headline pair.

    Attributes:
        variant: the variant compared (usually a shaped one).
        against: the variant it is compared with (usually a baseline).
        label: what the comparison is, in a few words (shown in the table).
    """

    variant: str
    against: str
    label: Optional[str] = None


@dataclass
class SelectionSettings:
    """How the headline pair is picked from the tuning rows (``study.selection``), stated in the
    config before the last tuning row lands, and applied by ``ndclf study CONFIG --select``.

    The rule (:func:`ndclf.study.selection.select_pair`): on each side, the candidate with the
    lowest mean steps to the criterion over ``seeds`` (a seed that never met it counts at its
    run's budget, ``rl.frames``), ties broken by the higher mean final value of the criterion's
    metric; the pick is made only once every candidate has a record on every seed.

    Attributes:
        seeds: the tuning seeds the means are taken over (e.g. ``[0, 1, 2]``).
        shaped: the shaped side's candidate variants.
        baseline: the baseline side's candidate variants.
        headline: optional ``{pick: fresh variant}`` of either side, e.g.
            ``{ppo-none-g0.99: ppo-none-g0.99-fresh}``: the fresh-seed rows to run once the
            pick is known (printed beside it; declared before they run).
    """

    seeds: list[int] = field(default_factory=lambda: [0, 1, 2])
    shaped: list[str] = field(default_factory=list)
    baseline: list[str] = field(default_factory=list)
    headline: dict = field(default_factory=dict)

    def validate(self) -> "SelectionSettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        if not self.seeds or any(not isinstance(k, int) or isinstance(k, bool) or k < 0
                                 for k in self.seeds):
            raise ValueError(f"seeds must be a non-empty list of seeds >= 0, got {self.seeds!r}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must not repeat a seed, got {self.seeds!r}")
        for side in ("shaped", "baseline"):
            names = getattr(self, side)
            if not names:
                raise ValueError(f"{side} must name at least one candidate variant")
            if len(set(names)) != len(names):
                raise ValueError(f"{side} names a variant twice: {names!r}")
        both = sorted(set(self.shaped) & set(self.baseline))
        if both:
            raise ValueError(f"shaped: {', '.join(both)} also a baseline candidate")
        return self


@dataclass
class StudySettings:
    """A study (the ``study:`` section): variants × seeds, criterion, where results go.

    Attributes:
        variants: the variants (at least one; see :class:`VariantSettings`).
        seeds: K, the number of seeds per variant; first_seed: the first one (a variant's own
            ``seeds`` / ``first_seed`` win for that variant: :meth:`seeds_of`).
        criterion: the success criterion (:class:`CriterionSettings`).
        overrides: ``key=value`` overrides shared by every run of the study.
        results_dir: where result files go (None: ``results/<system>``).
        log_dir: root of the run folders (None: ``<rl.log_dir>/study``); each variant's runs go
            to ``<log_dir>/<variant>/<experiment>/<algo>-<shaping>-seed<k>/`` (TensorBoard,
            checkpoint, ``config.yaml``), the layout of ``ndclf train`` one level down.
        workers: runs at once (None: one per CPU core; each run uses one thread).
        backend: ``"local"`` (process pool) or ``"ray"`` (one Ray task per run).
        cpus_per_run: CPUs each Ray task asks for.
        bootstrap_reps: bootstrap replications of the confidence intervals (default 100000;
            the largest Monte Carlo error of an interval end is stated below each table, see
            :mod:`ndclf.study.stats`; the curve bands of the plots use at most 20000).
        comparisons: pairs compared besides each variant and its ``baseline``
            (:class:`ComparisonSettings`).
        selection: the rule that picks the headline pair from the tuning rows
            (:class:`SelectionSettings`; None: none stated).
    """

    variants: list[VariantSettings] = field(default_factory=list)
    seeds: int = 5
    first_seed: int = 0
    criterion: CriterionSettings = field(default_factory=CriterionSettings)
    overrides: list[str] = field(default_factory=list)
    results_dir: Optional[str] = None
    log_dir: Optional[str] = None
    workers: Optional[int] = None
    backend: Backend = "local"
    cpus_per_run: float = 1.0
    bootstrap_reps: int = 100_000
    comparisons: list[ComparisonSettings] = field(default_factory=list)
    selection: Optional[SelectionSettings] = None

    def validate(self) -> "StudySettings":
        """Check every field; raise ValueError naming the field and the allowed values."""
        if not self.variants:
            raise ValueError("variants: a study needs at least one variant")
        names = [v.name for v in self.variants]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"variants: names must be unique; repeated: {', '.join(dup)}")
        for i, v in enumerate(self.variants):
            if v.baseline is not None and (v.baseline not in names or v.baseline == v.name):
                raise ValueError(f"variants[{i}].baseline: {v.baseline!r} is not another variant; "
                                 f"allowed: {', '.join(n for n in names if n != v.name)}")
        for i, c in enumerate(self.comparisons):
            for key in ("variant", "against"):
                if getattr(c, key) not in names:
                    raise ValueError(f"comparisons[{i}].{key}: {getattr(c, key)!r} is not a "
                                     f"variant; allowed: {', '.join(names)}")
            if c.variant == c.against:
                raise ValueError(f"comparisons[{i}]: variant and against are both {c.variant!r}")
        if self.selection is not None:
            sel = self.selection
            named = [("shaped", n) for n in sel.shaped] + [("baseline", n) for n in sel.baseline]
            named += [("headline", n) for pair in sel.headline.items() for n in pair]
            for side, n in named:
                if n not in names:
                    raise ValueError(f"selection.{side}: {n!r} is not a variant; allowed: "
                                     f"{', '.join(names)}")
            for pick in sel.headline:
                if pick not in sel.shaped + sel.baseline:
                    raise ValueError(f"selection.headline: {pick!r} is not a candidate of "
                                     f"selection.shaped or selection.baseline")
        check_integer(self, "seeds", 1)
        check_integer(self, "first_seed", 0)
        check_integer(self, "workers", 1, allow_none=True)
        check_choice(self, "backend", BACKENDS)
        check_number(self, "cpus_per_run", 0.0, lo_open=True)
        check_integer(self, "bootstrap_reps", 10)
        for i, o in enumerate(self.overrides):
            if not isinstance(o, str) or "=" not in o:
                raise ValueError(f"overrides[{i}]: expected 'key=value', got {o!r}")
            key = o.split("=", 1)[0].strip()
            if key in RESERVED_KEYS or key == "study" or key.startswith("study."):
                raise ValueError(f"overrides[{i}]: key {key!r} is not allowed (the runner sets "
                                 f"{', '.join(RESERVED_KEYS)}; seeds come from study.seeds, "
                                 f"study.first_seed and a variant's own seeds)")
        return self

    @property
    def seed_list(self) -> list[int]:
        """``[first_seed, …, first_seed + seeds − 1]``: the seeds of a variant that names none
        of its own (:meth:`seeds_of`)."""
        return list(range(self.first_seed, self.first_seed + self.seeds))

    def seeds_of(self, variant: VariantSettings) -> list[int]:
        """The seeds of ``variant``: its own ``first_seed`` / ``seeds`` where it names them, the
        study's otherwise (each independently: a variant with only ``first_seed: 100`` runs
        ``study.seeds`` seeds from 100)."""
        first = self.first_seed if variant.first_seed is None else variant.first_seed
        n = self.seeds if variant.seeds is None else variant.seeds
        return list(range(first, first + n))

    def variant(self, name: str) -> VariantSettings:
        """The variant called ``name`` (KeyError listing the names otherwise)."""
        for v in self.variants:
            if v.name == name:
                return v
        raise KeyError(f"no variant {name!r}; allowed: {', '.join(v.name for v in self.variants)}")

    def select(self, names: Optional[list[str]]) -> list[VariantSettings]:
        """The variants named (all if ``names`` is None), in the order given, each once (a name
        given twice is kept at its first place)."""
        if not names:
            return list(self.variants)
        return [self.variant(n) for n in dict.fromkeys(names)]
