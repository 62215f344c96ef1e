"""Sound-guided exploration (ISCM) on ManiSkill 3 as a TorchRL pipeline."""
