"""Type and range checks of the agents' SB3 arguments (constructor, ``learn``, ``load``), one message each.

The hyperparameters proper are checked by :mod:`gan_transfer.hyperparameters`; this module checks the
arguments SB3's base class would otherwise take as they come (a policy name, the TensorBoard folder,
``verbose``, ``seed``, ``device``) and those of ``learn`` and ``load``. Every refusal is a
``ValueError`` naming the argument: ``learn(1.5)``, ``learn("100")`` and ``learn(True)`` are refused
(``learn(1e5)``, a float with an integral value, is accepted as ``100_000``).
"""

from __future__ import annotations

import os
from typing import Any

import torch as th

from gan_transfer.hyperparameters import MAX_TIMESTEPS, check_bool, check_count, check_int, check_seed, check_verbose


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def check_policy(policy: Any, aliases: dict[str, type]) -> None:
    """A policy name of ``aliases`` or a subclass of one of their classes.

    :param policy: the value given.
    :param aliases: the algorithm's ``policy_aliases``.
    """
    if isinstance(policy, str):
        if policy not in aliases:
            raise ValueError(f"unknown policy {policy!r}; expected one of {tuple(aliases)}")
        return
    if isinstance(policy, type) and any(issubclass(policy, k) for k in aliases.values()):
        return
    raise ValueError(f"policy is {_short(policy)}; expected one of {tuple(aliases)} or a subclass of their class")


def check_path_argument(value: Any, name: str) -> None:
    """``None`` or a path (a string or ``os.PathLike``), e.g. ``tensorboard_log``.

    :param value: the value given.
    :param name: the argument's name.
    """
    if value is not None and not isinstance(value, (str, os.PathLike)):
        raise ValueError(f"{name} is {_short(value)}; expected a folder path (str or pathlib.Path) or None")


def check_device(value: Any) -> None:
    """SB3's ``device``: a string (``"auto"``, ``"cpu"``, ``"cuda"``, ...) or a ``torch.device``.

    :param value: the value given.
    """
    if isinstance(value, th.device):
        return
    if not isinstance(value, str):
        raise ValueError(f"device is {_short(value)}; expected a string such as 'auto' or 'cpu', or a torch.device")
    try:
        th.device("cpu" if value == "auto" else value)
    except RuntimeError as err:
        raise ValueError(f"device is {value!r}, which torch does not know: {err}") from None


def check_sb3_arguments(policy: Any, aliases: dict[str, type], tensorboard_log: Any, verbose: Any, seed: Any,
                        device: Any) -> None:
    """The constructor arguments SB3's ``BaseAlgorithm`` takes as they come.

    :param policy: the policy name or class.
    :param aliases: the algorithm's ``policy_aliases``.
    :param tensorboard_log: ``None`` or a folder.
    :param verbose: 0, 1 or 2.
    :param seed: ``None`` or an integer in ``[0, 2**32 - 1]``.
    :param device: a string or a ``torch.device``.
    """
    check_policy(policy, aliases)
    check_path_argument(tensorboard_log, "tensorboard_log")
    check_verbose(verbose)
    check_seed(seed)
    check_device(device)


def check_learn_arguments(total_timesteps: Any, log_interval: Any, tb_log_name: Any, reset_num_timesteps: Any,
                          progress_bar: Any) -> int:
    """``learn``'s arguments (the callback is SB3's to check).

    :param total_timesteps: an integer (or an integral float) in ``[1, 10**12]``.
    :param log_interval: ``None`` or an integer ``>= 1``.
    :param tb_log_name: a string.
    :param reset_num_timesteps: a bool.
    :param progress_bar: a bool.
    :return: ``total_timesteps`` as an int.
    """
    total = check_count(total_timesteps, "total_timesteps", 1, MAX_TIMESTEPS)
    if log_interval is not None:
        check_int(log_interval, "log_interval", 1, MAX_TIMESTEPS)
    if not isinstance(tb_log_name, str) or not tb_log_name or len(tb_log_name) > 255:
        raise ValueError(f"tb_log_name is {_short(tb_log_name)}; expected a non-empty string (a folder name)")
    check_bool(reset_num_timesteps, "reset_num_timesteps")
    check_bool(progress_bar, "progress_bar")
    return total


def check_load_arguments(custom_objects: Any, print_system_info: Any, force_reset: Any, trust_pickled_data: Any,
                         device: Any) -> None:
    """``load``'s arguments besides the path and the env (those are checked as they are read).

    :param custom_objects: ``None`` or a dict keyed by attribute names.
    :param print_system_info: a bool.
    :param force_reset: a bool.
    :param trust_pickled_data: a bool.
    :param device: a string or a ``torch.device``.
    """
    if custom_objects is not None and (not isinstance(custom_objects, dict)
                                       or not all(isinstance(k, str) for k in custom_objects)):
        raise ValueError(f"custom_objects is {_short(custom_objects)}; expected None or a dict of attribute name -> "
                         "value")
    check_bool(print_system_info, "print_system_info")
    check_bool(force_reset, "force_reset")
    check_bool(trust_pickled_data, "trust_pickled_data")
    check_device(device)
