"""A tiny TorchRL env that emits the impulse keys, to test the sound transforms without physics.

The action [N, C] in [0, 1] is each cube's impact impulse (N*s), placed in substep ``hit_substep``
with the table as partner; every cube scrapes at ``scrape`` W.
"""

import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase


class ImpulseToyEnv(EnvBase):
    def __init__(self, num_envs: int = 1, materials=(0, 1, 2), substeps: int = 5, hit_substep: int = 0,
                 scrape: float = 0.0, distance: float = 0.8):
        super().__init__(batch_size=torch.Size([num_envs]))
        self.c, self.s, self.k = len(materials), substeps, hit_substep
        self.materials = torch.tensor(materials).expand(num_envs, -1)
        self.scrape_w, self.distance = scrape, distance
        n = self.batch_size
        self.observation_spec = Composite(
            impact_impulse=Unbounded(shape=(*n, self.c, substeps)),
            impact_partner=Categorical(4, shape=(*n, self.c, substeps), dtype=torch.int64),
            scrape=Unbounded(shape=(*n, self.c, substeps)),
            material_id=Categorical(5, shape=(*n, self.c), dtype=torch.int64),
            mic_distance=Unbounded(shape=(*n, self.c)),
            shape=n,
        )
        self.action_spec = Bounded(0.0, 1.0, shape=(*n, self.c))
        self.reward_spec = Unbounded(shape=(*n, 1))
        flag = Categorical(2, shape=(*n, 1), dtype=torch.bool)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=n)

    def _obs(self, impulse: torch.Tensor) -> dict:
        n = self.batch_size[0]
        imp = torch.zeros(n, self.c, self.s)
        imp[..., self.k] = impulse
        return dict(impact_impulse=imp, impact_partner=(imp > 0).long(),
                    scrape=torch.full((n, self.c, self.s), self.scrape_w),
                    material_id=self.materials.clone(), mic_distance=torch.full((n, self.c), self.distance))

    def _reset(self, tensordict=None, **kwargs):
        n = self.batch_size[0]
        out = self._obs(torch.zeros(n, self.c))
        out.update(done=torch.zeros(n, 1, dtype=torch.bool), terminated=torch.zeros(n, 1, dtype=torch.bool),
                   truncated=torch.zeros(n, 1, dtype=torch.bool))
        return TensorDict(out, batch_size=self.batch_size)

    def _step(self, tensordict):
        n = self.batch_size[0]
        out = self._obs(tensordict["action"])
        out.update(reward=torch.zeros(n, 1), done=torch.zeros(n, 1, dtype=torch.bool),
                   terminated=torch.zeros(n, 1, dtype=torch.bool), truncated=torch.zeros(n, 1, dtype=torch.bool))
        return TensorDict(out, batch_size=self.batch_size)

    def _set_seed(self, seed):
        pass


def make_toy_with_sound(num_envs: int = 1):
    """A toy env with the three sound transforms (module level, so ParallelEnv can pickle it)."""
    from torchrl.envs import Compose, TransformedEnv

    from iscm_torchrl.transforms import sound_transforms

    return TransformedEnv(ImpulseToyEnv(num_envs), Compose(*sound_transforms()))
