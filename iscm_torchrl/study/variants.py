"""The study's variants: the paper's labels, the trainer stages each agent runs, and how the tables
and figures name and colour each agent."""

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

RANDOM_ACTIONS = "uniform random actions"
CONTROL_LABEL = "ICM on uniform random actions (the control)"
# The curiosity agents' pre-training; the control's is uniform random actions (ICM's losses learn on them).
AGENT_LABELS = {"icm": "ICM", "iscm": "ISCM", "iscm_reg": "ISCM/Reg", "icm_random": RANDOM_ACTIONS}
# The paper's colours: ICM orange, ISCM green, ISCM/Reg red, DDPG grey (-PR dashed in the figures); the
# control (ICM's losses on uniform random actions) brown.
COLOURS = {"ddpg": "0.45", "ddpg_enc": "0.7", "icm": "tab:orange", "iscm": "tab:green", "iscm_reg": "tab:red",
           "icm_random": "tab:brown"}
