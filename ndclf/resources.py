"""What this machine can hold (stdlib only, for every floor): the memory still available on a
device, and byte counts as text. The cost estimates before long work (``ndclf solve``'s grids,
:mod:`ndclf.rl.costs` for ``train`` and ``study``) compare their figures with it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional


def available_memory(device: str = "cpu") -> Optional[int]:
    """Bytes this machine can still allocate on ``device``: ``MemAvailable`` of
    ``/proc/meminfo`` (else the physical memory) for the CPU, the free memory of a CUDA device
    (``torch.cuda.mem_get_info``); None where it cannot be told."""
    if str(device).startswith("cuda"):
        try:
            import torch
            return int(torch.cuda.mem_get_info(torch.device(device))[0])
        except Exception:  # noqa: BLE001 - no usable CUDA: the device check reports it
            return None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def bytes_text(n: float) -> str:
    """``n`` bytes in decimal units: ``"1.28 TB"``, ``"189 kB"``."""
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} TB"
