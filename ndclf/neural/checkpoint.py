"""Checkpoint folders of fitted networks: ``<dir>/dclf.json`` + one ``<subsystem>.pt`` each.

``dclf.json`` holds ``format_version``, ``system``, ``state_dim``, ``combine``, ``grid_dir`` and a
list ``subsystems`` of entries with ``name``, ``states`` (full-state indices), ``controls``,
``file``, ``architecture`` (:meth:`SubsystemCLVF.architecture`), ``gamma``, ``grid``
(:meth:`Grid.to_dict`), ``grid_hash`` (:func:`grid_hash`), ``solver`` (the grid's solver
settings), ``fit_settings``, ``metrics`` (validation figures against the grid, see
:func:`ndclf.neural.fit.fit_metrics`) and ``network_figures`` (:func:`network_figures`, figures
of the network alone on a fixed evaluation set, re-computable without the grid).
The ``.pt`` files are plain state dicts (loaded with ``weights_only=True``). Every file is written
to a temporary name and moved into place with ``os.replace``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import torch

from ndclf.files import atomic_write, atomic_write_text
from ndclf.files import json_safe  # defined in ndclf.files; this old import path still works
from ndclf.grid_solver.value_grid import ValueGrid
from ndclf.neural.dclf import METADATA_FILE
from ndclf.neural.fit import sample_box
from ndclf.neural.model import SubsystemCLVF
from ndclf.neural.residual import decrease_residual, value_and_input_grad

FORMAT_VERSION = 1
EVAL_SEED = 20_241


def grid_hash(vg: ValueGrid) -> str:
    """SHA-256 (hex) of the grid description and its node values as float64 bytes."""
    h = hashlib.sha256(json.dumps(vg.grid.to_dict(), sort_keys=True).encode())
    h.update(vg.values.detach().cpu().double().contiguous().numpy().tobytes())
    return h.hexdigest()


def save_network(path: str | Path, net: SubsystemCLVF) -> None:
    """The network's state dict (tensors only) to ``path``, atomically."""
    state = {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}
    atomic_write(path, lambda tmp: torch.save(state, tmp))


def network_figures(net: SubsystemCLVF, system, gamma: float, tol_abs: float,
                    count: int = 1024, seed: int = EVAL_SEED) -> dict:
    """Figures of the network alone on ``count`` states uniform in its box (seeded).

    Returns ``seed``, ``count``, ``value_mean``, ``value_max``, ``grad_norm_mean`` (units of V per
    state unit), ``decrease_fraction`` (min_u ∇V·f + γV <= tol_abs), ``value_at_anchor`` and
    ``values_head`` (the first 8 values), all computed in float32 on CPU.
    """
    z = sample_box(net.lo, net.hi, count, torch.Generator().manual_seed(seed))
    was = net.training
    net.eval()
    with torch.enable_grad():
        v, g = value_and_input_grad(net, z, create_graph=False)
    net.train(was)
    v, g = v.detach(), g.detach()
    res = decrease_residual(system, z, v, g, gamma)
    anchor = float(net(net.anchor.unsqueeze(0)).detach()[0])
    return {"seed": seed, "count": count, "value_mean": float(v.mean()),
            "value_max": float(v.max()), "grad_norm_mean": float(g.norm(dim=-1).mean()),
            "decrease_fraction": float((res <= tol_abs).float().mean()),
            "value_at_anchor": anchor, "values_head": [float(t) for t in v[:8]]}


def save_checkpoint(directory: str | Path, meta: dict, networks: dict[str, SubsystemCLVF]) -> None:
    """Write ``<name>.pt`` for every network, then ``dclf.json`` (``meta`` plus format_version).

    ``meta["subsystems"]`` entries must name their ``file``; a network without an entry, or an
    entry without a network, raises ValueError.
    """
    directory = Path(directory)
    names = [e["name"] for e in meta["subsystems"]]
    if sorted(names) != sorted(networks):
        raise ValueError(
            f"metadata subsystems {names} do not match the networks {sorted(networks)}")
    for entry in meta["subsystems"]:
        save_network(directory / entry["file"], networks[entry["name"]])
    meta = dict(meta, format_version=FORMAT_VERSION)
    atomic_write_text(directory / METADATA_FILE, json.dumps(json_safe(meta), indent=1))

