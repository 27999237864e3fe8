"""Choosing the torch device of a prior: ``"cpu"``, ``"cuda"`` / ``"cuda:<i>"``, or ``"auto"``.

A CUDA device asked for on a machine without one is a ValueError naming the problem, raised before
any work starts (torch would otherwise fail later, deep inside a training loop, with a RuntimeError).
``"auto"`` takes the first GPU when torch sees one and the CPU otherwise.
"""

from __future__ import annotations

import torch

DEVICE_HELP = "torch device: cpu, cuda, cuda:<i> or auto (a GPU when present)"


def resolve_device(device: str | torch.device | None = "cpu") -> torch.device:
    """The torch device named by ``device``, checked to exist.

    :param device: ``"cpu"``, ``"cuda"``, ``"cuda:<i>"``, ``"auto"``, a ``torch.device`` or ``None`` (CPU).
    :return: the device.
    :raises ValueError: an unknown name, or a CUDA device that this machine does not have.
    """
    if device is None:
        return torch.device("cpu")
    if isinstance(device, str) and device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError):
        raise ValueError(f"device {device!r} is not a torch device name ({DEVICE_HELP})") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {device!r} asked for, but torch sees no CUDA GPU here; use 'cpu' or 'auto'")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise ValueError(f"device {device!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    elif dev.type != "cpu":
        raise ValueError(f"device {device!r} is not supported ({DEVICE_HELP})")
    return dev
