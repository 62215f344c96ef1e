"""The values each of the agent's string settings allows, in one place.

The objectives and networks refuse anything else (a ValueError naming the allowed values, in this
order), and the configs' schema (:mod:`iscm_torchrl.configs.schema`) makes its enums of these tuples,
so that hydra refuses the same values in one line. Pure Python: the configs' checks import it without
torch.
"""

__all__ = ["CROSSMODAL_MODES", "ENCODER_LOSSES", "ENCODER_SIZES", "OBJECTIVES", "PRECISIONS", "RADAM_STEPS",
           "REGRESSIONS", "UPDATE_STEPS"]

OBJECTIVES = ("code", "paper")  # the curiosity losses' form: the paper's code, or its equations
CROSSMODAL_MODES = ("discriminator", "regressor")  # ISCM's vision-to-sound model
ENCODER_LOSSES = ("curiosity", "critic", "none")  # what trains the encoder (fine-tuning: the last two)
ENCODER_SIZES = ("paper", "lite")  # the encoder's strides: 39,200 or 1,568 features
PRECISIONS = ("fp32", "bf16")  # the update's forward passes
RADAM_STEPS = ("fused", "foreach")  # how the RAdam optimizers step
UPDATE_STEPS = ("sequential", "joint")  # the losses stepped in turn, or one backward of their sum
REGRESSIONS = ("heads", "min")  # what the critic loss regresses to the target
