"""RAdam whose rectified steps run PyTorch's fused Adam kernel: the same update in one pass.

``torch.optim.RAdam`` has no fused implementation; its multi-tensor step reads and writes the
weights and both moment buffers in about ten separate passes, which on a CPU is memory-bound
(about 50 ms a step over the cpu preset's 10 M parameters here, against 10 ms fused:
docs/performance.md). Once the variance is tractable (``rho_t > 5``, from the 6th step on with
beta2 = 0.999), RAdam's step is Adam's with two scalars changed::

    RAdam:  p -= lr * r_t / bc1 * m * sqrt(bc2) / (sqrt(v) + eps)
    Adam:   p -= lr'       / bc1 * m / (sqrt(v) / sqrt(bc2) + eps')
            with lr' = lr * r_t and eps' = eps / sqrt(bc2), the two are equal,

where ``bc1 = 1 - beta1^t``, ``bc2 = 1 - beta2^t`` and ``r_t`` is RAdam's rectification factor.
So those steps call ``torch._fused_adam_`` (the kernel behind ``Adam(fused=True)``) with ``lr'``
and ``eps'``, and the first steps (momentum SGD in RAdam) call torch's own RAdam function. The
moments, step counts and state dict are torch.optim.RAdam's: a checkpoint of either loads in the
other. The two agree to float rounding (tests/objectives/test_radam.py). The fused path is for weights on the
CPU; elsewhere (and in the other cases :class:`FusedRAdam` lists) a group takes torch's own step.
``torch._fused_adam_`` (CPU since torch 2.4) and ``RAdam._init_group`` are torch internals.
"""

from __future__ import annotations

import math

import torch
from torch.optim.radam import radam

# RAdam's options the fused kernel has no equal for: a group with any of them set takes torch's step.
TORCH_STEP_OPTIONS = ("weight_decay", "maximize", "differentiable", "capturable", "decoupled_weight_decay")


class FusedRAdam(torch.optim.RAdam):
    """``torch.optim.RAdam`` (the same arguments; ``foreach`` by default) with the fused rectified step.

    A group takes torch's own RAdam step instead wherever the fused one would not be the same: in its
    first 5 steps, with weight decay, ``maximize``, ``differentiable`` or ``capturable``, complex or
    non-CPU parameters (RAdam's step counts live on the CPU), parameters whose step counts differ (some
    had no gradient at some step), or a parameter whose gradient or moments are laid out otherwise
    than it (the fused kernel walks memory in storage order).
    """

    def __init__(self, params, lr: float = 1e-3, **kwargs):
        kwargs.setdefault("foreach", True)
        super().__init__(params, lr=lr, **kwargs)

    @torch.no_grad()
    def step(self, closure=None):
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            params, grads, exp_avgs, exp_avg_sqs, steps = [], [], [], [], []
            has_complex = self._init_group(group, params, grads, exp_avgs, exp_avg_sqs, steps)
            if not params:
                continue
            beta1, beta2 = group["betas"]
            t = steps[0].item() + 1  # the step about to be taken
            rho_inf = 2 / (1 - beta2) - 1
            bc2 = 1 - beta2**t
            rho_t = rho_inf - 2 * t * beta2**t / bc2
            fusable = (rho_t > 5 and not has_complex and not any(group[k] for k in TORCH_STEP_OPTIONS)
                       and all(p.is_cpu and p.stride() == g.stride() == m.stride() == v.stride()
                               for p, g, m, v in zip(params, grads, exp_avgs, exp_avg_sqs))
                       and all(s.item() + 1 == t for s in steps))
            if not fusable:
                options = {k: group[k] for k in ("foreach", *TORCH_STEP_OPTIONS)}
                radam(params, grads, exp_avgs, exp_avg_sqs, steps, beta1=beta1, beta2=beta2, lr=group["lr"],
                      eps=group["eps"], has_complex=has_complex, **options)
                continue
            rect = math.sqrt((rho_t - 4) * (rho_t - 2) * rho_inf / ((rho_inf - 4) * (rho_inf - 2) * rho_t))
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(params, grads, exp_avgs, exp_avg_sqs, [], steps, lr=group["lr"] * rect,
                               beta1=beta1, beta2=beta2, weight_decay=0.0, eps=group["eps"] / math.sqrt(bc2),
                               amsgrad=False, maximize=False)
        return loss
