"""A config fuzzer (issue 39): seeded mutations of every shipped config go through the config
loader and the prepared run (every check before training: RL and env settings, the cost
estimate, W's files and W itself; nothing trained or written). Each must end in a clean
ConfigError that names a field of the mutated path (or the file W is read from), or in a valid
run; any other exception is a defect. Mutations: wrong types, NaN and infinities, values out of
range, unknown keys, sections replaced by scalars, lists of the wrong length."""

import math
import random
import re
import time
from pathlib import Path

import pytest
import yaml

from ndclf.config import ConfigError, config_from_dict

from hardening_helpers import ROOT

CONFIGS = ["dubins", "drone", "lunar_lander"]
#: mutations per shipped config
PER_CONFIG = 200
#: top-level sections the prepared run does not read (the study plans runs, the solver and the
#: fit make W's files): a mutation there that loads is a valid run without preparing it again
NOT_PREPARED = ("study", "solver", "fit", "experiment")

WRONG = ["abc", [1, 2, 3], {"x": 1}, True, None, 3.5, -7, ""]


def _paths(node, prefix=()):
    """Every key path below the root: dict keys and list indices."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


def _get(node, path):
    for k in path:
        node = node[k]
    return node


def _mutate(data: dict, rng: random.Random) -> tuple:
    """Mutate ``data`` in place at a random path; returns (path, what was done)."""
    path = rng.choice(list(_paths(data)))
    parent, key = _get(data, path[:-1]), path[-1]
    value = parent[key]
    kinds = ["wrong type", "nan", "inf", "out of range"]
    if isinstance(value, dict):
        kinds += ["unknown key", "section to scalar", "section to scalar"]
    if isinstance(value, list):
        kinds += ["list longer", "list shorter", "list empty"]
    kind = rng.choice(kinds)
    if kind == "wrong type":
        new = rng.choice([w for w in WRONG if type(w) is not type(value)])
    elif kind == "nan":
        new = math.nan
    elif kind == "inf":
        new = rng.choice([math.inf, -math.inf])
    elif kind == "out of range":
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            new = rng.choice([-1, 0, -abs(value) * 1e9 - 1, 1e30, 10 ** 22, 2 ** 62])
        else:
            new = rng.choice([-1, 1e30, 0])
    elif kind == "unknown key":
        value["zz_unknown"] = 1
        return path, kind
    elif kind == "section to scalar":
        new = rng.choice([1, "x", True])
    elif kind == "list longer":
        new = value + [value[-1] if value else 1]
    elif kind == "list shorter":
        new = value[:-1]
    else:
        new = []
    parent[key] = new
    return path, f"{kind}: {new!r}"


def _names_a_field(message: str, path: tuple) -> bool:
    """Whether ``message`` names the mutated key (the last key of its path), another field by
    its dotted path (``rl.frames``, ``subsystems[0].shape``: the check relates the mutated one
    to it), or the file W is read from with the command that makes it."""
    leaf = next((k for k in reversed(path) if isinstance(k, str)), "")
    if leaf and re.search(rf"(?<![A-Za-z0-9_]){re.escape(leaf)}(?![A-Za-z0-9_])", message):
        return True
    dotted = re.findall(r"[A-Za-z_]\w*(?:\[\d+\])?\.([A-Za-z_]\w*)", message)
    if any(tail not in ("yaml", "json", "pt", "py", "md") for tail in dotted):
        return True
    return bool(re.search(r"ndclf (fit|solve|check)", message))


@pytest.mark.parametrize("name", CONFIGS)
def test_mutated_configs_end_in_a_config_error_or_a_valid_run(name, monkeypatch, tmp_path):
    from ndclf.rl.run import load_checked_potential, prepare
    monkeypatch.chdir(ROOT)  # the configs' relative paths (checkpoints, outputs) resolve here
    base = yaml.safe_load((ROOT / "configs" / f"{name}.yaml").read_text())
    base.setdefault("rl", {})["log_dir"] = str(tmp_path / "runs")
    rng = random.Random(f"fuzz-{name}")
    bad, outcomes = [], {"config error": 0, "valid run": 0}
    loaded = {}  # W by the settings it is read with
    start = time.perf_counter()
    for i in range(PER_CONFIG):
        data = yaml.safe_load(yaml.safe_dump(base))
        path, what = _mutate(data, rng)
        try:
            cfg = config_from_dict(data, where=name, base_dir=ROOT / "configs")
            if path[0] not in NOT_PREPARED:
                # every check of a run before training; W loaded (and checked) once per source
                key = (str(cfg.system), cfg.rl.shaping, cfg.rl.combine,
                       cfg.rl.combine_temperature, str(cfg.checkpoint_path), str(cfg.grid_dir))
                if key not in loaded:
                    loaded[key] = load_checked_potential(cfg)
                prepare(cfg, check_folder=False, potential=loaded[key])
            outcomes["valid run"] += 1
        except ConfigError as exc:
            outcomes["config error"] += 1
            if not _names_a_field(str(exc), path):
                bad.append(f"#{i} {'.'.join(map(str, path))} {what}: ConfigError naming no "
                           f"field: {exc}")
        except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
            bad.append(f"#{i} {'.'.join(map(str, path))} {what}: {type(exc).__name__}: {exc}")
    assert not bad, f"{len(bad)} of {PER_CONFIG} mutations:\n" + "\n".join(bad[:15])
    assert outcomes["config error"] > PER_CONFIG // 2 and outcomes["valid run"] > 0, outcomes
    assert not (tmp_path / "runs").exists()  # nothing written
    print(f"{name}: {outcomes} in {time.perf_counter() - start:.1f} s")
