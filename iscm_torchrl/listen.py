"""Hear and see an episode: its synthesised audio as WAV, its frames beside their spectrograms as PNG.

``python -m iscm_torchrl.listen task=push_out_three seed=0`` runs the scripted pusher (or
``policy=random``) with sound on and writes ``listen.wav`` (16 kHz, 16-bit mono) and
``listen.png`` (top row: the 84x84 camera frames; bottom row: each step's 32x32 spectrogram,
low frequencies at the bottom, upscaled to 84x84).
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig

from iscm_torchrl.trainer.config_check import ConfigError, check_output_file, check_scene, hydra_command


def listen(cfg: DictConfig) -> None:
    """Run the command on ``cfg`` (configs/listen.yaml)."""
    import imageio.v2 as imageio

    check_scene(cfg)
    if not cfg.out:
        raise ConfigError(f"out must be a path prefix (it writes <out>.wav and <out>.png), got {cfg.out!r}")
    for suffix in (".wav", ".png"):
        check_output_file(Path(f"{cfg.out}{suffix}"), "out")
    # The simulator stack loads after the checks, so that bad input is refused in a moment.
    import torch

    from iscm_torchrl.envs import make_env
    from iscm_torchrl.media import frames_and_spectrograms, write_wav
    from iscm_torchrl.tasks.scripted import scripted_policy
    from iscm_torchrl.trainer.build import env_kwargs

    env = make_env(cfg.task.env_id, seed=cfg.seed, frame_stack=1, **env_kwargs(cfg, cfg.task))
    audio_tf = env.transform[0]
    torch.manual_seed(cfg.seed)
    td = env.reset()
    if cfg.policy == "scripted":
        policy = scripted_policy(env.maniskill_env)
        data = env.rollout(policy.num_steps, policy, auto_reset=False, tensordict=td)
    else:
        data = env.rollout(50, auto_reset=False, tensordict=td)
    data = data["next"][0]
    audio = data["audio"].reshape(-1)
    write_wav(f"{cfg.out}.wav", audio, audio_tf.sample_rate)
    imageio.imwrite(f"{cfg.out}.png", frames_and_spectrograms(data["pixels"], data["spectrogram"]))
    events = int(data["sound_event"].sum())
    print(f"{cfg.task.env_id}, seed {cfg.seed}, {cfg.policy}: {data.shape[0]} steps, {events} with sound, "
          f"peak {audio.abs().max():.3f} FS -> {cfg.out}.wav, {cfg.out}.png")
    env.close()


main = hydra_command("listen", listen)


if __name__ == "__main__":
    main()
