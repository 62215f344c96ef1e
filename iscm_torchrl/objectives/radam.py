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
other. The two agree to float rounding (tests/test_radam.py). Weights off the CPU (where RAdam's
step counts are not) take torch's RAdam step throughout.
"""

from __future__ import annotations

import math

import torch
from torch.optim.radam import radam


class FusedRAdam(torch.optim.RAdam):
    """``torch.optim.RAdam`` (no weight decay, real parameters) with the fused rectified step."""

    def __init__(self, params, lr: float = 1e-3, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        super().__init__(params, lr=lr, betas=betas, eps=eps, foreach=True)

    @torch.no_grad()
    def step(self, closure=None):
        loss = None
        if closure is not None:
            with torch.enable_grad():
                loss = closure()
        for group in self.param_groups:
            params, grads, exp_avgs, exp_avg_sqs, steps = [], [], [], [], []
            if self._init_group(group, params, grads, exp_avgs, exp_avg_sqs, steps):
                raise ValueError("FusedRAdam takes real parameters only")
            if not params:
                continue
            beta1, beta2 = group["betas"]
            t = steps[0].item() + 1  # the step about to be taken (a group's parameters step together)
            rho_inf = 2 / (1 - beta2) - 1
            bc2 = 1 - beta2**t
            rho_t = rho_inf - 2 * t * beta2**t / bc2
            # RAdam keeps its step counts on the CPU; the fused kernel wants them beside the weights.
            if rho_t <= 5 or not params[0].is_cpu or any(s.item() + 1 != t for s in steps):
                radam(params, grads, exp_avgs, exp_avg_sqs, steps, foreach=True, beta1=beta1, beta2=beta2,
                      lr=group["lr"], weight_decay=0.0, eps=group["eps"])
                continue
            rect = math.sqrt((rho_t - 4) * (rho_t - 2) * rho_inf / ((rho_inf - 4) * (rho_inf - 2) * rho_t))
            torch._foreach_add_(steps, 1)
            torch._fused_adam_(params, grads, exp_avgs, exp_avg_sqs, [], steps, lr=group["lr"] * rect,
                               beta1=beta1, beta2=beta2, weight_decay=0.0, eps=group["eps"] / math.sqrt(bc2),
                               amsgrad=False, maximize=False)
        return loss
