"""The study's variants: the paper's labels, and the trainer stages each agent runs."""

from __future__ import annotations

# Variant name -> (agent, trainer stage): the paper's labels.
VARIANTS: dict[str, tuple[str, str]] = {
    "DDPG": ("ddpg", "finetune_scratch"),
    "DDPG-Enc": ("ddpg_enc", "finetune_scratch"),
    "ICM": ("icm", "finetune_full"),
    "ICM-PR": ("icm", "finetune_pr"),
    "ISCM": ("iscm", "finetune_full"),
    "ISCM-PR": ("iscm", "finetune_pr"),
    "ISCM/Reg": ("iscm_reg", "finetune_full"),
    "ISCM/Reg-PR": ("iscm_reg", "finetune_pr"),
    "ICM-Random-PR": ("icm_random", "finetune_pr"),  # the control (round 3): ICM's encoder on random data
}
CONTROLS = ("ICM-Random-PR",)  # variants a study has only where it ran them (agents=[...,icm_random])


def study_variants(agents) -> list[str]:
    """The variants of a study whose runs have ``agents``: the paper's and DDPG-Enc always, a control
    only where its agent ran."""
    return [v for v, (agent, _) in VARIANTS.items() if v not in CONTROLS or agent in agents]
AGENT_STAGES = {"ddpg": ("finetune_scratch",), "ddpg_enc": ("finetune_scratch",),
                "icm": ("pretrain", "finetune_full", "finetune_pr"),
                "iscm": ("pretrain", "finetune_full", "finetune_pr"),
                "iscm_reg": ("pretrain", "finetune_full", "finetune_pr"),
                "icm_random": ("pretrain", "finetune_pr")}  # the control: its policy never acted
