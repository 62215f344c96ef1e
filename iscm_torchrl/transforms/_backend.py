"""Array backend of the sound transforms: numpy for a few envs on the CPU, torch otherwise.

The transforms' per-step arithmetic for one env runs on small arrays (a few thousand numbers),
where torch's per-operation dispatch (3-6 us) costs more than the arithmetic; numpy's is under
1 us. For large batches torch's multi-threaded kernels win (measured: 1,024 envs take 10 us an
env-step with torch, 32 with numpy). CPU tensors are viewed as numpy arrays without a copy, and
the results viewed back. The math is
written once with the operators, methods and ``xp.*`` functions that numpy and torch share
(``xp.stack``, ``xp.concatenate``, ``xp.log10``, ``xp.amax``, ``@``, ``.sum``, ``.reshape``,
``.swapaxes``, ``.clip``, fancy indexing), so CUDA tensors take the same code through torch.
"""

from __future__ import annotations

from types import ModuleType

import numpy as np
import torch

NUMPY_MAX_BATCH = 16  # envs


def backend(batch: int, device: torch.device) -> ModuleType:
    """``numpy`` for at most :data:`NUMPY_MAX_BATCH` envs on the CPU, else ``torch``."""
    return np if device.type == "cpu" and batch <= NUMPY_MAX_BATCH else torch


def namespace(x: torch.Tensor) -> ModuleType:
    """:func:`backend` of a tensor whose dim 0 is the envs."""
    return backend(x.shape[0] if x.ndim else 0, x.device)


def view(x: torch.Tensor, xp: ModuleType):
    """``x`` as an array of ``xp`` (numpy: a zero-copy view of a CPU tensor)."""
    return x.numpy() if xp is np else x


def to_tensor(a) -> torch.Tensor:
    """A backend array as a torch tensor (zero-copy from numpy)."""
    return torch.from_numpy(np.ascontiguousarray(a)) if isinstance(a, np.ndarray) else a
