"""Every command's config is typed by its schema (iscm_torchrl/configs/schema.py): each YAML option
composes into its dataclass, enums hold the values their keys allow, and typed values arrive typed."""

import pytest
from hydra import compose, initialize_config_module
from omegaconf import OmegaConf

from iscm_torchrl.configs import schema
from iscm_torchrl.trainer.config_check import CONFIG_DIR

COMMANDS = {"config": schema.TrainConfig, "study": schema.StudyConfig, "report": schema.ReportConfig,
            "record": schema.RecordConfig, "demo": schema.DemoConfig, "listen": schema.ListenConfig,
            "probe": schema.ProbeConfig}


def options(group):
    return sorted(p.stem for p in (CONFIG_DIR / group).glob("*.yaml"))


@pytest.mark.parametrize("name, node", COMMANDS.items())
def test_each_command_composes_into_its_schema(name, node):
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        cfg = compose(name)
    assert OmegaConf.get_type(cfg) is node
    assert not OmegaConf.missing_keys(cfg), f"{name}.yaml leaves keys without a value"


@pytest.mark.parametrize("group, node", [("task", schema.TaskConfig), ("agent", schema.AgentConfig),
                                         ("preset", schema.PresetConfig)])
def test_every_group_option_fills_its_schema(group, node):
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        for option in options(group):
            cfg = compose("config", overrides=[f"{group}={option}"])
            assert OmegaConf.get_type(cfg[group]) is node, option
            missing = [k for k in OmegaConf.missing_keys(cfg) if k.startswith(f"{group}.")]
            assert not missing, f"{group}/{option}.yaml lacks {missing}"


def test_curiosity_keys_are_set_exactly_where_the_agent_uses_them():
    """ICM sets its six keys and no crossmodal one; ISCM all twelve; DDPG none (null)."""
    from iscm_torchrl.trainer.config_check import CURIOSITY_KEYS

    all_keys = CURIOSITY_KEYS["iscm"]
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        for option in options("agent"):
            agent = compose("config", overrides=[f"agent={option}"]).agent
            used = CURIOSITY_KEYS.get(str(agent.curiosity), ())
            assert [k for k in all_keys if agent[k] is not None] == list(used), option


def test_values_arrive_typed_and_enums_compare_as_their_strings():
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        cfg = compose("config", overrides=["seed=7", "preset.gamma=1", "stage=pretrain", "agent=iscm_reg"])
    assert cfg.seed == 7 and type(cfg.seed) is int
    assert cfg.preset.gamma == 1.0 and type(cfg.preset.gamma) is float  # "1" given, a float kept
    assert cfg.stage is schema.Stage.pretrain and cfg.stage == "pretrain" and f"{cfg.stage}" == "pretrain"
    assert cfg.agent.mode == "regressor" and str(cfg.agent.mode) == "regressor"
    saved = OmegaConf.to_yaml(cfg)
    assert "stage: pretrain" in saved and "mode: regressor" in saved  # run_dir/config.yaml reads as before


@pytest.mark.parametrize("override, words", [
    ("seed=abc", "could not be converted to Integer"),
    ("preset.lr=fast", "could not be converted to Float"),
    ("stage=train", "expected one of [all, pretrain, finetune, eval]"),
    ("init=half", "expected one of [full, pr]"),
    ("preset.encoder=big", "expected one of [paper, lite]"),
    ("agent.encoder_loss=actor", "expected one of [curiosity, critic, none]"),
    ("agent.mode=classifier", "expected one of [discriminator, regressor]"),
    ("progress=sometimes", "is not a valid bool"),
    ("env.num_envs=2.5", "could not be converted to Integer"),
])
def test_the_schema_refuses_wrong_types_and_values_outside_its_sets(override, words):
    from iscm_torchrl.trainer.config_check import ConfigError, check_composes

    with pytest.raises(ConfigError) as e:
        check_composes([override], "config")
    key = override.split("=")[0]
    assert str(e.value).startswith(f"{key}: ") and words in str(e.value) and "\n" not in str(e.value)


def test_a_sweep_is_checked_value_by_value():
    from iscm_torchrl.trainer.config_check import ConfigError, check_composes

    check_composes(["seed=0,1", "agent=ddpg,icm"], "config")
    with pytest.raises(ConfigError, match="seed: Value 'x'"):
        check_composes(["agent=ddpg,icm", "seed=0,1,x"], "config")


def test_the_scene_node_is_the_scene_dataclass_and_reaches_the_env_kwargs():
    """Every command's ``scene`` node holds :class:`SceneSettings`' defaults; an override reaches
    ``make_env``'s keyword arguments; a run config without a node (before 2026-12-25) is round 3's env."""
    from iscm_torchrl.scene import SceneSettings
    from iscm_torchrl.trainer.build import env_kwargs, scene_kwargs

    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        for name in ("config", "study", "demo", "listen"):
            cfg = compose(name)
            assert scene_kwargs(cfg) == SceneSettings().kwargs(), name
        cfg = compose("config", overrides=["scene.cube_size=0.07", "scene.ik=tool_down"])
        legacy = compose("config", overrides=["scene=round3"])
    kwargs = env_kwargs(cfg, cfg.task)
    assert kwargs["cube_size"] == 0.07 and kwargs["ik"] == "tool_down" and kwargs["control_mode"] == "pd_ee_pos"
    round3 = dict(cube_size=0.045, cube_masses="real", cube_layout="jittered", ik="tool_down", ee_floor=0.03,
                  arm_speed="real", gripper="closed_open")
    assert scene_kwargs(legacy) == round3
    old = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "scene"])  # a config written before the node
    assert scene_kwargs(old) == round3


def test_an_old_run_config_is_upgraded_to_what_it_ran_with():
    """A config written before the keys of ``ADDED`` (and before the scene node) gets the values such
    runs ran with: the reference's update and remedies off, round 3's scene with its task's masses."""
    from omegaconf import OmegaConf

    from iscm_torchrl.configs.upgrade import ADDED, SCENE_BEFORE, upgrade
    from iscm_torchrl.trainer.build import scene_kwargs

    old = OmegaConf.create({"task": {"name": "push_out_three", "cube_masses": "real"},
                            "agent": {"name": "iscm", "curiosity": "iscm"}, "preset": {"name": "cpu"}})
    new = upgrade(old)
    assert all(OmegaConf.select(new, key) == value for key, (_, value) in ADDED.items())
    assert new.scene == OmegaConf.merge(OmegaConf.load(SCENE_BEFORE),
                                        {"cube_masses": "real"})
    assert scene_kwargs(old) == scene_kwargs(new) and "scene" not in old  # the input is left as it was
    today = upgrade(new)
    assert today == new  # a config with every key is unchanged


def test_round4_preset_is_the_study_at_the_papers_fine_tuning_length():
    """preset=round4: the study's settings (fp32, both fine-tunings, the reference's 4,000 seed frames),
    the paper's 30,000 fine-tuning frames in a buffer that holds them all, issue 57's pre-training length."""
    with initialize_config_module("iscm_torchrl.configs", version_base="1.3"):
        study, round4 = (compose("config", overrides=[f"preset={p}"]).preset for p in ("study", "round4"))
    assert (round4.finetune_frames, round4.pretrain_frames, round4.init_random_frames) == (30000, 20000, 4000)
    assert round4.buffer_size >= max(round4.finetune_frames, round4.pretrain_frames)
    differs = {k for k in study if study[k] != round4[k]}
    assert differs == {"name", "finetune_frames"}
