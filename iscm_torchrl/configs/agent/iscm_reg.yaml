# ISCM with the regressor onto a frozen random audio encoder (ISCM/Reg).
defaults:
  - iscm
  - _self_
name: iscm_reg
mode: regressor
